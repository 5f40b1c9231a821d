//! `ulvio train`: stage 1 or 2 on sequences the renderer draws along the given drives, in the
//! street world or the drone world.

use datasets::corrupt::Corruption;
use datasets::kitti::{FrameProvider, KittiSource};
use datasets::metrics::kitti_rel_errors;
use datasets::synth::{rendered_sequence, DriveSpec, SynthOptions, World};
use experiments::{errln, outln};
use std::path::PathBuf;
use vio_data::pose::chain;
use vio_model::train::{Stage, TrainConfig, Trainer};
use vio_model::weights::read_checkpoint;
use vio_model::{InertialDecoderPolicy, UlVio};

/// The options of `ulvio train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// Comma-separated training drives: kitti:NN, procedural:SEED, loop:SEED.
    #[arg(
        long,
        default_value = "kitti:00,kitti:01,kitti:02,kitti:04,kitti:06,kitti:08,kitti:09"
    )]
    pub drives: String,
    /// The world the drives are rendered in: `street` (car drives) or `drone` (flights in a
    /// room: `procedural:SEED` drives only).
    #[arg(long, default_value = "street", value_parser = crate::run::parse_world)]
    pub world: World,
    /// Frames of each procedural drive (default 1000 in the street world, 1200 in the drone
    /// world); KITTI drives keep their own length.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Comma-separated validation drives (none: no validation).
    #[arg(long, default_value = "")]
    pub val: String,
    /// Root of the real KITTI poses, times and IMU, for kitti:NN drives.
    #[arg(long, default_value = "../shared/data/kitti")]
    pub kitti_root: PathBuf,
    /// 1 or 2.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub stage: u8,
    /// Passes over the training drives.
    #[arg(long, default_value_t = 1)]
    pub epochs: usize,
    /// Batch size (default 16 for stage 1, 64 for stage 2).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f32,
    /// Learning-rate steps as EPOCH:RATE pairs, e.g. `6:3e-5,9:1e-5` (the rate from that
    /// epoch on, counting from 0).
    #[arg(long, default_value = "", value_parser = parse_lr_steps)]
    pub lr_steps: LrSteps,
    /// Stage 1 only (beyond the spec): also train the inertial decoder, adding this weight times the
    /// loss of its pose (0: the spec's stage 1, which leaves it out).
    #[arg(long, default_value_t = 0.0)]
    pub inertial_weight: f32,
    /// Weight of the rotation error (radians squared) against the translation error (metres
    /// squared) in the loss; the spec's is 100.
    #[arg(long, default_value_t = vio_model::net::ALPHA)]
    pub alpha: f32,
    /// Stop after this many steps in all.
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Start from these weights (.safetensors or .pth); without, a fresh initialisation.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Resume from the checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
    /// Also keep each epoch's weights, as `epochN.safetensors` in --out (N counting from 0),
    /// for `ulvio average`.
    #[arg(long)]
    pub keep_epochs: bool,
    /// Frame size as HxW.
    #[arg(long, default_value = "256x512", value_parser = crate::parse_size)]
    pub size: (usize, usize),
    /// Checkpoint folder (model.safetensors, trainer.safetensors), written each epoch.
    #[arg(long)]
    pub out: PathBuf,
    /// Keep rendered frames in memory up to this many GB (training and validation each), so
    /// that epochs after the first render nothing (0: render every time).
    #[arg(long, default_value_t = 8.0)]
    pub keep_frames_gb: f64,
    /// Seed of the scenes, the sample order, flips and dropout.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Instead of training: fit one scale of the fused pose's translation to the training
    /// drives (least squares, the loss's translation term, over every pair), and write the
    /// `--init` weights with it applied (`UlVio::scale_fused_translation`) as
    /// `--out`/model.safetensors. Reports the validation drives before and after.
    #[arg(long)]
    pub fit_scale: bool,
    /// Corrupt the training frames (not the validation ones) with KIND:SEVERITY, e.g.
    /// `blur:3`, each frame's random layer drawn for its index: fine-tuning on one corruption,
    /// the paper's FT baseline.
    #[arg(long, value_parser = parse_corruption)]
    pub corrupt: Option<Corruption>,
}

