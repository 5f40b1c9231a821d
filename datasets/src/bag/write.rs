//! Bag writers, for the tests and the synthetic world: a ROS 2 bag (an MCAP file through the
//! `mcap` crate, `ros2msg` schemas with the message definitions, `cdr` channels; as a rosbag2
//! directory with its `metadata.yaml`, or a bare `.mcap`) and a ROS 1 bag of format 2.0
//! (chunks uncompressed, bz2 or lz4, with index data, connection and chunk info records), of
//! images (raw, JPEG or PNG), IMU samples and poses. Log times are the stamps.

use super::error::BagError;
use super::msg::{self, Header, MessageKind, Stamp};
use super::ros1::{put_field, put_record, MAGIC as ROS1_MAGIC};
use super::wire::Wire;
use crate::image::Image;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use vio_data::pose::Pose;
use vio_data::ImuSample;

/// How a writer stores a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ImageCodec {
    /// `sensor_msgs/Image`, `rgb8` (or `mono8` for a grey frame).
    Rgb8,
    /// `sensor_msgs/Image`, `bgr8` (or `mono8`), as OpenCV drivers publish.
    Bgr8,
    /// `sensor_msgs/CompressedImage`, a JPEG of this quality (1-100).
    Jpeg(u8),
    /// `sensor_msgs/CompressedImage`, a PNG.
    Png,
}

/// What every bag writer writes: each message encoded in the bag's wire format, then written
/// on its topic.
pub trait BagWrite {
    /// The bag's serialization.
    fn wire(&self) -> Wire;
    /// The file written, for errors.
    fn file(&self) -> &Path;
    /// Writes one encoded message of `kind` on `topic` at `time` (s).
    fn write_message(
        &mut self,
        topic: &str,
        kind: MessageKind,
        time: f64,
        data: &[u8],
    ) -> Result<(), BagError>;
    /// Writes `frame` on `topic` at `time` (s) in `codec`.
    fn write_image(
        &mut self,
        topic: &str,
        time: f64,
        frame: &Image,
        codec: ImageCodec,
        frame_id: &str,
    ) -> Result<(), BagError> {
        let (kind, data) = encode(codec, time, frame, frame_id, self.wire())
            .map_err(|e| with_topic(e, self.file(), topic, time))?;
        self.write_message(topic, kind, time, &data)
    }
    /// Writes an IMU sample on `topic` (its time is the stamp).
    fn write_imu(
        &mut self,
        topic: &str,
        sample: &ImuSample,
        frame_id: &str,
    ) -> Result<(), BagError> {
        let data = imu_msg(sample, frame_id, self.wire());
        self.write_message(topic, MessageKind::Imu, sample.time, &data)
    }
    /// Writes a `geometry_msgs/PoseStamped` on `topic` at `time`.
    fn write_pose(
        &mut self,
        topic: &str,
        time: f64,
        pose: &Pose,
        frame_id: &str,
    ) -> Result<(), BagError> {
        let data = pose_msg(time, pose, frame_id, self.wire());
        self.write_message(topic, MessageKind::PoseStamped, time, &data)
    }
    /// Writes the index or summary and closes the bag.
    fn finish(self: Box<Self>) -> Result<(), BagError>;
}

