//! The speed the teacher's translation carries, for ground vehicles (this project's addition
//! to the paper's teacher; evidence in `docs/adaptation.md`).
//!
//! From one 0.1 s IMU window the speed is not observable, so the inertial decoder's translation
//! is a poor teacher. The accelerometer does tell how the speed *changes*: a Kalman filter over
//! the speed `v` along the body x axis (a car moves along its heading) and an offset `b` of the
//! forward specific force (a road's grade, the sensor's bias) integrates the forward specific
//! force between frames and corrects itself with the fused pose's distances: trusted on
//! in-distribution pairs (`clean_sigma`), and on shifted ones by as much as each domain's
//! distances have earned ([`SpeedTeacher::learn_sigma`]), each shifted domain's distance scale
//! learnt as a third state ([`SpeedTeacher::learn_scale`]). Its distance for a pair is
//! predicted before that pair's fused pose is seen, so a pair's label never contains its own
//! output.
//!
//! On shifted pairs the distances come from the *source* row ([`SpeedTeacher::source_every`]):
//! corrected by the adapted row's own, the filter and the row would drift together, the row
//! taught the filter's distances and the filter hearing them back.

use crate::imu::ImuWindow;

/// The filter's settings. The defaults were chosen on training drives only
/// (`docs/adaptation.md` names them).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct SpeedTeacher {
    /// How fast the speed may wander beyond what the accelerometer says, m/s per sqrt(s).
    pub accel_noise: f64,
    /// How fast the forward offset (road grade, bias) may wander, m/s^2 per sqrt(s).
    pub offset_walk: f64,
    /// The fused distance's error on a pair matched to the source domain (m).
    pub clean_sigma: f64,
    /// The fused distance's error on a pair matched to a shifted domain (m): every shifted
    /// domain's without [`SpeedTeacher::learn_sigma`], each one's first guess with it.
    pub shifted_sigma: f64,
    /// On shifted pairs, correct the filter with the *source* row's fused distance, from a
    /// second forward (no backward, no step) on every `source_every`-th shifted pair; the
    /// others only move it. Default 1: a shifted pair then costs one forward more. 0: with
    /// the adapted row's own distance on every pair, at no cost, safe only with a weak pull
    /// (`beta` 0.01). Why: under a strong translation pull the adapted row's distances follow
    /// the labels, and a filter corrected by them drifts with them (see [the module](self)).
    pub source_every: u32,
    /// Learn each shifted domain's distance error from the filter's innovations (their
    /// running mean square, and their lag-one correlation, since errors that persist over
    /// many pairs average out less; starting from `shifted_sigma`, never below
    /// `clean_sigma`) instead of taking `shifted_sigma` for every one: a kind whose distances
    /// stay good (rain) is then trusted more than one whose distances go wrong (snow).
    pub learn_sigma: bool,
    /// The lateral-force error of the speed a turn shows (see
    /// [`crate::experimental::TurnSpeed`]); `None`, distances only.
    pub(crate) turn_sigma: Option<f64>,
    /// Learn each shifted domain's distance scale online, as a third state of the filter
    /// (`z = scale d`, extended Kalman): `(prior_sd, walk)`, the prior's error around 1 and
    /// how fast the scale may wander (per sqrt(s)). Where the speed is known (a domain's first
    /// pairs after a clean one) a shifted domain's distances tell their scale; so do the
    /// accelerations. `None`: no scale state. Default `Some((0.1, 0.002))`.
    pub learn_scale: Option<(f64, f64)>,
    /// Learn how far the IMU's integration can be trusted: run a filter per factor of
    /// [`NOISE_FACTORS`] on `accel_noise` and `offset_walk` and predict with the one whose
    /// IMU-only predictions the clean pairs' distances make the most likely (see
    /// [`SpeedFilter`]). Default on; until clean pairs are seen, the settings as given.
    pub learn_noise: bool,
    /// Learn the pitch gyro's bias as a fourth state, in the bank's finer filters
    /// ([`SpeedTeacher::learn_noise`]): `(prior_sd, walk)`, rad/s and rad/s per sqrt(s). The
    /// offset follows the pitch the gyro integrates (a grade's gravity), so a filter that
    /// carries the speed for seconds on its IMU carries the gyro's bias into the offset and
    /// the speed with it: 3e-4 rad/s (60 deg/h) over 30 s is 0.09 m/s^2. `None`: no such
    /// state. Default `Some((3e-4, 3e-6))`, a MEMS unit's (chosen on the procedural tuning
    /// drives: `docs/adaptation.md`).
    pub gyro_bias: Option<(f64, f64)>,
    /// Learn the IMU's own states (the offset and the gyro's bias) from source pairs only: on
    /// shifted ones they are considered states (Schmidt), whose uncertainty weighs the
    /// correction while their values stay. Set for the bank's finer filters: a shifted
    /// domain's lasting distance error would otherwise be read as an offset, which they
    /// then integrate for seconds.
    pub(crate) hold_imu_states: bool,
    /// Take the speed for zero where the IMU stands still ([`Standstill`]): a stop under a
    /// corruption, where the source row reads 0.1-0.16 m a pair and the accelerometer alone
    /// cannot tell a standstill from a crawl. `None`: no such check.
    pub standstill: Option<Standstill>,
}

/// When the IMU says the vehicle stands: a car's vibration (the engine, the road) fades as it
/// stops. On KITTI's recordings the accelerometer's 3D spread over a 0.1 s window about its
/// mean is 0.013 m/s^2 standing and 0.1-0.2 m/s^2 on the move (`docs/adaptation.md`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Standstill {
    /// The most accelerometer spread (m/s^2) of a still pair.
    pub accel: f64,
    /// The most gyroscope spread (rad/s) of a still pair.
    pub gyro: f64,
    /// Still pairs in a row before the speed is taken for zero.
    pub pairs: u32,
    /// The fastest (m/s) the filter may think it goes for a still IMU to stop it: a car at
    /// speed does not stop within a few pairs, and a still-looking window there is a gap the
    /// recording interpolated across (KITTI's training drives have some above 3 m/s).
    pub max_speed: f64,
    /// The speed's error at a standstill (m/s).
    pub sigma: f64,
}

impl Standstill {
    /// The accelerometer's and the gyroscope's 3D spread about their means over `window`
    /// (root mean square; m/s^2, rad/s): a moving car's vibration.
    pub fn spread(window: &ImuWindow) -> (f64, f64) {
        let n = window.len() as f64;
        let mut mean = [0f64; 6];
        for w in window {
            for (m, &v) in mean.iter_mut().zip(w) {
                *m += v as f64 / n;
            }
        }
        let mut sq = [0f64; 2];
        for w in window {
            for (c, (&v, m)) in w.iter().zip(mean).enumerate() {
                sq[c / 3] += (v as f64 - m).powi(2) / n;
            }
        }
        (sq[0].sqrt(), sq[1].sqrt())
    }

    /// Whether a window of this spread looks still (one pair; the speed is taken for zero
    /// after [`Standstill::pairs`] of them).
    pub fn looks_still(&self, (accel, gyro): (f64, f64)) -> bool {
        accel <= self.accel && gyro <= self.gyro
    }
}

impl Default for Standstill {
    fn default() -> Self {
        Standstill {
            accel: 0.025,
            gyro: 0.004,
            pairs: 3,
            max_speed: 2.5,
            sigma: 0.05,
        }
    }
}

/// How a shifted domain distorts the source row's distances: a true distance `d`
/// (m) comes out as `slope d + offset`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DistanceMap {
    /// Metres out per metre in.
    pub slope: f64,
    /// Metres out at no motion.
    pub offset: f64,
}

impl DistanceMap {
    /// Distances as they are.
    pub const IDENTITY: DistanceMap = DistanceMap {
        slope: 1.0,
        offset: 0.0,
    };

    /// The least slope a map may have: a flatter one would tell distances apart too little to
    /// invert.
    pub const MIN_SLOPE: f64 = 0.2;

    /// Whether both numbers are finite and the slope at least [`DistanceMap::MIN_SLOPE`].
    pub fn is_valid(&self) -> bool {
        self.slope.is_finite() && self.offset.is_finite() && self.slope >= Self::MIN_SLOPE
    }

