//! The methods the experiments compare, each run over the same [`Stream`]:
//!
//! - `source`: the source model, no adaptation (the inference path, [`Session`]);
//! - `tta`: [`Odometry`] with the BN dictionary, its proxies calibrated on a training drive;
//! - `tta-open`: `tta` with open-set row creation ([`OpenSet`]'s defaults);
//! - `tta-oracle`: `tta` with each pseudo-label's translation length the ground truth's
//!   ([`Odometry::set_label_distance`]; what a wheel-speed sensor would give): a bound on
//!   what a better speed teacher could do, not a method;
//! - `single-row`: one shared row (the model's own visual BatchNorm gamma/beta) stepped on every
//!   pair, clean or corrupted, with no dictionary and no gating ([`Adapter::step`]);
//! - `single-row-frozen` (single shift only, not on the command line): `single-row` stepped
//!   until the corruption episode ends, then run as it stands (no more steps): on the clean
//!   frames after, what the one row forgot of them, apart from what its later steps win back;
//! - `bn-stats`: BatchNorm-statistics adaptation. Per pair, a training-mode forward updates the
//!   visual encoder's running mean and variance with the pair's statistics (over H x W of the
//!   one pair, PyTorch's momentum 0.1); the pose is then the eval-mode output with the updated
//!   statistics. The inertial encoder's statistics are put back after every update (they are
//!   not image statistics); gamma/beta stay the source's.

use super::stream::{Stream, H, W};
use crate::Weights;
use std::time::Instant;
use tensor::Shape;
use vio_model::infer::Session;
use vio_model::{ForwardOpts, InertialDecoderPolicy, UlVio};
use vio_tta::experimental::DistanceMaps;
use vio_tta::{
    Adapter, BnDictionary, Config, Ddf, ImuSample, ImuWindow, Odometry, OpenSet, SpeedFilter,
};

type Error = Box<dyn std::error::Error + Send + Sync>;

/// A method of the comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// The source model, no adaptation.
    Source,
    /// The adaptation with the BN dictionary.
    Tta,
    /// `tta` with open-set row creation.
    TtaOpen,
    /// `tta` with the ground truth's translation length in each pseudo-label (a bound).
    TtaOracle,
    /// One shared row stepped on every pair, no dictionary.
    SingleRow,
    /// `single-row`, no steps from this pair on.
    SingleRowFrozen(usize),
    /// BatchNorm-statistics adaptation.
    BnStats,
}

impl Method {
    /// The name in tables and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Source => "source",
            Method::Tta => "tta",
            Method::TtaOpen => "tta-open",
            Method::TtaOracle => "tta-oracle",
            Method::SingleRow => "single-row",
            Method::SingleRowFrozen(_) => "single-row-frozen",
            Method::BnStats => "bn-stats",
        }
    }

    /// Parses [`Method::name`].
    pub fn parse(s: &str) -> Result<Method, String> {
        [
            Method::Source,
            Method::Tta,
            Method::TtaOpen,
            Method::TtaOracle,
            Method::SingleRow,
            Method::BnStats,
        ]
        .into_iter()
        .find(|m| m.name() == s)
        .ok_or_else(|| {
            format!(
                "unknown method `{s}` (source, tta, tta-open, tta-oracle, single-row, bn-stats)"
            )
        })
    }

    /// Parses each of `names` ([`Method::parse`]).
    pub fn parse_list(names: &[String]) -> Result<Vec<Method>, Error> {
        Ok(names
            .iter()
            .map(|m| Method::parse(m))
            .collect::<Result<_, _>>()?)
    }
}

/// The calibration frame pairs of the dictionary: clean ones for the source proxy and, per
/// known domain `k = 1..`, corrupted ones (from a training drive, never the test drive).
pub struct Calibration {
    /// Clean pairs, for the source proxy.
    pub clean: Vec<Vec<f32>>,
    /// Per known domain, the clean pairs corrupted.
    pub domains: Vec<Vec<Vec<f32>>>,
    /// Per known domain, the speed teacher's distance map ([`crate::calib::calibrate`];
    /// `None`, the default: every domain's distances as they are).
    pub maps: Option<Vec<vio_tta::experimental::DistanceMap>>,
}

