//! The research harness of UL-VIO: the paper's adaptation experiments in this project's
//! synthetic worlds (the street world rendered along real KITTI drives with their real IMU, and
//! the drone world's room), the demo, and the tuning grid. `ulvio experiment NAME` runs each;
//! their protocols and results are described in `docs/experiments.md`.
//!
//! Every method runs on the same frames ([`stream`]); [`methods`] holds the methods, [`score`]
//! the numbers, [`calib`] the dictionary's calibration frames (from a training drive). The
//! `ulvio` binary shares [`plot`], [`out`] and [`Weights`] with the experiments.

#![warn(missing_docs)]

#[macro_use]
pub mod out;
pub mod calib;
pub mod continual;
pub mod demo;
pub mod drone;
pub mod methods;
pub mod open_set;
pub mod plot;
pub mod score;
pub mod single_shift;
pub mod stationary;
pub mod stream;
pub mod tune;
pub mod weights;

use clap::Subcommand;
use std::path::{Path, PathBuf};
use vio_tta::experimental::TurnSpeed;
use vio_tta::{Config, Optimizer, DEFAULT_BETA, DEFAULT_LR};
pub use weights::Weights;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// The options of `ulvio experiment`.
#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// The experiment to run.
    #[command(subcommand)]
    pub which: Which,
}

/// The experiments.
#[derive(Subcommand)]
pub enum Which {
    /// A grid over beta, the learning rate and the optimizer of the adaptation, on a training
    /// drive (street world along KITTI 06), each kind stationary.
    Tune(tune::TuneArgs),
    /// The paper's Table 3 in the street world along KITTI drives: blur, rain, snow, contrast
    /// cycling within each test drive (K = 4).
    Continual(Common),
    /// The paper's Fig. 6 in the street world along KITTI 07: clean, blur 3 from 22 s to
    /// 88 s, clean again (K = 1).
    SingleShift(Common),
    /// The paper's Table 2 in the street world along KITTI drives: one kind throughout, for
    /// each of the seven kinds (K = 1).
    Stationary(stationary::StationaryArgs),
    /// EuRoC-style protocol in the synthetic drone world (the paper's Table 5): blur,
    /// brightness, contrast cycling along procedural flights (K = 3), on the drone-world source
    /// model.
    Drone(drone::DroneArgs),
    /// A kind absent from the dictionary (contrast) cycling with three known ones: the fixed
    /// dictionary against open-set row creation (runs source, tta and tta-open; `--methods`
    /// is not read).
    OpenSet(Common),
    /// `ulvio demo` with the knobs for studying the method: the calibration drive, the
    /// teacher, the matching, the learning rate.
    Demo(demo::DemoStudyArgs),
}

/// The adaptation's settings.
#[derive(clap::Args, Clone, Debug)]
pub struct TtaArgs {
    /// Learning rate of the adaptation (default 1e-3; `drone`: 1e-1, chosen in the drone world).
    #[arg(long)]
    pub lr: Option<f32>,
    /// Adam instead of plain SGD.
    #[arg(long)]
    pub adam: bool,
    /// Translation weight of L_TTA (1: the spec's loss).
    #[arg(long, default_value_t = DEFAULT_BETA)]
    pub beta: f32,
    /// The teacher and the matching.
    #[command(flatten)]
    pub teacher: TeacherArgs,
}

impl Default for TtaArgs {
    /// The settings with no flag given: the library's defaults ([`Config::new`]).
    fn default() -> Self {
        #[derive(clap::Parser)]
        struct Defaults {
            #[command(flatten)]
            tta: TtaArgs,
        }
        <Defaults as clap::Parser>::try_parse_from(["defaults"])
            .expect("every adaptation flag has a default")
            .tta
    }
}

