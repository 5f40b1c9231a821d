//! The streaming API an application holds: [`Odometry`] takes one camera frame at a time with
//! the IMU samples since the previous one, and returns the relative and accumulated pose,
//! adapting its visual BatchNorm rows on the way (spec section 4).

use crate::adapter::{Adapter, Optimizer, StepResult, Update};
use crate::ddf::{ddf_from_conv1, Ddf, SourceNorm};
use crate::dictionary::BnDictionary;
use crate::imu::{check_samples, flat, ImuHistory, ImuSample, ImuWindow, Seq};
use crate::matching::{Domains, Match, Metric, OpenSet, Proxy};
use crate::speed::{DistanceMap, SpeedFilter, SpeedTeacher};
use crate::TtaError;
use std::path::Path;
use std::time::{Duration, Instant};
use tensor::Shape;
use vio_data::pose::{Pose, RelativePose};
use vio_data::{Frame, Resizer};
use vio_model::net::{ALPHA, IMU_CH, IMU_LEN};
use vio_model::UlVio;

/// The default learning rate of the adaptation (plain SGD; the paper gives none), chosen with
/// [`DEFAULT_BETA`] and the speed teacher's defaults on training drives only
/// (`docs/adaptation.md`).
pub const DEFAULT_LR: f32 = 1e-3;

/// The default translation weight `beta` of `L_TTA`: 1, the spec's loss (see [`Config::beta`]).
pub const DEFAULT_BETA: f32 = 1.0;

/// The least spread (standard deviation, m) of the clean distances that a distance map is
/// fitted as a line to ([`crate::experimental::DistanceMaps`]); below it, a ratio.
pub const MIN_SPREAD: f64 = 0.1;

/// The most IMU samples an [`Odometry`] buffers (about 5 minutes at 200 Hz, 1.8 MB).
pub const MAX_IMU_KEPT: usize = 1 << 16;

/// How an [`Odometry`] runs: [`Config::new`] with the defaults, then the `with_*` builders.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct Config {
    /// Frame width in pixels (any from 1; the models were trained at 512).
    pub width: usize,
    /// Frame height in pixels (any from 1; the models were trained at 256).
    pub height: usize,
    /// The optimizer of each dictionary row, as a fresh template: every row gets its own copy,
    /// so that Adam's moments (or SGD momentum) of one domain never mix with another's.
    /// Default plain SGD at [`DEFAULT_LR`], as the paper's Algorithm 1.
    pub optimizer: Optimizer,
    /// The rotation weight of `L_TTA` (default 100).
    pub alpha: f32,
    /// The translation weight of `L_TTA`, `L_TTA = beta ||v_i - v_f||^2 + alpha ||phi_i -
    /// phi_f||^2` (default [`DEFAULT_BETA`], the spec's loss). A small `beta` keeps the
    /// rotation teacher alone, for when the label's translation is poor (the inertial
    /// decoder's own, without [`Config::speed`]).
    pub beta: f32,
    /// The speed of the pseudo-label's translation from the forward specific force and the
    /// fused distances ([`crate::speed`]), for ground vehicles (a car moves along its body x
    /// axis); default on. `None`: the inertial decoder's translation as it is, the spec's
    /// teacher.
    pub speed: Option<SpeedTeacher>,
    /// Open-set domain creation ([`OpenSet`]); default `None`, the paper's closed set.
    pub open_set: Option<OpenSet>,
    /// How a ddf is matched to the proxies: default [`Metric::Whitened`] (the calibration
    /// frames' pooled covariance); [`Metric::Euclidean`] is the spec's.
    pub matching: Metric,
    /// Skips a step whose loss jumps far above its row's recent level ([`LossGuard`]);
    /// default on. `None` steps on every finite loss.
    pub loss_guard: Option<LossGuard>,
}

/// A row's step is skipped ([`Update::Skipped`], the row keeps its values) when its loss
/// exceeds `factor` times the row's recent level, once the row has taken `warmup` steps: one
/// pair with a broken pseudo-label (an IMU glitch, a mismatched domain) cannot throw a row far
/// from where its frames had brought it. The level is a running mean of the row's losses (the
/// last 32 or so), a skipped loss counted at the ceiling, so that a level that truly rises is
/// followed within a few dozen pairs.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct LossGuard {
    /// How many times the recent level a loss may reach (default 20).
    pub factor: f32,
    /// Steps a row takes before the guard applies to it (default 8).
    pub warmup: u32,
}

