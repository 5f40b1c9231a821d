//! Kalibr's calibration files, read and written: `camchain-imucam.yaml` (each camera's
//! pinhole intrinsics, lens distortion, resolution, topic, and its IMU extrinsics
//! `T_cam_imu` and `timeshift_cam_imu`) and `imu.yaml` (the IMU's topic, rate and noise).
//!
//! What is read becomes `vio_data`'s types: a [`CameraModel`] for each camera and an
//! [`Extrinsics`] where the file has `T_cam_imu`; see `vio_data::extrinsics` for the frames
//! and the time convention (`t_imu = t_cam + timeshift_cam_imu`). Kalibr's camera models
//! other than `pinhole` (`omni`, `ds`, `eucm`) and its `fov` distortion are refused with a
//! clear error.
//!
//! Files are read whole up to [`MAX_FILE_BYTES`] (Kalibr's are a few kB) by a maintained YAML
//! parser that bounds aliases, nesting and event counts; every error names the file and the
//! key (`cam0.intrinsics`), and nothing in a file can make the reader panic. The writer
//! writes what Kalibr (PyYAML) reads back, with every number exact: floats as the shortest
//! text that parses to the same `f64`, always with a decimal point (PyYAML reads `1e-05` as
//! a string), and keys sorted as PyYAML sorts them.

use crate::error::{DataError, Result};
use serde::de::{self, Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};
use std::fmt::{self, Write as _};
use std::io::Read;
use std::path::Path;
use vio_data::camera::{CameraModel, Distortion, Pinhole};
use vio_data::extrinsics::Extrinsics;
use vio_data::frame::MAX_SIDE;
use vio_data::pose::Pose;

/// The largest calibration file read, in bytes.
pub const MAX_FILE_BYTES: u64 = 1 << 20;
/// The most cameras a camera chain may hold.
pub const MAX_CAMERAS: usize = 64;

/// One camera of a Kalibr camera chain (`camN`).
#[derive(Clone, Debug, PartialEq)]
pub struct KalibrCamera {
    /// Its key: `cam0`, `cam1`, ...
    pub name: String,
    /// `camera_model: pinhole`, `intrinsics`, `resolution`, `distortion_model`,
    /// `distortion_coeffs`.
    pub model: CameraModel,
    /// `T_cam_imu` and `timeshift_cam_imu` (0 when absent), present in a
    /// `camchain-imucam.yaml` (after camera-IMU calibration), absent in a `camchain.yaml`.
    pub extrinsics: Option<Extrinsics>,
    /// `T_cn_cnm1`: maps the previous camera's coordinates to this one's (cameras after the
    /// first).
    pub t_cn_cnm1: Option<Pose>,
    /// `rostopic`: the image topic.
    pub rostopic: Option<String>,
    /// `cam_overlaps`: the indices of the cameras whose views overlap this one's.
    pub cam_overlaps: Vec<usize>,
}

/// A Kalibr camera chain: `camchain.yaml` or `camchain-imucam.yaml`, cameras in index order.
#[derive(Clone, Debug, PartialEq)]
pub struct CamChain {
    /// The cameras, `cam0` first.
    pub cameras: Vec<KalibrCamera>,
}

/// Kalibr's IMU description (`imu.yaml`): its topic, rate and noise model.
///
/// Both layouts Kalibr uses are read: the flat input file of `kalibr_calibrate_imu_camera
/// --imu`, and the `imu0:`-keyed file of its results (the first IMU is taken; its `T_i_b`
/// and `time_offset` are not read). The writer writes the flat layout.
#[derive(Clone, Debug, PartialEq)]
pub struct KalibrImu {
    /// `rostopic`: the IMU topic.
    pub rostopic: Option<String>,
    /// `update_rate`: samples a second, Hz.
    pub update_rate: f64,
    /// `accelerometer_noise_density`, m/s^2/sqrt(Hz).
    pub accelerometer_noise_density: Option<f64>,
    /// `accelerometer_random_walk`, m/s^3/sqrt(Hz).
    pub accelerometer_random_walk: Option<f64>,
    /// `gyroscope_noise_density`, rad/s/sqrt(Hz).
    pub gyroscope_noise_density: Option<f64>,
    /// `gyroscope_random_walk`, rad/s^2/sqrt(Hz).
    pub gyroscope_random_walk: Option<f64>,
}