/// The pseudo-label's teacher and the ddf matching (shared by the experiments and `tune`).
#[derive(clap::Args, Clone, Debug)]
pub struct TeacherArgs {
    /// The pseudo-label's translation: `speed` (its length from the speed filter,
    /// `vio_tta::speed`; this project's addition) or `decoder` (the inertial decoder's as it
    /// is, the spec's). Default: speed on the street, decoder for the drone (the speed filter
    /// assumes a ground vehicle).
    #[arg(long, value_parser = ["speed", "decoder"])]
    pub teacher: Option<String>,
    /// With the speed teacher: correct it on every N-th shifted pair with the source row's
    /// distance (a second forward); 0: with the adapted row's own, at no cost.
    #[arg(long, default_value_t = vio_tta::SpeedTeacher::default().source_every)]
    pub source_every: u32,
    /// With the speed teacher: take `--shifted-sigma` for every shifted domain's distance
    /// error instead of learning each one's from the filter's innovations.
    #[arg(long)]
    pub fixed_sigma: bool,
    /// With the speed teacher: the error (m) of a shifted pair's distance (the prior of the
    /// learnt one, unless `--fixed-sigma`).
    #[arg(long, default_value_t = vio_tta::SpeedTeacher::default().shifted_sigma)]
    pub shifted_sigma: f64,
    /// With the speed teacher: also read the speed from turns (`a_y / w_z`), with this error
    /// (m/s^2) of the lateral force; without, distances only (the default).
    #[arg(long)]
    pub turn_sigma: Option<f64>,
    /// With the speed teacher: take each known domain's distances through a map fitted on the
    /// calibration drive, corrupted against clean (`vio_tta::Odometry::calibrate_distances`).
    /// Off by default: it gained on some training drives and lost on others
    /// (docs/experiments.md).
    #[arg(long)]
    pub map_distances: bool,
    /// With the speed teacher: each shifted domain's distance scale learnt online
    /// (`SpeedTeacher::learn_scale`), as `PRIOR_SD,WALK` (default: the library's, 0.1,0.002).
    #[arg(long, value_parser = two_numbers)]
    pub learn_scale: Option<(f64, f64)>,
    /// With the speed teacher: how fast the speed may wander beyond what the accelerometer
    /// says, m/s per sqrt(s) (`SpeedTeacher::accel_noise`).
    #[arg(long, default_value_t = vio_tta::SpeedTeacher::default().accel_noise)]
    pub accel_noise: f64,
    /// With the speed teacher: how fast the forward offset (road grade, bias) may wander,
    /// m/s^2 per sqrt(s) (`SpeedTeacher::offset_walk`).
    #[arg(long, default_value_t = vio_tta::SpeedTeacher::default().offset_walk)]
    pub offset_walk: f64,
    /// With the speed teacher: the IMU's noise as `--accel-noise` and `--offset-walk` say,
    /// not learnt from the clean pairs (`SpeedTeacher::learn_noise`).
    #[arg(long)]
    pub fixed_noise: bool,
    /// With the speed teacher: the prior and walk of the pitch gyro's bias that the bank's
    /// finer filters learn, as `PRIOR_SD,WALK` (rad/s, rad/s per sqrt(s);
    /// `SpeedTeacher::gyro_bias`; default the library's, 3e-4,3e-6).
    #[arg(long, value_parser = two_numbers, conflicts_with = "no_gyro_bias")]
    pub gyro_bias: Option<(f64, f64)>,
    /// With the speed teacher: no gyro bias state (the offset follows the gyro's pitch as it
    /// is).
    #[arg(long)]
    pub no_gyro_bias: bool,
    /// With the speed teacher: no standstill check (the speed is never taken for zero where
    /// the IMU stands still; `SpeedTeacher::standstill`).
    #[arg(long)]
    pub no_standstill: bool,
    /// With the speed teacher: the standstill check's most accelerometer and gyroscope
    /// spread, as `ACCEL,GYRO` (m/s^2, rad/s; default the library's, 0.025,0.004).
    #[arg(long, value_parser = two_numbers, conflicts_with = "no_standstill")]
    pub standstill: Option<(f64, f64)>,
    /// With the speed teacher: no distance scale learnt (each shifted domain's distances
    /// taken as they are).
    #[arg(long, conflicts_with = "learn_scale")]
    pub fixed_scale: bool,
    /// With `--map-distances`: the pairs per domain, spread over the calibration drive, that
    /// each domain's distance map is fitted on.
    #[arg(long, default_value_t = calib::MAP_PAIRS)]
    pub map_pairs: usize,
    /// How a ddf is matched to the proxies: `whitened` (under the calibration frames' pooled
    /// covariance; this project's addition) or `euclidean` (the spec's).
    #[arg(long, default_value = "whitened", value_parser = ["whitened", "euclidean"])]
    pub matching: String,
}

/// `A,B` as two finite positive numbers.
fn two_numbers(s: &str) -> Result<(f64, f64), String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [a, b] if [a, b].iter().all(|x| x.is_finite() && *x > 0.0) => Ok((a, b)),
        _ => Err(format!("{s:?}: two positive numbers, A,B")),
    }
}

