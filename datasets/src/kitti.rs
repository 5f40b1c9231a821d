//! KITTI odometry: ground-truth poses, frame times, calibration, images and the released IMU
//! (spec section 2), and the [`DataSource`] that feeds them to training and adaptation.
//!
//! Layout under a root folder: `poses/NN.txt`, `sequences/NN/times.txt`, optional
//! `sequences/NN/calib.txt`, optional `sequences/NN/image_2/*.png` (left colour camera) and
//! optional `imus/NN.mat` (variable `imu_data_interp`, `(10 (N-1) + 1) x 6`).

use crate::error::{DataError, Result};
use crate::image::{read_png, Image};
use crate::mat::mat_variable;
use crate::resize::{resize_bilinear_antialias, to_network_input};
use std::path::{Path, PathBuf};
use vio_data::pose::{relative_targets, Pose};
use vio_data::{check_sample_buffers, DataSource, SourceError};

/// The training sequences of the spec's split.
pub const TRAIN_SEQS: [&str; 7] = ["00", "01", "02", "04", "06", "08", "09"];
/// The test sequences of the spec's split.
pub const TEST_SEQS: [&str; 3] = ["05", "07", "10"];
/// IMU sub-samples per frame interval.
pub const IMU_PER_FRAME: usize = 10;
/// IMU samples per pair window (`10 i ..= 10 i + 10`).
pub const IMU_WINDOW: usize = IMU_PER_FRAME + 1;
/// The variable of the released `imus/NN.mat` files.
pub const IMU_VARIABLE: &str = "imu_data_interp";

/// IMU samples a sequence of `frames` frames has: `10 (frames - 1) + 1` (0 for no frames).
pub fn imu_len(frames: usize) -> usize {
    frames.saturating_sub(1) * IMU_PER_FRAME + usize::from(frames > 0)
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))
}

/// Parses exactly `N` numbers from `tokens` (line `line` of `path`, 1-based); `what` ends
/// the error about a wrong count ("a pose has 12").
pub(crate) fn parse_numbers<'a, const N: usize>(
    tokens: impl Iterator<Item = &'a str>,
    path: &Path,
    line: usize,
    what: &str,
) -> Result<[f64; N]> {
    let vals: Vec<f64> = tokens
        .map(|t| {
            let t = t.trim();
            let what = match t.parse::<f64>() {
                Ok(v) if v.is_finite() => return Ok(v),
                Ok(_) => "is not finite",
                Err(_) => "is not a number",
            };
            Err(DataError::parse(path, Some(line), format!("`{t}` {what}")))
        })
        .collect::<Result<_>>()?;
    vals.try_into().map_err(|v: Vec<f64>| {
        DataError::parse(path, Some(line), format!("{} values, {what}", v.len()))
    })
}

/// `poses/NN.txt`: one pose a line, 12 floats (3 x 4, row-major), camera to world.
pub fn read_poses(path: &Path) -> Result<Vec<Pose>> {
    parse_poses(&read_text(path)?, path)
}

/// [`read_poses`] on a file's text; `path` names it in errors.
pub fn parse_poses(text: &str, path: &Path) -> Result<Vec<Pose>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v = parse_numbers::<12>(line.split_whitespace(), path, i + 1, "a pose has 12")?;
        out.push(Pose::from_kitti(&v));
    }
    Ok(out)
}

/// `sequences/NN/times.txt`: one time in seconds a line.
pub fn read_times(path: &Path) -> Result<Vec<f64>> {
    parse_times(&read_text(path)?, path)
}

/// [`read_times`] on a file's text; `path` names it in errors. Every time is finite.
pub fn parse_times(text: &str, path: &Path) -> Result<Vec<f64>> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| match l.trim().parse::<f64>() {
            Ok(t) if t.is_finite() => Ok(t),
            _ => Err(DataError::parse(
                path,
                Some(i + 1),
                format!("`{}` is not a time", l.trim()),
            )),
        })
        .collect()
}

/// Writes poses in `poses/NN.txt` format (the inverse of [`read_poses`]).
pub fn write_poses(path: &Path, poses: &[Pose]) -> Result<()> {
    let mut s = String::new();
    for p in poses {
        let v = p.to_kitti();
        let line: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
        s.push_str(&line.join(" "));
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|e| DataError::io(path, e))
}