    /// The true distance a distance `z` out of the map stands for, never below 0 (a car does
    /// not move backwards by a pair's worth); a NaN stays NaN (no distance).
    pub fn invert(&self, z: f64) -> f64 {
        let d = (z - self.offset) / self.slope;
        if d < 0.0 {
            0.0
        } else {
            d
        }
    }
}

/// The least learnt scale ([`SpeedTeacher::learn_scale`]); its inverse the most.
const MIN_SCALE: f64 = 0.3;

/// The least yaw rate (rad/s) whose turn the filter reads a speed from
/// ([`crate::experimental::TurnSpeed`]).
pub const TURN_MIN_RATE: f64 = 0.1;

impl Default for SpeedTeacher {
    fn default() -> Self {
        SpeedTeacher {
            accel_noise: 0.4,
            offset_walk: 0.1,
            clean_sigma: 0.05,
            shifted_sigma: 0.2,
            source_every: 1,
            learn_sigma: true,
            turn_sigma: None,
            learn_scale: Some((0.1, 0.002)),
            learn_noise: true,
            gyro_bias: Some((3e-4, 3e-6)),
            hold_imu_states: false,
            standstill: Some(Standstill::default()),
        }
    }
}

impl SpeedTeacher {
    /// [`SpeedTeacher::source_every`] set to `n`.
    pub fn with_source_every(mut self, n: u32) -> Self {
        self.source_every = n;
        self
    }

    /// [`SpeedTeacher::learn_sigma`] set to `on`.
    pub fn with_learn_sigma(mut self, on: bool) -> Self {
        self.learn_sigma = on;
        self
    }

    /// [`SpeedTeacher::learn_scale`] set to `scale`.
    pub fn with_learn_scale(mut self, scale: Option<(f64, f64)>) -> Self {
        self.learn_scale = scale;
        self
    }

    /// [`SpeedTeacher::learn_noise`] set to `on`.
    pub fn with_learn_noise(mut self, on: bool) -> Self {
        self.learn_noise = on;
        self
    }

    /// Whether every setting is finite and positive.
    pub fn is_valid(&self) -> bool {
        [
            self.accel_noise,
            self.offset_walk,
            self.clean_sigma,
            self.shifted_sigma,
        ]
        .iter()
        .chain(&self.turn_sigma)
        .chain(self.learn_scale.iter().flat_map(|(a, b)| [a, b]))
        .chain(self.gyro_bias.iter().flat_map(|(a, b)| [a, b]))
        .chain(
            self.standstill
                .iter()
                .flat_map(|z| [&z.accel, &z.gyro, &z.max_speed, &z.sigma]),
        )
        .all(|v| v.is_finite() && *v > 0.0)
    }
}

/// Speed, forward offset and the active domain's distance scale with their covariance, at the
/// start of the next pair.
#[derive(Clone, Copy, Debug)]
struct State {
    v: f64,
    b: f64,
    /// The scale of domain `active`'s distances (1 with no variance unless learnt).
    s: f64,
    /// The domain whose scale `s` is (0: none).
    active: usize,
    /// The pitch gyro's bias (rad/s), which the grade's offset would integrate
    /// ([`SpeedTeacher::gyro_bias`]; 0 with no variance unless learnt).
    beta: f64,
    p: [[f64; N]; N],
}

/// The filter's states: speed, offset, scale, the pitch gyro's bias.
const N: usize = 4;

impl State {
    /// The distance over a pair of `dt` seconds whose forward specific force integrates
    /// twice to `s`: `v dt + s - b dt^2 / 2`.
    fn distance(&self, dt: f64, s: f64) -> f64 {
        self.v * dt + s - self.b * dt * dt / 2.0
    }

    /// The Kalman update by a measured distance `z` with error `sigma`, of the true distance
    /// (`scaled` false: H = [dt, -dt^2 / 2, 0]) or of the active scale times it (extended:
    /// H = [s dt, -s dt^2 / 2, d]); returns the innovation and the prediction's own variance
    /// `H P H^T`. With `imu` false the IMU's states (offset, gyro bias) are considered
    /// (Schmidt): their uncertainty weighs the update, their values stay.
    fn correct(
        &mut self,
        dt: f64,
        s: f64,
        z: f64,
        sigma: f64,
        scaled: bool,
        imu: bool,
    ) -> (f64, f64) {
        let d = self.distance(dt, s);
        let (k, ds) = if scaled { (self.s, d) } else { (1.0, 0.0) };
        let hm = [k * dt, -k * dt * dt / 2.0, ds, 0.0];
        let p = self.p;
        let ph: [f64; N] = std::array::from_fn(|i| (0..N).map(|j| p[i][j] * hm[j]).sum());
        let hph: f64 = (0..N).map(|i| hm[i] * ph[i]).sum();
        let innov = hph + sigma * sigma;
        let mut gain = ph.map(|x| x / innov);
        let r = z - k * d;
        if imu {
            for (i, row) in self.p.iter_mut().enumerate() {
                for (j, p) in row.iter_mut().enumerate() {
                    *p -= gain[i] * ph[j];
                }
            }
        } else {
            gain[1] = 0.0;
            gain[3] = 0.0;
            // Joseph form, P' = (I - K H) P (I - K H)^T + K K^T sigma^2: right for any gain.
            let a: [[f64; N]; N] = std::array::from_fn(|i| {
                std::array::from_fn(|j| f64::from(u8::from(i == j)) - gain[i] * hm[j])
            });
            let ap: [[f64; N]; N] = std::array::from_fn(|i| {
                std::array::from_fn(|j| (0..N).map(|m| a[i][m] * p[m][j]).sum())
            });
            self.p = std::array::from_fn(|i| {
                std::array::from_fn(|j| {
                    (0..N).map(|m| ap[i][m] * a[j][m]).sum::<f64>()
                        + gain[i] * gain[j] * sigma * sigma
                })
            });
        }
        self.v += gain[0] * r;
        self.b += gain[1] * r;
        self.s += gain[2] * r;
        self.beta += gain[3] * r;
        (r, hph)
    }
}

/// The filter: [`SpeedFilter::predict`] a pair's distance, then [`SpeedFilter::update`] with
/// the fused distance, which also moves it to the pair's end.
///
/// With [`SpeedTeacher::learn_noise`] it is a bank of filters that differ only in how much
/// they trust the IMU ([`NOISE_FACTORS`] times `accel_noise` and `offset_walk`), all moved by
/// every pair. Each is scored on the clean pairs by what a corruption asks of it: its state at
/// a clean pair, carried on by the IMU alone for up to 5 s, predicts the clean distances that
/// follow, and the log-likelihood `-(r^2 / S + ln S) / 2` of each prediction (error `r`,
/// variance `S` from the filter's own covariance) adds to its score. The predictions come from
/// the best one so far, the settings as given until the clean pairs make another more likely
/// by [`PRIOR_LOG_ODDS`]. How far an IMU's integration holds is the sensor's (and the
/// mounting's) property, measurable where the camera is trusted and needed where it is not: a
/// MEMS unit on a car carries the speed through seconds of corrupted frames, a coarse one does
/// not. The finer filters learn no distance scale ([`SpeedTeacher::learn_scale`]), and learn
/// the IMU's own states (the offset, the gyro's bias) from clean pairs only: with the speed
/// carried by the IMU, a domain's distance errors are noise to weigh, not a scale or an
/// offset to believe.
#[derive(Clone, Debug)]
pub struct SpeedFilter {
    tracks: Vec<Track>,
    /// Per shifted domain `k` (at `k - 1`): the source row's distance under it as a function of
    /// the clean one ([`SpeedFilter::set_map`]); the identity until set.
    maps: Vec<DistanceMap>,
    /// Shifted pairs seen since the last reset, for [`SpeedTeacher::source_every`].
    shifted_pairs: u64,
    /// Still-looking pairs in a row ([`SpeedTeacher::standstill`]): the same for every filter.
    still: u32,
}

/// The factors of `accel_noise` and `offset_walk` of the bank's filters
/// ([`SpeedTeacher::learn_noise`]), the settings as given first.
pub const NOISE_FACTORS: [f64; 6] = [1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125];

