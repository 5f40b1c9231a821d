//! `ulvio experiment euroc`: the paper's Table 5 (continual TTA on EuRoC MH_04) in the drone
//! world. Blur, brightness and contrast (severity 3) cycle in segments of [`SEGMENT`] frames
//! along procedural test flights (20 Hz, synthesised IMU) that no training step saw; K = 3,
//! proxies from a training flight; the drone-world source model of `training/drone.sh`. The
//! speed teacher follows a ground vehicle's forward speed, so the teacher here is the inertial
//! decoder's pose (the spec's).

use super::continual::{run_setup, Setup};
use super::methods::Method;
use super::TtaArgs;
use crate::weights_arg::Weights;
use datasets::corrupt::Kind;
use datasets::synth::{DriveSpec, World};
use std::path::{Path, PathBuf};

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Frames per segment (10 s at the drone's 20 Hz). The paper gives no length; ours.
pub const SEGMENT: usize = 200;

/// The cycle, in order (the paper's EuRoC kinds).
pub const KINDS: [Kind; 3] = [Kind::GaussianBlur, Kind::Brightness, Kind::Contrast];

/// The adaptation's learning rate here unless `--lr` says otherwise, chosen on training flight
/// 2 (proxies from flight 1; `results/tuning/euroc-*`), change of t_rmse against the source:
/// SGD 1e-3 -6.8 %, 3e-3 -7.9 %, 1e-2 -9.3 %, 3e-2 -10.9 % with the proxies 10 frames apart;
/// 1e-2 -14.5 %, 3e-2 -16.4 %, 1e-1 -18.9 %, 3e-1 -15.6 % 60 frames apart. Far above the
/// street's 1e-3: the drone's inertial decoder is a better teacher than its fused pose
/// (validation t_rmse 0.013 against 0.019 m), so the nearer the row gets to it the better.
pub const LR: f32 = 1e-1;

/// Frames between two calibration pairs, chosen on training flight 2: 10 (0.5 s, the KITTI
/// experiments' 1 s) left two thirds of the blurred pairs taken for clean (ddf 77.5 %); 60 (3 s,
/// the pairs spread over 45 s of the flight) 99.5 %. The drone's room changes more from place
/// to place than a blur changes it.
pub const CALIB_STRIDE: usize = 60;

/// The options of `ulvio experiment euroc`.
#[derive(clap::Args, Clone, Debug)]
pub struct EurocArgs {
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
    #[arg(long, default_value = "results/euroc")]
    pub out: PathBuf,
    /// The methods, comma-separated (source, tta, tta-open, tta-oracle, single-row, bn-stats).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "source,tta,single-row,bn-stats"
    )]
    pub methods: Vec<String>,
    #[command(flatten)]
    pub tta: TtaArgs,
}

/// Runs the experiment.
pub fn run(a: &EurocArgs) -> Result<(), Error> {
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
            "Continual TTA in the drone world (paper Table 5, EuRoC MH_04), {}",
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
