//! Robot recordings: ROS 2 bags (MCAP files, or rosbag2 directories of them with a
//! `metadata.yaml`) and ROS 1 bags (format 2.0), read as one stream of camera frames, IMU
//! samples and ground-truth poses in stamp order, in bounded memory.
//!
//! ```no_run
//! use datasets::bag::{Event, Recording};
//! let rec = Recording::open("run1.mcap")?;
//! // One image and one IMU topic are found by themselves; else name them.
//! let sel = rec.select(None, None, None)?;
//! let mut events = rec.events(&sel)?;
//! for ev in &mut events {
//!     match ev? {
//!         Event::Imu(s) => { /* odometry.push_imu(s) */ }
//!         Event::Frame { time, frame } => { /* datasets::resize::as_frame(&frame) */ }
//!         Event::Pose { time, pose } => { /* ground truth */ }
//!     }
//! }
//! if let Some(cut) = &events.summary().truncation {
//!     eprintln!("{cut}");
//! }
//! # Ok::<(), datasets::bag::BagError>(())
//! ```
//!
//! Times are the messages' header stamps ([`StampSource::Header`]), in seconds. IMU samples
//! are in the IMU's own frame, as recorded (rotating them into the network's body frame is
//! the calibration's job). What is checked, and what happens:
//! - a stamp earlier than the one before it on the same topic: [`BagError::StampBackwards`];
//! - a stamp equal to the one before it (a repeated message): skipped, counted in
//!   [`ReadSummary::repeated`];
//! - an IMU sample with a NaN or infinite value: skipped, counted in [`ReadSummary::nan_imu`];
//!   a pose with a non-finite value or a zero quaternion: [`ReadSummary::bad_poses`];
//! - an image encoding that cannot be read: [`BagError::Encoding`] naming topic, time and
//!   encoding; any message that does not decode: [`BagError::Message`];
//! - a recording cut short (no index, summary or footer): read up to the cut, reported in
//!   [`ReadSummary::truncation`] (and [`Recording::truncation`] when opening found it).
//!
//! Topics are merged into stamp order with a small reorder buffer: an event is released once
//! every read topic has reached its stamp, or once it is [`ReadOptions::reorder_window`]
//! older than the newest stamp read (or the buffer holds [`ReadOptions::max_buffered_bytes`]
//! of frames). A message arriving after events later than it were released is skipped and
//! counted in [`ReadSummary::late`]. At equal stamps IMU samples come before poses, poses
//! before frames.

pub mod error;
pub mod msg;
mod ros1;
mod ros2;
pub mod wire;
pub mod write;

pub use error::{BagError, Truncation};
pub use msg::{MessageKind, Stamp};
pub use wire::Wire;
pub use write::{BagWrite, ImageCodec, McapCompression, McapWriter, Ros1Compression, Ros1Writer};

use crate::image::{Image, MAX_PNG_PIXELS};
use std::collections::BinaryHeap;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use vio_data::pose::{quat_to_rot, unit_quat, Pose};
use vio_data::ImuSample;

/// A readable, seekable source of bag bytes (a file, or bytes in memory).
pub(crate) trait ReadSeek: Read + Seek + Send {}
impl<T: Read + Seek + Send> ReadSeek for T {}

/// Where a recording's bytes are: its files in order, or one buffer in memory.
#[derive(Clone, Debug)]
pub(crate) enum Input {
    Files(Vec<PathBuf>),
    Bytes { name: PathBuf, data: Arc<[u8]> },
}

impl Input {
    /// Number of parts (files).
    fn len(&self) -> usize {
        match self {
            Input::Files(f) => f.len(),
            Input::Bytes { .. } => 1,
        }
    }

    /// Part `i`: its reader, its name and its length.
    fn open(&self, i: usize) -> Result<(Box<dyn ReadSeek>, PathBuf, u64), BagError> {
        match self {
            Input::Files(f) => {
                let p = &f[i];
                let file = std::fs::File::open(p).map_err(|e| BagError::io(p, e))?;
                let len = file.metadata().map_err(|e| BagError::io(p, e))?.len();
                Ok((Box::new(file), p.clone(), len))
            }
            Input::Bytes { name, data } => Ok((
                Box::new(std::io::Cursor::new(data.clone())),
                name.clone(),
                data.len() as u64,
            )),
        }
    }

    fn total(&self) -> Result<u64, BagError> {
        (0..self.len()).try_fold(0u64, |a, i| Ok(a + self.open(i)?.2))
    }
}