/// One message to write: its kind and bytes.
fn encode(
    kind_of: ImageCodec,
    time: f64,
    frame: &Image,
    frame_id: &str,
    wire: Wire,
) -> Result<(MessageKind, Vec<u8>), BagError> {
    let header = Header {
        stamp: Stamp::from_secs(time),
        frame_id: frame_id.into(),
    };
    let invalid = |e: msg::ImageError| BagError::Unrecognised {
        path: PathBuf::from("<frame>"),
        msg: e.to_string(),
    };
    if frame.data.len() != frame.width * frame.height * frame.channels
        || !matches!(frame.channels, 1 | 3)
    {
        return Err(invalid(msg::ImageError::Invalid(format!(
            "a {} x {} x {} frame of {} bytes",
            frame.width,
            frame.height,
            frame.channels,
            frame.data.len()
        ))));
    }
    Ok(match kind_of {
        ImageCodec::Rgb8 | ImageCodec::Bgr8 => {
            let grey = frame.channels == 1;
            let data: Vec<u8> = if !grey && kind_of == ImageCodec::Bgr8 {
                frame
                    .data
                    .chunks_exact(3)
                    .flat_map(|p| [p[2], p[1], p[0]])
                    .collect()
            } else {
                frame.data.clone()
            };
            let encoding = match (grey, kind_of) {
                (true, _) => "mono8",
                (false, ImageCodec::Rgb8) => "rgb8",
                _ => "bgr8",
            };
            let m = msg::RawImage {
                header,
                height: frame.height as u32,
                width: frame.width as u32,
                encoding: encoding.into(),
                is_bigendian: false,
                step: (frame.width * frame.channels) as u32,
                data: &data,
            };
            (MessageKind::Image, msg::encode_image(&m, wire))
        }
        ImageCodec::Jpeg(_) | ImageCodec::Png => {
            let (bytes, codec) = if let ImageCodec::Jpeg(q) = kind_of {
                (msg::encode_jpeg(frame, q).map_err(invalid)?, "jpeg")
            } else {
                (msg::encode_png(frame).map_err(invalid)?, "png")
            };
            let enc = if frame.channels == 1 { "mono8" } else { "bgr8" };
            let m = msg::CompressedImage {
                header,
                format: format!("{enc}; {codec} compressed {enc}"),
                data: &bytes,
            };
            (
                MessageKind::CompressedImage,
                msg::encode_compressed_image(&m, wire),
            )
        }
    })
}

fn imu_msg(s: &ImuSample, frame_id: &str, wire: Wire) -> Vec<u8> {
    let [ax, ay, az, wx, wy, wz] = s.values.map(|v| v as f64);
    msg::encode_imu(
        &msg::Imu {
            header: Header {
                stamp: Stamp::from_secs(s.time),
                frame_id: frame_id.into(),
            },
            orientation: [0.0; 4],
            angular_velocity: [wx, wy, wz],
            linear_acceleration: [ax, ay, az],
        },
        wire,
    )
}

fn pose_msg(time: f64, p: &Pose, frame_id: &str, wire: Wire) -> Vec<u8> {
    let [w, x, y, z] = p.quaternion();
    msg::encode_pose_stamped(
        &msg::PoseMsg {
            header: Header {
                stamp: Stamp::from_secs(time),
                frame_id: frame_id.into(),
            },
            position: p.t,
            orientation: [x, y, z, w],
        },
        wire,
    )
}

fn check_time(path: &Path, topic: &str, t: f64) -> Result<(), BagError> {
    if !(t.is_finite() && (0.0..4.0e9).contains(&t)) {
        return Err(BagError::Message {
            path: path.into(),
            topic: topic.into(),
            time: t,
            msg: "a stamp must be finite, 0 to 4e9 s".into(),
        });
    }
    Ok(())
}

/// The MCAP chunk compression of a [`McapWriter`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum McapCompression {
    /// Chunks stored as they are.
    #[default]
    None,
    /// zstd chunks (rosbag2's default).
    Zstd,
    /// lz4 chunks.
    Lz4,
}

struct Channel {
    id: u16,
    kind: MessageKind,
    count: u64,
}

/// Writes a ROS 2 bag: an MCAP file, in a rosbag2 directory with `metadata.yaml` when made
/// with [`McapWriter::create_dir`].
pub struct McapWriter {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    dir: Option<PathBuf>,
    channels: HashMap<String, Channel>,
    schemas: HashMap<MessageKind, u16>,
    order: Vec<String>,
    sequence: u32,
    bounds: Option<(u64, u64)>,
}

