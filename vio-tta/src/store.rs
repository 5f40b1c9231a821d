//! The dictionary on disk: rows, proxies and the open-set bookkeeping in one safetensors file,
//! written atomically (a temporary file in the same folder, fsync, rename:
//! [`vio_model::weights::write_safetensors`]), so a crash leaves the old file or the new one.
//!
//! | tensor | dtype, shape | what |
//! |---|---|---|
//! | `bn.rows` | f32 `[K+1, 1700]` | the rows, row 0 the source ([`BnDictionary`]) |
//! | `ddf.proxies` | f32 `[K+1, 32]` | the proxies `d^k` |
//! | `ddf.radius` | f32 `[K+1]` | their radii `r_k` |
//! | `ddf.frames` | i64 `[K+1]` | frames each proxy is the mean of |
//! | `ddf.created` | i64 `[K+1]` | 1 for a proxy created at run time, 0 for a calibrated one |
//! | `speed.slope`, `speed.offset` | f32 `[K+1]` each | each domain's distance map, the identity (1, 0) for row 0 ([`crate::SpeedFilter::set_map`]; optional: absent, all the identity) |
//!
//! Metadata: `format` = [`FORMAT`], `bn_layout` = the rows' parameter names and lengths
//! ([`BnDictionary::layout`]), `frozen_fingerprint` = the hash of the model's other weights
//! ([`BnDictionary::frozen_fingerprint`], 16 hex digits). Reading checks the layout, the
//! fingerprint, and that row 0 is bit for bit the model's own source row: a dictionary adapted
//! for other weights is refused.

use crate::ddf::DDF_LEN;
use crate::dictionary::BnDictionary;
use crate::matching::{Domains, Origin, Proxy};
use crate::speed::DistanceMap;
use crate::{DictionaryProblem, TtaError};
use std::path::Path;
use tensor::Tensor;
use vio_model::weights::{
    parse_safetensors, read_safetensors, write_safetensors, Checkpoint, StoreAs, Value,
};
use vio_model::ModelError;

/// The `format` metadata of a dictionary file.
pub const FORMAT: &str = "ulvio-bn-dictionary-v1";

fn err(path: &Path, problem: DictionaryProblem) -> TtaError {
    TtaError::Dictionary {
        path: path.to_path_buf(),
        problem,
    }
}

fn model_err(path: &Path, e: ModelError) -> TtaError {
    match e {
        ModelError::Io { source, .. } => err(path, DictionaryProblem::Io(source)),
        e => err(path, DictionaryProblem::Format(e.to_string())),
    }
}

/// Writes `dict`, its proxies `domains` and its distance maps `maps` (one of each per row) to
/// `path`, atomically.
pub fn write(
    path: &Path,
    dict: &BnDictionary,
    domains: &Domains,
    maps: &[DistanceMap],
) -> Result<(), TtaError> {
    let p = domains.proxies();
    if p.is_empty() {
        return Err(TtaError::NotCalibrated);
    }
    let k = dict.rows();
    if p.len() != k || maps.len() != k {
        return Err(TtaError::Arg(format!(
            "{} proxies and {} distance maps for {k} dictionary rows",
            p.len(),
            maps.len()
        )));
    }
    let f32t = |dims: &[usize], v: Vec<f32>| {
        Tensor::from_vec(tensor::Shape::new(dims)?, v).map(Value::F32)
    };
    let i64t = |v: Vec<i64>| Value::I64 {
        shape: vec![v.len()],
        data: v,
    };
    let mut tensors = vec![
        (
            "bn.rows".into(),
            f32t(&[k, dict.row_len()], dict.values().to_vec())?,
        ),
        (
            "ddf.proxies".into(),
            f32t(&[k, DDF_LEN], p.iter().flat_map(|p| p.ddf).collect())?,
        ),
        (
            "ddf.radius".into(),
            f32t(&[k], p.iter().map(|p| p.radius).collect())?,
        ),
        (
            "ddf.frames".into(),
            i64t(p.iter().map(|p| p.frames as i64).collect()),
        ),
        (
            "ddf.created".into(),
            i64t(
                p.iter()
                    .map(|p| i64::from(p.origin == Origin::Created))
                    .collect(),
            ),
        ),
    ];
    tensors.push((
        "speed.slope".into(),
        f32t(&[k], maps.iter().map(|m| m.slope as f32).collect())?,
    ));
    tensors.push((
        "speed.offset".into(),
        f32t(&[k], maps.iter().map(|m| m.offset as f32).collect())?,
    ));
    if let Some(w) = domains.whitening() {
        let w = w.to_vec();
        tensors.push(("ddf.whitening".into(), f32t(&[DDF_LEN, DDF_LEN], w)?));
    }
    let metadata = [
        ("format".to_string(), FORMAT.to_string()),
        ("bn_layout".to_string(), dict.layout().to_string()),
        (
            "frozen_fingerprint".to_string(),
            format!("{:016x}", dict.frozen_fingerprint()),
        ),
    ]
    .into();
    let ck = Checkpoint {
        tensors,
        metadata,
        ..Default::default()
    };
    write_safetensors(&ck, StoreAs::F32, path).map_err(|e| model_err(path, e))
}