/// The prior log-odds of the settings as given against each other filter of the bank
/// (1000 to 1): a few seconds of clean pairs that the IMU integrates well outweigh them, the
/// handful of corrupted pairs a matching takes for clean do not.
pub const PRIOR_LOG_ODDS: f64 = 6.9;

/// One filter of the bank.
#[derive(Clone, Debug)]
struct Track {
    cfg: SpeedTeacher,
    state: Option<State>,
    /// Per shifted domain `k` (at `k - 1`): what its innovations told of its distances' error
    /// ([`SpeedTeacher::learn_sigma`]).
    noise: Vec<Noise>,
    /// Per shifted domain `k` (at `k - 1`): its learnt scale and the scale's variance, while
    /// it is not the active one ([`SpeedTeacher::learn_scale`]).
    learnt: Vec<(f64, f64)>,
    /// Running mean of the lateral specific force the speed does not explain, `a_y - v w_z`
    /// (a road's camber, the sensor's mounting: about 0.1-0.3 m/s^2 on the KITTI drives), over
    /// the pairs that do not turn, and how many it weighs; taken off a turn's `a_y`.
    lateral: (f64, u32),
    /// Log-likelihood of the clean distances under its open-loop predictions.
    score: f64,
    /// The open-loop prediction: the state at a clean pair moved on by the IMU alone, and its
    /// age (s).
    ghost: Option<(State, f64)>,
}

/// How far ahead (s) the bank's filters are scored on predicting the clean distances by the
/// IMU alone ([`SpeedTeacher::learn_noise`]): about as long as a corruption lasts. (10 s made
/// the finer filters win on 22 s of a KITTI drive's clean frames and then carry its IMU
/// through 66 s of blur: `docs/adaptation.md`.)
const GHOST_HORIZON: f64 = 5.0;

/// The most pairs the lateral offset's running mean weighs (30 s at 10 Hz).
const LATERAL_COUNT: u32 = 300;

/// Running means over one domain's innovations `r`: its distances' squared error (`r^2` less
/// the prediction's own variance) and the lag-one covariance `r_t r_(t-1)`.
#[derive(Clone, Copy, Debug)]
struct Noise {
    var: f64,
    cov: f64,
    last: f64,
    n: u32,
}

impl Noise {
    /// The squared error the filter assumes: errors that persist from pair to pair (a blurred
    /// scene misjudged for seconds) average out less than independent ones, by
    /// `(1 + rho) / (1 - rho)` for a lag-one correlation `rho`.
    fn effective_var(&self) -> f64 {
        let rho = (self.cov / self.var).clamp(0.0, MAX_RHO);
        self.var * (1.0 + rho) / (1.0 - rho)
    }
}

/// Innovations the prior `shifted_sigma` counts for, and the most the running mean weighs
/// (so that it follows a domain's error as it changes, over about 100 pairs).
const PRIOR_COUNT: u32 = 10;
const MAX_COUNT: u32 = 100;
/// The most correlation [`Noise`] grants (at most 19 times the variance).
const MAX_RHO: f64 = 0.9;

/// Gravity (m/s^2), for the forward specific force of a road's grade.
const G: f64 = 9.81;

/// What one pair's IMU window (11 samples spread evenly over `dt`) tells, by the trapezoid
/// rule: the forward specific force integrated once (`dv`) and twice (`s`), and the pitch
/// change nose-up (`pitch`, rad: `-int wy`, y pointing left).
struct Integrals {
    dv: f64,
    s: f64,
    pitch: f64,
    /// Means of the lateral specific force (m/s^2) and of the yaw rate (rad/s).
    ay: f64,
    wz: f64,
}

fn integrals(window: &ImuWindow, dt: f64) -> Integrals {
    let h = dt / (window.len() - 1) as f64;
    let mut i = Integrals {
        dv: 0.0,
        s: 0.0,
        pitch: 0.0,
        ay: 0.0,
        wz: 0.0,
    };
    let trapezoid = |w: &[[f32; 6]], c: usize| 0.5 * (w[0][c] as f64 + w[1][c] as f64) * h;
    for w in window.windows(2) {
        let next = i.dv + trapezoid(w, 0);
        i.s += 0.5 * (i.dv + next) * h;
        i.dv = next;
        i.pitch -= trapezoid(w, 4);
        i.ay += trapezoid(w, 1) / dt;
        i.wz += trapezoid(w, 5) / dt;
    }
    i
}

impl SpeedFilter {
    /// A filter that knows no speed yet: a bank of [`NOISE_FACTORS`] with
    /// [`SpeedTeacher::learn_noise`], else one filter with `cfg` as it is.
    pub fn new(cfg: SpeedTeacher) -> Self {
        let factors: &[f64] = if cfg.learn_noise {
            &NOISE_FACTORS
        } else {
            &NOISE_FACTORS[..1]
        };
        let tracks = factors
            .iter()
            .map(|&f| {
                Track::new(SpeedTeacher {
                    accel_noise: cfg.accel_noise * f,
                    offset_walk: cfg.offset_walk * f,
                    // An IMU that carries the speed through a corruption needs no scale.
                    learn_scale: cfg.learn_scale.filter(|_| f == 1.0),
                    hold_imu_states: f < 1.0,
                    gyro_bias: cfg.gyro_bias.filter(|_| f < 1.0),
                    ..cfg
                })
            })
            .collect();
        SpeedFilter {
            tracks,
            maps: Vec::new(),
            shifted_pairs: 0,
            still: 0,
        }
    }

    /// The filter whose predictions count: the bank's best-scoring one, the settings as given
    /// starting [`PRIOR_LOG_ODDS`] ahead (a few clean-looking pairs inside a corruption must
    /// not move it).
    fn best(&self) -> &Track {
        let mut best = &self.tracks[0];
        let mut top = best.score + PRIOR_LOG_ODDS;
        for t in &self.tracks[1..] {
            if t.score > top {
                (best, top) = (t, t.score);
            }
        }
        best
    }

    /// The factor of `accel_noise` and `offset_walk` whose filter predicts
    /// ([`SpeedTeacher::learn_noise`]; 1 without).
    pub fn noise_factor(&self) -> f64 {
        let b = self.best();
        b.cfg.accel_noise / self.tracks[0].cfg.accel_noise
    }

    /// Forgets the speed (a new drive); what it learnt of each domain's error, of the
    /// lateral offset and of the IMU's noise stays.
    pub fn reset(&mut self) {
        self.tracks.iter_mut().for_each(Track::reset);
        self.shifted_pairs = 0;
        self.still = 0;
    }

    /// Moves the filter over a pair matched to domain `k` whose fused pose is `fused`,
    /// corrected as [`SpeedTeacher::source_every`] says: by `fused` on a source pair (or with
    /// `source_every = 0`), by the pose `source` computes (the source row's, a second forward)
    /// on every `source_every`-th shifted pair, by nothing on the other shifted pairs.
    pub fn update_pair<E>(
        &mut self,
        window: &ImuWindow,
        dt: f64,
        k: usize,
        fused: &[f32; 6],
        source: impl FnOnce() -> Result<[f32; 6], E>,
    ) -> Result<(), E> {
        let every = self.tracks[0].cfg.source_every;
        if k == 0 || every == 0 {
            self.update_with_pose(window, dt, fused, k);
            return Ok(());
        }
        self.shifted_pairs += 1;
        if self.shifted_pairs.is_multiple_of(u64::from(every)) {
            let pose = source()?;
            self.update_with_pose(window, dt, &pose, k);
        } else {
            self.update(window, dt, f64::NAN, k);
        }
        Ok(())
    }

    /// The distance error (m) assumed for domain `k`'s distances: `clean_sigma` for the
    /// source (0), else `shifted_sigma` or what [`SpeedTeacher::learn_sigma`] learnt.
    pub fn sigma(&self, k: usize) -> f64 {
        self.best().sigma(k)
    }