impl LossGuard {
    /// A guard at `factor` times the recent level after `warmup` steps.
    pub fn new(factor: f32, warmup: u32) -> Self {
        LossGuard { factor, warmup }
    }
}

impl Default for LossGuard {
    fn default() -> Self {
        LossGuard {
            factor: 20.0,
            warmup: 8,
        }
    }
}

/// A row's running loss level for its [`LossGuard`].
#[derive(Clone, Copy, Debug, Default)]
struct LossLevel {
    mean: f32,
    steps: u32,
}

impl LossLevel {
    /// The loss above which `guard` skips this row's step, if it applies yet.
    fn ceiling(&self, guard: Option<LossGuard>) -> Option<f32> {
        guard
            .filter(|g| self.steps >= g.warmup)
            .map(|g| g.factor * self.mean)
    }

    /// Counts a finite `loss` (capped at `ceiling`) into the level.
    fn observe(&mut self, loss: f32, ceiling: Option<f32>) {
        let l = ceiling.map_or(loss, |c| loss.min(c));
        self.steps = self.steps.saturating_add(1);
        let w = 1.0 / self.steps.min(32) as f32;
        self.mean += w * (l - self.mean);
    }
}

/// What each dictionary row keeps besides its values.
#[derive(Clone, Debug)]
struct RowState {
    opt: Optimizer,
    loss: LossLevel,
}

impl RowState {
    fn new(cfg: &Config) -> Self {
        RowState {
            opt: cfg.optimizer.clone(),
            loss: LossLevel::default(),
        }
    }
}

impl Config {
    /// Frames of `width x height` pixels, SGD at [`DEFAULT_LR`], alpha 100, the speed teacher,
    /// whitened matching, the loss guard, closed set.
    pub fn new(width: usize, height: usize) -> Self {
        Config {
            width,
            height,
            optimizer: Optimizer::sgd(DEFAULT_LR),
            alpha: ALPHA,
            beta: DEFAULT_BETA,
            speed: Some(SpeedTeacher::default()),
            open_set: None,
            matching: Metric::default(),
            loss_guard: Some(LossGuard::default()),
        }
    }

    /// [`Config::optimizer`] set to `opt`.
    pub fn with_optimizer(mut self, opt: Optimizer) -> Self {
        self.optimizer = opt;
        self
    }

    /// [`Config::alpha`] set to `alpha`.
    pub fn with_alpha(mut self, alpha: f32) -> Self {
        self.alpha = alpha;
        self
    }

    /// [`Config::beta`] set to `beta`.
    pub fn with_beta(mut self, beta: f32) -> Self {
        self.beta = beta;
        self
    }

    /// [`Config::speed`] set to `speed`.
    pub fn with_speed(mut self, speed: Option<SpeedTeacher>) -> Self {
        self.speed = speed;
        self
    }

    /// [`Config::open_set`] set to `open_set`.
    pub fn with_open_set(mut self, open_set: Option<OpenSet>) -> Self {
        self.open_set = open_set;
        self
    }

    /// [`Config::matching`] set to `metric`.
    pub fn with_matching(mut self, metric: Metric) -> Self {
        self.matching = metric;
        self
    }

    /// [`Config::loss_guard`] set to `guard`.
    pub fn with_loss_guard(mut self, guard: Option<LossGuard>) -> Self {
        self.loss_guard = guard;
        self
    }
}