/// The highest IMU rate accepted, Hz.
pub const MAX_IMU_RATE: f64 = 100_000.0;

// ---------------------------------------------------------------------------------------
// A YAML value tree, so that every error can name its key.

#[derive(Clone, Debug, PartialEq)]
enum Value {
    Null,
    Bool(bool),
    Num(f64),
    Str(String),
    Seq(Vec<Value>),
    Map(Vec<(String, Value)>),
}

impl Value {
    fn kind(&self) -> &'static str {
        match self {
            Value::Null => "nothing",
            Value::Bool(_) => "a boolean",
            Value::Num(_) => "a number",
            Value::Str(_) => "a string",
            Value::Seq(_) => "a list",
            Value::Map(_) => "a mapping",
        }
    }
}

struct ValueVisitor;

impl<'de> Visitor<'de> for ValueVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a YAML value")
    }
    fn visit_bool<E: de::Error>(self, v: bool) -> std::result::Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<Value, E> {
        Ok(Value::Num(v as f64))
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<Value, E> {
        Ok(Value::Num(v as f64))
    }
    fn visit_i128<E: de::Error>(self, v: i128) -> std::result::Result<Value, E> {
        Ok(Value::Num(v as f64))
    }
    fn visit_u128<E: de::Error>(self, v: u128) -> std::result::Result<Value, E> {
        Ok(Value::Num(v as f64))
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> std::result::Result<Value, E> {
        Ok(Value::Num(v))
    }
    fn visit_str<E: de::Error>(self, v: &str) -> std::result::Result<Value, E> {
        Ok(Value::Str(v.to_owned()))
    }
    fn visit_string<E: de::Error>(self, v: String) -> std::result::Result<Value, E> {
        Ok(Value::Str(v))
    }
    fn visit_unit<E: de::Error>(self) -> std::result::Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E: de::Error>(self) -> std::result::Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> std::result::Result<Value, D::Error> {
        Value::deserialize(d)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<Value, A::Error> {
        let mut v = Vec::new();
        while let Some(x) = seq.next_element()? {
            v.push(x);
        }
        Ok(Value::Seq(v))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> std::result::Result<Value, A::Error> {
        let mut v: Vec<(String, Value)> = Vec::new();
        while let Some((k, x)) = map.next_entry::<String, Value>()? {
            if v.iter().any(|(key, _)| *key == k) {
                return Err(de::Error::custom(format!("duplicate key `{k}`")));
            }
            v.push((k, x));
        }
        Ok(Value::Map(v))
    }
}

impl<'de> Deserialize<'de> for Value {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Value, D::Error> {
        d.deserialize_any(ValueVisitor)
    }
}

/// Reads `path` whole, refusing more than [`MAX_FILE_BYTES`].
fn read_text(path: &Path) -> Result<String> {
    let f = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let mut bytes = Vec::new();
    f.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| DataError::io(path, e))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(DataError::parse(
            path,
            None,
            format!("larger than {MAX_FILE_BYTES} bytes: not a calibration file"),
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        DataError::parse(
            path,
            None,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// The top-level mapping of a YAML document.
fn parse_map(text: &str, path: &Path) -> Result<Vec<(String, Value)>> {
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(DataError::parse(
            path,
            None,
            format!("larger than {MAX_FILE_BYTES} bytes: not a calibration file"),
        ));
    }
    let opts = serde_saphyr::options! { with_snippet: false };
    let v: Value = serde_saphyr::from_str_with_options(text, opts).map_err(|e| {
        let line = e.location().map(|l| l.line() as usize).filter(|&l| l > 0);
        let mut msg = e.to_string();
        // The message repeats the position the error's line already gives.
        if let Some(rest) = msg.strip_prefix("error: ") {
            msg = rest.to_owned();
        }
        if let Some(i) = msg.find(": ").filter(|_| msg.starts_with("line ")) {
            msg = msg[i + 2..].to_owned();
        }
        DataError::parse(path, line, format!("not valid YAML: {msg}"))
    })?;
    match v {
        Value::Map(m) => Ok(m),
        Value::Null => Ok(Vec::new()),
        other => Err(DataError::parse(
            path,
            None,
            format!("expected a mapping at the top, found {}", other.kind()),
        )),
    }
}

/// Reads the values of a mapping for one key path (`cam0`), naming it in every error.
struct Fields<'a> {
    path: &'a Path,
    key: String,
    map: &'a [(String, Value)],
}

impl<'a> Fields<'a> {
    fn err(&self, field: &str, msg: impl fmt::Display) -> DataError {
        let key = if field.is_empty() {
            self.key.clone()
        } else if self.key.is_empty() {
            field.to_owned()
        } else {
            format!("{}.{field}", self.key)
        };
        DataError::parse(self.path, None, format!("{key}: {msg}"))
    }

    fn get(&self, field: &str) -> Option<&'a Value> {
        self.map
            .iter()
            .find(|(k, _)| k == field)
            .map(|(_, v)| v)
            .filter(|v| **v != Value::Null)
    }

    fn need(&self, field: &str) -> Result<&'a Value> {
        self.get(field).ok_or_else(|| self.err(field, "missing"))
    }

    fn number(&self, field: &str, v: &Value) -> Result<f64> {
        match v {
            Value::Num(x) if x.is_finite() => Ok(*x),
            Value::Num(x) => Err(self.err(field, format!("{x} is not a finite number"))),
            other => Err(self.err(field, format!("expected a number, found {}", other.kind()))),
        }
    }

    fn opt_number(&self, field: &str) -> Result<Option<f64>> {
        self.get(field).map(|v| self.number(field, v)).transpose()
    }

    fn numbers(&self, field: &str, v: &Value, n: Option<usize>) -> Result<Vec<f64>> {
        let Value::Seq(items) = v else {
            return Err(self.err(field, format!("expected a list, found {}", v.kind())));
        };
        if let Some(n) = n.filter(|&n| n != items.len()) {
            return Err(self.err(
                field,
                format!("expected {n} numbers, found {}", items.len()),
            ));
        }
        items
            .iter()
            .enumerate()
            .map(|(i, x)| self.number(&format!("{field}[{i}]"), x))
            .collect()
    }

    fn string(&self, field: &str) -> Result<Option<String>> {
        match self.get(field) {
            None => Ok(None),
            Some(Value::Str(s)) => Ok(Some(s.clone())),
            Some(other) => {
                Err(self.err(field, format!("expected a string, found {}", other.kind())))
            }
        }
    }

    fn integers(&self, field: &str, v: &Value, range: (usize, usize)) -> Result<Vec<usize>> {
        let Value::Seq(items) = v else {
            return Err(self.err(field, format!("expected a list, found {}", v.kind())));
        };
        items
            .iter()
            .enumerate()
            .map(|(i, x)| match x {
                Value::Num(n)
                    if n.fract() == 0.0 && *n >= range.0 as f64 && *n <= range.1 as f64 =>
                {
                    Ok(*n as usize)
                }
                _ => Err(self.err(
                    &format!("{field}[{i}]"),
                    format!("expected an integer in {}..={}", range.0, range.1),
                )),
            })
            .collect()
    }

    /// A 4 x 4 homogeneous transform `[[R, t], [0, 0, 0, 1]]`.
    fn transform(&self, field: &str) -> Result<Option<Pose>> {
        let Some(v) = self.get(field) else {
            return Ok(None);
        };
        let Value::Seq(rows) = v else {
            return Err(self.err(field, format!("expected 4 rows, found {}", v.kind())));
        };
        if rows.len() != 4 {
            return Err(self.err(field, format!("expected 4 rows, found {}", rows.len())));
        }
        let mut m = [[0.0; 4]; 4];
        for (i, row) in rows.iter().enumerate() {
            let r = self.numbers(&format!("{field}[{i}]"), row, Some(4))?;
            m[i].copy_from_slice(&r);
        }
        let last = m[3];
        if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
            return Err(self.err(field, format!("the last row is {last:?}, not [0, 0, 0, 1]")));
        }
        Ok(Some(Pose {
            r: std::array::from_fn(|i| [m[i][0], m[i][1], m[i][2]]),
            t: [m[0][3], m[1][3], m[2][3]],
        }))
    }
}

/// The index of a `camN` (or `imuN`) key.
fn index_of(key: &str, prefix: &str) -> Option<usize> {
    let digits = key.strip_prefix(prefix)?;
    if digits.is_empty() || digits.len() > 4 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

fn parse_camera(path: &Path, name: &str, v: &Value) -> Result<KalibrCamera> {
    let Value::Map(map) = v else {
        return Err(DataError::parse(
            path,
            None,
            format!("{name}: expected a mapping, found {}", v.kind()),
        ));
    };
    let f = Fields {
        path,
        key: name.to_owned(),
        map,
    };
    let model = f
        .string("camera_model")?
        .ok_or_else(|| f.err("camera_model", "missing"))?;
    if model != "pinhole" {
        return Err(f.err(
            "camera_model",
            format!("`{model}` is not supported (only `pinhole`)"),
        ));
    }
    let k = f.numbers("intrinsics", f.need("intrinsics")?, Some(4))?;
    let res = f.integers("resolution", f.need("resolution")?, (1, MAX_SIDE))?;
    if res.len() != 2 {
        return Err(f.err(
            "resolution",
            format!("expected [width, height], found {} values", res.len()),
        ));
    }
    let dmodel = f
        .string("distortion_model")?
        .ok_or_else(|| f.err("distortion_model", "missing"))?;
    let coeffs = match f.get("distortion_coeffs") {
        Some(v) => f.numbers("distortion_coeffs", v, None)?,
        None => Vec::new(),
    };
    let want = |n: usize| -> Result<()> {
        if coeffs.len() == n {
            Ok(())
        } else {
            Err(f.err(
                "distortion_coeffs",
                format!("`{dmodel}` needs {n} coefficients, found {}", coeffs.len()),
            ))
        }
    };
    let distortion = match dmodel.as_str() {
        "none" => {
            want(0)?;
            Distortion::None
        }
        "radtan" => {
            want(4)?;
            Distortion::Radtan {
                k1: coeffs[0],
                k2: coeffs[1],
                p1: coeffs[2],
                p2: coeffs[3],
            }
        }
        "equidistant" => {
            want(4)?;
            Distortion::Equidistant {
                k1: coeffs[0],
                k2: coeffs[1],
                k3: coeffs[2],
                k4: coeffs[3],
            }
        }
        other => {
            return Err(f.err(
                "distortion_model",
                format!("`{other}` is not supported (none, radtan, equidistant)"),
            ))
        }
    };
    let pinhole = Pinhole {
        fx: k[0],
        fy: k[1],
        cx: k[2],
        cy: k[3],
        width: res[0],
        height: res[1],
    };
    let model = CameraModel::new(pinhole, distortion).map_err(|e| f.err("", e))?;
    let shift = f.opt_number("timeshift_cam_imu")?;
    let extrinsics = match (f.transform("T_cam_imu")?, shift) {
        (Some(t), shift) => {
            Some(Extrinsics::new(t, shift.unwrap_or(0.0)).map_err(|e| f.err("T_cam_imu", e))?)
        }
        (None, Some(_)) => {
            return Err(f.err("timeshift_cam_imu", "given without T_cam_imu"));
        }
        (None, None) => None,
    };
    let t_cn_cnm1 = f.transform("T_cn_cnm1")?;
    let cam_overlaps = match f.get("cam_overlaps") {
        Some(v) => f.integers("cam_overlaps", v, (0, MAX_CAMERAS - 1))?,
        None => Vec::new(),
    };
    Ok(KalibrCamera {
        name: name.to_owned(),
        model,
        extrinsics,
        t_cn_cnm1,
        rostopic: f.string("rostopic")?,
        cam_overlaps,
    })
}

impl CamChain {
    /// Reads a `camchain.yaml` or `camchain-imucam.yaml`.
    pub fn read(path: &Path) -> Result<CamChain> {
        CamChain::parse(&read_text(path)?, path)
    }

    /// Parses the text of a camera chain; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<CamChain> {
        let map = parse_map(text, path)?;
        let mut cams: Vec<(usize, KalibrCamera)> = Vec::new();
        for (key, v) in &map {
            let Some(i) = index_of(key, "cam") else {
                return Err(DataError::parse(
                    path,
                    None,
                    format!("unexpected key `{key}` (a camera chain holds cam0, cam1, ...)"),
                ));
            };
            if cams.iter().any(|(j, _)| *j == i) {
                return Err(DataError::parse(
                    path,
                    None,
                    format!("`{key}`: a second camera {i}"),
                ));
            }
            if cams.len() >= MAX_CAMERAS {
                return Err(DataError::parse(
                    path,
                    None,
                    format!("more than {MAX_CAMERAS} cameras"),
                ));
            }
            cams.push((i, parse_camera(path, key, v)?));
        }
        if cams.is_empty() {
            return Err(DataError::parse(path, None, "no camera (cam0, ...)"));
        }
        cams.sort_by_key(|(i, _)| *i);
        Ok(CamChain {
            cameras: cams.into_iter().map(|(_, c)| c).collect(),
        })
    }

    /// A chain of one camera, `cam0`.
    pub fn single(
        model: CameraModel,
        extrinsics: Option<Extrinsics>,
        rostopic: Option<&str>,
    ) -> CamChain {
        CamChain {
            cameras: vec![KalibrCamera {
                name: "cam0".into(),
                model,
                extrinsics,
                t_cn_cnm1: None,
                rostopic: rostopic.map(str::to_owned),
                cam_overlaps: Vec::new(),
            }],
        }
    }

    /// The camera keyed `name` (`cam0`).
    pub fn camera(&self, name: &str) -> Option<&KalibrCamera> {
        self.cameras.iter().find(|c| c.name == name)
    }

    /// The chain as Kalibr writes it. Errors for a camera name that is not `camN`, a value
    /// that is not finite, a distortion Kalibr has no name for, or a topic with control
    /// characters.
    pub fn to_yaml(&self) -> Result<String> {
        let mut s = String::new();
        let bad = |msg: String| DataError::Invalid(format!("Kalibr camera chain: {msg}"));
        for c in &self.cameras {
            if index_of(&c.name, "cam").is_none() {
                return Err(bad(format!("camera name `{}` is not camN", c.name)));
            }
            let _ = writeln!(s, "{}:", c.name);
            let matrix = |s: &mut String, key: &str, p: &Pose| -> Result<()> {
                let _ = writeln!(s, "  {key}:");
                for row in p.to_matrix() {
                    let _ = writeln!(s, "  - {}", floats(&row).map_err(bad)?);
                }
                Ok(())
            };
            if let Some(e) = &c.extrinsics {
                matrix(&mut s, "T_cam_imu", &e.t_cam_imu)?;
            }
            if let Some(p) = &c.t_cn_cnm1 {
                matrix(&mut s, "T_cn_cnm1", p)?;
            }
            let overlaps: Vec<String> = c.cam_overlaps.iter().map(|i| i.to_string()).collect();
            let _ = writeln!(s, "  cam_overlaps: [{}]", overlaps.join(", "));
            let _ = writeln!(s, "  camera_model: pinhole");
            let d = c.model.distortion();
            let _ = writeln!(
                s,
                "  distortion_coeffs: {}",
                floats(&d.coeffs()).map_err(bad)?
            );
            let _ = writeln!(s, "  distortion_model: {}", d.kalibr_name());
            let k = c.model.intrinsics();
            let _ = writeln!(
                s,
                "  intrinsics: {}",
                floats(&[k.fx, k.fy, k.cx, k.cy]).map_err(bad)?
            );
            let _ = writeln!(s, "  resolution: [{}, {}]", k.width, k.height);
            if let Some(t) = &c.rostopic {
                let _ = writeln!(s, "  rostopic: {}", topic(t).map_err(bad)?);
            }
            if let Some(e) = &c.extrinsics {
                let _ = writeln!(
                    s,
                    "  timeshift_cam_imu: {}",
                    float(e.timeshift_cam_imu).map_err(bad)?
                );
            }
        }
        Ok(s)
    }

    /// Writes the chain to `path` ([`CamChain::to_yaml`]).
    pub fn write(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_yaml()?).map_err(|e| DataError::io(path, e))
    }
}

