//! `ulvio experiment drone`: the EuRoC-style protocol of the paper's Table 5 (continual TTA on
//! EuRoC MH_04) in the synthetic drone world. Blur, brightness and contrast (severity 3) cycle
//! in segments of [`SEGMENT`] frames along procedural test flights (20 Hz, synthesised IMU) that
//! no training step saw; K = 3, proxies from a training flight; the drone-world source model of
//! `training/drone.sh`. The speed teacher follows a ground vehicle's forward speed, so the
//! teacher here is the inertial decoder's pose (the spec's).

use super::continual::{run_setup, Setup};
use super::methods::Method;
use super::TtaArgs;
use crate::Weights;
use datasets::corrupt::Kind;
use datasets::synth::{DriveSpec, World};
use std::path::{Path, PathBuf};

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Frames per segment (10 s at the drone's 20 Hz); the paper gives no length.
pub const SEGMENT: usize = 200;

/// The cycle, in order (the paper's EuRoC kinds).
pub const KINDS: [Kind; 3] = [Kind::GaussianBlur, Kind::Brightness, Kind::Contrast];

/// The adaptation's learning rate here unless `--lr` says otherwise, chosen on a training
/// flight (docs/experiments.md). Far above the street's: the drone's inertial decoder is a
/// better teacher than its fused pose, so the nearer the row gets to it the better.
pub const LR: f32 = 1e-1;

/// Frames between two calibration pairs (3 s), chosen on a training flight
/// (docs/experiments.md): the drone's room changes more from place to place than a blur
/// changes it, so the pairs spread over much of the flight.
pub const CALIB_STRIDE: usize = 60;

/// The options of `ulvio experiment drone`.
#[derive(clap::Args, Clone, Debug)]
pub struct DroneArgs {
    /// The drone-world source model (`training/drone.sh` writes it there).
    #[arg(long, default_value = "training/candidates/drone.safetensors")]
    pub weights: PathBuf,
    /// Seeds of the test flights (`procedural:SEED` in the drone world; the training flights
    /// are 1-10).
    #[arg(long, value_delimiter = ',', default_value = "104,105")]
    pub flights: Vec<u64>,
    /// The training flight whose frames calibrate the proxies (16 pairs, `--calib-stride`
    /// frames apart from its start).
    #[arg(long, default_value_t = 1)]
    pub calib: u64,
    /// Frames between two calibration pairs of the calibration flight.
    #[arg(long, default_value_t = CALIB_STRIDE)]
    pub calib_stride: usize,
    /// Frames of each test flight (2400: two minutes, four cycles).
    #[arg(long, default_value_t = 2400)]
    pub frames: usize,
    /// Output folder.
    #[arg(long, default_value = "results/drone")]
    pub out: PathBuf,
    /// The methods, comma-separated (source, tta, tta-open, tta-oracle, single-row, bn-stats).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "source,tta,single-row,bn-stats"
    )]
    pub methods: Vec<String>,
    /// The adaptation's settings (the inertial decoder's teacher).
    #[command(flatten)]
    pub tta: TtaArgs,
}

/// Runs the experiment.
pub fn run(a: &DroneArgs) -> Result<(), Error> {
    let mut tta = a.tta.for_drone()?;
    tta.lr.get_or_insert(LR);
    let flights: Vec<String> = a.flights.iter().map(|f| format!("flight {f}")).collect();
    let spread = super::calib::Spread {
        stride: a.calib_stride,
        ..Default::default()
    };
    let setup = Setup {
        world: World::Drone,
        kinds: KINDS.to_vec(),
        segment: SEGMENT,
        calib: DriveSpec::Procedural(a.calib),
        spread,
        drives: a
            .flights
            .iter()
            .zip(&flights)
            .map(|(&f, name)| (name.clone(), DriveSpec::Procedural(f)))
            .collect(),
        frames: Some(a.frames),
        title: format!(
            "Continual TTA in the drone world (EuRoC-style protocol of the paper's Table 5), {}",
            flights.join(", ")
        ),
        what: format!(
            "Procedural flights in the drone world's room (20 Hz, synthesised IMU, {} frames), \
             never trained on; blur, brightness, contrast at severity 3 cycling in segments of \
             {SEGMENT} frames (10 s); K = 3; proxies from {} pairs per domain, {} frames apart, \
             of training flight {}; the drone-world source model `{}` (`training/drone.sh`).",
            a.frames,
            spread.pairs,
            spread.stride,
            a.calib,
            a.weights.display()
        ),
        paper: "the paper, EuRoC MH_04: source .0262 -> TTA .0254, -3.1 %; ddf 98.5 %".into(),
        plot_title: |f| format!("drone world, {f}, continual"),
    };
    run_setup(
        &setup,
        &a.out,
        &Method::parse_list(&a.methods)?,
        &Weights::File(a.weights.clone()),
        &tta,
        Path::new("unused"),
    )
}