fn parse_corruption(s: &str) -> Result<Corruption, String> {
    let (k, sev) = s
        .split_once(':')
        .ok_or_else(|| format!("`{s}`: expected KIND:SEVERITY, e.g. blur:3"))?;
    let kind = k.parse().map_err(|e| format!("{e}"))?;
    let sev = sev
        .parse()
        .map_err(|_| format!("`{sev}` is not a severity (1..5)"))?;
    Corruption::new(kind, sev, 0, false).map_err(|e| e.to_string())
}

type Error = Box<dyn std::error::Error>;

/// `(epoch, rate)` pairs of `--lr-steps`.
#[derive(Clone, Debug)]
pub struct LrSteps(pub Vec<(usize, f32)>);

fn parse_lr_steps(s: &str) -> Result<LrSteps, String> {
    s.split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (e, r) = p
                .split_once(':')
                .ok_or_else(|| format!("`{p}`: expected EPOCH:RATE, e.g. 6:3e-5"))?;
            let e = e.parse().map_err(|_| format!("`{e}` is not an epoch"))?;
            let r: f32 = r.parse().map_err(|_| format!("`{r}` is not a rate"))?;
            if !(r.is_finite() && r > 0.0) {
                return Err(format!("rate `{r}` must be positive"));
            }
            Ok((e, r))
        })
        .collect::<Result<_, _>>()
        .map(LrSteps)
}

/// A source over rendered sequences of the comma-separated `drives` (None when empty), their
/// frames corrupted by `corrupt` when given.
fn source(
    drives: &str,
    a: &TrainArgs,
    corrupt: Option<Corruption>,
) -> Result<Option<KittiSource>, Error> {
    let specs: Vec<&str> = drives
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    if specs.is_empty() {
        return Ok(None);
    }
    let mut seqs = Vec::new();
    for s in specs {
        let drive = DriveSpec::parse(s)?;
        let mut o = SynthOptions::new(a.world, drive.clone(), "unused");
        o.kitti_root = Some(a.kitti_root.clone());
        if !matches!(drive, DriveSpec::Kitti(_)) {
            o.frames = a.frames;
        }
        (o.height, o.width) = (Some(a.size.0), Some(a.size.1));
        o.seed = a.seed;
        let (seq, mut frames) = rendered_sequence(&o)?;
        let frames: Box<dyn FrameProvider + Send> = match corrupt {
            Some(c) => Box::new(move |i: usize| c.apply(&frames.frame(i)?, i as u64)),
            None => frames,
        };
        seqs.push((seq, frames));
    }
    let bytes = (a.keep_frames_gb.max(0.0) * 1e9) as usize;
    Ok(Some(
        KittiSource::new(seqs, a.size.0, a.size.1)?.keep_frames(bytes),
    ))
}

