//! The messages a recording is read for, in both wire formats: `std_msgs/Header`,
//! `sensor_msgs/Image`, `sensor_msgs/CompressedImage`, `sensor_msgs/Imu`,
//! `geometry_msgs/PoseStamped`, `nav_msgs/Odometry`; and the turning of image messages into
//! 8-bit frames.
//!
//! Only the fields this crate uses are kept; the others (covariances, the twist of an
//! odometry message) are read past or not at all. Decoding never allocates more than the
//! message holds.

use super::wire::{Reader, Wire, WireError, Writer};
use crate::image::{Image, MAX_PNG_PIXELS, MAX_PNG_SIDE};

/// A ROS time: whole seconds and nanoseconds (`builtin_interfaces/Time`, ROS 1's `time`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Stamp {
    /// Seconds (ROS 2's are signed 32-bit, ROS 1's unsigned).
    pub sec: i64,
    /// Nanoseconds, `0..1_000_000_000` in a well-formed stamp.
    pub nanosec: u32,
}

impl Stamp {
    /// Seconds as `f64` (`sec + nanosec * 1e-9`).
    pub fn to_secs(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// The stamp nearest to `t` seconds (rounded to the nanosecond; `t` finite).
    pub fn from_secs(t: f64) -> Stamp {
        let sec = t.floor();
        // `t - floor(t)` is exact, so the rounding is to the nanosecond of `t` itself.
        let mut ns = ((t - sec) * 1e9).round() as i64;
        let mut sec = sec as i64;
        if ns >= 1_000_000_000 {
            sec += 1;
            ns -= 1_000_000_000;
        }
        Stamp {
            sec,
            nanosec: ns as u32,
        }
    }

    /// Nanoseconds since the epoch (saturating), as MCAP's log times and ROS 1 record times
    /// count them.
    pub fn to_nanos(self) -> u64 {
        (self.sec.max(0) as u64)
            .saturating_mul(1_000_000_000)
            .saturating_add(self.nanosec as u64)
    }

    /// The stamp of `ns` nanoseconds since the epoch.
    pub fn from_nanos(ns: u64) -> Stamp {
        Stamp {
            sec: (ns / 1_000_000_000) as i64,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `std_msgs/Header`: the stamp and frame of a message (ROS 1's `seq` is read and dropped).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Header {
    /// When the data were taken.
    pub stamp: Stamp,
    /// The coordinate frame the data are in.
    pub frame_id: String,
}

/// What a message type is to this crate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum MessageKind {
    /// `sensor_msgs/Image`: raw pixels.
    Image,
    /// `sensor_msgs/CompressedImage`: a JPEG or PNG.
    CompressedImage,
    /// `sensor_msgs/Imu`.
    Imu,
    /// `geometry_msgs/PoseStamped` (ground truth).
    PoseStamped,
    /// `nav_msgs/Odometry` (ground truth; the pose part).
    Odometry,
    /// Anything else: listed, never decoded.
    Other,
}

impl MessageKind {
    /// The kind of a type name as ROS 2 (`sensor_msgs/msg/Image`) or ROS 1
    /// (`sensor_msgs/Image`) spells it.
    pub fn from_type(name: &str) -> MessageKind {
        let name = name.trim();
        let short = name.replacen("/msg/", "/", 1);
        match short.as_str() {
            "sensor_msgs/Image" => MessageKind::Image,
            "sensor_msgs/CompressedImage" => MessageKind::CompressedImage,
            "sensor_msgs/Imu" => MessageKind::Imu,
            "geometry_msgs/PoseStamped" => MessageKind::PoseStamped,
            "nav_msgs/Odometry" => MessageKind::Odometry,
            _ => MessageKind::Other,
        }
    }

    /// Whether messages of this kind are camera frames.
    pub fn is_image(self) -> bool {
        matches!(self, MessageKind::Image | MessageKind::CompressedImage)
    }

    /// Whether messages of this kind are poses (ground truth).
    pub fn is_pose(self) -> bool {
        matches!(self, MessageKind::PoseStamped | MessageKind::Odometry)
    }

    /// The ROS 2 type name (`pkg/msg/Type`), `None` for [`MessageKind::Other`].
    pub fn ros2_name(self) -> Option<&'static str> {
        Some(match self {
            MessageKind::Image => "sensor_msgs/msg/Image",
            MessageKind::CompressedImage => "sensor_msgs/msg/CompressedImage",
            MessageKind::Imu => "sensor_msgs/msg/Imu",
            MessageKind::PoseStamped => "geometry_msgs/msg/PoseStamped",
            MessageKind::Odometry => "nav_msgs/msg/Odometry",
            MessageKind::Other => return None,
        })
    }

    /// The ROS 1 type name (`pkg/Type`), `None` for [`MessageKind::Other`].
    pub fn ros1_name(self) -> Option<&'static str> {
        Some(match self {
            MessageKind::Image => "sensor_msgs/Image",
            MessageKind::CompressedImage => "sensor_msgs/CompressedImage",
            MessageKind::Imu => "sensor_msgs/Imu",
            MessageKind::PoseStamped => "geometry_msgs/PoseStamped",
            MessageKind::Odometry => "nav_msgs/Odometry",
            MessageKind::Other => return None,
        })
    }
}

/// `sensor_msgs/Image`, its pixels borrowed from the message.
#[derive(Clone, Debug, PartialEq)]
pub struct RawImage<'a> {
    /// Stamp and frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`mono8`, `bgr8`, ...).
    pub encoding: String,
    /// Whether 16-bit values are big endian.
    pub is_bigendian: bool,
    /// Bytes from one row's start to the next's (at least the row's pixel bytes).
    pub step: u32,
    /// `height * step` bytes.
    pub data: &'a [u8],
}