impl McapWriter {
    /// A bare `.mcap` file at `path`.
    pub fn create(path: &Path, compression: McapCompression) -> Result<McapWriter, BagError> {
        let file = File::create(path).map_err(|e| BagError::io(path, e))?;
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library("ulvio")
            .compression(match compression {
                McapCompression::None => None,
                McapCompression::Zstd => Some(mcap::Compression::Zstd),
                McapCompression::Lz4 => Some(mcap::Compression::Lz4),
            });
        let writer = opts
            .create(BufWriter::new(file))
            .map_err(|e| BagError::format(path, None, format!("MCAP writer: {e}")))?;
        Ok(McapWriter {
            writer,
            path: path.into(),
            dir: None,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            order: Vec::new(),
            sequence: 0,
            bounds: None,
        })
    }

    /// A rosbag2 directory at `dir` (made if missing): `<name>_0.mcap` and, on
    /// [`BagWrite::finish`], `metadata.yaml`.
    pub fn create_dir(dir: &Path, compression: McapCompression) -> Result<McapWriter, BagError> {
        std::fs::create_dir_all(dir).map_err(|e| BagError::io(dir, e))?;
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "bag".into());
        let mut w = McapWriter::create(&dir.join(format!("{name}_0.mcap")), compression)?;
        w.dir = Some(dir.into());
        Ok(w)
    }

    fn err(&self, e: mcap::McapError) -> BagError {
        BagError::format(&self.path, None, format!("MCAP writer: {e}"))
    }

    fn channel(&mut self, topic: &str, kind: MessageKind) -> Result<u16, BagError> {
        if let Some(c) = self.channels.get(topic) {
            if c.kind != kind {
                return Err(BagError::Message {
                    path: self.path.clone(),
                    topic: topic.into(),
                    time: 0.0,
                    msg: format!("written as {:?} before, now {kind:?}", c.kind),
                });
            }
            return Ok(c.id);
        }
        let schema = match self.schemas.get(&kind) {
            Some(&s) => s,
            None => {
                let name = kind.ros2_name().expect("the writers write known kinds");
                let text = msg::definition_text(kind, Wire::Cdr).expect("known kinds");
                let s = self
                    .writer
                    .add_schema(name, "ros2msg", text.as_bytes())
                    .map_err(|e| self.err(e))?;
                self.schemas.insert(kind, s);
                s
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), String::new());
        let id = self
            .writer
            .add_channel(schema, topic, "cdr", &meta)
            .map_err(|e| self.err(e))?;
        self.channels
            .insert(topic.into(), Channel { id, kind, count: 0 });
        self.order.push(topic.into());
        Ok(id)
    }

    fn write(
        &mut self,
        topic: &str,
        kind: MessageKind,
        time: f64,
        data: &[u8],
    ) -> Result<(), BagError> {
        check_time(&self.path, topic, time)?;
        let id = self.channel(topic, kind)?;
        let t = Stamp::from_secs(time).to_nanos();
        self.sequence += 1;
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: self.sequence,
                    log_time: t,
                    publish_time: t,
                },
                data,
            )
            .map_err(|e| self.err(e))?;
        if let Some(c) = self.channels.get_mut(topic) {
            c.count += 1;
        }
        self.bounds = Some(match self.bounds {
            None => (t, t),
            Some((a, b)) => (a.min(t), b.max(t)),
        });
        Ok(())
    }

    fn metadata_yaml(&self) -> String {
        let (start, end) = self.bounds.unwrap_or((0, 0));
        let file = self
            .path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let total: u64 = self.channels.values().map(|c| c.count).sum();
        let mut y = String::new();
        y.push_str("rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n");
        y.push_str(&format!(
            "  duration:\n    nanoseconds: {}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n",
            end - start
        ));
        y.push_str(&format!(
            "  message_count: {total}\n  topics_with_message_count:\n"
        ));
        for t in &self.order {
            let c = &self.channels[t];
            y.push_str(&format!(
                "    - topic_metadata:\n        name: {t}\n        type: {}\n        \
                 serialization_format: cdr\n        offered_qos_profiles: ''\n      \
                 message_count: {}\n",
                c.kind.ros2_name().unwrap_or(""),
                c.count
            ));
        }
        y.push_str("  compression_format: ''\n  compression_mode: ''\n");
        y.push_str(&format!("  relative_file_paths:\n    - {file}\n"));
        y.push_str(&format!(
            "  files:\n    - path: {file}\n      starting_time:\n        nanoseconds_since_epoch: \
             {start}\n      duration:\n        nanoseconds: {}\n      message_count: {total}\n",
            end - start
        ));
        y
    }
}