/// Reads a dictionary saved by [`write()`] for the model whose source dictionary is `source`
/// (its row 0 and layout are checked against it). Returns the dictionary, its proxies and
/// its distance maps.
pub fn read(path: &Path, source: &BnDictionary) -> Result<Saved, TtaError> {
    let ck = read_safetensors(path).map_err(|e| model_err(path, e))?;
    from_checkpoint(&ck, path, source)
}

/// [`read()`] on a dictionary file's bytes; `path` names them in errors.
pub fn parse(bytes: &[u8], path: &Path, source: &BnDictionary) -> Result<Saved, TtaError> {
    let ck = parse_safetensors(bytes, path).map_err(|e| model_err(path, e))?;
    from_checkpoint(&ck, path, source)
}

/// What a dictionary file holds: the rows, their proxies, and their distance maps (row 0's
/// the identity).
pub type Saved = (BnDictionary, Domains, Vec<DistanceMap>);

fn from_checkpoint(ck: &Checkpoint, path: &Path, source: &BnDictionary) -> Result<Saved, TtaError> {
    let format = |m: String| err(path, DictionaryProblem::Format(m));
    let mismatch = |m: String| err(path, DictionaryProblem::Mismatch(m));
    match ck.metadata.get("format") {
        Some(f) if f == FORMAT => {}
        f => return Err(format(format!("format {f:?}, expected {FORMAT:?}"))),
    }
    let layout = ck.metadata.get("bn_layout").map(String::as_str);
    if layout != Some(source.layout()) {
        return Err(mismatch(format!(
            "BatchNorm layout {layout:?}, the model's is {:?}",
            source.layout()
        )));
    }
    let fp = format!("{:016x}", source.frozen_fingerprint());
    match ck.metadata.get("frozen_fingerprint") {
        Some(f) if *f == fp => {}
        f => {
            return Err(mismatch(format!(
                "frozen weights fingerprint {f:?}, the model's is {fp:?} (made for other weights)"
            )))
        }
    }
    // An f32 tensor `[K]` (`tail` None) or `[K, tail]`, every value finite.
    let floats = |name: &str, tail: Option<usize>| -> Result<(usize, &[f32]), TtaError> {
        let want = match tail {
            Some(n) => format!("an f32 [K, {n}] tensor"),
            None => "an f32 [K] tensor".into(),
        };
        let t = match ck.get(name) {
            Some(Value::F32(t)) => t,
            Some(_) => return Err(format(format!("`{name}` is not {want}"))),
            None => return Err(format(format!("no tensor `{name}`"))),
        };
        let d = t.dims();
        let fits = match tail {
            Some(n) => d.len() == 2 && d[1] == n,
            None => d.len() == 1,
        };
        if !fits {
            return Err(format(format!("`{name}` has shape {d:?}, not {want}")));
        }
        if t.data().iter().any(|v| !v.is_finite()) {
            return Err(format(format!("`{name}` holds a non-finite value")));
        }
        Ok((d[0], t.data()))
    };
    let ints = |name: &str| -> Result<&[i64], TtaError> {
        match ck.get(name) {
            Some(Value::I64 { shape, data }) if shape.len() == 1 => Ok(data),
            Some(_) => Err(format(format!("`{name}` is not an i64 [K] tensor"))),
            None => Err(format(format!("no tensor `{name}`"))),
        }
    };
    let (k, rows) = floats("bn.rows", Some(source.row_len()))?;
    let (kp, ddfs) = floats("ddf.proxies", Some(DDF_LEN))?;
    let (kr, radius) = floats("ddf.radius", None)?;
    let (frames, created) = (ints("ddf.frames")?, ints("ddf.created")?);
    if k == 0
        || [kp, kr, frames.len(), created.len()]
            .iter()
            .any(|&n| n != k)
    {
        return Err(format(format!(
            "{k} rows but {kp} proxies, {kr} radii, {} frame counts, {} origins",
            frames.len(),
            created.len()
        )));
    }
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    if bits(&rows[..source.row_len()]) != bits(source.row(0)) {
        return Err(mismatch(
            "its source row is not this model's BatchNorm gamma/beta (made for other weights)"
                .into(),
        ));
    }
    if created[0] != 0 {
        return Err(format("proxy 0 (the source) must be calibrated".into()));
    }
    // Whitened matching (optional: absent, the matching is Euclidean).
    let whitening = match ck.get("ddf.whitening") {
        None => None,
        Some(_) => {
            let (n, w) = floats("ddf.whitening", Some(DDF_LEN))?;
            if n != DDF_LEN {
                return Err(format(format!(
                    "`ddf.whitening` has {n} rows, not {DDF_LEN}"
                )));
            }
            let mut m = Box::new([0.0f32; DDF_LEN * DDF_LEN]);
            m.copy_from_slice(w);
            Some(m)
        }
    };
    let maps = match (ck.get("speed.slope"), ck.get("speed.offset")) {
        (None, None) => vec![DistanceMap::IDENTITY; k],
        _ => {
            let (ns, slope) = floats("speed.slope", None)?;
            let (no, offset) = floats("speed.offset", None)?;
            let maps: Vec<DistanceMap> = slope
                .iter()
                .zip(offset)
                .map(|(&s, &o)| DistanceMap {
                    slope: f64::from(s),
                    offset: f64::from(o),
                })
                .collect();
            if ns != k || no != k || maps[0] != DistanceMap::IDENTITY {
                return Err(format(format!(
                    "`speed.slope` and `speed.offset` must hold {k} values each, row 0's 1 and 0"
                )));
            }
            if let Some(i) = maps.iter().position(|m| !m.is_valid()) {
                return Err(format(format!(
                    "distance map {i}: {:?}, its slope under {}",
                    maps[i],
                    DistanceMap::MIN_SLOPE
                )));
            }
            maps
        }
    };
    let mut dict = source.clone();
    dict.set_rows_after_source(&rows[source.row_len()..]);
    let mut domains = Domains::new();
    domains.set_whitening(whitening);
    for i in 0..k {
        let origin = match created[i] {
            0 => Origin::Calibrated,
            1 => Origin::Created,
            c => return Err(format(format!("proxy {i}: origin {c}, expected 0 or 1"))),
        };
        if radius[i] < 0.0 || frames[i] < 1 {
            return Err(format(format!(
                "proxy {i}: radius {} and {} frames",
                radius[i], frames[i]
            )));
        }
        let mut ddf = [0.0; DDF_LEN];
        ddf.copy_from_slice(&ddfs[i * DDF_LEN..(i + 1) * DDF_LEN]);
        domains.set(
            i,
            Proxy {
                ddf,
                radius: radius[i],
                origin,
                frames: frames[i] as u64,
            },
        );
    }
    Ok((dict, domains, maps))
}