impl Calibration {
    /// `"; distance maps blur 0.80 d + 0.18, rain 1.05 d - 0.02"` for the known `kinds` (row
    /// k is `kinds[k - 1]`), or nothing without maps.
    pub fn describe_maps(&self, kinds: &[datasets::corrupt::Corruption]) -> String {
        self.maps.as_ref().map_or(String::new(), |m| {
            let each: Vec<String> = kinds
                .iter()
                .zip(m)
                .map(|(c, m)| {
                    let sign = if m.offset < 0.0 { '-' } else { '+' };
                    format!("{} {:.2} d {sign} {:.2}", c.kind, m.slope, m.offset.abs())
                })
                .collect();
            format!("; distance maps {}", each.join(", "))
        })
    }
}

/// What a method gave on a stream.
pub struct Outcome {
    /// The method that gave it.
    pub method: Method,
    /// Per pair, the fused relative pose.
    pub fused: Vec<[f64; 6]>,
    /// Per pair, the matched dictionary row (`tta` and `tta-open` only).
    pub matched: Option<Vec<usize>>,
    /// Per pair, the ddf the match was made on (`tta` and `tta-open` only).
    pub ddfs: Option<Vec<Ddf>>,
    /// Per pair, the pseudo-label of the adaptation step (`tta` and `tta-open` only).
    pub labels: Option<Vec<[f64; 6]>>,
    /// Mean wall time per pair of the method's own call (frame conversion excluded), ms.
    pub ms_per_frame: f64,
}

fn to_f64(v: &[f32]) -> [f64; 6] {
    std::array::from_fn(|k| f64::from(v[k]))
}

fn shape() -> Shape {
    Shape::from([1, 6, H, W])
}

/// The source model of `weights`, freshly loaded (each method adapts its own copy).
pub fn load(weights: &Weights) -> Result<UlVio, Error> {
    Ok(weights.load(InertialDecoderPolicy::Absent)?)
}

/// Runs `method` over `stream` from the source model of `weights`.
pub fn run(
    method: Method,
    stream: &Stream,
    weights: &Weights,
    calib: &Calibration,
    cfg: &Config,
) -> Result<Outcome, Error> {
    run_with(method, stream, weights, calib, cfg, &mut || {})
}

/// [`run`], calling `tick` after each pair (a progress bar).
pub fn run_with(
    method: Method,
    stream: &Stream,
    weights: &Weights,
    calib: &Calibration,
    cfg: &Config,
    tick: &mut dyn FnMut(),
) -> Result<Outcome, Error> {
    let model = load(weights)?;
    let plain = |(fused, secs)| (fused, None, secs);
    let (fused, tta_out, secs) = match method {
        Method::Source => plain(source(stream, &model, tick)?),
        Method::Tta | Method::TtaOpen | Method::TtaOracle => {
            let cfg = cfg
                .clone()
                .with_open_set((method == Method::TtaOpen).then(OpenSet::default));
            let mut odo = calibrated_odometry(model, calib, &cfg)?;
            let oracle = method == Method::TtaOracle;
            let r = tta_on(&mut odo, stream, oracle, tick)?;
            (r.fused, Some((r.matched, r.ddfs, r.labels)), r.secs)
        }
        Method::SingleRow => plain(single_row(stream, model, cfg, stream.pairs(), tick)?),
        Method::SingleRowFrozen(until) => plain(single_row(stream, model, cfg, until, tick)?),
        Method::BnStats => plain(bn_stats(stream, model, tick)?),
    };
    Ok(outcome(method, stream, fused, tta_out, secs))
}

/// What a dictionary method records per pair: the matched rows, the ddfs, the labels.
type Record = (Vec<usize>, Vec<Ddf>, Vec<[f64; 6]>);