impl BagWrite for McapWriter {
    fn wire(&self) -> Wire {
        Wire::Cdr
    }

    fn file(&self) -> &Path {
        &self.path
    }

    fn write_message(
        &mut self,
        topic: &str,
        kind: MessageKind,
        time: f64,
        data: &[u8],
    ) -> Result<(), BagError> {
        self.write(topic, kind, time, data)
    }

    fn finish(mut self: Box<Self>) -> Result<(), BagError> {
        self.writer.finish().map_err(|e| self.err(e))?;
        if let Some(dir) = &self.dir {
            let yaml = dir.join("metadata.yaml");
            std::fs::write(&yaml, self.metadata_yaml()).map_err(|e| BagError::io(&yaml, e))?;
        }
        Ok(())
    }
}

fn with_topic(e: BagError, path: &Path, topic: &str, time: f64) -> BagError {
    match e {
        BagError::Unrecognised { msg, .. } => BagError::Message {
            path: path.into(),
            topic: topic.into(),
            time,
            msg,
        },
        e => e,
    }
}

/// The chunk compression of a [`Ros1Writer`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Ros1Compression {
    /// `none`: chunks stored as they are (rosbag's default).
    #[default]
    None,
    /// `bz2`.
    Bz2,
    /// `lz4` (LZ4 frames, as `roslz4` writes them).
    Lz4,
}

struct Conn {
    id: u32,
    topic: String,
    kind: MessageKind,
    /// The connection record's data (its connection header).
    header: Vec<u8>,
}

/// Writes a ROS 1 bag of format 2.0.
pub struct Ros1Writer {
    out: BufWriter<File>,
    path: PathBuf,
    compression: Ros1Compression,
    conns: Vec<Conn>,
    by_topic: HashMap<String, usize>,
    /// The open chunk's records, and per connection its index entries (time, offset).
    chunk: Vec<u8>,
    chunk_index: BTreeMap<u32, Vec<(u64, u32)>>,
    chunk_bounds: Option<(u64, u64)>,
    /// Connections already written into some chunk.
    written: Vec<bool>,
    /// Per chunk: position, start and end times, messages per connection.
    chunk_infos: Vec<(u64, u64, u64, BTreeMap<u32, u32>)>,
    /// Chunks are closed past this many bytes (rosbag's default: 768 KiB).
    threshold: usize,
}

/// A ROS 1 time field (`sec` low, `nsec` high) of a stamp.
fn ros1_time(s: Stamp) -> u64 {
    (s.sec.clamp(0, u32::MAX as i64) as u64) | ((s.nanosec as u64) << 32)
}

impl Ros1Writer {
    /// A bag at `path` with chunks compressed as `compression`.
    pub fn create(path: &Path, compression: Ros1Compression) -> Result<Ros1Writer, BagError> {
        let file = File::create(path).map_err(|e| BagError::io(path, e))?;
        let mut w = Ros1Writer {
            out: BufWriter::new(file),
            path: path.into(),
            compression,
            conns: Vec::new(),
            by_topic: HashMap::new(),
            chunk: Vec::new(),
            chunk_index: BTreeMap::new(),
            chunk_bounds: None,
            written: Vec::new(),
            chunk_infos: Vec::new(),
            threshold: 768 << 10,
        };
        w.put(ROS1_MAGIC)?;
        let header = w.bag_header(0, 0, 0);
        w.put(&header)?;
        Ok(w)
    }

    /// Closes chunks past `bytes` (smaller chunks for tests of chunk boundaries).
    pub fn with_chunk_threshold(mut self, bytes: usize) -> Self {
        self.threshold = bytes.max(1);
        self
    }

    fn io(&self, e: std::io::Error) -> BagError {
        BagError::io(&self.path, e)
    }