    /// Says that under shifted domain `k` a true distance `d` comes out of the
    /// source row as `map.slope d + map.offset` (the odometry fits it on calibration pairs:
    /// [`crate::experimental::DistanceMaps`]); the filter then takes domain `k`'s distances
    /// through the inverse. Kept in f32; ignored for `k = 0` or a map that is not
    /// [`DistanceMap::is_valid`].
    pub fn set_map(&mut self, k: usize, map: DistanceMap) {
        if k == 0 || !map.is_valid() {
            return;
        }
        if self.maps.len() < k {
            self.maps.resize(k, DistanceMap::IDENTITY);
        }
        // In f32, as a dictionary file keeps it: a saved filter comes back to the bit.
        let f = |v: f64| f64::from(v as f32);
        self.maps[k - 1] = DistanceMap {
            slope: f(map.slope),
            offset: f(map.offset),
        };
    }

    /// Replaces every shifted domain's map: `maps[k - 1]` is domain `k`'s (as a dictionary
    /// file holds them).
    pub(crate) fn set_maps(&mut self, maps: &[DistanceMap]) {
        self.maps = maps.to_vec();
    }

    /// Domain `k`'s distance map ([`SpeedFilter::set_map`]; the identity for the source and
    /// for a domain never fitted).
    pub fn map(&self, k: usize) -> DistanceMap {
        k.checked_sub(1)
            .and_then(|i| self.maps.get(i))
            .copied()
            .unwrap_or(DistanceMap::IDENTITY)
    }

    /// The speed (m/s) at the end of the last updated pair, once one distance was seen.
    pub fn speed(&self) -> Option<f64> {
        self.best().state.map(|s| s.v)
    }

    /// The distance (m) the filter expects over a pair of `dt` seconds with IMU `window`,
    /// `None` before the first [`SpeedFilter::update`]. Never negative: a car that has
    /// stopped, whose speed the filter puts a little below zero, has moved 0 m.
    pub fn predict(&self, window: &ImuWindow, dt: f64) -> Option<f64> {
        self.best().predict(window, dt)
    }

    /// [`SpeedFilter::update`] with the pair's fused pose `[rx, ry, rz, tx, ty, tz]`: the
    /// length of its translation is the distance.
    pub fn update_with_pose(&mut self, window: &ImuWindow, dt: f64, pose: &[f32; 6], k: usize) {
        let d = pose[3..].iter().map(|v| v * v).sum::<f32>().sqrt();
        self.update(window, dt, f64::from(d), k);
    }

    /// Takes the fused pose's distance `z` (m) over the pair, matched to domain `k` (0: the
    /// source), and moves the filter to the pair's end. A non-finite `z` only moves it; the
    /// first finite one starts it. Domain `k`'s distances count through the inverse of its
    /// [`SpeedFilter::map`].
    pub fn update(&mut self, window: &ImuWindow, dt: f64, z: f64, k: usize) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let (z, ints) = (self.map(k).invert(z), integrals(window, dt));
        // Every filter has the same check; the window's spread is measured once for the bank.
        let check = self.tracks[0].cfg.standstill;
        let still = check.filter(|c| c.looks_still(Standstill::spread(window)));
        self.still = if still.is_some() { self.still + 1 } else { 0 };
        let standing = still.filter(|c| self.still >= c.pairs);
        self.tracks
            .iter_mut()
            .for_each(|t| t.update(&ints, dt, z, k, standing));
    }
}

impl Track {
    fn new(cfg: SpeedTeacher) -> Self {
        Track {
            cfg,
            state: None,
            noise: Vec::new(),
            learnt: Vec::new(),
            lateral: (0.0, 0),
            score: 0.0,
            ghost: None,
        }
    }

    fn reset(&mut self) {
        self.ghost = None;
        if let Some(mut st) = self.state.take() {
            // Park the active domain's learnt scale with the others.
            self.activate(&mut st, 0);
        }
    }

    fn sigma(&self, k: usize) -> f64 {
        match k {
            0 => self.cfg.clean_sigma,
            _ => self
                .noise
                .get(k - 1)
                .map_or(self.cfg.shifted_sigma, |n| n.effective_var().sqrt()),
        }
    }

    fn predict(&self, window: &ImuWindow, dt: f64) -> Option<f64> {
        let st = self.state?;
        let d = st.distance(dt, integrals(window, dt).s);
        d.is_finite().then_some(d.max(0.0))
    }

    /// [`SpeedFilter::update`] for this filter: `ints` of the pair's IMU window, `z` the true
    /// distance the fused one stands for (through domain `k`'s map), `dt` positive;
    /// `standing` the standstill check when the IMU has looked still long enough.
    fn update(
        &mut self,
        ints: &Integrals,
        dt: f64,
        z: f64,
        k: usize,
        standing: Option<Standstill>,
    ) {
        self.score_ghost(dt, ints, z, k);
        let &Integrals {
            dv,
            s,
            pitch,
            ay,
            wz,
        } = ints;
        let sigma = self.sigma(k);
        let scaled = k > 0 && self.cfg.learn_scale.is_some();
        let (mut st, measure) = match self.state {
            Some(st) => (st, z.is_finite()),
            // The first distance gives the speed, with its own error; the offset starts at 0
            // give or take 0.2 m/s^2.
            None if z.is_finite() => {
                let mut st = State {
                    v: 0.0,
                    b: 0.0,
                    s: 1.0,
                    active: 0,
                    beta: 0.0,
                    p: [[0.0; N]; N],
                };
                st.p[1][1] = 0.04;
                st.p[3][3] = self.cfg.gyro_bias.map_or(0.0, |(sd, _)| sd * sd);
                if scaled {
                    self.activate(&mut st, k);
                }
                st.v = (z / st.s - s) / dt;
                st.p[0][0] = (sigma / (st.s * dt)).powi(2);
                (st, false)
            }
            None => return,
        };
        if scaled {
            self.activate(&mut st, k);
        }
        if let Some(z) = standing.filter(|z| st.v.abs() < z.max_speed) {
            // Standing: no distance, whatever the camera says; the IMU's states are learnt.
            st.correct(dt, s, 0.0, z.sigma * dt, false, true);
        }
        if measure {
            let (r, prior_var) =
                st.correct(dt, s, z, sigma, scaled, k == 0 || !self.cfg.hold_imu_states);
            // A scale the distances alone cannot hold sane (a stop, a bad pair) stays in reach.
            st.s = st.s.clamp(MIN_SCALE, 1.0 / MIN_SCALE);
            if k > 0 && self.cfg.learn_sigma {
                self.learn(k, r, r * r - prior_var);
            }
        }
        if let Some(sa) = self.cfg.turn_sigma {
            let (offset, n) = &mut self.lateral;
            let ay = ay - *offset;
            if wz.abs() > TURN_MIN_RATE {
                // In a turn the mean speed is a_y / w_z, give or take sa / |w_z|: a distance
                // of dt times that, of the true distance.
                if ay / wz > 0.0 {
                    st.correct(dt, s, dt * ay / wz, dt * sa / wz.abs(), false, true);
                }
            } else if (ay - st.v * wz).is_finite() {
                *n = (*n + 1).min(LATERAL_COUNT);
                *offset += (ay - st.v * wz) / f64::from(*n);
            }
        }
        self.propagate(&mut st, dt, dv, pitch);
        let finite = st.v.is_finite()
            && st.b.is_finite()
            && st.s.is_finite()
            && st.p.iter().flatten().all(|x| x.is_finite());
        self.state = finite.then_some(st);
        // The next open-loop prediction starts here once the last is a horizon old, or
        // after a pair that was not clean.
        self.ghost = match self.ghost.take() {
            Some((g, age)) if k == 0 && age < GHOST_HORIZON => Some((g, age)),
            _ if k == 0 => self.state.map(|st| (st, 0.0)),
            _ => None,
        };
    }