/// An [`Outcome`] from a method's poses, its dictionary's record and its time.
fn outcome(
    method: Method,
    stream: &Stream,
    fused: Vec<[f64; 6]>,
    tta: Option<Record>,
    secs: f64,
) -> Outcome {
    let (matched, ddfs, labels) = match tta {
        Some((m, d, l)) => (Some(m), Some(d), Some(l)),
        None => (None, None, None),
    };
    Outcome {
        method,
        ms_per_frame: secs * 1e3 / stream.pairs().max(1) as f64,
        fused,
        matched,
        ddfs,
        labels,
    }
}

fn source(
    stream: &Stream,
    model: &UlVio,
    tick: &mut dyn FnMut(),
) -> Result<(Vec<[f64; 6]>, f64), Error> {
    infer(stream, model, 0..stream.pairs(), tick)
}

/// The inference path's fused poses of `model` on the pairs `range`, and the time it took.
fn infer(
    stream: &Stream,
    model: &UlVio,
    range: std::ops::Range<usize>,
    tick: &mut dyn FnMut(),
) -> Result<(Vec<[f64; 6]>, f64), Error> {
    let mut session = Session::new();
    let mut pair = vec![0.0; 6 * H * W];
    let (mut out, mut secs) = (Vec::with_capacity(range.len()), 0.0);
    for i in range {
        stream.pair_into(i, &mut pair)?;
        let t = Instant::now();
        let y = session.run(model, &pair, shape(), &stream.imu[i])?;
        out.push(to_f64(y.fused));
        secs += t.elapsed().as_secs_f64();
        tick();
    }
    Ok((out, secs))
}

/// The IMU samples of pair `i`'s window on its own 11-point grid over `[t0, t1]` (as the
/// odometry's resampling places them, so the window comes back exactly): for frame 0 the
/// window's first sample at `t0`, for frame `i + 1` samples 1..=10 of window `i`.
pub fn grid_samples(stream: &Stream, frame: usize) -> Vec<ImuSample> {
    let val = |w: &[f32; 66], j: usize| -> [f32; 6] { std::array::from_fn(|c| w[6 * j + c]) };
    if frame == 0 {
        return vec![ImuSample::new(stream.times[0], val(&stream.imu[0], 0))];
    }
    let i = frame - 1;
    let (t0, t1) = (stream.times[i], stream.times[frame]);
    (1..=10)
        .map(|j| {
            let t = if j == 10 {
                t1
            } else {
                t0 + (t1 - t0) * j as f64 / 10.0
            };
            ImuSample::new(t, val(&stream.imu[i], j))
        })
        .collect()
}

/// An odometry on `model` with `cfg`, its source proxy and known domains from `calib`.
pub fn calibrated_odometry(
    model: UlVio,
    calib: &Calibration,
    cfg: &Config,
) -> Result<Odometry, Error> {
    let mut odo = Odometry::new(model, cfg.clone())?;
    odo.calibrate_source(&calib.clean)?;
    for d in &calib.domains {
        let k = odo.add_domain(d)?;
        if let Some(m) = &calib.maps {
            odo.set_distance_map(k, m[k - 1])?;
        }
    }
    Ok(odo)
}

/// What an odometry gave over one drive, per pair.
struct TtaRun {
    fused: Vec<[f64; 6]>,
    matched: Vec<usize>,
    ddfs: Vec<Ddf>,
    labels: Vec<[f64; 6]>,
    secs: f64,
}