/// `sensor_msgs/CompressedImage`, its bytes borrowed from the message.
#[derive(Clone, Debug, PartialEq)]
pub struct CompressedImage<'a> {
    /// Stamp and frame.
    pub header: Header,
    /// `jpeg`, `png`, or image_transport's `bgr8; jpeg compressed bgr8` and the like.
    pub format: String,
    /// The compressed file's bytes.
    pub data: &'a [u8],
}

/// `sensor_msgs/Imu` (covariances dropped).
#[derive(Clone, Debug, PartialEq)]
pub struct Imu {
    /// Stamp and frame.
    pub header: Header,
    /// Orientation quaternion `[x, y, z, w]` (ROS order; often all zero when not estimated).
    pub orientation: [f64; 4],
    /// Angular rate `[x, y, z]`, rad/s.
    pub angular_velocity: [f64; 3],
    /// Specific force `[x, y, z]`, m/s^2, gravity included.
    pub linear_acceleration: [f64; 3],
}

/// A pose message (`geometry_msgs/PoseStamped`, or the pose of `nav_msgs/Odometry`).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseMsg {
    /// Stamp and frame.
    pub header: Header,
    /// Position `[x, y, z]`.
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]` (ROS order).
    pub orientation: [f64; 4],
}

fn header(r: &mut Reader<'_>) -> Result<Header, WireError> {
    let stamp = if r.is_ros1() {
        let _seq = r.u32("header.seq")?;
        Stamp {
            sec: r.u32("header.stamp.sec")? as i64,
            nanosec: r.u32("header.stamp.nsec")?,
        }
    } else {
        Stamp {
            sec: r.i32("header.stamp.sec")? as i64,
            nanosec: r.u32("header.stamp.nanosec")?,
        }
    };
    let frame_id = r.string("header.frame_id")?;
    Ok(Header { stamp, frame_id })
}

fn write_header(w: &mut Writer, h: &Header) {
    if w.is_ros1() {
        w.u32(0);
        w.u32(h.stamp.sec.clamp(0, u32::MAX as i64) as u32);
    } else {
        w.i32(h.stamp.sec.clamp(i32::MIN as i64, i32::MAX as i64) as i32);
    }
    w.u32(h.stamp.nanosec);
    w.string(&h.frame_id);
}

/// Decodes a `sensor_msgs/Image`.
pub fn decode_image(data: &[u8], wire: Wire) -> Result<RawImage<'_>, WireError> {
    let mut r = Reader::new(data, wire)?;
    Ok(RawImage {
        header: header(&mut r)?,
        height: r.u32("height")?,
        width: r.u32("width")?,
        encoding: r.string("encoding")?,
        is_bigendian: r.u8("is_bigendian")? != 0,
        step: r.u32("step")?,
        data: r.bytes("data")?,
    })
}

/// Encodes a `sensor_msgs/Image`.
pub fn encode_image(m: &RawImage<'_>, wire: Wire) -> Vec<u8> {
    let mut w = Writer::new(wire);
    write_header(&mut w, &m.header);
    w.u32(m.height);
    w.u32(m.width);
    w.string(&m.encoding);
    w.u8(m.is_bigendian as u8);
    w.u32(m.step);
    w.bytes(m.data);
    w.finish()
}

/// Decodes a `sensor_msgs/CompressedImage`.
pub fn decode_compressed_image(data: &[u8], wire: Wire) -> Result<CompressedImage<'_>, WireError> {
    let mut r = Reader::new(data, wire)?;
    Ok(CompressedImage {
        header: header(&mut r)?,
        format: r.string("format")?,
        data: r.bytes("data")?,
    })
}

/// Encodes a `sensor_msgs/CompressedImage`.
pub fn encode_compressed_image(m: &CompressedImage<'_>, wire: Wire) -> Vec<u8> {
    let mut w = Writer::new(wire);
    write_header(&mut w, &m.header);
    w.string(&m.format);
    w.bytes(m.data);
    w.finish()
}

/// Decodes a `sensor_msgs/Imu`.
pub fn decode_imu(data: &[u8], wire: Wire) -> Result<Imu, WireError> {
    let mut r = Reader::new(data, wire)?;
    let header = header(&mut r)?;
    let orientation = r.f64s::<4>("orientation")?;
    r.f64s::<9>("orientation_covariance")?;
    let angular_velocity = r.f64s::<3>("angular_velocity")?;
    r.f64s::<9>("angular_velocity_covariance")?;
    let linear_acceleration = r.f64s::<3>("linear_acceleration")?;
    r.f64s::<9>("linear_acceleration_covariance")?;
    Ok(Imu {
        header,
        orientation,
        angular_velocity,
        linear_acceleration,
    })
}

/// Encodes a `sensor_msgs/Imu`; the covariances are written as zeros except the first
/// element of the orientation's, -1 ("no orientation estimate", as REP 145 asks).
pub fn encode_imu(m: &Imu, wire: Wire) -> Vec<u8> {
    let mut w = Writer::new(wire);
    write_header(&mut w, &m.header);
    w.f64s(&m.orientation);
    let mut cov = [0.0; 9];
    cov[0] = -1.0;
    w.f64s(&cov);
    w.f64s(&m.angular_velocity);
    w.f64s(&[0.0; 9]);
    w.f64s(&m.linear_acceleration);
    w.f64s(&[0.0; 9]);
    w.finish()
}

fn pose_fields(r: &mut Reader<'_>) -> Result<([f64; 3], [f64; 4]), WireError> {
    Ok((
        r.f64s::<3>("pose.position")?,
        r.f64s::<4>("pose.orientation")?,
    ))
}

/// Decodes a `geometry_msgs/PoseStamped`.
pub fn decode_pose_stamped(data: &[u8], wire: Wire) -> Result<PoseMsg, WireError> {
    let mut r = Reader::new(data, wire)?;
    let header = header(&mut r)?;
    let (position, orientation) = pose_fields(&mut r)?;
    Ok(PoseMsg {
        header,
        position,
        orientation,
    })
}

/// Encodes a `geometry_msgs/PoseStamped`.
pub fn encode_pose_stamped(m: &PoseMsg, wire: Wire) -> Vec<u8> {
    let mut w = Writer::new(wire);
    write_header(&mut w, &m.header);
    w.f64s(&m.position);
    w.f64s(&m.orientation);
    w.finish()
}

/// Decodes the header and pose of a `nav_msgs/Odometry` (the covariance and twist after it
/// are not read).
pub fn decode_odometry(data: &[u8], wire: Wire) -> Result<PoseMsg, WireError> {
    let mut r = Reader::new(data, wire)?;
    let header = header(&mut r)?;
    let _child = r.string("child_frame_id")?;
    let (position, orientation) = pose_fields(&mut r)?;
    Ok(PoseMsg {
        header,
        position,
        orientation,
    })
}

/// Encodes a `nav_msgs/Odometry` of a pose (covariances and twist zero).
pub fn encode_odometry(m: &PoseMsg, child_frame_id: &str, wire: Wire) -> Vec<u8> {
    let mut w = Writer::new(wire);
    write_header(&mut w, &m.header);
    w.string(child_frame_id);
    w.f64s(&m.position);
    w.f64s(&m.orientation);
    w.f64s(&[0.0; 36]);
    w.f64s(&[0.0; 6]);
    w.f64s(&[0.0; 36]);
    w.finish()
}

/// Why an image message gives no frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ImageError {
    /// An encoding (or compressed format) this crate does not turn into frames.
    Encoding(String),
    /// Sizes that do not fit together, or a frame past the limits.
    Invalid(String),
    /// A compressed image its decoder refused.
    Decode(String),
}

impl std::fmt::Display for ImageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ImageError::Encoding(e) => write!(f, "image encoding {e:?} is not readable"),
            ImageError::Invalid(m) | ImageError::Decode(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for ImageError {}

/// The raw encodings [`raw_to_frame`] reads (with OpenCV's `8UC1`, `8UC3` = bgr8, `8UC4` =
/// bgra8 and `16UC1` = mono16).
pub const RAW_ENCODINGS: [&str; 6] = ["mono8", "mono16", "rgb8", "bgr8", "rgba8", "bgra8"];

fn check_size(width: usize, height: usize, max_pixels: usize) -> Result<(), ImageError> {
    if width == 0
        || height == 0
        || width > MAX_PNG_SIDE
        || height > MAX_PNG_SIDE
        || width * height > max_pixels.min(MAX_PNG_PIXELS)
    {
        return Err(ImageError::Invalid(format!(
            "a {width} x {height} image: frames are 1..={MAX_PNG_SIDE} a side and at most {} \
             pixels",
            max_pixels.min(MAX_PNG_PIXELS)
        )));
    }
    Ok(())
}

fn alloc(n: usize) -> Result<Vec<u8>, ImageError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n)
        .map_err(|_| ImageError::Invalid(format!("cannot allocate {n} bytes for a frame")))?;
    Ok(v)
}

/// Turns a raw image into an 8-bit frame: grey for `mono8`/`mono16` (16-bit values scaled
/// by 1/256 and rounded, as `cv_bridge` converts them), RGB for the colour encodings (alpha
/// dropped, BGR reordered). Rows are read `step` bytes apart, so padded rows work; data
/// shorter than the rows need is an error, extra bytes after them are ignored.
pub fn raw_to_frame(m: &RawImage<'_>, max_pixels: usize) -> Result<Image, ImageError> {
    let (w, h) = (m.width as usize, m.height as usize);
    // (bytes a pixel, channels out, channel order out of the source pixel, 16-bit)
    let (bpp, order): (usize, &[usize]) = match m.encoding.trim() {
        "mono8" | "8UC1" => (1, &[0]),
        "mono16" | "16UC1" => (2, &[0]),
        "rgb8" => (3, &[0, 1, 2]),
        "bgr8" | "8UC3" => (3, &[2, 1, 0]),
        "rgba8" => (4, &[0, 1, 2]),
        "bgra8" | "8UC4" => (4, &[2, 1, 0]),
        e => return Err(ImageError::Encoding(e.to_string())),
    };
    check_size(w, h, max_pixels)?;
    let row = w * bpp;
    let step = m.step as usize;
    if step < row {
        return Err(ImageError::Invalid(format!(
            "a {w} x {h} {} image with step {step}, less than its {row} bytes a row",
            m.encoding
        )));
    }
    let need = step * (h - 1) + row;
    if m.data.len() < need {
        return Err(ImageError::Invalid(format!(
            "a {w} x {h} {} image (step {step}) needs {} bytes, the message holds {}",
            m.encoding,
            step * h,
            m.data.len()
        )));
    }
    let ch = order.len();
    let mut out = alloc(w * h * ch)?;
    for y in 0..h {
        let src = &m.data[y * step..y * step + row];
        if bpp == 2 {
            out.extend(src.chunks_exact(2).map(|p| {
                let v = if m.is_bigendian {
                    u16::from_be_bytes([p[0], p[1]])
                } else {
                    u16::from_le_bytes([p[0], p[1]])
                };
                ((v as u32 + 128) >> 8).min(255) as u8
            }));
        } else if bpp == 1 {
            out.extend_from_slice(src);
        } else {
            for p in src.chunks_exact(bpp) {
                out.extend(order.iter().map(|&c| p[c]));
            }
        }
    }
    Ok(Image {
        width: w,
        height: h,
        channels: ch,
        data: out,
    })
}

/// Which codec a compressed image is in: the format string's `jpeg`/`jpg` or `png` when it
/// names one, else the data's magic bytes. `compressedDepth` (16-bit depth PNGs with a
/// header of their own) is refused.
pub fn compressed_codec(format: &str, data: &[u8]) -> Result<Codec, ImageError> {
    let f = format.to_ascii_lowercase();
    if f.contains("compresseddepth") {
        return Err(ImageError::Encoding(format.to_string()));
    }
    if f.contains("jpeg") || f.contains("jpg") {
        return Ok(Codec::Jpeg);
    }
    if f.contains("png") {
        return Ok(Codec::Png);
    }
    if data.starts_with(&[0xff, 0xd8]) {
        return Ok(Codec::Jpeg);
    }
    if data.starts_with(b"\x89PNG") {
        return Ok(Codec::Png);
    }
    Err(ImageError::Encoding(format.to_string()))
}

/// The codecs of compressed images.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Codec {
    /// JPEG (baseline or progressive; grey or colour).
    Jpeg,
    /// PNG.
    Png,
}

/// Decodes a compressed image to an 8-bit grey or RGB frame. JPEG through `zune-jpeg`
/// (grey JPEGs stay grey), PNG through [`crate::image::decode_png`]; frames over
/// `max_pixels` (and [`MAX_PNG_PIXELS`]) are refused from the header, before any
/// allocation for the pixels.
pub fn decode_compressed(
    format: &str,
    data: &[u8],
    max_pixels: usize,
) -> Result<Image, ImageError> {
    match compressed_codec(format, data)? {
        Codec::Png => {
            let img = crate::image::decode_png(
                std::io::Cursor::new(data),
                std::path::Path::new("<message>"),
            )
            .map_err(|e| ImageError::Decode(e.to_string().replace("<message>: ", "")))?;
            check_size(img.width, img.height, max_pixels)?;
            Ok(img)
        }
        Codec::Jpeg => decode_jpeg(data, max_pixels),
    }
}

fn decode_jpeg(data: &[u8], max_pixels: usize) -> Result<Image, ImageError> {
    use zune_jpeg::zune_core::bytestream::ZCursor;
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let opts = DecoderOptions::default()
        .set_max_width(MAX_PNG_SIDE)
        .set_max_height(MAX_PNG_SIDE)
        .jpeg_set_max_scans(64);
    let bad = |e: zune_jpeg::errors::DecodeErrors| ImageError::Decode(format!("JPEG: {e}"));
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(data), opts);
    dec.decode_headers().map_err(bad)?;
    let info = dec
        .info()
        .ok_or_else(|| ImageError::Decode("JPEG without a frame header".into()))?;
    let (w, h) = (info.width as usize, info.height as usize);
    check_size(w, h, max_pixels)?;
    let grey = matches!(dec.input_colorspace(), Some(ColorSpace::Luma));
    let (cs, ch) = if grey {
        (ColorSpace::Luma, 1)
    } else {
        (ColorSpace::RGB, 3)
    };
    dec.set_options(opts.jpeg_set_out_colorspace(cs));
    let size = dec
        .output_buffer_size()
        .ok_or_else(|| ImageError::Decode("JPEG too large".into()))?;
    if size != w * h * ch {
        return Err(ImageError::Decode(format!(
            "JPEG of {w} x {h} gives {size} bytes, not {}",
            w * h * ch
        )));
    }
    let mut out = alloc(size)?;
    out.resize(size, 0);
    dec.decode_into(&mut out).map_err(bad)?;
    Ok(Image {
        width: w,
        height: h,
        channels: ch,
        data: out,
    })
}

/// Encodes an 8-bit grey or RGB frame as a baseline JPEG of `quality` (1-100) with the
/// pure-Rust `jpeg-encoder`.
pub fn encode_jpeg(img: &Image, quality: u8) -> Result<Vec<u8>, ImageError> {
    let ct = match img.channels {
        1 => jpeg_encoder::ColorType::Luma,
        3 => jpeg_encoder::ColorType::Rgb,
        c => {
            return Err(ImageError::Invalid(format!(
                "cannot encode a {c}-channel image as JPEG"
            )))
        }
    };
    if img.width > u16::MAX as usize || img.height > u16::MAX as usize {
        return Err(ImageError::Invalid("JPEG sides are at most 65535".into()));
    }
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100))
        .encode(&img.data, img.width as u16, img.height as u16, ct)
        .map_err(|e| ImageError::Invalid(format!("JPEG encoding: {e}")))?;
    Ok(out)
}

/// Encodes an 8-bit grey or RGB frame as a PNG.
pub fn encode_png(img: &Image) -> Result<Vec<u8>, ImageError> {
    let color = match img.channels {
        1 => png::ColorType::Grayscale,
        3 => png::ColorType::Rgb,
        c => {
            return Err(ImageError::Invalid(format!(
                "cannot encode a {c}-channel image as PNG"
            )))
        }
    };
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, img.width as u32, img.height as u32);
    enc.set_color(color);
    enc.set_depth(png::BitDepth::Eight);
    let fail = |e: png::EncodingError| ImageError::Invalid(format!("PNG encoding: {e}"));
    let mut w = enc.write_header().map_err(fail)?;
    w.write_image_data(&img.data).map_err(fail)?;
    w.finish().map_err(fail)?;
    Ok(out)
}

const SEP: &str =
    "================================================================================\n";

fn definition(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s.push_str(SEP);
        s.push_str("MSG: ");
        s.push_str(name);
        s.push('\n');
        s.push_str(text);
    }
    s
}

const IMAGE: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
uint8 is_bigendian\nuint32 step\nuint8[] data\n";
const COMPRESSED: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const IMU: &str = "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n\
float64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\n\
float64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n\
float64[9] linear_acceleration_covariance\n";
const POSE_STAMPED: &str = "std_msgs/Header header\ngeometry_msgs/Pose pose\n";
const POSE: &str = "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const HEADER2: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const TIME2: &str = "int32 sec\nuint32 nanosec\n";
const HEADER1: &str = "uint32 seq\ntime stamp\nstring frame_id\n";

/// The message definition text of `kind` with its dependencies, as rosbag2 stores it in a
/// `ros2msg` MCAP schema (`wire == Cdr`) or `rosbag` in a ROS 1 connection header (`Ros1`).
/// `None` for the kinds the writers do not write.
pub fn definition_text(kind: MessageKind, wire: Wire) -> Option<String> {
    let hdr: Vec<(&str, &str)> = match wire {
        Wire::Cdr => vec![
            ("std_msgs/Header", HEADER2),
            ("builtin_interfaces/Time", TIME2),
        ],
        Wire::Ros1 => vec![("std_msgs/Header", HEADER1)],
    };
    let with = |main: &str, extra: &[(&str, &str)]| {
        let mut deps = hdr.clone();
        deps.extend_from_slice(extra);
        definition(main, &deps)
    };
    Some(match kind {
        MessageKind::Image => with(IMAGE, &[]),
        MessageKind::CompressedImage => with(COMPRESSED, &[]),
        MessageKind::Imu => with(
            IMU,
            &[
                ("geometry_msgs/Quaternion", QUATERNION),
                ("geometry_msgs/Vector3", VECTOR3),
            ],
        ),
        MessageKind::PoseStamped => with(
            POSE_STAMPED,
            &[
                ("geometry_msgs/Pose", POSE),
                ("geometry_msgs/Point", POINT),
                ("geometry_msgs/Quaternion", QUATERNION),
            ],
        ),
        _ => return None,
    })
}

/// The ROS 1 MD5 sum of `kind`'s definition (what `rosbag` checks connections against).
pub fn ros1_md5(kind: MessageKind) -> Option<&'static str> {
    Some(match kind {
        MessageKind::Image => "060021388200f6f0f447d0fcd9c64743",
        MessageKind::CompressedImage => "8f7a12909da2c9d3332d540a0977563f",
        MessageKind::Imu => "6a62c6daae103f4ff57a132d6f95cec2",
        MessageKind::PoseStamped => "d3812c3cbc69362b77dc0b19b345f8f5",
        MessageKind::Odometry => "cd5e73d190d741a2f92e81eda573aca7",
        MessageKind::Other => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hdr(sec: i64, ns: u32) -> Header {
        Header {
            stamp: Stamp { sec, nanosec: ns },
            frame_id: "cam".into(),
        }
    }

    #[test]
    fn stamps_round_trip_through_seconds() {
        for t in [1.7e9, 1_700_000_000.123_456_789, 0.5, 12.999_999_999_9] {
            let s = Stamp::from_secs(t);
            assert!(s.nanosec < 1_000_000_000);
            assert!((s.to_secs() - t).abs() < 1e-6, "{t} {s:?}");
        }
        let s = Stamp {
            sec: 1_700_000_000,
            nanosec: 5_000_192,
        };
        assert_eq!(Stamp::from_nanos(s.to_nanos()), s);
        // Seconds as f64 near 1.7e9 resolve 238 ns: the round trip is that close.
        let back = Stamp::from_secs(s.to_secs());
        assert_eq!(back.sec, s.sec);
        assert!(back.nanosec.abs_diff(s.nanosec) <= 120, "{back:?}");
    }

    #[test]
    fn every_message_round_trips_in_both_wires() {
        for wire in [Wire::Cdr, Wire::Ros1] {
            let px = [1u8, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 0, 0];
            let m = RawImage {
                header: hdr(1_700_000_000, 7),
                height: 2,
                width: 2,
                encoding: "bgr8".into(),
                is_bigendian: false,
                step: 7,
                data: &px,
            };
            let b = encode_image(&m, wire);
            assert_eq!(decode_image(&b, wire).unwrap(), m);
            let f = raw_to_frame(&m, usize::MAX).unwrap();
            assert_eq!(f.channels, 3);
            // Row 0 at 0, row 1 at the step (7); bgr reordered.
            assert_eq!(f.data, vec![3, 2, 1, 6, 5, 4, 10, 9, 8, 0, 12, 11]);

            let c = CompressedImage {
                header: hdr(3, 4),
                format: "png".into(),
                data: &[9, 9, 9],
            };
            assert_eq!(
                decode_compressed_image(&encode_compressed_image(&c, wire), wire).unwrap(),
                c
            );
            let i = Imu {
                header: hdr(5, 6),
                orientation: [0.0, 0.0, 0.0, 1.0],
                angular_velocity: [0.1, 0.2, 0.3],
                linear_acceleration: [1.0, 2.0, 9.8],
            };
            assert_eq!(decode_imu(&encode_imu(&i, wire), wire).unwrap(), i);
            let p = PoseMsg {
                header: hdr(8, 9),
                position: [1.0, 2.0, 3.0],
                orientation: [0.0, 0.6, 0.0, 0.8],
            };
            assert_eq!(
                decode_pose_stamped(&encode_pose_stamped(&p, wire), wire).unwrap(),
                p
            );
            assert_eq!(
                decode_odometry(&encode_odometry(&p, "base", wire), wire).unwrap(),
                p
            );
        }
    }

    #[test]
    fn raw_encodings_and_their_errors() {
        let img = |enc: &str, step: u32, data: &'static [u8]| RawImage {
            header: Header::default(),
            height: 1,
            width: 2,
            encoding: enc.into(),
            is_bigendian: false,
            step,
            data,
        };
        let f = raw_to_frame(&img("mono16", 4, &[0x80, 0x12, 0xff, 0xff]), 100).unwrap();
        assert_eq!(f.data, vec![0x13, 0xff]);
        let f = raw_to_frame(&img("rgba8", 8, &[1, 2, 3, 4, 5, 6, 7, 8]), 100).unwrap();
        assert_eq!(f.data, vec![1, 2, 3, 5, 6, 7]);
        let f = raw_to_frame(&img("bgra8", 8, &[1, 2, 3, 4, 5, 6, 7, 8]), 100).unwrap();
        assert_eq!(f.data, vec![3, 2, 1, 7, 6, 5]);
        let f = raw_to_frame(&img("mono8", 2, &[1, 2]), 100).unwrap();
        assert_eq!((f.channels, f.data), (1, vec![1, 2]));
        assert_eq!(
            raw_to_frame(&img("bayer_rggb8", 2, &[1, 2]), 100),
            Err(ImageError::Encoding("bayer_rggb8".into()))
        );
        // Data shorter than the rows, a step shorter than a row, a frame over the limit.
        assert!(matches!(
            raw_to_frame(&img("rgb8", 6, &[1, 2, 3]), 100),
            Err(ImageError::Invalid(_))
        ));
        assert!(matches!(
            raw_to_frame(&img("rgb8", 5, &[0; 6]), 100),
            Err(ImageError::Invalid(_))
        ));
        assert!(matches!(
            raw_to_frame(&img("mono8", 2, &[1, 2]), 1),
            Err(ImageError::Invalid(_))
        ));
    }

    #[test]
    fn jpeg_and_png_round_trip() {
        let mut img = Image::new(16, 8, 3);
        img.data
            .iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v = (i % 251) as u8 / 2 + 60);
        let png = encode_png(&img).unwrap();
        assert_eq!(decode_compressed("png", &png, usize::MAX).unwrap(), img);
        let jpg = encode_jpeg(&img, 95).unwrap();
        let back = decode_compressed("bgr8; jpeg compressed bgr8", &jpg, usize::MAX).unwrap();
        assert_eq!((back.width, back.height, back.channels), (16, 8, 3));
        let grey = Image {
            width: 8,
            height: 8,
            channels: 1,
            data: vec![128; 64],
        };
        let g = decode_compressed("", &encode_jpeg(&grey, 90).unwrap(), usize::MAX).unwrap();
        assert_eq!(g.channels, 1);
        assert!(g.data.iter().all(|&v| v.abs_diff(128) <= 1));
        assert!(matches!(
            decode_compressed("jpeg", &jpg, 10),
            Err(ImageError::Invalid(_))
        ));
        assert!(matches!(
            decode_compressed("jpeg", &jpg[..jpg.len() / 3], usize::MAX),
            Err(ImageError::Decode(_)) | Ok(_)
        ));
        assert_eq!(
            decode_compressed("16UC1; compressedDepth png", &png, usize::MAX),
            Err(ImageError::Encoding("16UC1; compressedDepth png".into()))
        );
        assert!(matches!(
            decode_compressed("tiff", b"II*\0", usize::MAX),
            Err(ImageError::Encoding(_))
        ));
    }
}