pub fn run(a: TrainArgs) -> Result<(), Error> {
    let mut train = source(&a.drives, &a, a.corrupt)?.ok_or("no training drives")?;
    let mut val = source(&a.val, &a, None)?;
    let decoder = InertialDecoderPolicy::Fresh(a.seed);
    let mut model = match &a.init {
        Some(p) => {
            let (m, report) = UlVio::from_checkpoint(&read_checkpoint(p)?, decoder)?;
            if report.inertial_decoder_initialised {
                errln!(
                    "note: {} has no inertial decoder; it starts freshly initialised",
                    p.display()
                );
            }
            m
        }
        None => UlVio::new(a.seed, true),
    };
    if a.fit_scale {
        return fit_scale(&a, model, &mut train, val.as_mut());
    }
    let mut cfg = if a.stage == 1 {
        TrainConfig::stage1(a.epochs)
    } else {
        TrainConfig::stage2(a.epochs)
    };
    if let Some(b) = a.batch {
        cfg.batch = b;
    }
    cfg.lr = a.lr;
    cfg.lr_steps = a.lr_steps.0.clone();
    cfg.inertial_weight = a.inertial_weight;
    cfg.alpha = a.alpha;
    cfg.max_steps = a.max_steps;
    cfg.seed = a.seed;
    cfg.checkpoint_dir = Some(a.out.clone());
    let stage = cfg.stage;
    let mut trainer = Trainer::new(cfg, &mut model)?;
    let bar =
        experiments::out::progress_bar(0, "epoch {prefix} [{bar:30}] {pos}/{len} {msg} ({eta})");
    let b = bar.clone();
    trainer.on_step(move |p| {
        if p.done == 1 {
            b.reset();
            b.set_length(p.batches as u64);
            b.set_prefix(p.epoch.to_string());
        }
        b.set_position(p.done as u64);
        b.set_message(format!("loss {:.5}", p.loss));
        if p.done == p.batches {
            b.finish_and_clear();
        }
    });
    if a.resume {
        trainer.resume(&mut model, &a.out)?;
        errln!("resumed at epoch {}, step {}", trainer.epoch, trainer.step);
    }
    errln!(
        "training stage {} on {} pairs ({}x{}), checkpoints in {}",
        if stage == Stage::One { 1 } else { 2 },
        vio_model::train::DataSource::len(&train),
        a.size.0,
        a.size.1,
        a.out.display()
    );
    let runs = val.as_ref().map(KittiSource::runs).unwrap_or_default();
    let val_ref = val
        .as_mut()
        .map(|v| v as &mut dyn vio_model::train::DataSource);
    // A closed standard output does not stop training, which goes on saving its checkpoints;
    // the first write error is reported when it ends.
    let mut lost = None;
    let mut kept = None;
    trainer.fit(&mut model, &mut train, val_ref, |log| {
        if lost.is_none() {
            lost = outln!("{log}{}", drive_errors(&runs, &log.val_poses)).err();
        }
        if a.keep_epochs && kept.is_none() {
            let dst = a.out.join(format!("epoch{}.safetensors", log.epoch));
            kept = std::fs::copy(a.out.join("model.safetensors"), &dst)
                .err()
                .map(|e| format!("{}: {e}", dst.display()));
        }
    })?;
    if let Some(e) = kept {
        return Err(format!("keeping an epoch's weights: {e}").into());
    }
    match lost {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

/// The model's eval-mode fused pose and the target, `[predicted, target]`, for every pair of
/// `data`, with a progress bar labelled `what`.
fn fused_poses(
    model: &UlVio,
    data: &mut KittiSource,
    what: &str,
) -> Result<Vec<[[f32; 6]; 2]>, Error> {
    let n = vio_model::train::DataSource::len(data) as u64;
    let bar = experiments::out::progress_bar(
        n,
        &format!("{what} [{{bar:30}}] {{pos}}/{{len}} ({{eta}})"),
    );
    let poses = vio_model::train::evaluate_poses_with(model, data, Stage::One, &mut || bar.inc(1))?;
    bar.finish_and_clear();
    Ok(poses)
}

/// Translation RMSE (m) of `[predicted, target]` poses with the prediction's translation
/// times `s`.
fn scaled_t_rmse(poses: &[[[f32; 6]; 2]], s: f64) -> f64 {
    let sq: f64 = poses
        .iter()
        .map(|[y, t]| {
            (3..6)
                .map(|k| (s * f64::from(y[k]) - f64::from(t[k])).powi(2))
                .sum::<f64>()
        })
        .sum();
    (sq / poses.len().max(1) as f64).sqrt()
}

/// `--fit-scale`: the scale `s` minimising `sum ||s t_hat - t||^2` over the training pairs,
/// `sum t_hat . t / sum ||t_hat||^2`, applied to the model and written to `--out`.
fn fit_scale(
    a: &TrainArgs,
    mut model: UlVio,
    train: &mut KittiSource,
    val: Option<&mut KittiSource>,
) -> Result<(), Error> {
    let poses = fused_poses(&model, train, "training drives")?;
    let (num, den) = poses.iter().fold((0.0, 0.0), |(n, d), [y, t]| {
        (3..6).fold((n, d), |(n, d), k| {
            let (y, t) = (f64::from(y[k]), f64::from(t[k]));
            (n + y * t, d + y * y)
        })
    });
    let s = num / den;
    if !(s.is_finite() && s > 0.0) {
        return Err(format!("no scale fits the training drives (got {s})").into());
    }
    outln!(
        "scale {s:.5} from {} training pairs: their t_rmse {:.4} -> {:.4} m",
        poses.len(),
        scaled_t_rmse(&poses, 1.0),
        scaled_t_rmse(&poses, s)
    )?;
    if let Some(v) = val {
        let runs = v.runs();
        let vp = fused_poses(&model, v, "validation drives")?;
        let scaled: Vec<[[f32; 6]; 2]> = vp
            .iter()
            .map(|[y, t]| {
                let mut y = *y;
                y[3..]
                    .iter_mut()
                    .for_each(|x| *x = (f64::from(*x) * s) as f32);
                [y, *t]
            })
            .collect();
        outln!(
            "validation t_rmse {:.4} -> {:.4} m\n  before{}\n  after {}",
            scaled_t_rmse(&vp, 1.0),
            scaled_t_rmse(&vp, s),
            drive_errors(&runs, &vp),
            drive_errors(&runs, &scaled)
        )?;
    }
    model.scale_fused_translation(s as f32)?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let path = a.out.join("model.safetensors");
    let mut ck = model.to_checkpoint();
    ck.metadata
        .insert("fused_translation_scale".into(), format!("{s:.6}"));
    vio_model::weights::write_safetensors(&ck, vio_model::weights::StoreAs::F32, &path)?;
    outln!("wrote {}", path.display())?;
    Ok(())
}

/// `  val t_rel (%) NAME x.xx ... mean x.xx  r_rel (deg/100 m) mean x.xx`: the KITTI devkit's
/// errors of each validation drive, its predicted and target poses chained from the start
/// (empty without validation).
fn drive_errors(runs: &[(String, usize)], poses: &[[[f32; 6]; 2]]) -> String {
    let mut out = String::new();
    let (mut rest, mut sum, mut rsum, mut n) = (poses, 0.0, 0.0, 0);
    for (name, len) in runs {
        let Some((mine, tail)) = rest.split_at_checked(*len) else {
            break;
        };
        rest = tail;
        let chained =
            |k: usize| chain(&mine.iter().map(|p| p[k].map(f64::from)).collect::<Vec<_>>());
        if let Some(e) = kitti_rel_errors(&chained(0), &chained(1)) {
            out += &format!(" {name} {:.2}", e.t_rel);
            (sum, rsum, n) = (sum + e.t_rel, rsum + e.r_rel, n + 1);
        }
    }
    if n > 0 {
        let n = n as f64;
        out = format!(
            "  val t_rel (%){out} mean {:.2}  r_rel (deg/100 m) mean {:.2}",
            sum / n,
            rsum / n
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corruption_arguments() {
        let c = parse_corruption("blur:3").unwrap();
        assert_eq!((c.kind.to_string().as_str(), c.severity), ("blur", 3));
        for bad in ["blur", "blur:9", "blur:x", "fog:3", ":3"] {
            assert!(parse_corruption(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn drive_errors_are_per_drive_t_rel() {
        // Two straight drives of 1.5 m a pair; the estimate 10 % (first) and 20 % (second) too
        // long, no rotation. The devkit divides a segment's error by its nominal length (100,
        // 200, ... m) while the segment runs to the first frame past it (up to 1.5 m more):
        // t_rel is the scale error times at most (100 + 1.5) / 100.
        let drive = |n: usize, scale: f32| {
            (0..n).map(move |_| {
                [
                    [0.0, 0.0, 0.0, 0.0, 0.0, 1.5 * scale],
                    [0.0, 0.0, 0.0, 0.0, 0.0, 1.5],
                ]
            })
        };
        let poses: Vec<_> = drive(200, 1.1).chain(drive(150, 1.2)).collect();
        let runs = [("05".to_string(), 200), ("07".to_string(), 150)];
        let s = drive_errors(&runs, &poses);
        let f: Vec<&str> = s.split_whitespace().collect();
        assert_eq!(f[..4], ["val", "t_rel", "(%)", "05"], "{s}");
        let num = |i: usize| f[i].parse::<f64>().unwrap();
        assert!((10.0..=10.15).contains(&num(4)), "{s}");
        assert_eq!(f[5], "07", "{s}");
        assert!((20.0..=20.3).contains(&num(6)), "{s}");
        assert_eq!(f[7], "mean", "{s}");
        assert!((num(8) - (num(4) + num(6)) / 2.0).abs() < 0.006, "{s}");
        // Straight drives: no rotation error.
        assert_eq!(f[9..], ["r_rel", "(deg/100", "m)", "mean", "0.00"], "{s}");
        // No validation, or a drive too short for a 100 m segment: nothing printed for it.
        assert_eq!(drive_errors(&[], &[]), "");
        let short = [("x".to_string(), 10)];
        assert_eq!(drive_errors(&short, &poses[..10]), "");
    }
}