/// What one frame pair gave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// This frame's time (s).
    pub time: f64,
    /// The fused pose `y_f` from the previous frame to this one, `[rx, ry, rz, tx, ty, tz]`:
    /// Euler angles in radians (`R = Rz(rz) Ry(ry) Rx(rx)`) and translation in metres, in the
    /// camera frame (x right, y down, z forward). Output before this frame's update, as in the
    /// paper's Algorithm 1.
    pub fused: RelativePose,
    /// The inertial-only pose `y_i` (the inertial decoder's), same layout.
    pub inertial: RelativePose,
    /// The pseudo-label of this pair's step: `inertial`, its translation rescaled to the speed
    /// filter's distance when [`Config::speed`] is on (and the filter has seen a distance).
    pub label: RelativePose,
    /// This frame's pose relative to the first frame's, `P_(i+1) = P_i [R(y_f) | t(y_f)]` from
    /// the identity (camera frame, metres). A non-finite `fused` (only from extreme inputs) is
    /// not chained: the pose then stays where it was.
    pub pose: Pose,
    /// The matched dictionary row (0: the source) and the distance to its proxy.
    pub domain: Match,
    /// This pair's ddf.
    pub ddf: Ddf,
    /// `L_TTA` of this pair before the update.
    pub loss: f32,
    /// Whether adaptation ran: [`Update::Frozen`] for the source row, else applied or skipped.
    pub update: Update,
    /// Wall time of the whole call.
    pub elapsed: Duration,
}

/// Visual-inertial odometry with online adaptation, frame by frame.
///
/// Frames are `3 x H x W` buffers, channel-major RGB (all of R, then G, then B; rows top to
/// bottom, pixels left to right), each value `v / 255 - 0.5` for the 8-bit value `v`; the
/// network sees the previous frame and this one stacked as `6 x H x W`. IMU samples come with
/// their time ([`ImuSample`]), at any rate; each is given once, in time order, with the first
/// frame after it arrived. Frame and IMU times share one clock, in seconds.
///
/// Before the first frame, record the source domain's ddf proxy with
/// [`Odometry::calibrate_source`] (clean frame pairs) and the known corrupted domains with
/// [`Odometry::add_domain`] (and, for the speed teacher, each one's distance map with
/// [`crate::experimental::DistanceMaps`] where clean twins of its pairs exist), or load a saved
/// dictionary ([`Odometry::load_dictionary`]).
///
/// Once warm (every row in use stepped once), a frame allocates nothing, except one that
/// creates an open-set row.
#[derive(Debug)]
pub struct Odometry {
    model: UlVio,
    adapter: Adapter,
    /// Each row's optimizer (swapped into the adapter for a step) and loss level; row 0's are
    /// never used.
    rows: Vec<RowState>,
    dict: BnDictionary,
    domains: Domains,
    source: SourceNorm,
    cfg: Config,
    /// `[latest frame | next frame]`, 6 x H x W: the next pair, its first half the latest frame;
    /// a new frame goes into its second half and, once through, the buffers swap.
    next: Vec<f32>,
    /// The buffer `next` swaps with: a new frame also goes into its first half, so that after
    /// the swap it starts the pair after (each frame written twice, never copied from one pair
    /// to the next).
    pair: Vec<f32>,
    prev_time: Option<f64>,
    imu: ImuHistory,
    pose: Pose,
    frames: u64,
    /// The speed of the pseudo-label (used when [`Config::speed`] is set).
    speed: SpeedFilter,
    /// A distance for the next pair's label from another sensor ([`Odometry::set_label_distance`]).
    external: Option<f32>,
    /// A camera frame resized and normalised for [`Odometry::push_frame`].
    resized: Vec<f32>,
    resizer: Resizer,
}

/// Checks a frame buffer: its length, then that every value is finite.
fn check_frame(buf: &[f32], want: usize) -> Result<(), TtaError> {
    if buf.len() != want {
        return Err(TtaError::FrameSize {
            got: buf.len(),
            want,
        });
    }
    // Blocks of a branch-free fold vectorise; the index is looked for only on failure.
    if buf
        .chunks(256)
        .any(|c| c.iter().fold(false, |bad, v| bad | !v.is_finite()))
    {
        let index = buf.iter().position(|v| !v.is_finite()).unwrap_or(0);
        return Err(TtaError::NonFinitePixel { index });
    }
    Ok(())
}