/// A topic as a stream sees it.
#[derive(Clone, Debug)]
pub(crate) struct StreamTopic {
    pub(crate) topic: String,
    pub(crate) msg_type: String,
    pub(crate) encoding: String,
    pub(crate) wire: Option<Wire>,
}

/// One message as it lies in the file.
pub(crate) struct RawMsg<'a> {
    /// Index into the stream's topics.
    pub(crate) topic: usize,
    /// The topic's name.
    pub(crate) name: &'a str,
    /// How the topic's messages are serialized, `None` for an encoding not decoded here.
    pub(crate) wire: Option<Wire>,
    /// Log (receive) time, nanoseconds.
    pub(crate) log_time: u64,
    pub(crate) data: &'a [u8],
}

/// The messages of the read topics of one container format, in file order.
pub(crate) trait RawStream: Send {
    fn next_msg(&mut self) -> Result<Option<RawMsg<'_>>, BagError>;
    fn topics(&self) -> &[StreamTopic];
    fn bytes_read(&self) -> u64;
    fn truncation(&self) -> Option<&Truncation>;
}

/// A topic of a recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    /// The topic's name (`/cam0/image_raw`).
    pub topic: String,
    /// The message type as the recording spells it (`sensor_msgs/msg/Image`,
    /// `sensor_msgs/Image`).
    pub msg_type: String,
    /// What the type is to this crate.
    pub kind: MessageKind,
    /// The serialization (`cdr`, `ros1`; MCAP allows others, which are not decoded).
    pub encoding: String,
    /// Messages on it, where the index or summary says (or a scan counted them).
    pub count: Option<u64>,
}

impl TopicInfo {
    pub(crate) fn new(
        topic: String,
        msg_type: String,
        encoding: String,
        count: Option<u64>,
    ) -> Self {
        TopicInfo {
            kind: MessageKind::from_type(&msg_type),
            topic,
            msg_type,
            encoding,
            count,
        }
    }
}

/// What kind of recording a path holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum BagFormat {
    /// One MCAP file.
    Mcap,
    /// A rosbag2 directory: `metadata.yaml` and its MCAP files.
    Ros2Dir,
    /// A ROS 1 bag, format 2.0.
    Ros1,
}

/// Which time an event gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum StampSource {
    /// The message's header stamp (when the data were taken): the default.
    #[default]
    Header,
    /// The time the recorder logged the message (for drivers that leave stamps at zero).
    LogTime,
}

/// Limits and choices of reading.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct ReadOptions {
    /// The largest record (MCAP record, ROS 1 record or chunk, compressed or not) read, in
    /// bytes; a larger declared length is [`BagError::TooLarge`]. 256 MiB.
    pub max_record_bytes: usize,
    /// The most pixels an image may have (a larger one is an error before it is decoded).
    /// [`MAX_PNG_PIXELS`].
    pub max_pixels: usize,
    /// How far, in seconds, a message may arrive behind the newest stamp read and still be
    /// put in order. 1 s.
    pub reorder_window: f64,
    /// The most frame bytes held for reordering before the oldest is released. 512 MiB.
    pub max_buffered_bytes: usize,
    /// Which time the events get.
    pub stamps: StampSource,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            max_record_bytes: 256 << 20,
            max_pixels: MAX_PNG_PIXELS,
            reorder_window: 1.0,
            max_buffered_bytes: 512 << 20,
            stamps: StampSource::Header,
        }
    }
}

impl ReadOptions {
    /// These options with records limited to `bytes`.
    pub fn with_max_record_bytes(mut self, bytes: usize) -> Self {
        self.max_record_bytes = bytes;
        self
    }

    /// These options with images limited to `pixels`.
    pub fn with_max_pixels(mut self, pixels: usize) -> Self {
        self.max_pixels = pixels;
        self
    }

    /// These options with a reorder window of `seconds`.
    pub fn with_reorder_window(mut self, seconds: f64) -> Self {
        self.reorder_window = seconds;
        self
    }

    /// These options with at most `bytes` of frames held for reordering.
    pub fn with_max_buffered_bytes(mut self, bytes: usize) -> Self {
        self.max_buffered_bytes = bytes;
        self
    }

    /// These options with event times from `stamps`.
    pub fn with_stamps(mut self, stamps: StampSource) -> Self {
        self.stamps = stamps;
        self
    }
}

/// The topics to read: an image topic, an IMU topic, a pose (ground-truth) topic, each
/// optional ([`Recording::select`] finds them).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Selection {
    /// A `sensor_msgs/Image` or `CompressedImage` topic.
    pub image: Option<String>,
    /// A `sensor_msgs/Imu` topic.
    pub imu: Option<String>,
    /// A `geometry_msgs/PoseStamped` or `nav_msgs/Odometry` topic.
    pub pose: Option<String>,
}