impl TeacherArgs {
    /// The teacher's name, `speed` unless `--teacher` said otherwise.
    pub fn name(&self) -> &str {
        self.teacher.as_deref().unwrap_or("speed")
    }
}

impl TtaArgs {
    /// These settings for a drone: the decoder's teacher unless `--teacher` said otherwise; the
    /// speed teacher is refused (its filter follows a ground vehicle's forward speed).
    pub fn for_drone(&self) -> Result<TtaArgs, Error> {
        let mut a = self.clone();
        match a.teacher.teacher.as_deref() {
            Some("speed") => Err("the speed teacher assumes a ground vehicle; a drone takes \
                                  `--teacher decoder` (the default there)"
                .into()),
            _ => {
                a.teacher.teacher = Some("decoder".into());
                Ok(a)
            }
        }
    }

    /// The learning rate: `--lr`, else [`DEFAULT_LR`].
    pub fn lr(&self) -> f32 {
        self.lr.unwrap_or(DEFAULT_LR)
    }

    /// The odometry's configuration at the experiments' frame size.
    pub fn config(&self) -> Config {
        let mut c = Config::new(stream::W, stream::H);
        c.optimizer = if self.adam {
            Optimizer::adam(self.lr())
        } else {
            Optimizer::sgd(self.lr())
        };
        c.beta = self.beta;
        let t = &self.teacher;
        if t.name() == "decoder" {
            c.speed = None;
        }
        if t.matching == "euclidean" {
            c.matching = vio_tta::Metric::Euclidean;
        }
        if let Some(s) = c.speed {
            c.speed = Some(s.with_turn_sigma(t.turn_sigma));
        }
        if let Some(s) = c.speed.as_mut() {
            s.source_every = t.source_every;
            s.learn_sigma = !t.fixed_sigma;
            s.shifted_sigma = t.shifted_sigma;
            s.accel_noise = t.accel_noise;
            s.offset_walk = t.offset_walk;
            s.learn_noise = !t.fixed_noise;
            s.gyro_bias = if t.no_gyro_bias {
                None
            } else {
                t.gyro_bias.or(s.gyro_bias)
            };
            if t.no_standstill {
                s.standstill = None;
            } else if let (Some((a, g)), Some(z)) = (t.standstill, s.standstill.as_mut()) {
                (z.accel, z.gyro) = (a, g);
            }
            s.learn_scale = if t.fixed_scale {
                None
            } else {
                t.learn_scale.or(s.learn_scale)
            };
        }
        c
    }

    /// `SGD lr 0.001, beta 0, speed teacher`.
    pub fn describe(&self) -> String {
        format!(
            "{} lr {}, beta {}, {} teacher{}{}{}{}{}{}",
            if self.adam { "Adam" } else { "SGD" },
            self.lr(),
            self.beta,
            self.teacher.name(),
            match (self.teacher.name(), self.teacher.source_every) {
                ("speed", 0) => " (the adapted row's distances)".to_string(),
                ("speed", n) if n > 1 => format!(" (source distances every {n})"),
                _ => String::new(),
            },
            if self.teacher.fixed_sigma && self.teacher.name() == "speed" {
                format!(" (fixed sigma {})", self.teacher.shifted_sigma)
            } else {
                String::new()
            },
            match (
                self.teacher.fixed_scale,
                self.teacher.learn_scale,
                self.teacher.name()
            ) {
                (true, _, "speed") => " (no scale learnt)".to_string(),
                (_, Some((sd, walk)), "speed") => {
                    format!(" (scales learnt, prior sd {sd}, walk {walk})")
                }
                _ => String::new(),
            },
            if self.teacher.map_distances && self.teacher.name() == "speed" {
                " (mapped distances)"
            } else {
                ""
            },
            match (self.teacher.name(), self.teacher.turn_sigma) {
                ("speed", Some(t)) => format!(" (speeds from turns, lateral error {t})"),
                _ => String::new(),
            },
            if self.teacher.matching == "euclidean" {
                "; Euclidean ddf matching"
            } else {
                ""
            }
        )
    }
}