impl KalibrImu {
    /// An IMU of `update_rate` Hz on `rostopic`, noise unknown.
    pub fn new(update_rate: f64, rostopic: Option<&str>) -> KalibrImu {
        KalibrImu {
            rostopic: rostopic.map(str::to_owned),
            update_rate,
            accelerometer_noise_density: None,
            accelerometer_random_walk: None,
            gyroscope_noise_density: None,
            gyroscope_random_walk: None,
        }
    }

    /// Reads an `imu.yaml`.
    pub fn read(path: &Path) -> Result<KalibrImu> {
        KalibrImu::parse(&read_text(path)?, path)
    }

    /// Parses the text of an `imu.yaml` (flat, or keyed `imu0:`); `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<KalibrImu> {
        let top = parse_map(text, path)?;
        let flat = top
            .iter()
            .any(|(k, _)| k == "update_rate" || k == "rostopic");
        let (key, map) = if flat {
            (String::new(), &top[..])
        } else {
            let first = top
                .iter()
                .filter_map(|(k, v)| index_of(k, "imu").map(|i| (i, k, v)))
                .min_by_key(|(i, _, _)| *i);
            match first {
                Some((_, k, Value::Map(m))) => (k.clone(), &m[..]),
                Some((_, k, v)) => {
                    return Err(DataError::parse(
                        path,
                        None,
                        format!("{k}: expected a mapping, found {}", v.kind()),
                    ))
                }
                None => {
                    return Err(DataError::parse(
                        path,
                        None,
                        "no update_rate, and no imu0 holding one",
                    ))
                }
            }
        };
        let f = Fields { path, key, map };
        let rate = f.number("update_rate", f.need("update_rate")?)?;
        if !(rate > 0.0 && rate <= MAX_IMU_RATE) {
            return Err(f.err(
                "update_rate",
                format!("{rate} Hz is outside 0..={MAX_IMU_RATE}"),
            ));
        }
        let noise = |field: &str| -> Result<Option<f64>> {
            match f.opt_number(field)? {
                Some(v) if v < 0.0 => Err(f.err(field, format!("{v} is negative"))),
                v => Ok(v),
            }
        };
        Ok(KalibrImu {
            rostopic: f.string("rostopic")?,
            update_rate: rate,
            accelerometer_noise_density: noise("accelerometer_noise_density")?,
            accelerometer_random_walk: noise("accelerometer_random_walk")?,
            gyroscope_noise_density: noise("gyroscope_noise_density")?,
            gyroscope_random_walk: noise("gyroscope_random_walk")?,
        })
    }

    /// The IMU as Kalibr's flat `imu.yaml` (the noise values it has, keys sorted).
    pub fn to_yaml(&self) -> Result<String> {
        let bad = |msg: String| DataError::Invalid(format!("Kalibr IMU: {msg}"));
        let mut s = String::new();
        for (key, v) in [
            (
                "accelerometer_noise_density",
                self.accelerometer_noise_density,
            ),
            ("accelerometer_random_walk", self.accelerometer_random_walk),
            ("gyroscope_noise_density", self.gyroscope_noise_density),
            ("gyroscope_random_walk", self.gyroscope_random_walk),
        ] {
            if let Some(v) = v {
                let _ = writeln!(s, "{key}: {}", float(v).map_err(bad)?);
            }
        }
        if let Some(t) = &self.rostopic {
            let _ = writeln!(s, "rostopic: {}", topic(t).map_err(bad)?);
        }
        let _ = writeln!(s, "update_rate: {}", float(self.update_rate).map_err(bad)?);
        Ok(s)
    }

    /// Writes the IMU to `path` ([`KalibrImu::to_yaml`]).
    pub fn write(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_yaml()?).map_err(|e| DataError::io(path, e))
    }
}