/// A recording: where it is, what it holds.
#[derive(Clone, Debug)]
pub struct Recording {
    path: PathBuf,
    format: BagFormat,
    input: Input,
    topics: Vec<TopicInfo>,
    truncation: Option<Truncation>,
    total: u64,
    opts: ReadOptions,
}

fn natural_key(s: &str) -> (String, u64) {
    let digits = s
        .trim_end_matches(".mcap")
        .chars()
        .rev()
        .take_while(|c| c.is_ascii_digit())
        .count();
    let stem = s.trim_end_matches(".mcap");
    let (head, num) = stem.split_at(stem.len() - digits);
    (head.to_string(), num.parse().unwrap_or(0))
}

/// The storage and file list of a rosbag2 `metadata.yaml` (read line by line: only
/// `storage_identifier` and `relative_file_paths` are needed).
fn parse_metadata(text: &str) -> (Option<String>, Vec<String>) {
    let unquote = |s: &str| s.trim().trim_matches(|c| c == '\'' || c == '"').to_string();
    let mut storage = None;
    let mut files = Vec::new();
    let mut list: Option<usize> = None;
    for line in text.lines() {
        let indent = line.len() - line.trim_start().len();
        let t = line.trim();
        if let Some(base) = list {
            if let Some(item) = t.strip_prefix("- ").or(t.strip_prefix('-')) {
                if indent >= base {
                    files.push(unquote(item));
                    continue;
                }
            }
            if !t.is_empty() {
                list = None;
            }
        }
        if let Some(v) = t.strip_prefix("storage_identifier:") {
            storage = Some(unquote(v));
        } else if t == "relative_file_paths:" {
            list = Some(indent);
        }
    }
    (storage, files)
}

impl Recording {
    /// Opens a recording with the default [`ReadOptions`]: a `.mcap` file, a rosbag2
    /// directory (or its `metadata.yaml`), or a ROS 1 `.bag`, told apart by their content.
    /// Reads the index or summary for the topics (a bag without one is scanned through).
    pub fn open(path: impl AsRef<Path>) -> Result<Recording, BagError> {
        Recording::open_with(path, ReadOptions::default())
    }

    /// Opens a recording with `opts`.
    pub fn open_with(path: impl AsRef<Path>, opts: ReadOptions) -> Result<Recording, BagError> {
        let mut path = path.as_ref().to_path_buf();
        let meta = std::fs::metadata(&path).map_err(|e| BagError::io(&path, e))?;
        if meta.is_file() && path.file_name().is_some_and(|n| n == "metadata.yaml") {
            path = path.parent().map(Path::to_path_buf).unwrap_or_default();
        }
        if path.is_dir() {
            let files = Self::bag_dir_files(&path)?;
            return Recording::from_input(path, BagFormat::Ros2Dir, Input::Files(files), opts);
        }
        let mut head = [0u8; 16];
        let n = {
            let mut f = std::fs::File::open(&path).map_err(|e| BagError::io(&path, e))?;
            let mut n = 0;
            while n < head.len() {
                match f.read(&mut head[n..]) {
                    Ok(0) => break,
                    Ok(k) => n += k,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(BagError::io(&path, e)),
                }
            }
            n
        };
        let format = Self::sniff(&path, &head[..n])?;
        let input = Input::Files(vec![path.clone()]);
        Recording::from_input(path, format, input, opts)
    }

    fn sniff(path: &Path, head: &[u8]) -> Result<BagFormat, BagError> {
        let unrecognised = |msg: &str| BagError::Unrecognised {
            path: path.into(),
            msg: msg.into(),
        };
        if head.starts_with(ros2::MAGIC) {
            return Ok(BagFormat::Mcap);
        }
        if head.starts_with(ros1::MAGIC) {
            return Ok(BagFormat::Ros1);
        }
        if head.starts_with(b"#ROSBAG V") {
            return Err(unrecognised(
                "a ROS 1 bag of an old format (this reader takes 2.0; `rosbag fix` converts)",
            ));
        }
        if head.starts_with(b"SQLite format 3") {
            return Err(unrecognised(
                "a rosbag2 sqlite3 file (this reader takes MCAP storage; `ros2 bag convert` \
                 writes it)",
            ));
        }
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        Err(match ext {
            "mcap" => BagError::format(path, Some(0), "does not start with the MCAP magic"),
            "bag" => BagError::format(path, Some(0), "does not start with `#ROSBAG V2.0`"),
            _ => unrecognised("neither an MCAP file, a ROS 1 bag nor a rosbag2 directory"),
        })
    }