    /// Moves `st` over a pair of `dt` seconds whose forward force integrates to `dv` and
    /// whose pitch, as the gyro integrates it, changes by `pitch`: v' = v + dv - b dt,
    /// b' = b + g (pitch + beta dt) (a grade's gravity follows the pitch; the gyro reads it
    /// `beta` too low per second), s' = s, beta' = beta; F is the identity but for
    /// F[v][b] = -dt and F[b][beta] = g dt.
    fn propagate(&self, st: &mut State, dt: f64, dv: f64, pitch: f64) {
        let mut f = [[0.0; N]; N];
        (0..N).for_each(|i| f[i][i] = 1.0);
        f[0][1] = -dt;
        f[1][3] = G * dt;
        let p = st.p;
        let fp: [[f64; N]; N] = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..N).map(|m| f[i][m] * p[m][j]).sum())
        });
        st.p = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..N).map(|m| fp[i][m] * f[j][m]).sum())
        });
        st.p[0][0] += self.cfg.accel_noise.powi(2) * dt;
        st.p[1][1] += self.cfg.offset_walk.powi(2) * dt;
        if let (Some((_, walk)), true) = (self.cfg.learn_scale, st.active > 0) {
            st.p[2][2] += walk * walk * dt;
        }
        if let Some((_, walk)) = self.cfg.gyro_bias {
            st.p[3][3] += walk * walk * dt;
        }
        st.v += dv - st.b * dt;
        st.b += G * (pitch + st.beta * dt);
    }

    /// Scores a clean distance `z` against the open-loop prediction, then moves that on.
    fn score_ghost(&mut self, dt: f64, i: &Integrals, z: f64, k: usize) {
        let Some((mut g, age)) = self.ghost else {
            return;
        };
        if k == 0 && z.is_finite() && age > 0.0 {
            let hm = [dt, -dt * dt / 2.0];
            let hph: f64 = (0..2)
                .map(|a| (0..2).map(|b| hm[a] * g.p[a][b] * hm[b]).sum::<f64>())
                .sum();
            let var = hph + self.cfg.clean_sigma.powi(2);
            let r = z - g.distance(dt, i.s);
            if r.is_finite() && var > 0.0 {
                self.score -= 0.5 * (r * r / var + var.ln());
            }
        }
        self.propagate(&mut g, dt, i.dv, i.pitch);
        self.ghost = Some((g, age + dt));
    }

    /// A scale not yet learnt and its variance: 1 give or take the prior's `prior_sd`.
    fn prior_scale(&self) -> (f64, f64) {
        (1.0, self.cfg.learn_scale.map_or(0.0, |(sd, _)| sd * sd))
    }

    /// Domain `k`'s learnt scale and its variance, [`SpeedFilter::prior_scale`] until learnt.
    fn scale_of(&self, k: usize) -> (f64, f64) {
        self.learnt
            .get(k - 1)
            .copied()
            .unwrap_or_else(|| self.prior_scale())
    }

    /// Puts domain `k`'s scale into the state's third slot, the active domain's kept for
    /// later; their correlations with the speed and offset are let go.
    fn activate(&mut self, st: &mut State, k: usize) {
        if st.active == k {
            return;
        }
        if st.active > 0 {
            if self.learnt.len() < st.active {
                self.learnt.resize(st.active, self.prior_scale());
            }
            self.learnt[st.active - 1] = (st.s, st.p[2][2]);
        }
        let (sc, var) = if k > 0 { self.scale_of(k) } else { (1.0, 0.0) };
        (st.s, st.active) = (sc, k);
        for i in [0, 1, 3] {
            st.p[i][2] = 0.0;
            st.p[2][i] = 0.0;
        }
        st.p[2][2] = var;
    }

    /// Moves domain `k`'s running means by one innovation `r` whose estimate of the squared
    /// error is `sample`; they start from the prior `shifted_sigma`.
    fn learn(&mut self, k: usize, r: f64, sample: f64) {
        if self.noise.len() < k {
            self.noise.resize(k, Noise::prior(self.cfg.shifted_sigma));
        }
        self.noise[k - 1].push(r, sample, self.cfg.clean_sigma.powi(2));
    }
}

impl Noise {
    /// Running means that start from an error of `sigma`, weighed as [`PRIOR_COUNT`] samples.
    fn prior(sigma: f64) -> Self {
        Noise {
            var: sigma * sigma,
            cov: 0.0,
            last: f64::NAN,
            n: PRIOR_COUNT,
        }
    }