/// Writes frame times one a line (the inverse of [`read_times`]).
pub fn write_times(path: &Path, times: &[f64]) -> Result<()> {
    let s: String = times.iter().map(|t| format!("{t:e}\n")).collect();
    std::fs::write(path, s).map_err(|e| DataError::io(path, e))
}

/// A sequence's `calib.txt`: the rectified projection matrices of the four cameras and the
/// velodyne-to-camera-0 motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Calib {
    /// `P0:` .. `P3:`, each 3 x 4 row-major: `P = K [I | t]` in camera 0's rectified frame.
    pub p: [[f64; 12]; 4],
    /// `Tr:`, velodyne to camera 0.
    pub tr: Pose,
}

impl Calib {
    /// Camera `cam`'s offset along x from camera 0, in metres: `P[0][3] = -fx * b`, so
    /// `b = -P[0][3] / fx` (about 0.54 m for camera 1, the grey stereo partner).
    pub fn baseline(&self, cam: usize) -> f64 {
        -self.p[cam][3] / self.p[cam][0]
    }
}

/// Reads `calib.txt`: lines `P0:` .. `P3:` and `Tr:`, 12 numbers each; other keys are ignored.
pub fn read_calib(path: &Path) -> Result<Calib> {
    parse_calib(&read_text(path)?, path)
}

/// [`read_calib`] on a file's text; `path` names it in errors.
pub fn parse_calib(text: &str, path: &Path) -> Result<Calib> {
    let mut found: [Option<[f64; 12]>; 5] = [None; 5];
    const KEYS: [&str; 5] = ["P0", "P1", "P2", "P3", "Tr"];
    for (i, line) in text.lines().enumerate() {
        let Some((key, rest)) = line.split_once(':') else {
            if line.trim().is_empty() {
                continue;
            }
            return Err(DataError::parse(
                path,
                Some(i + 1),
                "no `key:` at the start",
            ));
        };
        if let Some(k) = KEYS.iter().position(|&k| k == key.trim()) {
            let what = format!("`{}:` has 12", KEYS[k]);
            found[k] = Some(parse_numbers::<12>(
                rest.split_whitespace(),
                path,
                i + 1,
                &what,
            )?);
        }
    }
    let get = |k: usize| {
        found[k].ok_or_else(|| DataError::parse(path, None, format!("no `{}:` line", KEYS[k])))
    };
    Ok(Calib {
        p: [get(0)?, get(1)?, get(2)?, get(3)?],
        tr: Pose::from_kitti(&get(4)?),
    })
}