impl Odometry {
    /// An odometry running `model` (which needs an inertial decoder: its pose is the
    /// pseudo-label) on frames of `cfg.height x cfg.width`. The model's current visual
    /// BatchNorm gamma/beta become the source row 0; every other parameter is frozen.
    pub fn new(mut model: UlVio, cfg: Config) -> Result<Self, TtaError> {
        UlVio::check_inputs(
            Shape::from([1, 6, cfg.height, cfg.width]),
            Shape::from([1, IMU_LEN, IMU_CH]),
        )?;
        let lr = cfg.optimizer.lr();
        let weight_ok = |w: f32| w.is_finite() && w >= 0.0;
        if !(lr.is_finite() && lr > 0.0 && weight_ok(cfg.alpha) && weight_ok(cfg.beta)) {
            return Err(TtaError::Arg(format!(
                "learning rate {lr} must be finite and positive, alpha {} and beta {} finite and not negative",
                cfg.alpha, cfg.beta
            )));
        }
        if cfg.speed.is_some_and(|t| !t.is_valid()) {
            return Err(TtaError::Arg(format!(
                "speed teacher settings must be finite and positive: {:?}",
                cfg.speed
            )));
        }
        if let Some(o) = cfg.open_set {
            if !(o.factor.is_finite() && o.factor > 0.0) {
                return Err(TtaError::Arg(format!(
                    "open-set factor {} must be finite and positive",
                    o.factor
                )));
            }
        }
        let mut adapter = Adapter::new(&mut model, cfg.optimizer.clone())?;
        adapter.alpha = cfg.alpha;
        adapter.beta = cfg.beta;
        let n = 6 * cfg.height * cfg.width;
        Ok(Odometry {
            dict: BnDictionary::new(&model),
            source: SourceNorm::from_model(&model)?,
            rows: vec![RowState::new(&cfg)],
            domains: Domains::with_metric(cfg.matching),
            adapter,
            model,
            pair: vec![0.0; n],
            next: vec![0.0; n],
            prev_time: None,
            imu: ImuHistory::default(),
            pose: Pose::IDENTITY,
            frames: 0,
            speed: SpeedFilter::new(cfg.speed.unwrap_or_default()),
            external: None,
            resized: Vec::new(),
            resizer: Resizer::new(),
            cfg,
        })
    }

    fn frame_len(&self) -> usize {
        3 * self.cfg.height * self.cfg.width
    }

    fn pair_shape(&self) -> Shape {
        Shape::from([1, 6, self.cfg.height, self.cfg.width])
    }

    /// Buffers one IMU sample for the frames after it: samples come at any rate, each once,
    /// in time order, on the frames' clock ([`ImuSample`]: body frame, m/s^2 with gravity,
    /// rad/s). Rejected, with nothing buffered: a non-finite time or value
    /// ([`TtaError::NonFiniteImu`]), a time not after the previous sample's
    /// ([`TtaError::ImuOrder`]).
    ///
    /// The buffer keeps the samples from the last one at or before the latest frame on, at
    /// most [`MAX_IMU_KEPT`]; beyond that the oldest go (a frame whose interval they covered is
    /// then rejected for coverage). It allocates only while it grows past its largest size.
    pub fn push_imu(&mut self, sample: ImuSample) -> Result<(), TtaError> {
        self.push_imu_many(std::slice::from_ref(&sample))
    }

    /// [`Odometry::push_imu`] of several samples at once: all are checked before any is
    /// buffered.
    pub fn push_imu_many(&mut self, samples: &[ImuSample]) -> Result<(), TtaError> {
        check_samples(samples, self.imu.last_time())?;
        self.imu.extend(samples, MAX_IMU_KEPT);
        Ok(())
    }