    /// Moves the running means by one innovation `r` whose estimate of the squared error is
    /// `sample`, the variance kept at `floor` or above.
    fn push(&mut self, r: f64, sample: f64, floor: f64) {
        if !(sample.is_finite() && r.is_finite()) {
            return;
        }
        self.n = (self.n + 1).min(MAX_COUNT);
        let n = f64::from(self.n);
        self.var = (self.var + (sample - self.var) / n).max(floor);
        if self.last.is_finite() {
            self.cov += (r * self.last - self.cov) / n;
        }
        self.last = r;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(a: impl Fn(usize) -> f32) -> ImuWindow {
        std::array::from_fn(|j| [a(j), 0.0, 9.81, 0.0, 0.0, 0.0])
    }

    /// [`window`] with a moving car's vibration on every axis: about 0.12 m/s^2 and
    /// 0.006 rad/s of 3D spread about the mean (KITTI's on the move: 0.1-0.2 and 0.008).
    fn shaking(pair: usize, a: f32) -> ImuWindow {
        std::array::from_fn(|j| {
            let ph = (pair * 11 + j) as f32;
            let v = |k: f32| (ph * k).sin();
            [
                a + 0.07 * v(1.3),
                0.07 * v(2.1),
                9.81 + 0.07 * v(0.7),
                0.0035 * v(1.7),
                0.0035 * v(2.9),
                0.0035 * v(0.5),
            ]
        })
    }

    #[test]
    fn a_still_imu_stops_the_speed_where_the_camera_does_not() {
        // 5 m/s with clean distances, braking at 1 m/s^2 to a stop under a corruption whose
        // distances read 0.12 m a pair long, 10 s standing (the corruption still reading
        // 0.12 m), then away at 1 m/s^2 under it. The accelerometer over-reads the braking
        // by 0.1 m/s^2, so alone it ends the stop at a crawl.
        let dt = 0.1;
        let run = |standstill: Option<Standstill>| {
            let mut f = SpeedFilter::new(SpeedTeacher {
                standstill,
                ..SpeedTeacher::default()
            });
            let mut v = 5.0f64;
            let mut errs = (Vec::new(), Vec::new());
            // (pairs, the accelerometer's forward reading, the true acceleration, domain,
            // the distances' error, shaking)
            let phases = [
                (100, 0.0, 0.0, 0, 0.0, true),
                (50, -1.1, -1.0, 1, 0.12, true),
                (100, 0.0, 0.0, 1, 0.12, false),
                (50, 1.0, 1.0, 1, 0.12, true),
            ];
            let mut pair = 0;
            for (n, read, a, k, bias, moving) in phases {
                for _ in 0..n {
                    let w = match moving {
                        true => shaking(pair, read),
                        false => window(|_| read),
                    };
                    let d = (v + 0.5 * a * dt).max(0.0) * dt;
                    if k > 0 {
                        let p = f.predict(&w, dt).unwrap();
                        let e = if moving { &mut errs.1 } else { &mut errs.0 };
                        e.push((p - d).abs());
                    }
                    f.update(&w, dt, d + bias, k);
                    v = (v + a * dt).max(0.0);
                    pair += 1;
                }
            }
            let mean = |e: &[f64]| e.iter().sum::<f64>() / e.len() as f64;
            (mean(&errs.0), mean(&errs.1))
        };
        let (still, moving) = run(Some(Standstill::default()));
        let (still_without, moving_without) = run(None);
        // Standing, the distance it teaches is within 5 mm of none; without the check the
        // corruption's 0.12 m pulls it (and the speed it drives off with).
        assert!(still < 0.005, "{still} (without {still_without})");
        assert!(still_without > 4.0 * still, "{still_without} vs {still}");
        assert!(moving < moving_without, "{moving} vs {moving_without}");
    }

    #[test]
    fn spread_is_the_rms_about_the_mean() {
        // x alternates +0.1, -0.1 over 11 samples (mean 0.1 / 11), gravity and a turn are
        // constant: the spread is sqrt(0.01 - (0.1 / 11)^2) = 0.1 sqrt(120 / 121), and 0 for
        // the gyroscope.
        let w: ImuWindow = std::array::from_fn(|j| {
            let x = if j % 2 == 0 { 0.1 } else { -0.1 };
            [x, 0.0, 9.81, 0.0, 0.0, 0.5]
        });
        let (a, g) = Standstill::spread(&w);
        assert!((a - 0.1 * (120.0f64 / 121.0).sqrt()).abs() < 1e-7, "{a}");
        assert!(g.abs() < 1e-9, "{g}");
        let check = Standstill::default();
        assert!(!check.looks_still((a, g)) && check.looks_still((0.01, 0.001)));
        let bad = Standstill {
            sigma: f64::NAN,
            ..Standstill::default()
        };
        assert!(!SpeedTeacher {
            standstill: Some(bad),
            ..SpeedTeacher::default()
        }
        .is_valid());
    }

    #[test]
    fn a_still_looking_window_at_speed_does_not_stop_it() {
        // A recording's gap bridged by flat samples at 10 m/s (KITTI's bridge theirs with
        // straight lines, which look as still): the filter believes it moves too fast to
        // have stopped.
        let dt = 0.1;
        let mut f = SpeedFilter::new(SpeedTeacher::default());
        for pair in 0..100 {
            f.update(&shaking(pair, 0.0), dt, 1.0, 0);
        }
        for _ in 0..20 {
            f.update(&window(|_| 0.0), dt, f64::NAN, 1);
        }
        let v = f.speed().unwrap();
        assert!((v - 10.0).abs() < 0.1, "{v}");
    }

    #[test]
    fn integrals_of_a_linear_force_are_exact() {
        // a(t) = 1 + 2 t over 0.1 s: int a = 0.1 + 0.01 = 0.11, int int a = 0.005 + 0.000333..
        let dt = 0.1;
        let Integrals { dv, s, pitch, .. } =
            integrals(&window(|j| 1.0 + 2.0 * (j as f32 * 0.01)), dt);
        assert_eq!(pitch, 0.0);
        assert!((dv - 0.11).abs() < 1e-7, "{dv}");
        // The trapezoid rule on the quadratic int a is off by dt h^2 / 12 times its second
        // derivative (2), h = 0.01.
        let trapezoid_error = dt * 1e-4 / 12.0 * 2.0;
        assert!(
            (s - (0.005 + 1.0 / 3000.0) - trapezoid_error).abs() < 1e-8,
            "{s}"
        );
    }

    #[test]
    fn follows_an_acceleration_it_is_not_told_of() {
        // A car at 10 m/s accelerating at 1 m/s^2: 10 s of clean (trusted) distances, then
        // only shifted (untrusted) ones, all of them wrong by +30 %.
        let dt = 0.1;
        let w = window(|_| 1.0);
        // Settings that trust the accelerometer more than the defaults do.
        let mut f = SpeedFilter::new(SpeedTeacher {
            accel_noise: 0.1,
            offset_walk: 0.003,
            clean_sigma: 0.05,
            shifted_sigma: 1.0,
            ..SpeedTeacher::default()
        });
        assert_eq!(f.predict(&w, dt), None);
        let mut v = 10.0;
        let dist = |v: f64| v * dt + 0.5 * dt * dt;
        for _ in 0..100 {
            f.update(&w, dt, dist(v), 0);
            v += dt;
        }
        for _ in 0..100 {
            let d = f.predict(&w, dt).unwrap();
            // The +30 % pulls it by less than 5 % in 100 pairs (10 s).
            assert!(
                (d / dist(v) - 1.0).abs() < 0.05,
                "predicted {d}, true {}",
                dist(v)
            );
            f.update(&w, dt, 1.3 * dist(v), 1);
            v += dt;
        }
        // Trusted distances pull it: after clean ones that say +30 % it believes them.
        for _ in 0..50 {
            f.update(&w, dt, 1.3 * dist(v), 0);
            v += dt;
        }
        let d = f.predict(&w, dt).unwrap();
        assert!((d / dist(v) - 1.3).abs() < 0.03, "{}", d / dist(v));
    }

    /// A drive at 8 m/s that speeds up and slows down (forward acceleration `1.5 sin(0.3 t)`):
    /// per pair, its IMU window (the forward force plus `accel_error(pair)`, constant over
    /// the pair) and its true distance.
    fn wavy_drive(pairs: usize, accel_error: impl Fn(usize) -> f32) -> Vec<(ImuWindow, f64)> {
        let dt = 0.1;
        let a = |t: f64| 1.5 * (0.3 * t).sin();
        let mut v = 8.0;
        (0..pairs)
            .map(|i| {
                let t0 = i as f64 * dt;
                let w = window(|j| a(t0 + j as f64 * dt / 10.0) as f32 + accel_error(i));
                // The true distance by fine steps (the window's trapezoid is the filter's).
                let (mut d, h) = (0.0, dt / 100.0);
                for n in 0..100 {
                    let t = t0 + (n as f64 + 0.5) * h;
                    d += (v + a(t) * h / 2.0) * h;
                    v += a(t) * h;
                }
                (w, d)
            })
            .collect()
    }

    #[test]
    fn a_fine_imu_carries_the_speed_through_a_corruption() {
        // 30 s of clean distances (3 cm noise) with an exact accelerometer, then 20 s of a
        // domain whose distances are 0.15 m long (an offset no scale describes). The bank
        // learns from the clean pairs that the IMU integrates well and keeps the true speed;
        // the given settings alone follow the corrupted distances.
        let drive = wavy_drive(500, |_| 0.0);
        let mut noise = tensor::dropout::SplitMix64(7);
        let dt = 0.1;
        let run = |learn_noise: bool, noise: &mut tensor::dropout::SplitMix64| {
            let mut f = SpeedFilter::new(SpeedTeacher {
                learn_noise,
                ..SpeedTeacher::default()
            });
            let mut err = 0.0;
            for (i, (w, d)) in drive.iter().enumerate() {
                let k = usize::from(i >= 300);
                if k == 1 {
                    err += (f.predict(w, dt).unwrap() / d - 1.0).abs() / 200.0;
                }
                let z = d + 0.03 * f64::from(noise.normal()) + if k == 1 { 0.15 } else { 0.0 };
                f.update(w, dt, z, k);
            }
            (err, f.noise_factor())
        };
        let (given, factor_given) = run(false, &mut noise.clone());
        let (bank, factor) = run(true, &mut noise);
        assert_eq!(factor_given, 1.0);
        assert!(factor <= 0.125, "factor {factor}");
        assert!(bank < 0.03, "bank's mean error {bank}");
        assert!(given > 1.5 * bank, "given {given}, bank {bank}");
    }

    #[test]
    fn a_fine_imu_holds_its_offset_under_a_corruption() {
        // 30 s of clean distances, 10 s of a domain whose distances grow longer by 1 cm a pair
        // each second (a misjudged scene, which looks like a falling offset), then 10 s
        // without distances. The bank's finer filters learn the offset from the clean pairs
        // only, so what the corrupted distances pulled does not grow afterwards; learnt from
        // them, the offset's error is integrated into the speed.
        let drive = wavy_drive(500, |_| 0.0);
        let dt = 0.1;
        let run = |hold: bool| {
            let mut noise = tensor::dropout::SplitMix64(11);
            let mut f = SpeedFilter::new(SpeedTeacher::default());
            f.tracks[1..]
                .iter_mut()
                .for_each(|t| t.cfg.hold_imu_states = hold);
            let mut err = 0.0;
            for (i, (w, d)) in drive.iter().enumerate() {
                let z = match i {
                    ..300 => d + 0.03 * f64::from(noise.normal()),
                    300..400 => d + 0.03 * f64::from(noise.normal()) + 0.001 * (i - 300) as f64,
                    _ => {
                        err += (f.predict(w, dt).unwrap() / d - 1.0).abs() / 100.0;
                        f64::NAN
                    }
                };
                f.update(w, dt, z, usize::from(i >= 300));
            }
            (err, f.noise_factor())
        };
        let ((held, factor), (learnt, _)) = (run(true), run(false));
        assert!(factor <= 0.125, "factor {factor}");
        // What the corrupted distances pulled the speed by stays (6 % here); learnt from
        // them, the offset adds more than half as much again (10 %).
        assert!(
            held < 0.75 * learnt,
            "mean error {held} held, {learnt} learnt"
        );
    }

    #[test]
    fn learns_the_pitch_gyros_bias_on_clean_pairs() {
        // A flat road and an exact accelerometer, but the pitch gyro reads 5e-4 rad/s off:
        // integrated into the grade, 0.1 m/s^2 of offset after 20 s. 30 s of clean distances
        // teach the bias; 20 s without distances follow.
        let bias = 5e-4;
        let drive: Vec<(ImuWindow, f64)> = wavy_drive(500, |_| 0.0)
            .into_iter()
            .map(|(mut w, d)| {
                w.iter_mut().for_each(|s| s[4] = bias as f32);
                (w, d)
            })
            .collect();
        let dt = 0.1;
        let run = |gyro_bias: Option<(f64, f64)>| {
            let mut noise = tensor::dropout::SplitMix64(13);
            let mut f = SpeedFilter::new(SpeedTeacher {
                gyro_bias,
                ..SpeedTeacher::default()
            });
            let mut err = 0.0;
            for (i, (w, d)) in drive.iter().enumerate() {
                if i < 300 {
                    f.update(w, dt, d + 0.03 * f64::from(noise.normal()), 0);
                } else {
                    err += (f.predict(w, dt).unwrap() / d - 1.0).abs() / 200.0;
                    f.update(w, dt, f64::NAN, 1);
                }
            }
            (err, f.best().state.unwrap().beta, f.noise_factor())
        };
        let (with, beta, factor) = run(Some((3e-4, 3e-6)));
        let (without, _, _) = run(None);
        assert!(factor < 1.0, "factor {factor}");
        assert!((beta - bias).abs() < 0.3 * bias, "learnt bias {beta}");
        assert!(
            with < 0.5 * without,
            "error {with} with the state, {without} without"
        );
    }

    #[test]
    fn a_coarse_imu_keeps_the_given_noise() {
        // The accelerometer is off by 1.3 m/s^2 (sd) on each pair: its speed wanders by
        // 0.4 m/s per sqrt(s), as much as the default `accel_noise` allows. The clean
        // distances say so, and the bank keeps the given settings.
        let mut e = tensor::dropout::SplitMix64(3);
        let errors: Vec<f32> = (0..300).map(|_| 1.3 * e.normal()).collect();
        let drive = wavy_drive(300, |i| errors[i]);
        let mut noise = tensor::dropout::SplitMix64(5);
        let mut f = SpeedFilter::new(SpeedTeacher::default());
        for (w, d) in &drive {
            f.update(w, 0.1, d + 0.03 * f64::from(noise.normal()), 0);
        }
        assert!(f.noise_factor() >= 0.5, "factor {}", f.noise_factor());
    }

    #[test]
    fn without_clean_pairs_the_bank_predicts_as_the_given_settings() {
        let drive = wavy_drive(200, |_| 0.0);
        let mut a = SpeedFilter::new(SpeedTeacher::default());
        let mut b = SpeedFilter::new(SpeedTeacher {
            learn_noise: false,
            ..SpeedTeacher::default()
        });
        for (i, (w, d)) in drive.iter().enumerate() {
            assert_eq!(a.predict(w, 0.1), b.predict(w, 0.1), "pair {i}");
            let k = 1 + i / 100;
            a.update(w, 0.1, 1.2 * d, k);
            b.update(w, 0.1, 1.2 * d, k);
        }
        assert_eq!(a.noise_factor(), 1.0);
        assert_eq!(a.sigma(2), b.sigma(2));
    }

    #[test]
    fn learns_a_constant_offset_from_clean_distances() {
        // The road climbs: the accelerometer reads 0.3 m/s^2 forward while the speed holds at
        // 8 m/s. Clean distances teach the offset; after them the prediction holds the speed.
        let dt = 0.1;
        let w = window(|_| 0.3);
        let mut f = SpeedFilter::new(SpeedTeacher::default());
        for _ in 0..300 {
            f.update(&w, dt, 0.8, 0);
        }
        for _ in 0..200 {
            f.update(&w, dt, f64::NAN, 1);
        }
        let d = f.predict(&w, dt).unwrap();
        assert!((d - 0.8).abs() < 0.02, "{d}");
    }

    #[test]
    fn a_domains_map_is_taken_off_its_distances() {
        // 8 m/s throughout; 30 s of clean distances, then a minute of a domain whose distances
        // are 0.6 d + 0.2 (0.68 m for the true 0.8). Unmapped the filter comes to believe them;
        // told the domain's map, it keeps the true speed.
        let (dt, w) = (0.1, window(|_| 0.0));
        let map = DistanceMap {
            slope: 0.6,
            offset: 0.2,
        };
        let run = |map: Option<DistanceMap>| {
            // The map alone: no scale learnt on top of it.
            let mut f = SpeedFilter::new(SpeedTeacher {
                learn_scale: None,
                ..SpeedTeacher::default()
            });
            if let Some(m) = map {
                f.set_map(1, m);
            }
            for _ in 0..300 {
                f.update(&w, dt, 0.8, 0);
            }
            for _ in 0..600 {
                f.update(&w, dt, 0.6 * 0.8 + 0.2, 1);
            }
            f.predict(&w, dt).unwrap()
        };
        let raw = run(None);
        assert!((raw - 0.68).abs() < 0.02, "{raw}");
        let mapped = run(Some(map));
        assert!((mapped - 0.8).abs() < 1e-6, "{mapped}");
        // Kept in f32; the source's and invalid maps are ignored.
        let mut f = SpeedFilter::new(SpeedTeacher::default());
        f.set_map(2, map);
        assert_eq!(f.map(2).slope, f64::from(0.6f32));
        assert_eq!(f.map(1), DistanceMap::IDENTITY);
        for (k, slope, offset) in [
            (0, 0.5, 0.0),
            (1, f64::NAN, 0.0),
            (1, 0.1, 0.0),
            (1, 1.0, f64::INFINITY),
        ] {
            f.set_map(k, DistanceMap { slope, offset });
        }
        assert_eq!([f.map(0), f.map(1)], [DistanceMap::IDENTITY; 2]);
        // A distance below the offset stands for no motion; no distance stays none.
        assert_eq!(map.invert(0.1), 0.0);
        assert!(map.invert(f64::NAN).is_nan());
    }

    #[test]
    fn a_domains_scale_is_learnt_where_the_speed_is_known() {
        // 8 m/s; 30 s clean, then a minute of a domain whose distances are 0.8 of the truth.
        // With the scale learnt online the filter comes back toward the true speed (a loose
        // prior all the way, the default's tight one more than half of it); coming back to
        // the domain after a reset it starts from what it learnt. Off, the distorted
        // distances are believed.
        let (dt, w) = (0.1, window(|_| 0.0));
        let run = |learn_scale: Option<(f64, f64)>| {
            // One filter: the bank's finer ones learn no scale.
            let mut f = SpeedFilter::new(SpeedTeacher {
                learn_scale,
                learn_noise: false,
                ..SpeedTeacher::default()
            });
            for _ in 0..300 {
                f.update(&w, dt, 0.8, 0);
            }
            for _ in 0..600 {
                f.update(&w, dt, 0.64, 1);
            }
            (f.predict(&w, dt).unwrap(), f)
        };
        let (loose, mut f) = run(Some((0.3, 0.01)));
        assert!((loose - 0.8).abs() < 0.03, "{loose}");
        f.reset();
        let (s, var) = f.tracks[0].scale_of(1);
        assert!((s - 0.8).abs() < 0.04 && var < 0.3 * 0.3, "{s} {var}");
        let (tight, _) = run(SpeedTeacher::default().learn_scale);
        assert!((tight - 0.8).abs() < 0.08, "{tight}");
        let (off, _) = run(None);
        assert!((off - 0.64).abs() < 0.02, "{off}");
    }

    #[test]
    fn a_grade_the_gyro_saw_is_not_taken_for_acceleration() {
        // 8 m/s on level ground, taught by clean distances; then the road pitches up by 0.05
        // rad over 1 s (wy = -0.05 rad/s: y points left) and the forward specific force rises
        // to g sin(0.05) while the speed holds. No distances after the level part.
        let dt = 0.1;
        let level = window(|_| 0.0);
        let mut f = SpeedFilter::new(SpeedTeacher::default());
        for _ in 0..100 {
            f.update(&level, dt, 0.8, 0);
        }
        let grade = (G * 0.05f64.sin()) as f32;
        for k in 0..10 {
            // The force rises with the pitch, sample by sample.
            let pitching: ImuWindow = std::array::from_fn(|j| {
                let frac = (k as f32 + j as f32 / 10.0) / 10.0;
                [grade * frac, 0.0, 9.81, 0.0, -0.05, 0.0]
            });
            f.update(&pitching, dt, f64::NAN, 1);
        }
        let uphill = window(|_| grade);
        for _ in 0..100 {
            f.update(&uphill, dt, f64::NAN, 1);
        }
        let d = f.predict(&uphill, dt).unwrap();
        // Without the pitch, 11 s at 0.49 m/s^2 would read 1.3 m here.
        assert!((d - 0.8).abs() < 0.02, "{d}");
    }

    #[test]
    fn learns_each_domains_distance_error_from_the_innovations() {
        // 8 m/s held; domain 1's distances are off by an independent uniform error of std
        // 0.03 m, domain 2's by one of std 0.3 m, domain 3's by one of std 0.1 m that persists
        // (lag-one correlation 0.9), in alternating stretches of 50 pairs. The independent
        // ones' learnt sigma comes near their error, the persistent one's well above it; a
        // domain never seen keeps the prior.
        let dt = 0.1;
        let w = window(|_| 0.0);
        let cfg = SpeedTeacher {
            clean_sigma: 0.01,
            learn_sigma: true,
            ..SpeedTeacher::default()
        };
        let mut f = SpeedFilter::new(cfg);
        // A uniform on [-1, 1] from a fixed LCG (std 1 / sqrt 3).
        let mut seed = 12345u64;
        let mut uniform = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        let sqrt3 = 3f64.sqrt();
        for _ in 0..100 {
            f.update(&w, dt, 0.8, 0);
        }
        let mut persistent = 0.0;
        for _ in 0..6 {
            for (k, std) in [(1, 0.03), (2, 0.3)] {
                for _ in 0..50 {
                    f.update(&w, dt, 0.8 + std * sqrt3 * uniform(), k);
                }
            }
            for _ in 0..50 {
                // AR(1): e' = 0.9 e + sqrt(1 - 0.81) 0.1 u keeps std 0.1.
                persistent = 0.9 * persistent + 0.19f64.sqrt() * 0.1 * sqrt3 * uniform();
                f.update(&w, dt, 0.8 + persistent, 3);
            }
        }
        assert_eq!(f.sigma(0), 0.01);
        assert!((f.sigma(1) / 0.03 - 1.0).abs() < 0.35, "{}", f.sigma(1));
        assert!((f.sigma(2) / 0.3 - 1.0).abs() < 0.35, "{}", f.sigma(2));
        assert!(f.sigma(3) > 0.2, "{}", f.sigma(3));
        assert_eq!(f.sigma(4), cfg.shifted_sigma);
        // Off, every shifted domain keeps `shifted_sigma`.
        let mut fixed = SpeedFilter::new(SpeedTeacher {
            learn_sigma: false,
            ..cfg
        });
        fixed.update(&w, dt, 0.8, 0);
        fixed.update(&w, dt, 5.0, 1);
        assert_eq!(fixed.sigma(1), cfg.shifted_sigma);
    }

    #[test]
    fn a_turn_tells_the_speed() {
        // Circling left at 8 m/s and 0.3 rad/s: a_y = v w_z = 2.4 m/s^2. The filter starts
        // from one distance that says 5 m/s, then hears none. Reading turns, it finds 8 m/s;
        // without, it keeps 5; on a straight (a banked road: the same a_y, no yaw) it keeps 5.
        let dt = 0.1;
        let imu = |ay: f32, wz: f32| -> ImuWindow {
            std::array::from_fn(|_| [0.0, ay, 9.81, 0.0, 0.0, wz])
        };
        let run = |turn_sigma, w: &ImuWindow| {
            let mut f = SpeedFilter::new(SpeedTeacher {
                turn_sigma,
                ..SpeedTeacher::default()
            });
            f.update(w, dt, 0.5, 0);
            for _ in 0..100 {
                f.update(w, dt, f64::NAN, 1);
            }
            f.speed().unwrap()
        };
        let turning = imu(2.4, 0.3);
        assert!(
            (run(Some(0.3), &turning) - 8.0).abs() < 0.05,
            "{}",
            run(Some(0.3), &turning)
        );
        assert!((run(None, &turning) - 5.0).abs() < 1e-9);
        assert!((run(Some(0.3), &imu(2.4, 0.0)) - 5.0).abs() < 1e-9);
        // A turn's speed is trusted by its yaw rate: at 0.15 rad/s one pair moves it less.
        let one_pair = |wz: f32| {
            let mut f = SpeedFilter::new(SpeedTeacher {
                turn_sigma: Some(0.3),
                ..SpeedTeacher::default()
            });
            f.update(&imu(8.0 * wz, wz), dt, 0.5, 0);
            f.update(&imu(8.0 * wz, wz), dt, f64::NAN, 1);
            f.speed().unwrap() - 5.0
        };
        assert!(one_pair(0.3) > one_pair(0.15) && one_pair(0.15) > 0.0);
        // A cambered road adds 0.3 m/s^2 to a_y everywhere: learnt on the straights (at the
        // speed clean distances give), it is taken off the turn's, which then reads 8 m/s,
        // not (2.4 + 0.3) / 0.3 = 9.
        let mut f = SpeedFilter::new(SpeedTeacher {
            turn_sigma: Some(0.3),
            ..SpeedTeacher::default()
        });
        for _ in 0..300 {
            f.update(&imu(0.3, 0.0), dt, 0.8, 0);
        }
        for _ in 0..100 {
            f.update(&imu(2.7, 0.3), dt, f64::NAN, 1);
        }
        assert!((f.speed().unwrap() - 8.0).abs() < 0.05, "{:?}", f.speed());
        assert!(!SpeedTeacher {
            turn_sigma: Some(0.0),
            ..SpeedTeacher::default()
        }
        .is_valid());
    }

    #[test]
    fn a_stopped_car_moves_no_distance() {
        // 5 m/s, then braking at 2 m/s^2 to a stop and standing; the distances say so at
        // first, then stop coming. Where the filter's speed ends a little below zero, the
        // distance it predicts is 0, not negative (a negative label would be refused and the
        // decoder's translation taken instead).
        let dt = 0.1;
        // The flat windows here would read as a standstill and stop the speed at zero.
        let mut f = SpeedFilter::new(SpeedTeacher {
            standstill: None,
            ..SpeedTeacher::default()
        });
        let mut v = 5.0;
        for _ in 0..50 {
            f.update(&window(|_| 0.0), dt, v * dt, 0);
        }
        for _ in 0..25 {
            f.update(&window(|_| -2.0), dt, f64::NAN, 1);
            v -= 0.2;
        }
        assert!(v.abs() < 1e-9);
        // The accelerometer over-reads the braking a little: the speed goes below zero.
        for _ in 0..20 {
            f.update(&window(|_| -0.05), dt, f64::NAN, 1);
        }
        assert!(f.speed().unwrap() < 0.0, "{:?}", f.speed());
        assert_eq!(f.predict(&window(|_| 0.0), dt), Some(0.0));
    }

    #[test]
    fn bad_input_leaves_it_sane() {
        let w = window(|_| 0.0);
        let mut f = SpeedFilter::new(SpeedTeacher::default());
        f.update(&w, 0.1, f64::NAN, 0);
        assert_eq!(f.speed(), None);
        f.update(&w, 0.0, 1.0, 0);
        assert_eq!(f.speed(), None);
        f.update(&w, 0.1, 1.0, 0);
        assert!((f.speed().unwrap() - 10.0).abs() < 1e-9);
        f.update(&window(|_| f32::INFINITY), 0.1, 1.0, 0);
        assert_eq!(f.speed(), None, "a non-finite state is dropped");
        f.reset();
        assert_eq!(f.speed(), None);
    }
}