    fn bag_dir_files(dir: &Path) -> Result<Vec<PathBuf>, BagError> {
        let yaml = dir.join("metadata.yaml");
        let (storage, listed) = match std::fs::read(&yaml) {
            Ok(b) => parse_metadata(&String::from_utf8_lossy(&b)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => (None, Vec::new()),
            Err(e) => return Err(BagError::io(&yaml, e)),
        };
        if let Some(s) = storage.as_deref().filter(|s| !s.is_empty() && *s != "mcap") {
            return Err(BagError::Unrecognised {
                path: yaml,
                msg: format!(
                    "rosbag2 storage {s:?} (this reader takes mcap; `ros2 bag convert` writes it)"
                ),
            });
        }
        let files: Vec<PathBuf> = if listed.is_empty() {
            let rd = std::fs::read_dir(dir).map_err(|e| BagError::io(dir, e))?;
            let mut names: Vec<String> = rd
                .filter_map(|e| e.ok())
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| n.ends_with(".mcap"))
                .collect();
            names.sort_by_key(|n| natural_key(n));
            names.into_iter().map(|n| dir.join(n)).collect()
        } else {
            listed.iter().map(|f| dir.join(f)).collect()
        };
        if files.is_empty() {
            return Err(BagError::Unrecognised {
                path: dir.into(),
                msg: "a directory without MCAP files (a rosbag2 bag directory holds \
                      metadata.yaml and *.mcap)"
                    .into(),
            });
        }
        for f in &files {
            if f.extension().is_some_and(|e| e != "mcap") {
                return Err(BagError::Unrecognised {
                    path: f.clone(),
                    msg: "a compressed rosbag2 file (`ros2 bag decompress` restores the .mcap)"
                        .into(),
                });
            }
            if !f.is_file() {
                return Err(BagError::io(
                    f,
                    std::io::Error::new(std::io::ErrorKind::NotFound, "listed in metadata.yaml"),
                ));
            }
        }
        Ok(files)
    }

    /// A recording held in memory (`format` [`BagFormat::Mcap`] or [`BagFormat::Ros1`]);
    /// `name` names it in errors. For tests, fuzzing, and bags that arrive over a network.
    pub fn from_bytes(
        format: BagFormat,
        name: impl Into<PathBuf>,
        data: impl Into<Arc<[u8]>>,
        opts: ReadOptions,
    ) -> Result<Recording, BagError> {
        let name = name.into();
        let data = data.into();
        let format = match format {
            BagFormat::Ros2Dir => BagFormat::Mcap,
            f => f,
        };
        let head = &data[..data.len().min(16)];
        let sniffed = Self::sniff(&name, head)?;
        if sniffed != format {
            return Err(BagError::Unrecognised {
                path: name,
                msg: format!("holds a {sniffed:?} recording, not {format:?}"),
            });
        }
        Recording::from_input(name.clone(), format, Input::Bytes { name, data }, opts)
    }

    fn from_input(
        path: PathBuf,
        format: BagFormat,
        input: Input,
        opts: ReadOptions,
    ) -> Result<Recording, BagError> {
        let limit = opts.max_record_bytes;
        let total = input.total()?;
        let indexed = match format {
            BagFormat::Ros1 => ros1::index_topics(&input, limit)?,
            _ => {
                let mut all: Option<Vec<TopicInfo>> = Some(Vec::new());
                for i in 0..input.len() {
                    match (ros2::summary_topics(&input, i, limit)?, all.as_mut()) {
                        (Some(ts), Some(acc)) => merge_topics(acc, ts),
                        _ => all = None,
                    }
                }
                all
            }
        };
        let (topics, truncation) = match indexed {
            Some(t) => (t, None),
            None => {
                // No index or summary: count the messages of every topic by reading through.
                let mut stream = Self::stream(format, &input, None, limit)?;
                let mut counts: Vec<u64> = Vec::new();
                while let Some(m) = stream.next_msg()? {
                    if counts.len() <= m.topic {
                        counts.resize(m.topic + 1, 0);
                    }
                    counts[m.topic] += 1;
                }
                let topics = stream
                    .topics()
                    .iter()
                    .enumerate()
                    .map(|(i, t)| {
                        TopicInfo::new(
                            t.topic.clone(),
                            t.msg_type.clone(),
                            t.encoding.clone(),
                            Some(counts.get(i).copied().unwrap_or(0)),
                        )
                    })
                    .collect();
                (topics, stream.truncation().cloned())
            }
        };
        Ok(Recording {
            path,
            format,
            input,
            topics,
            truncation,
            total,
            opts,
        })
    }