    fn put(&mut self, b: &[u8]) -> Result<(), BagError> {
        self.out
            .write_all(b)
            .map_err(|e| BagError::io(&self.path, e))
    }

    fn pos(&mut self) -> Result<u64, BagError> {
        self.out.stream_position().map_err(|e| self.io(e))
    }

    /// The bag header record, padded to 4096 bytes as rosbag writes it.
    fn bag_header(&self, index_pos: u64, conns: u32, chunks: u32) -> Vec<u8> {
        let mut h = Vec::new();
        put_field(&mut h, "index_pos", &index_pos.to_le_bytes());
        put_field(&mut h, "conn_count", &conns.to_le_bytes());
        put_field(&mut h, "chunk_count", &chunks.to_le_bytes());
        put_field(&mut h, "op", &[0x03]);
        let pad = 4096 - 8 - h.len();
        let mut r = Vec::new();
        put_record(&mut r, &h, &vec![b' '; pad]);
        r
    }

    fn conn_record(c: &Conn) -> Vec<u8> {
        let mut h = Vec::new();
        put_field(&mut h, "op", &[0x07]);
        put_field(&mut h, "conn", &c.id.to_le_bytes());
        put_field(&mut h, "topic", c.topic.as_bytes());
        let mut r = Vec::new();
        put_record(&mut r, &h, &c.header);
        r
    }

    fn conn(&mut self, topic: &str, kind: MessageKind) -> Result<usize, BagError> {
        if let Some(&i) = self.by_topic.get(topic) {
            if self.conns[i].kind != kind {
                return Err(BagError::Message {
                    path: self.path.clone(),
                    topic: topic.into(),
                    time: 0.0,
                    msg: format!("written as {:?} before, now {kind:?}", self.conns[i].kind),
                });
            }
            return Ok(i);
        }
        let mut header = Vec::new();
        put_field(&mut header, "topic", topic.as_bytes());
        put_field(
            &mut header,
            "type",
            kind.ros1_name().expect("known kinds").as_bytes(),
        );
        put_field(
            &mut header,
            "md5sum",
            msg::ros1_md5(kind).expect("known kinds").as_bytes(),
        );
        put_field(
            &mut header,
            "message_definition",
            msg::definition_text(kind, Wire::Ros1)
                .expect("known kinds")
                .as_bytes(),
        );
        put_field(&mut header, "callerid", b"/ulvio");
        put_field(&mut header, "latching", b"0");
        let i = self.conns.len();
        self.conns.push(Conn {
            id: i as u32,
            topic: topic.into(),
            kind,
            header,
        });
        self.written.push(false);
        self.by_topic.insert(topic.into(), i);
        Ok(i)
    }

    fn write(
        &mut self,
        topic: &str,
        kind: MessageKind,
        time: f64,
        data: &[u8],
    ) -> Result<(), BagError> {
        check_time(&self.path, topic, time)?;
        let i = self.conn(topic, kind)?;
        if !self.written[i] {
            let rec = Self::conn_record(&self.conns[i]);
            self.chunk.extend_from_slice(&rec);
            self.written[i] = true;
        }
        let stamp = Stamp::from_secs(time);
        let t = ros1_time(stamp);
        let id = self.conns[i].id;
        let offset = self.chunk.len() as u32;
        let mut h = Vec::new();
        put_field(&mut h, "op", &[0x02]);
        put_field(&mut h, "conn", &id.to_le_bytes());
        put_field(&mut h, "time", &t.to_le_bytes());
        put_record(&mut self.chunk, &h, data);
        self.chunk_index.entry(id).or_default().push((t, offset));
        let ns = stamp.to_nanos();
        self.chunk_bounds = Some(match self.chunk_bounds {
            None => (ns, ns),
            Some((a, b)) => (a.min(ns), b.max(ns)),
        });
        if self.chunk.len() >= self.threshold {
            self.close_chunk()?;
        }
        Ok(())
    }

