//! The `ulvio` binary as a user meets it: help, exit codes, `info` and `convert`.

use std::path::PathBuf;
use std::process::Command;
use vio_model::weights::{write_safetensors, StoreAs};
use vio_model::UlVio;

fn ulvio(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ulvio"))
        .args(args)
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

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
    let pth =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/weights/model_ulvio_v1.pth");
    if !pth.exists() {
        println!("skipping: {} absent", pth.display());
        return;
    }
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