/// `tta` over `streams` `passes` times in turn with one odometry, its rows carried from drive
/// to drive and pass to pass (the paper's stationary protocol): the outcomes of every pass.
pub fn tta_passes(
    streams: &[&Stream],
    weights: &Weights,
    calib: &Calibration,
    cfg: &Config,
    passes: usize,
    tick: &mut dyn FnMut(),
) -> Result<Vec<Vec<Outcome>>, Error> {
    let mut odo = calibrated_odometry(load(weights)?, calib, cfg)?;
    let mut all = Vec::new();
    for _ in 0..passes.max(1) {
        let mut pass = Vec::new();
        for s in streams {
            odo.reset();
            let r = tta_on(&mut odo, s, false, tick)?;
            let rec = Some((r.matched, r.ddfs, r.labels));
            pass.push(outcome(Method::Tta, s, r.fused, rec, r.secs));
        }
        all.push(pass);
    }
    Ok(all)
}

/// One drive through `odo` from its current rows; with `oracle`, each label's translation
/// length the ground truth's.
fn tta_on(
    odo: &mut Odometry,
    stream: &Stream,
    oracle: bool,
    tick: &mut dyn FnMut(),
) -> Result<TtaRun, Error> {
    let mut frame = vec![0.0; 3 * H * W];
    let mut r = TtaRun {
        fused: Vec::new(),
        matched: Vec::new(),
        ddfs: Vec::new(),
        labels: Vec::new(),
        secs: 0.0,
    };
    for f in 0..stream.frames.len() {
        stream.frame_into(f, &mut frame)?;
        let imu = grid_samples(stream, f);
        if let (true, Some(t)) = (oracle, f.checked_sub(1).map(|p| stream.targets[p])) {
            odo.set_label_distance((t[3] * t[3] + t[4] * t[4] + t[5] * t[5]).sqrt() as f32);
        }
        let t = Instant::now();
        odo.push_imu_many(&imu)?;
        let e = odo.push(&frame, stream.times[f])?;
        r.secs += t.elapsed().as_secs_f64();
        if let Some(e) = e {
            r.fused.push(to_f64(&e.fused.to_array()));
            r.matched.push(e.domain.k);
            r.ddfs.push(e.ddf);
            r.labels.push(to_f64(&e.label.to_array()));
            tick();
        }
    }
    Ok(r)
}

/// One shared row stepped on pairs `..until`; from `until` on the model as it then stands, with
/// no more steps ([`Method::SingleRowFrozen`], the gating check's measure of forgetting).
fn single_row(
    stream: &Stream,
    mut m: UlVio,
    cfg: &Config,
    until: usize,
    tick: &mut dyn FnMut(),
) -> Result<(Vec<[f64; 6]>, f64), Error> {
    let mut a = Adapter::new(&mut m, cfg.optimizer.clone())?;
    (a.alpha, a.beta) = (cfg.alpha, cfg.beta);
    // The same teacher as `tta`; with no domains to tell clean from shifted, every fused
    // distance counts as one of a shifted domain (1), and with `source_every` it is the
    // source BatchNorm's, from a second forward.
    let mut speed = cfg.speed.map(SpeedFilter::new);
    let mut dict = BnDictionary::new(&m);
    dict.add_source_copy();
    let mut pair = vec![0.0; 6 * H * W];
    let (mut out, mut secs) = (Vec::with_capacity(stream.pairs()), 0.0);
    for i in 0..until.min(stream.pairs()) {
        stream.pair_into(i, &mut pair)?;
        let t = Instant::now();
        let window: ImuWindow =
            std::array::from_fn(|j| std::array::from_fn(|c| stream.imu[i][6 * j + c]));
        let dt = stream.times[i + 1] - stream.times[i];
        a.label_distance = speed
            .as_ref()
            .and_then(|f| f.predict(&window, dt))
            .map(|d| d as f32);
        let r = a.step(&mut m, &pair, shape(), &stream.imu[i])?;
        if let Some(f) = &mut speed {
            f.update_pair(&window, dt, 1, &r.pose_fused, || {
                dict.store(1, m.params())?;
                a.pose_with_row(&mut m, &dict, (0, 1), &pair, shape(), &stream.imu[i])
            })?;
        }
        secs += t.elapsed().as_secs_f64();
        out.push(to_f64(&r.pose_fused));
        tick();
    }
    let (frozen, frozen_secs) = infer(stream, &m, out.len()..stream.pairs(), tick)?;
    out.extend(frozen);
    Ok((out, secs + frozen_secs))
}