    fn stream(
        format: BagFormat,
        input: &Input,
        want: Option<Vec<String>>,
        limit: usize,
    ) -> Result<Box<dyn RawStream>, BagError> {
        Ok(match format {
            BagFormat::Ros1 => Box::new(ros1::Ros1Stream::open(input, want, limit)?),
            _ => Box::new(ros2::McapStream::new(input.clone(), want, limit)),
        })
    }

    /// The path opened.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What kind of recording it is.
    pub fn format(&self) -> BagFormat {
        self.format
    }

    /// Its topics: name, type, message count where known.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// Where the recording is cut short, when opening found that (a bag without an index or
    /// summary is read through on opening).
    pub fn truncation(&self) -> Option<&Truncation> {
        self.truncation.as_ref()
    }

    /// Bytes in the recording's files.
    pub fn total_bytes(&self) -> u64 {
        self.total
    }

    /// The options it was opened with.
    pub fn options(&self) -> &ReadOptions {
        &self.opts
    }

    fn topics_error(&self, msg: String) -> BagError {
        BagError::Topics {
            path: self.path.clone(),
            msg,
            topics: self.topics.clone(),
        }
    }

    fn pick(
        &self,
        named: Option<&str>,
        fits: fn(MessageKind) -> bool,
        what: &str,
        flag: &str,
        required: bool,
    ) -> Result<Option<String>, BagError> {
        if let Some(name) = named {
            let Some(t) = self.topics.iter().find(|t| t.topic == name) else {
                return Err(self.topics_error(format!("no topic {name}")));
            };
            if !fits(t.kind) {
                return Err(self.topics_error(format!("{name} is a {}, not {what}", t.msg_type)));
            }
            return Ok(Some(name.to_string()));
        }
        let found: Vec<&TopicInfo> = self.topics.iter().filter(|t| fits(t.kind)).collect();
        match found.as_slice() {
            [one] => Ok(Some(one.topic.clone())),
            [] if !required => Ok(None),
            [] => Err(self.topics_error(format!("no {what} topic"))),
            _ if !required => Ok(None),
            many => Err(self.topics_error(format!(
                "{} {what} topics ({}): choose one ({flag})",
                many.len(),
                many.iter()
                    .map(|t| t.topic.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))),
        }
    }

    /// Chooses the topics to read: each named one must exist and be of its kind; an unnamed
    /// image or IMU topic is the only one of its kind in the recording, else an error
    /// ([`BagError::Topics`], listing what the recording holds); an unnamed pose topic is the
    /// only `PoseStamped`/`Odometry` topic if there is exactly one, else none.
    pub fn select(
        &self,
        image: Option<&str>,
        imu: Option<&str>,
        pose: Option<&str>,
    ) -> Result<Selection, BagError> {
        Ok(Selection {
            image: self.pick(
                image,
                MessageKind::is_image,
                "image (sensor_msgs/Image or CompressedImage)",
                "--image-topic",
                true,
            )?,
            imu: self.pick(
                imu,
                |k| k == MessageKind::Imu,
                "IMU (sensor_msgs/Imu)",
                "--imu-topic",
                true,
            )?,
            pose: self.pick(
                pose,
                MessageKind::is_pose,
                "pose (geometry_msgs/PoseStamped or nav_msgs/Odometry)",
                "--gt-topic",
                false,
            )?,
        })
    }

    /// Reads the topics of `sel` from the start, as events in stamp order. Checks first that
    /// each exists, is of its kind and is encoded in a way this reader decodes, and that a
    /// counted image or IMU topic is not empty.
    pub fn events(&self, sel: &Selection) -> Result<Events, BagError> {
        let roles = [
            (&sel.image, Role::Image),
            (&sel.imu, Role::Imu),
            (&sel.pose, Role::Pose),
        ];
        let mut slots = Vec::new();
        for (name, role) in roles {
            let Some(name) = name else { continue };
            let Some(t) = self.topics.iter().find(|t| &t.topic == name) else {
                return Err(self.topics_error(format!("no topic {name}")));
            };
            let fits = match role {
                Role::Image => t.kind.is_image(),
                Role::Imu => t.kind == MessageKind::Imu,
                Role::Pose => t.kind.is_pose(),
            };
            if !fits {
                return Err(self.topics_error(format!(
                    "{name} is a {}, which is not read as {role:?}",
                    t.msg_type
                )));
            }
            if !matches!(t.encoding.as_str(), "cdr" | "ros1") {
                return Err(self.topics_error(format!(
                    "{name} is encoded as {:?}; this reader decodes cdr and ros1",
                    t.encoding
                )));
            }
            if t.count == Some(0) && role != Role::Pose {
                return Err(BagError::EmptyTopic {
                    path: self.path.clone(),
                    topic: name.clone(),
                    truncated: self.truncation.is_some(),
                });
            }
            slots.push(Slot {
                topic: name.clone(),
                kind: t.kind,
                role,
                last: None,
                latest: f64::NEG_INFINITY,
                count: 0,
            });
        }
        let want = slots.iter().map(|s| s.topic.clone()).collect();
        let stream = Self::stream(
            self.format,
            &self.input,
            Some(want),
            self.opts.max_record_bytes,
        )?;
        Ok(Events {
            path: self.path.clone(),
            stream,
            slots,
            map: Vec::new(),
            heap: BinaryHeap::new(),
            seq: 0,
            buffered: 0,
            newest: f64::NEG_INFINITY,
            released: f64::NEG_INFINITY,
            summary: ReadSummary::default(),
            opts: self.opts.clone(),
            total: self.total,
            error: None,
            finished: false,
            checked_empty: false,
        })
    }
}

fn merge_topics(acc: &mut Vec<TopicInfo>, more: Vec<TopicInfo>) {
    for t in more {
        match acc.iter_mut().find(|a| a.topic == t.topic) {
            Some(a) => a.count = a.count.zip(t.count).map(|(x, y)| x + y),
            None => acc.push(t),
        }
    }
}

/// One thing a recording says, at its time.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// An IMU sample (`[ax, ay, az, wx, wy, wz]` in the IMU's frame).
    Imu(ImuSample),
    /// A camera frame, 8-bit grey or RGB ([`crate::resize::as_frame`] lends it as a
    /// `vio_data::Frame`).
    Frame {
        /// Its stamp, seconds.
        time: f64,
        /// The pixels.
        frame: Image,
    },
    /// A ground-truth pose, as the topic gives it (its parent frame to the child's).
    Pose {
        /// Its stamp, seconds.
        time: f64,
        /// The pose.
        pose: Pose,
    },
}