    /// Feeds one frame (`3 x H x W`, already normalised: see [`Odometry`]) taken at `time`
    /// (s). Returns `None` for the first frame (or the first after [`Odometry::reset`]),
    /// which only starts the stream, else the pair's [`Estimate`]. This is the zero-copy path;
    /// [`Odometry::push_frame`] takes 8-bit camera frames of any size.
    ///
    /// The IMU samples buffered by [`Odometry::push_imu`] must reach from the previous
    /// frame's time or earlier to this frame's time or later (on the first frame: to its time
    /// or earlier); they are resampled onto the network's 11 samples over the interval
    /// ([`crate::imu::resample`]). A frame that comes before the IMU samples after it
    /// ([`TtaError::ImuCoverage`]) can be pushed again once they are in.
    ///
    /// Rejected, with the odometry left exactly as it was: a frame of the wrong size
    /// ([`TtaError::FrameSize`]), a NaN or infinite pixel, too few IMU samples for the interval
    /// ([`TtaError::ImuCoverage`]), a time that is not after the previous frame's
    /// ([`TtaError::Timestamp`]), and a call before the source proxy is recorded.
    pub fn push(&mut self, frame: &[f32], time: f64) -> Result<Option<Estimate>, TtaError> {
        let start = Instant::now();
        if !time.is_finite() || self.prev_time.is_some_and(|p| time <= p) {
            return Err(TtaError::Timestamp {
                previous: self.prev_time,
                time,
            });
        }
        check_frame(frame, self.frame_len())?;
        if self.domains.proxies().is_empty() {
            return Err(TtaError::NotCalibrated);
        }
        let seq = Seq(&self.imu.kept, &[]);
        let n3 = frame.len();
        let Some(t0) = self.prev_time else {
            // The first frame: the next interval starts here, so a sample at or before it is
            // needed.
            seq.check_reaches_back(time)?;
            self.imu.advance(time);
            self.next[..n3].copy_from_slice(frame);
            self.prev_time = Some(time);
            self.frames = 1;
            return Ok(None);
        };
        seq.check_covers(t0, time)?;
        let mut window: ImuWindow = [[0.0; IMU_CH]; IMU_LEN];
        seq.resample(t0, time, &mut window);
        // Checked: from here on only an internal model error can fail.
        // A failed step leaves `next` as it was in its first half (`pair` is scratch until the
        // swap), so the frame before stays the previous one.
        self.next[n3..].copy_from_slice(frame);
        self.pair[..n3].copy_from_slice(frame);
        let (m, ddf, r) = tensor::flushed(|| tensor::with_team(|| self.adapt(&window, time - t0)))?;
        std::mem::swap(&mut self.pair, &mut self.next);
        self.imu.advance(time);
        self.prev_time = Some(time);
        self.frames += 1;
        let fused = RelativePose::from(r.pose_fused);
        if fused.is_finite() {
            self.pose = self.pose.compose(&fused.transform());
        }
        Ok(Some(Estimate {
            time,
            fused,
            inertial: r.pose_inertial.into(),
            label: r.label.into(),
            pose: self.pose,
            domain: m,
            ddf,
            loss: r.loss,
            update: r.update,
            elapsed: start.elapsed(),
        }))
    }

    /// [`Odometry::push`] of an 8-bit camera frame of any size, RGB or grey: resized to the
    /// configured `W x H` exactly as the reference pipeline does (Pillow's bilinear,
    /// antialiased) and normalised inside. Once a frame size has been seen, this allocates
    /// nothing either.
    pub fn push_frame(&mut self, frame: &Frame, time: f64) -> Result<Option<Estimate>, TtaError> {
        let mut buf = std::mem::take(&mut self.resized);
        buf.resize(self.frame_len(), 0.0);
        let size = (self.cfg.height, self.cfg.width);
        let r = match self.resizer.to_network(frame, size, &mut buf) {
            Ok(()) => self.push(&buf, time),
            Err(e) => Err(vio_model::ModelError::from(e).into()),
        };
        self.resized = buf;
        r
    }

    /// The online step on the pair in `next` (spec section 4): conv1 -> ddf -> match k -> load
    /// row k -> the rest of the forward -> y_f; if k != 0 one step on row k, stored back.
    ///
    /// With [`Config::speed`], the label's distance is the speed filter's prediction for the
    /// pair (`dt` seconds), and the fused distance then updates the filter.
    fn adapt(&mut self, window: &ImuWindow, dt: f64) -> Result<(Match, Ddf, StepResult), TtaError> {
        let shape = self.pair_shape();
        let o1 = self.adapter.conv1(&mut self.model, &self.next, shape)?;
        let ddf = ddf_from_conv1(o1.values, &self.source)?;
        let m = self.domains.observe(&ddf, self.cfg.open_set)?;
        if m.created {
            self.dict.add_source_copy();
            self.rows.push(RowState::new(&self.cfg));
        }
        self.dict.load(m.k, self.model.params_mut())?;
        // The row's own optimizer state steps it, under its own loss ceiling.
        let row = &mut self.rows[m.k];
        let ceiling = row.loss.ceiling(self.cfg.loss_guard);
        self.adapter.loss_ceiling = ceiling;
        std::mem::swap(&mut self.adapter.opt, &mut row.opt);
        self.adapter.label_distance = self.external.take().or_else(|| {
            self.cfg
                .speed
                .and_then(|_| self.speed.predict(window, dt))
                .map(|d| d as f32)
        });
        let r = self.adapter.finish(&mut self.model, flat(window), m.k != 0);
        std::mem::swap(&mut self.adapter.opt, &mut row.opt);
        let r = r?;
        if m.k != 0 && r.loss.is_finite() {
            row.loss.observe(r.loss, ceiling);
        }
        if r.update == Update::Applied {
            self.dict.store(m.k, self.model.params())?;
        }
        if self.cfg.speed.is_some() {
            let (adapter, model, dict) = (&mut self.adapter, &mut self.model, &self.dict);
            let (pair, imu) = (&self.next, flat(window));
            // On shifted pairs, the source row's distance: independent of what row k learnt.
            self.speed.update_pair(window, dt, m.k, &r.pose_fused, || {
                adapter.pose_with_row(model, dict, (0, m.k), pair, shape, imu)
            })?;
        }
        Ok((m, ddf, r))
    }

