//! The `ulvio` binary as a user meets it: help, exit codes, `info`, `convert`, `run`, `eval`,
//! `demo` and `experiment`'s arguments.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use vio_model::weights::{write_safetensors, StoreAs};
use vio_model::UlVio;

#[test]
fn help_and_usage_errors() {
    let (code, out, _) = ulvio(&["--help"]);
    assert_eq!(code, 0);
    assert!(
        out.contains("info") && out.contains("convert") && out.contains("bench"),
        "{out}"
    );
    let (code, _, err) = ulvio(&[]);
    assert_eq!(code, 2, "no subcommand is a usage error");
    assert!(err.contains("Usage"), "{err}");
    let (code, _, err) = ulvio(&["info", "/nonexistent/w.safetensors"]);
    assert_eq!(code, 1);
    assert!(err.contains("/nonexistent/w.safetensors"), "{err}");
    // A pair of numbers is checked before anything runs.
    for bad in ["0.1", "0.1,x", "0.1,-1", "0.1,0.2,0.3"] {
        let (code, _, err) = ulvio(&["experiment", "continual", "--learn-scale", bad]);
        assert_eq!(code, 2, "--learn-scale {bad}");
        assert!(err.contains("learn-scale"), "{err}");
    }
}

/// `demo` and `run` list the flags a user needs; the knobs for studying the method are with
/// `ulvio experiment`, whose help (every subcommand's) says what each does, not how it came.
#[test]
fn the_users_commands_hold_the_users_flags_and_the_research_knobs_are_with_experiment() {
    let knobs = [
        "--teacher",
        "--source-every",
        "--map-distances",
        "--learn-scale",
        "--fixed-scale",
        "--matching",
        "--calib-seed",
        "--lr",
        "--beta",
    ];
    let (code, demo, _) = ulvio(&["demo", "--help"]);
    assert_eq!(code, 0);
    for flag in ["--out", "--frames", "--seed", "--weights", "--threads"] {
        assert!(demo.contains(flag), "{flag}: {demo}");
    }
    let (_, run, _) = ulvio(&["run", "--help"]);
    for k in knobs {
        assert!(!demo.contains(k) && !run.contains(k), "{k}: {demo}\n{run}");
    }
    let (code, study, _) = ulvio(&["experiment", "demo", "--help"]);
    assert_eq!(code, 0);
    for k in knobs {
        assert!(study.contains(k), "{k}: {study}");
    }
    // A drone experiment, not one named after a dataset it does not read.
    assert_eq!(ulvio(&["experiment", "euroc", "--help"]).0, 2);
    let (_, list, _) = ulvio(&["experiment", "--help"]);
    let subcommands = [
        "tune",
        "continual",
        "single-shift",
        "stationary",
        "drone",
        "open-set",
        "demo",
    ];
    for sub in subcommands {
        let (code, help, err) = ulvio(&["experiment", sub, "--help"]);
        assert_eq!(code, 0, "{sub}: {err}");
        for text in [&help, &list] {
            let lower = text.to_lowercase();
            for word in ["session ", "issue "] {
                let dated = lower.match_indices(word).any(|(i, _)| {
                    lower[i + word.len()..].starts_with(|c: char| c.is_ascii_digit())
                });
                assert!(!dated, "{sub}: {text}");
            }
            let mark = format!("[{}]", "ours");
            assert!(!text.contains(&mark), "{sub}: {text}");
        }
    }
    let (_, drone, _) = ulvio(&["experiment", "drone", "--help"]);
    assert!(drone.contains("results/drone"), "{drone}");
}