/// The PNG files of `dir`, sorted by name.
pub(crate) fn list_pngs(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
    let mut out = Vec::new();
    for entry in rd {
        let p = entry.map_err(|e| DataError::io(dir, e))?.path();
        if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// Reads the released IMU: variable `imu_data_interp`, `rows x 6`.
pub fn read_imu_mat(path: &Path) -> Result<Vec<[f64; 6]>> {
    let a = mat_variable(path, IMU_VARIABLE)?;
    a.to_rows::<6>().ok_or_else(|| {
        DataError::parse(
            path,
            None,
            format!("`{IMU_VARIABLE}` is {:?}, expected rows x 6", a.dims),
        )
    })
}

/// Where a sequence's pieces came from; errors about them name these paths.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SequenceFiles {
    /// The ground-truth pose file, `poses/NN.txt`.
    pub poses: PathBuf,
    /// The frame times, `sequences/NN/times.txt`.
    pub times: PathBuf,
    /// The frame folder, `sequences/NN/image_2`.
    pub images: PathBuf,
    /// The IMU file, `imus/NN.mat`.
    pub imu: PathBuf,
}

/// The pieces of a sequence, for [`KittiSequence::from_parts`].
#[derive(Clone, Debug, Default)]
pub struct SequenceParts {
    /// The sequence's name, as in `"07"`.
    pub name: String,
    /// Ground-truth poses, camera frame (x right, y down, z forward), camera to world.
    pub poses: Vec<Pose>,
    /// Frame times in seconds, one per pose, or `None` when unknown.
    pub times: Option<Vec<f64>>,
    /// Calibration from `calib.txt`, when present.
    pub calib: Option<Calib>,
    /// `10 (N-1) + 1` samples `[ax, ay, az, wx, wy, wz]`, or `None` without IMU.
    pub imu: Option<Vec<[f64; 6]>>,
    /// One PNG per pose, or none (frames then come from elsewhere).
    pub images: Vec<PathBuf>,
    /// The paths the pieces came from, named in errors.
    pub files: SequenceFiles,
}

/// One sequence: poses, times, optional calibration, IMU and frame files, with counts that
/// agree (checked when it is built).
#[derive(Clone, Debug)]
pub struct KittiSequence {
    parts: SequenceParts,
    targets: Vec<[f64; 6]>,
}

impl KittiSequence {
    /// Opens KITTI sequence `seq` ("07") under `root` (see the module docs for the layout).
    /// Poses and times are required; calibration, frames and IMU are read when present.
    pub fn open(root: &Path, seq: &str) -> Result<Self> {
        let seq_dir = root.join("sequences").join(seq);
        let files = SequenceFiles {
            poses: root.join("poses").join(format!("{seq}.txt")),
            times: seq_dir.join("times.txt"),
            images: seq_dir.join("image_2"),
            imu: root.join("imus").join(format!("{seq}.mat")),
        };
        let calib_path = seq_dir.join("calib.txt");
        let images = if files.images.is_dir() {
            let l = list_pngs(&files.images)?;
            if l.is_empty() {
                return Err(DataError::parse(&files.images, None, "no PNG frames"));
            }
            l
        } else {
            Vec::new()
        };
        Self::from_parts(SequenceParts {
            name: seq.to_string(),
            poses: read_poses(&files.poses)?,
            times: Some(read_times(&files.times)?),
            calib: match calib_path.is_file() {
                true => Some(read_calib(&calib_path)?),
                false => None,
            },
            imu: match files.imu.is_file() {
                true => Some(read_imu_mat(&files.imu)?),
                false => None,
            },
            images,
            files,
        })
    }

    /// A sequence from its pieces, after checking that the counts agree: times and frames
    /// (when given) one per pose, IMU `10 (N-1) + 1` rows.
    pub fn from_parts(parts: SequenceParts) -> Result<Self> {
        let n = parts.poses.len();
        let f = &parts.files;
        if n == 0 {
            return Err(DataError::parse(&f.poses, None, "no poses"));
        }
        let mismatch = |path: &Path, what: String| {
            DataError::parse(
                path,
                None,
                format!("{what}, but {} has {n} poses", f.poses.display()),
            )
        };
        if let Some(t) = parts.times.as_ref().filter(|t| t.len() != n) {
            return Err(mismatch(&f.times, format!("{} times", t.len())));
        }
        if !parts.images.is_empty() && parts.images.len() != n {
            let what = format!("{} PNG frames", parts.images.len());
            return Err(mismatch(&f.images, what));
        }
        if let Some(imu) = parts.imu.as_ref().filter(|m| m.len() != imu_len(n)) {
            let what = format!(
                "{} IMU rows (want 10 (N-1) + 1 = {})",
                imu.len(),
                imu_len(n)
            );
            return Err(mismatch(&f.imu, what));
        }
        Ok(KittiSequence {
            targets: relative_targets(&parts.poses),
            parts,
        })
    }

    /// The sequence's name ("07").
    pub fn name(&self) -> &str {
        &self.parts.name
    }
    /// Number of frames (= poses).
    pub fn len(&self) -> usize {
        self.parts.poses.len()
    }
    /// Whether there are no frames (never true of a built sequence).
    pub fn is_empty(&self) -> bool {
        self.parts.poses.is_empty()
    }
    /// Number of frame pairs, `N - 1`.
    pub fn pairs(&self) -> usize {
        self.len() - 1
    }
    /// Ground-truth poses.
    pub fn poses(&self) -> &[Pose] {
        &self.parts.poses
    }
    /// Frame times in seconds, when known.
    pub fn times(&self) -> Option<&[f64]> {
        self.parts.times.as_deref()
    }
    /// The calibration, when the sequence has one.
    pub fn calib(&self) -> Option<&Calib> {
        self.parts.calib.as_ref()
    }
    /// All IMU samples, when the sequence has them.
    pub fn imu(&self) -> Option<&[[f64; 6]]> {
        self.parts.imu.as_deref()
    }
    /// The frame files, sorted (empty when the sequence has none).
    pub fn image_paths(&self) -> &[PathBuf] {
        &self.parts.images
    }
    /// Where the pieces came from.
    pub fn files(&self) -> &SequenceFiles {
        &self.parts.files
    }
    /// Relative-pose targets `inv(P_i) P_(i+1)` as `[rx, ry, rz, tx, ty, tz]`, one per pair.
    pub fn targets(&self) -> &[[f64; 6]] {
        &self.targets
    }

    /// Frame `i`'s time (s): from `times.txt`, else `0.1 i` (KITTI's 10 Hz).
    pub fn time(&self, i: usize) -> f64 {
        self.times()
            .and_then(|t| t.get(i).copied())
            .unwrap_or(0.1 * i as f64)
    }

    /// The IMU as timed samples for a stream ([`vio_data::ImuSample`]): row `r` lies
    /// `(r % 10) / 10` of the way from frame `r / 10`'s time to the next frame's, the layout
    /// of the UL-VIO release's `imus/NN.mat` (10 rows per frame interval, row `10 i` at frame
    /// `i`). Rows past the last frame are left out. `None` without an IMU.
    pub fn imu_samples(&self) -> Option<Vec<vio_data::ImuSample>> {
        let imu = self.imu()?;
        let last = self.len().saturating_sub(1);
        let rows = imu.len().min(last * IMU_PER_FRAME + 1);
        Some(
            (0..rows)
                .map(|r| {
                    let (i, j) = (r / IMU_PER_FRAME, r % IMU_PER_FRAME);
                    let t = if j == 0 {
                        self.time(i)
                    } else {
                        let (a, b) = (self.time(i), self.time(i + 1));
                        a + j as f64 / IMU_PER_FRAME as f64 * (b - a)
                    };
                    vio_data::ImuSample::new(t, imu[r].map(|v| v as f32))
                })
                .collect(),
        )
    }

    /// The IMU window of pair `i`: samples `10 i ..= 10 i + 10`.
    pub fn imu_window(&self, i: usize) -> Result<[[f64; 6]; IMU_WINDOW]> {
        let imu = self.imu().ok_or_else(|| {
            DataError::Invalid(format!(
                "sequence {} has no IMU ({} is absent)",
                self.name(),
                self.parts.files.imu.display()
            ))
        })?;
        if i >= self.pairs() {
            return Err(DataError::Invalid(format!(
                "pair {i} of sequence {}, which has {} pairs",
                self.name(),
                self.pairs()
            )));
        }
        let s = i * IMU_PER_FRAME;
        Ok(std::array::from_fn(|k| imu[s + k]))
    }

    /// A frame provider reading this sequence's PNG files; an error when it has none.
    pub fn png_frames(&self) -> Result<PngFrames> {
        if self.parts.images.is_empty() {
            return Err(DataError::Invalid(format!(
                "sequence {} has no frames: {} is absent",
                self.name(),
                self.parts.files.images.display()
            )));
        }
        Ok(PngFrames {
            paths: self.parts.images.clone(),
        })
    }
}

/// Supplies frame `i` of a sequence: PNG files, or a renderer.
pub trait FrameProvider {
    /// Frame `i` (grey or RGB, any size: the source resizes it).
    fn frame(&mut self, i: usize) -> Result<Image>;
}

impl<F: FnMut(usize) -> Result<Image>> FrameProvider for F {
    fn frame(&mut self, i: usize) -> Result<Image> {
        self(i)
    }
}

/// Frames read from PNG files, one per frame index.
#[derive(Clone, Debug)]
pub struct PngFrames {
    paths: Vec<PathBuf>,
}

impl PngFrames {
    /// Frames from these files, frame `i` being `paths[i]`.
    pub fn new(paths: Vec<PathBuf>) -> Self {
        PngFrames { paths }
    }
}

impl FrameProvider for PngFrames {
    fn frame(&mut self, i: usize) -> Result<Image> {
        let p = self.paths.get(i).ok_or_else(|| {
            DataError::Invalid(format!("frame {i} of {} PNG files", self.paths.len()))
        })?;
        read_png(p)
    }
}

/// A sequence with where its frames come from.
pub type SequenceWithFrames = (KittiSequence, Box<dyn FrameProvider + Send>);

/// A frame already decoded (or rendered) and resized: 8-bit, a quarter of its network
/// layout, which is rebuilt from it faster than copied.
struct CachedFrame {
    seq: usize,
    frame: usize,
    img: Image,
}

/// Frames the source keeps: the two of the last pair, so that in-order reading decodes each
/// frame once.
const CACHED_FRAMES: usize = 2;

/// The [`DataSource`] over one or several sequences: sample order is every pair of the first
/// sequence, then of the next, and so on. Frames are resized to `W x H` with
/// [`resize_bilinear_antialias`] (unless already that size) and written as
/// [`to_network_input`] does.
pub struct KittiSource {
    seqs: Vec<SequenceWithFrames>,
    index: Vec<(usize, usize)>,
    h: usize,
    w: usize,
    cache: Vec<CachedFrame>,
    /// Every frame decoded so far, per sequence, while within `store_budget` bytes.
    store: Vec<Vec<Option<Image>>>,
    store_budget: usize,
}

impl KittiSource {
    /// A source over `seqs` at `h x w`; every sequence needs IMU.
    pub fn new(seqs: Vec<SequenceWithFrames>, h: usize, w: usize) -> Result<Self> {
        if h == 0 || w == 0 {
            return Err(DataError::Invalid(format!("frame size {h} x {w}")));
        }
        let mut index = Vec::new();
        for (k, (s, _)) in seqs.iter().enumerate() {
            if s.imu().is_none() {
                return Err(DataError::Invalid(format!(
                    "sequence {} has no IMU ({} is absent)",
                    s.name(),
                    s.files().imu.display()
                )));
            }
            index.extend((0..s.pairs()).map(|p| (k, p)));
        }
        Ok(KittiSource {
            seqs,
            index,
            h,
            w,
            cache: Vec::with_capacity(CACHED_FRAMES),
            store: Vec::new(),
            store_budget: 0,
        })
    }

    /// Each sequence's name and pair count, in sample order: sample `i` belongs to the first
    /// sequence whose running pair count passes `i`.
    pub fn runs(&self) -> Vec<(String, usize)> {
        self.seqs
            .iter()
            .map(|(s, _)| (s.name().to_string(), s.pairs()))
            .collect()
    }

    /// Keeps every frame once decoded (or rendered), 8-bit at `H x W`, up to `bytes` in all:
    /// from the second epoch on, training reads frames from memory (3 H W bytes a frame:
    /// 6.8 GB for the seven KITTI training drives at 256 x 512). Frames past the budget are
    /// decoded again each time.
    pub fn keep_frames(mut self, bytes: usize) -> Self {
        self.store = self
            .seqs
            .iter()
            .map(|(s, _)| (0..s.len()).map(|_| None).collect())
            .collect();
        self.store_budget = bytes;
        self
    }

    /// KITTI sequences `names` under `root`, frames from their PNG files.
    pub fn open(root: &Path, names: &[&str], h: usize, w: usize) -> Result<Self> {
        let seqs = names
            .iter()
            .map(|n| KittiSequence::open(root, n))
            .collect::<Result<Vec<_>>>()?;
        Self::from_png_sequences(seqs, h, w)
    }

    /// A source over `seqs`, frames from their PNG files.
    pub fn from_png_sequences(seqs: Vec<KittiSequence>, h: usize, w: usize) -> Result<Self> {
        let seqs = seqs
            .into_iter()
            .map(|s| {
                let frames: Box<dyn FrameProvider + Send> = Box::new(s.png_frames()?);
                Ok((s, frames))
            })
            .collect::<Result<Vec<_>>>()?;
        Self::new(seqs, h, w)
    }

    /// The sequences, in sample order.
    pub fn sequences(&self) -> impl Iterator<Item = &KittiSequence> {
        self.seqs.iter().map(|(s, _)| s)
    }

    /// Which sequence (its position) and pair sample `i` is.
    pub fn sample(&self, i: usize) -> Option<(usize, usize)> {
        self.index.get(i).copied()
    }

    /// Writes sample `i`'s IMU window and target; returns its (sequence, pair).
    fn write_motion(
        &self,
        i: usize,
        imu: &mut [f32],
        target: &mut [f32],
    ) -> Result<(usize, usize)> {
        let (s, p) = self
            .sample(i)
            .ok_or_else(|| DataError::Invalid(format!("sample {i} of {}", self.index.len())))?;
        let seq = &self.seqs[s].0;
        for (o, v) in imu.iter_mut().zip(seq.imu_window(p)?.iter().flatten()) {
            *o = *v as f32;
        }
        for (o, v) in target.iter_mut().zip(&seq.targets()[p]) {
            *o = *v as f32;
        }
        Ok((s, p))
    }

    /// Writes frame `frame` of sequence `seq` into `out` (`3 x H x W`), from the cache or the
    /// provider.
    fn frame_into(&mut self, seq: usize, frame: usize, out: &mut [f32]) -> Result<()> {
        let err = |e: DataError, name: &str| {
            DataError::Invalid(format!("frame {frame} of sequence {name}: {e}"))
        };
        let stored = self
            .store
            .get(seq)
            .and_then(|s| s.get(frame))
            .and_then(Option::as_ref);
        if let Some(img) = stored.or_else(|| {
            let c = self.cache.iter().find(|c| c.seq == seq && c.frame == frame);
            c.map(|c| &c.img)
        }) {
            return to_network_input(img, out).map_err(|e| err(e, self.seqs[seq].0.name()));
        }
        let img = self.seqs[seq].1.frame(frame)?;
        let img = if (img.width, img.height) == (self.w, self.h) {
            img
        } else {
            resize_bilinear_antialias(&img, self.w, self.h)
        };
        to_network_input(&img, out).map_err(|e| err(e, self.seqs[seq].0.name()))?;
        if let Some(slot) = self.store.get_mut(seq).and_then(|s| s.get_mut(frame)) {
            if img.data.len() <= self.store_budget {
                self.store_budget -= img.data.len();
                *slot = Some(img);
                return Ok(());
            }
        }
        if self.cache.len() == CACHED_FRAMES {
            self.cache.remove(0);
        }
        self.cache.push(CachedFrame { seq, frame, img });
        Ok(())
    }
}

impl DataSource for KittiSource {
    fn len(&self) -> usize {
        self.index.len()
    }

    fn frame_size(&self) -> (usize, usize) {
        (self.h, self.w)
    }

    fn fill(
        &mut self,
        i: usize,
        pair: &mut [f32],
        imu: &mut [f32],
        target: &mut [f32],
    ) -> std::result::Result<(), SourceError> {
        check_sample_buffers((self.h, self.w), pair, imu, target)?;
        let plane = 3 * self.h * self.w;
        let (s, p) = self.write_motion(i, imu, target)?;
        let (a, b) = pair.split_at_mut(plane);
        self.frame_into(s, p, a)?;
        self.frame_into(s, p + 1, b)?;
        Ok(())
    }

    fn fill_motion(
        &mut self,
        i: usize,
        imu: &mut [f32],
        target: &mut [f32],
    ) -> std::result::Result<(), SourceError> {
        check_sample_buffers((0, 0), &[], imu, target)?;
        self.write_motion(i, imu, target)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_and_times_round_trip_and_errors_name_the_line() {
        let dir = std::env::temp_dir().join(format!("ulvio-kitti-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("00.txt");
        let poses = vec![
            Pose::IDENTITY,
            Pose {
                t: [1.5, -2.0, 0.25],
                ..Pose::IDENTITY
            },
        ];
        write_poses(&p, &poses).unwrap();
        assert_eq!(read_poses(&p).unwrap(), poses);
        std::fs::write(&p, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n").unwrap();
        let e = read_poses(&p).unwrap_err().to_string();
        assert!(e.contains("00.txt:2") && e.contains("11 values"), "{e}");
        let t = dir.join("times.txt");
        std::fs::write(&t, "0.0\n1.036e-01\nx\n").unwrap();
        let e = read_times(&t).unwrap_err().to_string();
        assert!(e.contains("times.txt:3"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