impl Event {
    /// The event's time, seconds.
    pub fn time(&self) -> f64 {
        match self {
            Event::Imu(s) => s.time,
            Event::Frame { time, .. } | Event::Pose { time, .. } => *time,
        }
    }
}

/// What a read skipped and found, so far (complete once the events are exhausted).
#[derive(Clone, Debug, PartialEq, Default)]
#[non_exhaustive]
pub struct ReadSummary {
    /// Frames delivered.
    pub frames: u64,
    /// IMU samples delivered.
    pub imu: u64,
    /// Poses delivered.
    pub poses: u64,
    /// IMU samples skipped for a NaN or infinite value.
    pub nan_imu: u64,
    /// Messages skipped for repeating the stamp of the one before on their topic.
    pub repeated: u64,
    /// Messages skipped for arriving after later events were released (out of stamp order
    /// across topics by more than the reorder window).
    pub late: u64,
    /// Poses skipped for a non-finite value or a quaternion of zero norm.
    pub bad_poses: u64,
    /// The longest interval between consecutive IMU samples: `(stamp before it, length)`,
    /// seconds.
    pub largest_imu_gap: Option<(f64, f64)>,
    /// Where the recording is cut short, if it is.
    pub truncation: Option<Truncation>,
}

/// How far a read has come.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// Bytes of the recording read.
    pub read: u64,
    /// Bytes in the recording.
    pub total: u64,
}