fn bn_stats(
    stream: &Stream,
    mut m: UlVio,
    tick: &mut dyn FnMut(),
) -> Result<(Vec<[f64; 6]>, f64), Error> {
    m.params_mut().set_requires_grad_where(false, |_| true);
    let visual: Vec<_> = m
        .visual
        .layers
        .iter()
        .flat_map(|l| [l.bn.running_mean, l.bn.running_var])
        .collect();
    // Every other running statistic, to put back after each update.
    let others: Vec<_> = m
        .params()
        .iter()
        .filter(|(id, p)| {
            !visual.contains(id)
                && (p.name.ends_with(".running_mean") || p.name.ends_with(".running_var"))
        })
        .map(|(id, p)| (id, p.value.data().to_vec()))
        .collect();
    let mut session = Session::new();
    let mut pair = vec![0.0; 6 * H * W];
    let (mut out, mut secs) = (Vec::with_capacity(stream.pairs()), 0.0);
    for i in 0..stream.pairs() {
        stream.pair_into(i, &mut pair)?;
        let t = Instant::now();
        tensor::flushed(|| -> Result<(), Error> {
            let g = &mut m.graph;
            g.reset();
            let pv = g.input_with(shape(), false, |d| d.copy_from_slice(&pair))?;
            let iv = g.input_with(Shape::from([1, 11, 6]), false, |d| {
                d.copy_from_slice(&stream.imu[i])
            })?;
            m.forward(pv, iv, ForwardOpts::train(None))?;
            Ok(())
        })?;
        for (id, v) in &others {
            m.params_mut()
                .get_mut(*id)
                .value
                .data_mut()
                .copy_from_slice(v);
        }
        let y = session.run(&m, &pair, shape(), &stream.imu[i])?;
        out.push(to_f64(y.fused));
        secs += t.elapsed().as_secs_f64();
        tick();
    }
    Ok((out, secs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stream::Rendered;
    use datasets::corrupt::{Corruption, Kind};
    use datasets::synth::DriveSpec;

    #[test]
    fn a_frozen_single_row_steps_until_told_then_keeps_what_it_learnt() {
        let blur = Corruption::new(Kind::GaussianBlur, 3, 0, false).unwrap();
        let r =
            Rendered::render(DriveSpec::Procedural(3), std::path::Path::new(""), Some(9)).unwrap();
        let s = r.stream_by(|_, _| Some((1, blur))).unwrap();
        let w = Weights::Embedded;
        let cfg = Config::new(W, H);
        let calib = Calibration {
            clean: Vec::new(),
            domains: Vec::new(),
            maps: None,
        };
        let stepped = run(Method::SingleRow, &s, &w, &calib, &cfg).unwrap();
        let src = run(Method::Source, &s, &w, &calib, &cfg).unwrap();
        let until = 4;
        let frozen = run(Method::SingleRowFrozen(until), &s, &w, &calib, &cfg).unwrap();
        assert_eq!(frozen.method.name(), "single-row-frozen");
        assert_eq!(frozen.fused.len(), s.pairs());
        // The same steps up to `until`, then none: its poses part from the stepped run's ...
        assert_eq!(frozen.fused[..until], stepped.fused[..until]);
        let differ = |a: &[[f64; 6]], b: &[[f64; 6]]| {
            a.iter()
                .zip(b)
                .all(|(p, q)| p.iter().zip(q).any(|(x, y)| (x - y).abs() > 1e-6))
        };
        assert!(differ(
            &frozen.fused[until + 1..],
            &stepped.fused[until + 1..]
        ));
        // ... and keep what the steps did: not the source's.
        assert!(differ(&frozen.fused[until..], &src.fused[until..]));
        // The first pose precedes any step.
        assert_eq!(frozen.fused[0], src.fused[0]);
    }
}
