//! The check numbers recorded in the default weights' metadata: translation and rotation RMSE
//! of the fused and the inertial-only poses over the first N pairs of a synthetic street drive
//! along a real KITTI trajectory (`vio-cli/tests/embedded.rs` recomputes them).
//!
//! `cargo run --release -p ulvio-cli --example window_metrics -- WEIGHTS [DRIVE] [N]`
//! (default `kitti:07`, 64 pairs; needs `../shared`). Prints `KEY=VALUE` lines, the form
//! `ulvio convert --meta` takes.

use datasets::synth::{street_samples, DriveSpec};
use std::path::PathBuf;
use vio_model::train::{evaluate, Stage};
use vio_model::weights::read_checkpoint;
use vio_model::{InertialDecoderPolicy, UlVio};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let weights = args
        .first()
        .ok_or("usage: window_metrics WEIGHTS [DRIVE] [N]")?;
    let drive = args.get(1).map_or("kitti:07", String::as_str);
    let n: usize = args.get(2).map_or(Ok(64), |s| s.parse())?;
    let ck = read_checkpoint(std::path::Path::new(weights))?;
    let (mut m, _) = UlVio::from_checkpoint(&ck, InertialDecoderPolicy::Absent)?;
    let kitti = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/kitti");
    let mut data = street_samples(DriveSpec::parse(drive)?, Some(&kitti), (256, 512), n)?;
    let key = format!("check.{}.{n}", drive.replace(':', "_"));
    let (t, r) = evaluate(&mut m, &mut data, Stage::One)?;
    println!("{key}.fused_t_rmse={t}");
    println!("{key}.fused_r_rmse={r}");
    if m.inertial_decoder.is_some() {
        let (t, r) = evaluate(&mut m, &mut data, Stage::Two)?;
        println!("{key}.inertial_t_rmse={t}");
        println!("{key}.inertial_r_rmse={r}");
    }
    Ok(())
}