impl Progress {
    /// `read / total`, 0 to 1.
    pub fn fraction(&self) -> f64 {
        if self.total == 0 {
            1.0
        } else {
            (self.read as f64 / self.total as f64).min(1.0)
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Image,
    Imu,
    Pose,
}

impl Role {
    /// Order at equal stamps: IMU, poses, frames.
    fn rank(self) -> u8 {
        match self {
            Role::Imu => 0,
            Role::Pose => 1,
            Role::Image => 2,
        }
    }
}

struct Slot {
    topic: String,
    kind: MessageKind,
    role: Role,
    /// The last accepted stamp.
    last: Option<Stamp>,
    /// The last accepted time, seconds (what the merge waits for).
    latest: f64,
    count: u64,
}

struct Pending {
    time: f64,
    rank: u8,
    seq: u64,
    event: Event,
}

impl PartialEq for Pending {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == std::cmp::Ordering::Equal
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Pending {
    /// Reversed, so that the max-heap pops the earliest.
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.time
            .total_cmp(&self.time)
            .then(o.rank.cmp(&self.rank))
            .then(o.seq.cmp(&self.seq))
    }
}

/// The events of a recording's selected topics in stamp order (an iterator of
/// `Result<Event, BagError>`; after an error it ends).
pub struct Events {
    path: PathBuf,
    stream: Box<dyn RawStream>,
    slots: Vec<Slot>,
    /// Stream topic index -> slot.
    map: Vec<Option<usize>>,
    heap: BinaryHeap<Pending>,
    seq: u64,
    /// Frame bytes in the heap.
    buffered: usize,
    newest: f64,
    released: f64,
    summary: ReadSummary,
    opts: ReadOptions,
    total: u64,
    error: Option<BagError>,
    finished: bool,
    checked_empty: bool,
}

impl Events {
    /// Bytes read of the recording's total.
    pub fn progress(&self) -> Progress {
        Progress {
            read: self.stream.bytes_read().min(self.total),
            total: self.total,
        }
    }

    /// What was skipped and found so far.
    pub fn summary(&self) -> ReadSummary {
        let mut s = self.summary.clone();
        s.truncation = self.stream.truncation().cloned();
        s
    }

    /// Reads one message into the reorder buffer; `false` at the end.
    fn pull(&mut self) -> Result<bool, BagError> {
        let Events {
            stream,
            slots,
            map,
            summary,
            opts,
            path,
            ..
        } = self;
        let Some(raw) = stream.next_msg()? else {
            return Ok(false);
        };
        if map.len() <= raw.topic {
            map.resize(raw.topic + 1, None);
        }
        let slot_i = match map[raw.topic] {
            Some(s) => s,
            None => {
                let Some(s) = slots.iter().position(|s| s.topic == raw.name) else {
                    return Ok(true);
                };
                map[raw.topic] = Some(s);
                s
            }
        };
        let slot = &mut slots[slot_i];
        let Some((time, event)) = decode(path, slot, &raw, opts, summary)? else {
            return Ok(true);
        };
        let rank = slot.role.rank();
        slot.latest = slot.latest.max(time);
        slot.count += 1;
        if time < self.released {
            self.summary.late += 1;
            return Ok(true);
        }
        if let Event::Frame { frame, .. } = &event {
            self.buffered += frame.data.len();
        }
        self.newest = self.newest.max(time);
        self.seq += 1;
        self.heap.push(Pending {
            time,
            rank,
            seq: self.seq,
            event,
        });
        Ok(true)
    }

    /// The earliest buffered event, if it may go out.
    fn pop_ready(&mut self) -> Option<Event> {
        let top = self.heap.peek()?;
        let ready = self.finished
            || self.buffered > self.opts.max_buffered_bytes
            || self.newest - top.time > self.opts.reorder_window
            || self.slots.iter().all(|s| s.latest >= top.time);
        if !ready {
            return None;
        }
        let p = self.heap.pop()?;
        self.released = self.released.max(p.time);
        match &p.event {
            Event::Frame { frame, .. } => {
                self.buffered -= frame.data.len();
                self.summary.frames += 1;
            }
            Event::Imu(_) => self.summary.imu += 1,
            Event::Pose { .. } => self.summary.poses += 1,
        }
        Some(p.event)
    }
}

/// Decodes a message of `slot`, checks it, and gives its event (`None`: skipped, counted).
fn decode(
    path: &Path,
    slot: &mut Slot,
    raw: &RawMsg<'_>,
    opts: &ReadOptions,
    summary: &mut ReadSummary,
) -> Result<Option<(f64, Event)>, BagError> {
    let log = Stamp::from_nanos(raw.log_time);
    let (topic, kind_name) = (slot.topic.clone(), slot.kind_name());
    let msg_err = |msg: String| BagError::Message {
        path: path.into(),
        topic: topic.clone(),
        time: log.to_secs(),
        msg,
    };
    let Some(wire) = raw.wire else {
        return Err(msg_err(
            "a message encoding this reader does not decode".into(),
        ));
    };
    let bad = |e: msg::ImageError, time: f64| match e {
        msg::ImageError::Encoding(encoding) => BagError::Encoding {
            path: path.into(),
            topic: topic.clone(),
            time,
            encoding,
        },
        e => BagError::Message {
            path: path.into(),
            topic: topic.clone(),
            time,
            msg: e.to_string(),
        },
    };
    let stamp_of = |h: &msg::Header| match opts.stamps {
        StampSource::Header => h.stamp,
        StampSource::LogTime => log,
    };
    let wire_err = |e: wire::WireError| msg_err(format!("{kind_name}: {e}"));
    match slot.kind {
        MessageKind::Imu => {
            let m = msg::decode_imu(raw.data, wire).map_err(wire_err)?;
            let stamp = stamp_of(&m.header);
            let t = stamp.to_secs();
            let a = m.linear_acceleration;
            let w = m.angular_velocity;
            let s = ImuSample::new(t, [a[0], a[1], a[2], w[0], w[1], w[2]].map(|v| v as f32));
            if !s.is_finite() {
                summary.nan_imu += 1;
                return Ok(None);
            }
            let prev = slot.last.map(Stamp::to_secs);
            if !check_order(path, slot, stamp, summary)? {
                return Ok(None);
            }
            if let Some(p) = prev {
                if summary.largest_imu_gap.is_none_or(|(_, g)| t - p > g) {
                    summary.largest_imu_gap = Some((p, t - p));
                }
            }
            Ok(Some((t, Event::Imu(s))))
        }
        MessageKind::Image => {
            let m = msg::decode_image(raw.data, wire).map_err(wire_err)?;
            let stamp = stamp_of(&m.header);
            if !check_order(path, slot, stamp, summary)? {
                return Ok(None);
            }
            let t = stamp.to_secs();
            let frame = msg::raw_to_frame(&m, opts.max_pixels).map_err(|e| bad(e, t))?;
            Ok(Some((t, Event::Frame { time: t, frame })))
        }
        MessageKind::CompressedImage => {
            let m = msg::decode_compressed_image(raw.data, wire).map_err(wire_err)?;
            let stamp = stamp_of(&m.header);
            if !check_order(path, slot, stamp, summary)? {
                return Ok(None);
            }
            let t = stamp.to_secs();
            let frame = msg::decode_compressed(&m.format, m.data, opts.max_pixels)
                .map_err(|e| bad(e, t))?;
            Ok(Some((t, Event::Frame { time: t, frame })))
        }
        MessageKind::PoseStamped | MessageKind::Odometry => {
            let m = if slot.kind == MessageKind::Odometry {
                msg::decode_odometry(raw.data, wire)
            } else {
                msg::decode_pose_stamped(raw.data, wire)
            }
            .map_err(wire_err)?;
            let [x, y, z, w] = m.orientation;
            let q = unit_quat([w, x, y, z]).filter(|_| m.position.iter().all(|v| v.is_finite()));
            let Some(q) = q else {
                summary.bad_poses += 1;
                return Ok(None);
            };
            let stamp = stamp_of(&m.header);
            if !check_order(path, slot, stamp, summary)? {
                return Ok(None);
            }
            let t = stamp.to_secs();
            let pose = Pose {
                r: quat_to_rot(q),
                t: m.position,
            };
            Ok(Some((t, Event::Pose { time: t, pose })))
        }
        MessageKind::Other => Ok(None),
    }
}

/// Whether `stamp` goes on from the topic's last one: `false` (counted) when it repeats it, an
/// error when it is earlier.
fn check_order(
    path: &Path,
    slot: &mut Slot,
    stamp: Stamp,
    summary: &mut ReadSummary,
) -> Result<bool, BagError> {
    if let Some(prev) = slot.last {
        if stamp < prev {
            return Err(BagError::StampBackwards {
                path: path.into(),
                topic: slot.topic.clone(),
                time: stamp.to_secs(),
                previous: prev.to_secs(),
            });
        }
        if stamp == prev {
            summary.repeated += 1;
            return Ok(false);
        }
    }
    slot.last = Some(stamp);
    Ok(true)
}

impl Slot {
    fn kind_name(&self) -> &'static str {
        self.kind.ros2_name().unwrap_or("message")
    }
}

impl Iterator for Events {
    type Item = Result<Event, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(ev) = self.pop_ready() {
                return Some(Ok(ev));
            }
            if self.finished {
                if let Some(e) = self.error.take() {
                    return Some(Err(e));
                }
                if !self.checked_empty {
                    self.checked_empty = true;
                    if let Some(s) = self
                        .slots
                        .iter()
                        .find(|s| s.count == 0 && s.role != Role::Pose)
                    {
                        return Some(Err(BagError::EmptyTopic {
                            path: self.path.clone(),
                            topic: s.topic.clone(),
                            truncated: self.stream.truncation().is_some(),
                        }));
                    }
                }
                return None;
            }
            match self.pull() {
                Ok(true) => {}
                Ok(false) => self.finished = true,
                Err(e) => {
                    // What was read before the error goes out first.
                    self.error = Some(e);
                    self.finished = true;
                    self.checked_empty = true;
                }
            }
        }
    }
}