    /// Gives the next pair's pseudo-label this translation length (m) instead of
    /// the speed filter's: a distance from another sensor (wheel odometry, a GNSS speed) for
    /// the interval up to the next frame. Used by the next [`Odometry::push`] that returns an
    /// estimate; a rejected push keeps it. Not finite or negative: ignored.
    pub fn set_label_distance(&mut self, distance: f32) {
        self.external = (distance.is_finite() && distance >= 0.0).then_some(distance);
    }

    /// The ddf of one frame pair `6 x H x W` (previous frame first; pixels as in
    /// [`Odometry`]), `i2` with the source row's conv1 BatchNorm. Changes no state.
    pub fn pair_ddf(&mut self, pair: &[f32]) -> Result<Ddf, TtaError> {
        check_frame(pair, 2 * self.frame_len())?;
        let shape = self.pair_shape();
        tensor::flushed(|| {
            let o1 = self.adapter.conv1(&mut self.model, pair, shape)?;
            ddf_from_conv1(o1.values, &self.source)
        })
    }

    fn calibration_ddfs<I>(&mut self, pairs: I) -> Result<Vec<Ddf>, TtaError>
    where
        I: IntoIterator,
        I::Item: AsRef<[f32]>,
    {
        pairs
            .into_iter()
            .map(|p| self.pair_ddf(p.as_ref()))
            .collect()
    }

    /// Consecutive camera frames as network pairs `[f_j | f_(j+1)]` (resized and normalised as
    /// [`Odometry::push_frame`] does).
    fn frame_pairs(&mut self, frames: &[Frame]) -> Result<Vec<Vec<f32>>, TtaError> {
        let n3 = self.frame_len();
        let size = (self.cfg.height, self.cfg.width);
        let mut planes = vec![0.0; frames.len() * n3];
        for (f, out) in frames.iter().zip(planes.chunks_exact_mut(n3)) {
            self.resizer
                .to_network(f, size, out)
                .map_err(vio_model::ModelError::from)?;
        }
        Ok(planes
            .windows(2 * n3)
            .step_by(n3)
            .map(<[f32]>::to_vec)
            .collect())
    }

    /// [`Odometry::calibrate_source`] from consecutive clean camera frames (8-bit, any size:
    /// `n` frames give `n - 1` pairs; default [`crate::CALIBRATION_FRAMES`] pairs).
    pub fn calibrate_source_frames(&mut self, frames: &[Frame]) -> Result<Proxy, TtaError> {
        let pairs = self.frame_pairs(frames)?;
        self.calibrate_source(&pairs)
    }

    /// [`Odometry::add_domain`] from consecutive camera frames of that domain (8-bit, any
    /// size: `n` frames give `n - 1` pairs).
    pub fn add_domain_frames(&mut self, frames: &[Frame]) -> Result<usize, TtaError> {
        let pairs = self.frame_pairs(frames)?;
        self.add_domain(&pairs)
    }

    /// Records (or re-records) the source proxy `d^0` from clean frame pairs (`6 x H x W`
    /// each; default [`crate::CALIBRATION_FRAMES`] of them): their mean ddf and spread.
    pub fn calibrate_source<I>(&mut self, pairs: I) -> Result<Proxy, TtaError>
    where
        I: IntoIterator,
        I::Item: AsRef<[f32]>,
    {
        let ddfs = self.calibration_ddfs(pairs)?;
        self.domains.calibrate(0, &ddfs)
    }