/// What every test experiment takes.
#[derive(clap::Args, Clone, Debug)]
pub struct Common {
    /// KITTI root (poses/, sequences/NN/times.txt, imus/).
    #[arg(long, default_value = "../shared/data/kitti")]
    pub data: PathBuf,
    /// Output folder (default results/NAME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The training drive whose frames calibrate the dictionary's proxies.
    #[arg(long, default_value = "06")]
    pub calib: String,
    /// Calibration pairs per domain from that drive.
    #[arg(long, default_value_t = calib::PAIRS)]
    pub calib_pairs: usize,
    /// Frames between two of its calibration pairs (from its start).
    #[arg(long, default_value_t = calib::STRIDE)]
    pub calib_stride: usize,
    /// The test drives.
    #[arg(long, value_delimiter = ',', default_value = "05,07,10")]
    pub seqs: Vec<String>,
    /// Only the first N frames of each drive (quick runs).
    #[arg(long)]
    pub frames: Option<usize>,
    /// The methods, comma-separated (source, tta, tta-open, tta-oracle, single-row, bn-stats).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "source,tta,single-row,bn-stats"
    )]
    pub methods: Vec<String>,
    /// The weights (default: the embedded ones).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// The adaptation's settings.
    #[command(flatten)]
    pub tta: TtaArgs,
}

impl Common {
    fn methods(&self) -> Result<Vec<methods::Method>, Error> {
        methods::Method::parse_list(&self.methods)
    }

    /// The proxies' calibration pairs for `kinds` from the `--calib` drive.
    fn calibration(
        &self,
        kinds: &[datasets::corrupt::Corruption],
    ) -> Result<methods::Calibration, Error> {
        calib::calibrate(
            datasets::synth::World::Street,
            datasets::synth::DriveSpec::Kitti(self.calib.clone()),
            &self.data,
            kinds,
            self.spread(),
            &self.tta.teacher,
            &self.weights(),
        )
    }

    /// `--calib-pairs`, `--calib-stride`.
    fn spread(&self) -> calib::Spread {
        calib::Spread {
            pairs: self.calib_pairs,
            stride: self.calib_stride,
        }
    }

    fn weights(&self) -> Weights {
        Weights::from_arg(self.weights.clone())
    }

    fn out(&self, name: &str) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| Path::new("results").join(name))
    }
}

/// Writes `text` to `dir/name`, creating `dir`.
pub fn write(dir: &Path, name: &str, text: &str) -> Result<(), Error> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let p = dir.join(name);
    std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(())
}

/// A results table to write as CSV: file name, header, rows.
pub type Table<'a> = (&'a str, &'a [&'a str], &'a [Vec<String>]);

/// An experiment's results: `README.md` (the markdown `md`, also printed), each table of
/// `tables` as its CSV file (name, header, rows), and `COMMAND`, the command line that made
/// them, all in `dir`.
pub fn publish(dir: &Path, md: &str, tables: &[Table]) -> Result<(), Error> {
    write(dir, "README.md", md)?;
    for &(name, header, rows) in tables {
        write(dir, name, &score::csv(header, rows))?;
    }
    write(dir, "COMMAND", &(command_line() + "\n"))?;
    outln!("{md}")?;
    Ok(())
}

/// The command line that is running, for the COMMAND file beside the results.
pub fn command_line() -> String {
    let args: Vec<String> = std::env::args().skip(1).collect();
    format!("ulvio {}", args.join(" "))
}

/// Runs the experiment.
pub fn run(a: &ExperimentArgs) -> Result<(), Error> {
    match &a.which {
        Which::Tune(t) => tune::run(t),
        Which::Continual(c) => continual::run(c),
        Which::SingleShift(c) => single_shift::run(c),
        Which::Stationary(s) => stationary::run(s),
        Which::OpenSet(c) => open_set::run(c),
        Which::Drone(d) => drone::run(d),
        Which::Demo(d) => demo::run_study(d),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_flag_means_the_library_defaults() {
        assert_eq!(
            format!("{:?}", TtaArgs::default().config()),
            format!("{:?}", Config::new(stream::W, stream::H))
        );
        assert!(!TtaArgs::default().teacher.map_distances);
    }

    #[test]
    fn two_numbers_takes_two_positive_ones() {
        assert_eq!(two_numbers("0.1, 0.002"), Ok((0.1, 0.002)));
        for bad in ["0.1", "0.1,x", "0.1,-1", "0.1,0.2,0.3", "inf,1"] {
            assert!(two_numbers(bad).is_err(), "{bad}");
        }
    }
}