    fn close_chunk(&mut self) -> Result<(), BagError> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let chunk_pos = self.pos()?;
        let (name, data) = match self.compression {
            Ros1Compression::None => ("none", std::mem::take(&mut self.chunk)),
            Ros1Compression::Bz2 => {
                let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
                e.write_all(&self.chunk).map_err(|e| self.io(e))?;
                ("bz2", e.finish().map_err(|e| self.io(e))?)
            }
            Ros1Compression::Lz4 => {
                let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
                e.write_all(&self.chunk).map_err(|e| self.io(e))?;
                let out = e
                    .finish()
                    .map_err(|e| BagError::format(&self.path, None, format!("lz4 chunk: {e}")))?;
                ("lz4", out)
            }
        };
        let size = if self.compression == Ros1Compression::None {
            data.len()
        } else {
            self.chunk.len()
        };
        self.chunk.clear();
        let mut h = Vec::new();
        put_field(&mut h, "op", &[0x05]);
        put_field(&mut h, "compression", name.as_bytes());
        put_field(&mut h, "size", &(size as u32).to_le_bytes());
        let mut r = Vec::new();
        put_record(&mut r, &h, &data);
        self.put(&r)?;
        let mut counts = BTreeMap::new();
        for (conn, entries) in std::mem::take(&mut self.chunk_index) {
            let mut h = Vec::new();
            put_field(&mut h, "op", &[0x04]);
            put_field(&mut h, "ver", &1u32.to_le_bytes());
            put_field(&mut h, "conn", &conn.to_le_bytes());
            put_field(&mut h, "count", &(entries.len() as u32).to_le_bytes());
            let mut d = Vec::with_capacity(entries.len() * 12);
            for (t, off) in &entries {
                d.extend_from_slice(&t.to_le_bytes());
                d.extend_from_slice(&off.to_le_bytes());
            }
            let mut r = Vec::new();
            put_record(&mut r, &h, &d);
            self.put(&r)?;
            counts.insert(conn, entries.len() as u32);
        }
        let (a, b) = self.chunk_bounds.take().unwrap_or((0, 0));
        self.chunk_infos.push((chunk_pos, a, b, counts));
        Ok(())
    }
}

impl BagWrite for Ros1Writer {
    fn wire(&self) -> Wire {
        Wire::Ros1
    }

    fn file(&self) -> &Path {
        &self.path
    }

    fn write_message(
        &mut self,
        topic: &str,
        kind: MessageKind,
        time: f64,
        data: &[u8],
    ) -> Result<(), BagError> {
        self.write(topic, kind, time, data)
    }

    fn finish(mut self: Box<Self>) -> Result<(), BagError> {
        self.close_chunk()?;
        let index_pos = self.pos()?;
        let chunks = self.chunk_infos.len() as u32;
        for i in 0..self.conns.len() {
            let r = Self::conn_record(&self.conns[i]);
            self.put(&r)?;
        }
        for (pos, a, b, counts) in std::mem::take(&mut self.chunk_infos) {
            let mut h = Vec::new();
            put_field(&mut h, "op", &[0x06]);
            put_field(&mut h, "ver", &1u32.to_le_bytes());
            put_field(&mut h, "chunk_pos", &pos.to_le_bytes());
            put_field(
                &mut h,
                "start_time",
                &ros1_time(Stamp::from_nanos(a)).to_le_bytes(),
            );
            put_field(
                &mut h,
                "end_time",
                &ros1_time(Stamp::from_nanos(b)).to_le_bytes(),
            );
            put_field(&mut h, "count", &(counts.len() as u32).to_le_bytes());
            let mut d = Vec::new();
            for (conn, n) in counts {
                d.extend_from_slice(&conn.to_le_bytes());
                d.extend_from_slice(&n.to_le_bytes());
            }
            let mut r = Vec::new();
            put_record(&mut r, &h, &d);
            self.put(&r)?;
        }
        let header = self.bag_header(index_pos, self.conns.len() as u32, chunks);
        self.out
            .seek(SeekFrom::Start(ROS1_MAGIC.len() as u64))
            .map_err(|e| self.io(e))?;
        self.put(&header)?;
        self.out.flush().map_err(|e| self.io(e))
    }
}