    /// Adds a known domain: a new dictionary row (a copy of the source row) whose proxy is
    /// the mean ddf of `pairs` (frame pairs of that domain, `6 x H x W` each). Returns its
    /// index `k`. Needs the source proxy first.
    pub fn add_domain<I>(&mut self, pairs: I) -> Result<usize, TtaError>
    where
        I: IntoIterator,
        I::Item: AsRef<[f32]>,
    {
        if self.domains.proxies().is_empty() {
            return Err(TtaError::NotCalibrated);
        }
        let ddfs = self.calibration_ddfs(pairs)?;
        // Calibrate first: a bad set of pairs leaves the dictionary as it was.
        self.domains.calibrate(self.dict.rows(), &ddfs)?;
        let k = self.dict.add_source_copy();
        self.rows.push(RowState::new(&self.cfg));
        Ok(k)
    }

    /// [`crate::experimental::DistanceMaps::calibrate_distances`]: over `pairs` of
    /// `(shifted, clean, imu)` (a
    /// pair of domain `k`, `6 x H x W`; the same pair before the corruption; its IMU window,
    /// `11 x 6` values row-major as the network takes it), the least-squares line of the
    /// fused translation's length on the shifted pair against that on the clean one. Clean
    /// distances that spread less than [`MIN_SPREAD`] (one speed) cannot place a line: the
    /// map is then their ratio. No ground truth is needed; the pairs may be made as they are
    /// taken (a calibration drive of a few hundred pairs need not be held in memory). Returns
    /// the map; without one a domain's distances are taken as they are. On error the map
    /// stays as it was. The model holds the source row after it (the next frame loads its own).
    ///
    /// Needs pairs of one scene in both domains, as a recorded drive corrupted on purpose
    /// gives; pairs of a real rain drive have no clean twin.
    pub(crate) fn fit_distance_map<I, P, Q, R>(
        &mut self,
        k: usize,
        pairs: I,
    ) -> Result<DistanceMap, TtaError>
    where
        I: IntoIterator<Item = (P, Q, R)>,
        P: AsRef<[f32]>,
        Q: AsRef<[f32]>,
        R: AsRef<[f32]>,
    {
        self.check_shifted(k)?;
        let (len, shape) = (2 * self.frame_len(), self.pair_shape());
        // Sums of x (clean), y (shifted), x^2, x y.
        let (mut sx, mut sy, mut sxx, mut sxy, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0usize);
        for (shifted, clean, imu) in pairs {
            let w = imu.as_ref();
            if w.len() != IMU_LEN * IMU_CH || w.iter().any(|v| !v.is_finite()) {
                return Err(TtaError::Arg(format!(
                    "IMU window {n}: {} values, wanted {} finite ones",
                    w.len(),
                    IMU_LEN * IMU_CH
                )));
            }
            let mut d = [0.0f64; 2];
            for (d, pair) in d.iter_mut().zip([shifted.as_ref(), clean.as_ref()]) {
                check_frame(pair, len)?;
                let (adapter, model, dict) = (&mut self.adapter, &mut self.model, &self.dict);
                let p =
                    tensor::flushed(|| adapter.pose_with_row(model, dict, (0, 0), pair, shape, w))?;
                *d = p[3..].iter().map(|v| f64::from(v * v)).sum::<f64>().sqrt();
            }
            let [y, x] = d;
            (sx, sy, sxx, sxy, n) = (sx + x, sy + y, sxx + x * x, sxy + x * y, n + 1);
        }
        let nf = n as f64;
        let var = sxx / nf.max(1.0) - (sx / nf.max(1.0)).powi(2);
        let map = if var >= MIN_SPREAD * MIN_SPREAD {
            let slope = (sxy - sx * sy / nf) / (sxx - sx * sx / nf);
            DistanceMap {
                slope,
                offset: (sy - slope * sx) / nf,
            }
        } else {
            DistanceMap {
                slope: sy / sx,
                offset: 0.0,
            }
        };
        if n == 0 || sx <= 1e-3 * nf || !map.is_valid() {
            return Err(TtaError::Arg(format!(
                "a distance map from {n} pairs: clean ones moved {sx:.4} m, shifted ones \
                 {sy:.4} m, giving {map:?} (its slope must be {} or more)",
                DistanceMap::MIN_SLOPE
            )));
        }
        self.speed.set_map(k, map);
        Ok(self.speed.map(k))
    }