#[test]
fn info_counts_modules_with_and_without_the_inertial_decoder() {
    let with = tmp("with.safetensors");
    write_safetensors(&UlVio::new(1, true).to_checkpoint(), StoreAs::F16, &with).unwrap();
    let (code, out, err) = ulvio(&["info", with.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("944,286") && out.contains("50,310"), "{out}");
    let without = tmp("without.safetensors");
    write_safetensors(
        &UlVio::new(1, false).to_checkpoint(),
        StoreAs::F32,
        &without,
    )
    .unwrap();
    let (_, out, _) = ulvio(&["info", without.to_str().unwrap()]);
    assert!(out.contains("893,976") && out.contains("absent"), "{out}");
}

#[test]
fn convert_the_release_pth_without_python() {
    let Some(pth) = test_support::shared("weights/model_ulvio_v1.pth") else {
        return;
    };
    let out = tmp("release.safetensors");
    let (code, _, err) = ulvio(&["convert", pth.to_str().unwrap(), out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let (code, info, _) = ulvio(&["info", out.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(
        info.contains("893,976") && info.contains("685,554"),
        "{info}"
    );
}

#[test]
fn corrupt_writes_a_changed_png_of_the_same_size() {
    use datasets::image::{read_png, write_png, Image};
    let mut img = Image::new(64, 48, 3);
    img.data
        .iter_mut()
        .enumerate()
        .for_each(|(i, v)| *v = (i * 7 % 251) as u8);
    let (inp, out) = (tmp("in.png"), tmp("out.png"));
    write_png(&inp, &img).unwrap();
    let (code, _, err) = ulvio(&[
        "corrupt",
        "--kind",
        "contrast",
        "--severity",
        "5",
        inp.to_str().unwrap(),
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let back = read_png(&out).unwrap();
    assert_eq!((back.width, back.height, back.channels), (64, 48, 3));
    // Contrast 5 (c = 0.05) pulls every value to within 5 % of its channel mean's distance.
    let spread = |im: &Image| {
        im.data.iter().map(|&v| v as i32).max().unwrap()
            - im.data.iter().map(|&v| v as i32).min().unwrap()
    };
    assert!(
        spread(&back) * 10 < spread(&img),
        "{} vs {}",
        spread(&back),
        spread(&img)
    );
    let (code, _, err) = ulvio(&[
        "corrupt",
        "--kind",
        "fog",
        "--severity",
        "1",
        inp.to_str().unwrap(),
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "an unknown kind is a usage error: {err}");
    let (code, _, _) = ulvio(&[
        "corrupt",
        "--kind",
        "blur",
        "--severity",
        "6",
        inp.to_str().unwrap(),
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "severity 6 is a usage error");
}

#[test]
fn synth_writes_a_folder_the_kitti_loader_reads_and_train_checkpoints() {
    let out = tmp("synth");
    let (code, _, err) = ulvio(&[
        "synth",
        "--drive",
        "procedural:3",
        "--frames",
        "6",
        "--size",
        "64x128",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let seq = datasets::kitti::KittiSequence::open(&out, "00").unwrap();
    assert_eq!((seq.len(), seq.imu().map(|i| i.len())), (6, Some(51)));
    let frame = datasets::image::read_png(&seq.image_paths()[5]).unwrap();
    assert_eq!((frame.width, frame.height), (128, 64));
    let ck = tmp("train");
    let args = [
        "--threads",
        "2",
        "train",
        "--drives",
        "procedural:1",
        "--size",
        "64x128",
        "--max-steps",
        "3",
        "--batch",
        "2",
        "--out",
        ck.to_str().unwrap(),
    ];
    let (code, stdout, err) = ulvio(&args);
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains("epoch   0") && stdout.contains("loss"),
        "{stdout}"
    );
    assert!(ck.join("model.safetensors").exists() && ck.join("trainer.safetensors").exists());
    let (code, _, err) = ulvio(&[
        "synth",
        "--drive",
        "nowhere:1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "a bad drive is reported: {err}");
    assert!(err.contains("nowhere"), "{err}");
}

/// `ulvio train --fit-scale` on a short drone flight, from the drone model: the scale it prints is the least-squares
/// factor of the translations it wrote, so refitting its own output finds 1 (to rounding), and
/// the file's fused translations are the first model's times that factor.
#[test]
fn fit_scale_writes_weights_whose_own_fit_is_one() {
    let init =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../training/candidates/drone.safetensors");
    let fit = |from: &Path, name: &str| -> (f64, PathBuf) {
        let out = tmp(name);
        let (code, stdout, err) = ulvio(&[
            "--threads",
            "2",
            "train",
            "--world",
            "drone",
            "--drives",
            "procedural:3",
            "--frames",
            "12",
            "--size",
            "128x256",
            "--fit-scale",
            "--init",
            from.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        let s: f64 = stdout
            .split_whitespace()
            .nth(1)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no scale in {stdout}"));
        (s, out.join("model.safetensors"))
    };
    let (s, first) = fit(&init, "scale-1");
    assert!(s.is_finite() && s > 0.0 && (s - 1.0).abs() > 1e-3, "{s}");
    let (again, _) = fit(&first, "scale-2");
    assert!((again - 1.0).abs() < 1e-4, "refitted {again}");
    // The written model's last fused layer: translation rows times s, rotation rows as they were.
    let a = vio_model::weights::read_checkpoint(&init).unwrap();
    let b = vio_model::weights::read_checkpoint(&first).unwrap();
    let rows = |ck: &vio_model::weights::Checkpoint| match ck.get("pose_net.regressor.2.bias") {
        Some(vio_model::weights::Value::F32(t)) => t.data().to_vec(),
        _ => panic!("no fused bias"),
    };
    let (ra, rb) = (rows(&a), rows(&b));
    assert_eq!(ra[..3], rb[..3]);
    for k in 3..6 {
        assert!(
            (f64::from(rb[k]) - s * f64::from(ra[k])).abs() < 1e-5,
            "{k}"
        );
    }
}

/// The JSON object `ulvio eval --json` prints: its keys in order and their values (`None`
/// for `null`).
fn eval_json(s: &str) -> Vec<(String, Option<f64>)> {
    let body = s.trim().strip_prefix('{').and_then(|b| b.strip_suffix('}'));
    body.unwrap_or_else(|| panic!("not one JSON object: {s}"))
        .split(',')
        .map(|kv| {
            let (k, v) = kv.split_once(':').unwrap();
            let v = v.trim();
            let v = (v != "null").then(|| v.parse::<f64>().unwrap());
            (k.trim().trim_matches('"').to_string(), v)
        })
        .collect()
}

fn ate(s: &str) -> f64 {
    eval_json(s)[4].1.unwrap()
}

#[test]
fn run_writes_a_trajectory_that_eval_reads_and_malformed_files_name_file_and_line() {
    use datasets::kitti::{read_poses, read_times};
    let data = tmp("run-data");
    let d = data.to_str().unwrap();
    let (code, _, err) = ulvio(&[
        "synth",
        "--drive",
        "procedural:2",
        "--frames",
        "8",
        "--size",
        "64x128",
        "--out",
        d,
    ]);
    assert_eq!(code, 0, "{err}");
    let (with, without) = (tmp("run-with.safetensors"), tmp("run-without.safetensors"));
    write_safetensors(&UlVio::new(3, true).to_checkpoint(), StoreAs::F32, &with).unwrap();
    write_safetensors(
        &UlVio::new(3, false).to_checkpoint(),
        StoreAs::F32,
        &without,
    )
    .unwrap();
    let (est, svg) = (tmp("run-est.txt"), tmp("run.svg"));
    let run = |weights: &PathBuf, more: &[&str]| {
        let mut args = vec![
            "--threads",
            "2",
            "run",
            "--weights",
            weights.to_str().unwrap(),
            "--data",
            d,
            "--seq",
            "00",
            "--size",
            "64x128",
        ];
        args.extend_from_slice(more);
        ulvio(&args)
    };
    // The sequence's own PNG frames, all 8: 7 pairs, 8 poses.
    let (code, out, err) = run(
        &with,
        &[
            "--out",
            est.to_str().unwrap(),
            "--plot",
            svg.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("fused") && out.contains("inertial-only"),
        "{out}"
    );
    assert!(!out.contains("absent"), "{out}");
    assert_eq!(read_poses(&est).unwrap().len(), 8);
    let plot = std::fs::read_to_string(&svg).unwrap();
    assert!(plot.starts_with("<svg") && plot.contains("x (m)") && plot.contains("z (m)"));
    assert!(plot.contains("ground truth") && plot.contains("inertial-only"));
    let (code, out, _) = run(&without, &["--out", est.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(out.contains("absent"), "{out}");

    // eval on the output: the five keys, and alignments that can only lower the ATE (the
    // identity is among the rigid motions, the rigid motions among the similarities).
    let gt = data.join("poses/00.txt");
    let (gt, e) = (gt.to_str().unwrap(), est.to_str().unwrap());
    let mut ates = Vec::new();
    for align in ["none", "se3", "sim3"] {
        let (code, out, err) = ulvio(&["eval", "--gt", gt, "--est", e, "--align", align, "--json"]);
        assert_eq!(code, 0, "{err}");
        let keys: Vec<String> = eval_json(&out).into_iter().map(|(k, _)| k).collect();
        assert_eq!(keys, ["t_rel", "r_rel", "t_rmse", "r_rmse", "ate"], "{out}");
        ates.push(ate(&out));
    }
    assert!(ates[1] <= ates[0] && ates[2] <= ates[1] + 1e-12, "{ates:?}");
    let (code, _, _) = ulvio(&["eval", "--gt", gt, "--est", e, "--align", "affine"]);
    assert_eq!(code, 2, "an unknown alignment is a usage error");

    // Frames 2..6 as TUM, paired by time with the whole ground truth as TUM.
    let tum = tmp("run-est.tum");
    let (code, _, err) = run(
        &without,
        &[
            "--frames",
            "2..6",
            "--format",
            "tum",
            "--out",
            tum.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}");
    let gt_tum = tmp("run-gt.tum");
    let times = read_times(&data.join("sequences/00/times.txt")).unwrap();
    datasets::tum::write_tum(
        &gt_tum,
        &times,
        &read_poses(&data.join("poses/00.txt")).unwrap(),
    )
    .unwrap();
    let (code, out, err) = ulvio(&[
        "eval",
        "--gt",
        gt_tum.to_str().unwrap(),
        "--est",
        tum.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("4 poses paired"), "{out}");
    let (code, _, err) = run(&without, &["--frames", "5..6", "--out", e]);
    assert_eq!(code, 1);
    assert!(err.contains("5..6") && err.contains("2 frames"), "{err}");

    // A malformed estimate: one line of stderr naming the file and the line.
    let bad = tmp("run-bad.txt");
    let mut lines: Vec<String> = std::fs::read_to_string(&est)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    lines[2] = lines[2].replacen(' ', " x ", 1);
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let (code, out, err) = ulvio(&["eval", "--gt", gt, "--est", bad.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("run-bad.txt:3:") && err.contains("`x`"),
        "{err}"
    );
}

#[test]
fn run_renders_kitti_07_and_eval_pairs_it_with_the_ground_truth() {
    let (Some(root), Some(_)) = (
        test_support::shared("data/kitti"),
        test_support::shared("weights/ulvio_v1.safetensors"),
    ) else {
        return;
    };
    let est = tmp("run07.tum");
    // From the project's root, where the default weights (the release, without an inertial
    // decoder) are ../shared/weights/ulvio_v1.safetensors.
    let project = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let (code, out, err) = ulvio_in(
        &project,
        &[
            "--threads",
            "2",
            "run",
            "--data",
            root.to_str().unwrap(),
            "--seq",
            "07",
            "--world",
            "street",
            "--frames",
            "0..6",
            "--size",
            "64x128",
            "--format",
            "tum",
            "--out",
            est.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("street world") && out.contains("fused"),
        "{out}"
    );
    let gt = tmp("gt07.tum");
    let poses = datasets::kitti::read_poses(&root.join("poses/07.txt")).unwrap();
    let times = datasets::kitti::read_times(&root.join("sequences/07/times.txt")).unwrap();
    datasets::tum::write_tum(&gt, &times, &poses).unwrap();
    let (code, out, err) = ulvio(&[
        "eval",
        "--gt",
        gt.to_str().unwrap(),
        "--est",
        est.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("6 poses paired"), "{out}");
    // Six frames of KITTI 07 cover about 4 m: no 100 m segment for t_rel.
    assert!(out.contains("no segment of 100 m"), "{out}");
}

#[test]
fn the_embedded_weights_info_and_average_as_a_user_meets_them() {
    // No file: the embedded weights, their parameter count and their metadata record.
    let (code, out, err) = ulvio(&["info"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("944,286") && out.contains("command:"), "{out}");
    // The mean of two copies of one model is that model (f32 round trip).
    let a = tmp("avg-a.safetensors");
    write_safetensors(&UlVio::new(3, true).to_checkpoint(), StoreAs::F32, &a).unwrap();
    let out_path = tmp("avg-out.safetensors");
    let (a_s, o_s) = (a.to_str().unwrap(), out_path.to_str().unwrap());
    let (code, _, err) = ulvio(&["average", a_s, a_s, "--out", o_s]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        std::fs::read(&out_path).map(|b| b.len()).unwrap(),
        std::fs::read(&a).map(|b| b.len()).unwrap()
    );
    // Checkpoints of different models: a one-line error, exit 1, no panic.
    let b = tmp("avg-b.safetensors");
    write_safetensors(&UlVio::new(3, false).to_checkpoint(), StoreAs::F32, &b).unwrap();
    let (code, _, err) = ulvio(&["average", a_s, b.to_str().unwrap(), "--out", o_s]);
    assert_eq!(code, 1, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    // A file that is not weights at all.
    let junk = tmp("junk.safetensors");
    std::fs::write(&junk, b"not weights").unwrap();
    let (code, _, err) = ulvio(&["info", junk.to_str().unwrap()]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("junk.safetensors"), "{err}");
}

#[test]
fn a_writer_killed_mid_save_leaves_the_previous_file_whole() {
    let dir = tmp("kill");
    std::fs::create_dir_all(&dir).unwrap();
    let (src, target, want_new) = (
        dir.join("src.safetensors"),
        dir.join("target.safetensors"),
        dir.join("new.safetensors"),
    );
    write_safetensors(&UlVio::new(2, true).to_checkpoint(), StoreAs::F32, &src).unwrap();
    let s = src.to_str().unwrap();
    // What a finished save writes, and the file it replaces.
    assert_eq!(ulvio(&["convert", s, want_new.to_str().unwrap()]).0, 0);
    let new = std::fs::read(&want_new).unwrap();
    write_safetensors(&UlVio::new(1, true).to_checkpoint(), StoreAs::F32, &target).unwrap();
    let old = std::fs::read(&target).unwrap();
    assert_ne!(old, new);
    // Kill the writer at spread-out moments (a fixed sequence, 0 to 60 ms).
    let (mut kept, mut replaced) = (0, 0);
    for k in 0..16u64 {
        let mut child = Command::new(env!("CARGO_BIN_EXE_ulvio"))
            .args(["convert", s, target.to_str().unwrap()])
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(k * 37 % 61));
        let _ = child.kill();
        let _ = child.wait();
        let now = std::fs::read(&target).unwrap();
        if now == old {
            kept += 1;
        } else {
            assert_eq!(
                now, new,
                "kill {k}: the target is neither the old file nor the new one"
            );
            replaced += 1;
            std::fs::write(&target, &old).unwrap();
        }
    }
    println!("{kept} kills left the old file, {replaced} came after the rename");
    std::fs::remove_dir_all(&dir).ok();
}

/// `ulvio demo` needs nothing but the binary: run from an empty folder (no `../shared`), it
/// writes its table, per-pair CSV and plots, and the numbers parse and hang together.
#[test]
fn demo_writes_its_table_and_plots() {
    let dir = tmp("demo-cwd");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let (code, stdout, err) = ulvio_in(
        &dir,
        &["demo", "--frames", "24", "--out", out.to_str().unwrap()],
    );
    assert_eq!(code, 0, "{stdout}\n{err}");
    assert!(stdout.contains("corrupted-tta"), "{stdout}");
    for f in ["demo.csv", "per-pair.csv", "error.svg", "trajectory.svg"] {
        let p = out.join(f);
        assert!(
            std::fs::metadata(&p).map(|m| m.len() > 0).unwrap_or(false),
            "{}",
            p.display()
        );
    }
    let svg = std::fs::read_to_string(out.join("trajectory.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("ground truth"));
    // The error plot shades the blur and the rain segment, each with its label.
    let svg = std::fs::read_to_string(out.join("error.svg")).unwrap();
    assert!(svg.contains("blur 3") && svg.contains("rain 3"), "{svg}");
    // The summary says what ran and where the numbers come from.
    for what in [
        "procedural street drive 7",
        "synthesised IMU",
        "weights: embedded",
        "blur 3 frames 8-15, rain 3 frames 16-23",
        "library's defaults",
        "results/demo-seeds/",
    ] {
        assert!(stdout.contains(what), "{what}: {stdout}");
    }
    let table = std::fs::read_to_string(out.join("demo.csv")).unwrap();
    let rows: Vec<Vec<&str>> = table
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let names: Vec<&str> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(names, ["clean-source", "corrupted-source", "corrupted-tta"]);
    for r in &rows {
        let t_rmse: f64 = r[1].parse().unwrap();
        // A car's per-pair translation error, metres: finite, positive, not absurd.
        assert!(t_rmse > 0.0 && t_rmse < 2.0, "{r:?}");
    }
    let ddf: f64 = rows[2][7].parse().unwrap();
    assert!((0.0..=100.0).contains(&ddf));
    // 24 frames: 23 pairs; frames 8..16 blur (domain 1), 16.. rain (2), by the pair's 2nd frame.
    let pp = std::fs::read_to_string(out.join("per-pair.csv")).unwrap();
    let dom: Vec<usize> = pp
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect();
    let want: Vec<usize> = (1..24)
        .map(|f| {
            if f < 8 {
                0
            } else if f < 16 {
                1
            } else {
                2
            }
        })
        .collect();
    assert_eq!(dom, want);
    // The clean source's errors equal the corrupted source's on the clean third (same pixels).
    for l in pp.lines().skip(1).take(7) {
        let v: Vec<&str> = l.split(',').collect();
        assert_eq!(v[4], v[5], "{l}");
    }
    // Every pair's label error: a distance, finite, in metres.
    assert!(stdout.contains("pseudo-labels"), "{stdout}");
    for l in pp.lines().skip(1) {
        let e: f64 = l.split(',').nth(7).unwrap().parse().unwrap();
        assert!(e.is_finite() && (0.0..2.0).contains(&e), "{l}");
    }
}

/// `ulvio experiment demo`: the demo with the knobs, here another calibration drive and no
/// distance scale learnt; the summary names them.
#[test]
fn the_experiment_demo_takes_the_knobs_the_demo_does_not() {
    let dir = tmp("demo-study");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let args = [
        "demo",
        "--frames",
        "12",
        "--calib-seed",
        "11",
        "--fixed-scale",
        "--out",
        out.to_str().unwrap(),
    ];
    let (code, _, err) = ulvio_in(&dir, &args);
    assert_eq!(code, 2, "the demo has no research knobs: {err}");
    let (code, stdout, err) = ulvio_in(
        &dir,
        &[&["--threads", "2", "experiment"][..], &args].concat(),
    );
    assert_eq!(code, 0, "{stdout}\n{err}");
    assert!(
        stdout.contains("procedural drive 11") && stdout.contains("no scale learnt"),
        "{stdout}"
    );
    assert!(!stdout.contains("library's defaults"), "{stdout}");
    assert!(out.join("error.svg").exists());
    let (code, _, err) = ulvio_in(
        &dir,
        &["experiment", "demo", "--seed", "4", "--calib-seed", "4"],
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("calibration drive"), "{err}");
}

#[test]
fn a_frame_range_past_usize_is_an_error_not_a_panic() {
    let Some(kitti) = test_support::shared("data/kitti") else {
        return;
    };
    let out = tmp("never.txt");
    for frames in [
        "18446744073709551615..",
        "18446744073709551614..18446744073709551615",
    ] {
        let (code, _, err) = ulvio(&[
            "run",
            "--data",
            kitti.to_str().unwrap(),
            "--seq",
            "07",
            "--world",
            "street",
            "--frames",
            frames,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 1, "{frames}: {err}");
        assert!(!err.contains("panicked"), "{frames}: {err}");
        assert!(err.starts_with("ulvio: frames "), "{frames}: {err}");
    }
}