/// `v` as YAML that both YAML 1.2 and PyYAML (YAML 1.1) read as the same `f64`: Rust's
/// shortest round-trip digits, with a decimal point and a signed exponent (`2.0e-05` style:
/// `2.0e-5`).
fn float(v: f64) -> std::result::Result<String, String> {
    if !v.is_finite() {
        return Err(format!("{v} is not finite"));
    }
    let s = format!("{v:?}");
    Ok(match s.split_once('e') {
        None => s,
        Some((m, e)) => {
            let m = if m.contains('.') {
                m.to_owned()
            } else {
                format!("{m}.0")
            };
            let e = if e.starts_with('-') {
                e.to_owned()
            } else {
                format!("+{e}")
            };
            format!("{m}e{e}")
        }
    })
}

fn floats(v: &[f64]) -> std::result::Result<String, String> {
    let parts: std::result::Result<Vec<String>, String> = v.iter().map(|&x| float(x)).collect();
    Ok(format!("[{}]", parts?.join(", ")))
}

/// A topic as a YAML scalar: plain when it is a usual ROS name, else double-quoted.
fn topic(t: &str) -> std::result::Result<String, String> {
    if t.chars().any(char::is_control) {
        return Err(format!("topic {t:?} holds control characters"));
    }
    let plain = t.starts_with('/')
        && t.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/' || c == '~');
    Ok(if plain {
        t.to_owned()
    } else {
        format!("\"{}\"", t.replace('\\', "\\\\").replace('"', "\\\""))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_are_written_as_pyyaml_reads_them() {
        assert_eq!(float(0.005).unwrap(), "0.005");
        assert_eq!(float(200.0).unwrap(), "200.0");
        assert_eq!(float(2e-5).unwrap(), "2.0e-5");
        assert_eq!(float(-1.5e-7).unwrap(), "-1.5e-7");
        assert_eq!(float(1e20).unwrap(), "1.0e+20");
        assert_eq!(float(-0.0).unwrap(), "-0.0");
        assert!(float(f64::NAN).is_err());
        for v in [0.1 + 0.2, 1.0 / 3.0, 718.856, -8.121e-05, 1e-300, f64::MAX] {
            assert_eq!(float(v).unwrap().parse::<f64>().unwrap(), v);
        }
        assert_eq!(topic("/cam0/image_raw").unwrap(), "/cam0/image_raw");
        assert_eq!(topic("cam: \"x\"").unwrap(), "\"cam: \\\"x\\\"\"");
        assert!(topic("a\nb").is_err());
    }

    #[test]
    fn keys() {
        assert_eq!(index_of("cam12", "cam"), Some(12));
        assert_eq!(index_of("cam", "cam"), None);
        assert_eq!(index_of("cam-1", "cam"), None);
        assert_eq!(index_of("cam99999", "cam"), None);
        assert_eq!(index_of("imu0", "cam"), None);
    }
}