    /// Sets known domain `k`'s distance map (see [`crate::experimental::DistanceMaps`]) to one
    /// fitted elsewhere: [`DistanceMap::is_valid`], `k` a known shifted domain.
    pub(crate) fn put_distance_map(&mut self, k: usize, map: DistanceMap) -> Result<(), TtaError> {
        self.check_shifted(k)?;
        if !map.is_valid() {
            return Err(TtaError::Arg(format!(
                "distance map {map:?}: finite, its slope {} or more",
                DistanceMap::MIN_SLOPE
            )));
        }
        self.speed.set_map(k, map);
        Ok(())
    }

    /// Known domain `k`'s distance map ([`crate::experimental::DistanceMaps`]; the identity for
    /// the source and for a domain never fitted).
    pub(crate) fn get_distance_map(&self, k: usize) -> DistanceMap {
        self.speed.map(k)
    }

    fn check_shifted(&self, k: usize) -> Result<(), TtaError> {
        if k == 0 || k >= self.dict.rows() {
            return Err(TtaError::Arg(format!(
                "a distance map for known domain {k}: rows 1..{} are known",
                self.dict.rows()
            )));
        }
        Ok(())
    }

    /// Forgets the stream (previous frame, kept IMU samples, accumulated pose, speed), keeping the
    /// dictionary and proxies: the next frame starts a new trajectory at the identity.
    pub fn reset(&mut self) {
        self.prev_time = None;
        self.imu.kept.clear();
        self.pose = Pose::IDENTITY;
        self.frames = 0;
        self.speed.reset();
    }

    /// Saves the dictionary rows, the proxies, the distance maps and the open-set bookkeeping
    /// to `path` (safetensors, written atomically; see [`crate::store`]). Needs the source
    /// proxy.
    pub fn save_dictionary(&self, path: &Path) -> Result<(), TtaError> {
        let maps: Vec<DistanceMap> = (0..self.dict.rows()).map(|k| self.speed.map(k)).collect();
        crate::store::write(path, &self.dict, &self.domains, &maps)
    }

    /// Replaces the dictionary, proxies and distance maps by those saved in `path` (a file
    /// without maps: every domain's distances as they are); errors, naming the file and
    /// leaving the odometry as it was, when it is not a dictionary file or one for another
    /// model. Every row's optimizer state starts afresh.
    pub fn load_dictionary(&mut self, path: &Path) -> Result<(), TtaError> {
        let (dict, domains, maps) = crate::store::read(path, &self.dict)?;
        self.speed.set_maps(&maps[1..]);
        self.rows = vec![RowState::new(&self.cfg); dict.rows()];
        self.dict = dict;
        self.domains = domains;
        Ok(())
    }

    /// The model. Its visual BatchNorm gamma/beta hold the row of the latest frame.
    pub fn model(&self) -> &UlVio {
        &self.model
    }

    /// The BN dictionary.
    pub fn dictionary(&self) -> &BnDictionary {
        &self.dict
    }

    /// The proxies, one per dictionary row.
    pub fn domains(&self) -> &Domains {
        &self.domains
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The speed teacher's filter ([`Config::speed`]; its state is kept even when off): what
    /// it learnt of the IMU's noise ([`SpeedFilter::noise_factor`]), the speed, each domain's
    /// distance error.
    pub fn speed_filter(&self) -> &SpeedFilter {
        &self.speed
    }

    /// The latest frame's pose relative to the first frame's (identity before a pair).
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// The latest frame's time (s), `None` before the first frame.
    pub fn previous_time(&self) -> Option<f64> {
        self.prev_time
    }

    /// The latest frame (`3 x H x W`), `None` before the first frame.
    pub fn previous_frame(&self) -> Option<&[f32]> {
        self.prev_time.map(|_| &self.next[..self.frame_len()])
    }

    /// The IMU samples kept for the next interval: from the last at or before the latest frame
    /// on.
    pub fn imu_kept(&self) -> &[ImuSample] {
        &self.imu.kept
    }

    /// Frames accepted since the start (or the last [`Odometry::reset`]).
    pub fn frames(&self) -> u64 {
        self.frames
    }
}
