//! Weights on disk as safetensors, f32 or f16, under the PyTorch state_dict names.
//!
//! Reading loads the file into memory and converts each tensor into its f32 buffer;
//! writing goes to a temporary file beside the target and renames it into place, so a crash
//! never leaves a half-written checkpoint.

use crate::ModelError;
use half::f16;
use safetensors::tensor::{Dtype, SafeTensors, TensorView, View};
use std::borrow::Cow;
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;
use tensor::{Shape, Tensor};

/// A checkpoint entry: float tensors become f32 [`Tensor`]s; integer ones (BatchNorm's
/// `num_batches_tracked`) keep their values.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A float tensor, converted to f32 whatever precision it was stored in.
    F32(Tensor),
    /// An integer tensor (stored as i64 or i32).
    I64 {
        /// Its dimensions; empty for a scalar such as `num_batches_tracked`.
        shape: Vec<usize>,
        /// Its values in row-major order.
        data: Vec<i64>,
    },
}

/// How floats are stored in a saved file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum StoreAs {
    /// Single precision: the values exactly.
    #[default]
    F32,
    /// Half precision: half the bytes, poses within about 1e-3 of f32.
    F16,
}

/// Named tensors in file order, plus the file's metadata.
#[derive(Clone, Debug, Default)]
pub struct Checkpoint {
    /// `(state_dict name, value)` pairs, in file order when read (state_dict order for a
    /// `.pth`).
    pub tensors: Vec<(String, Value)>,
    /// The safetensors header's `__metadata__` strings (e.g. a trainer's `epoch` and
    /// `step`); empty when the file has none (always, for a `.pth`).
    pub metadata: HashMap<String, String>,
    /// Bytes each tensor took in the file it was read from (empty for a built checkpoint).
    pub stored_bytes: HashMap<String, usize>,
}

impl Checkpoint {
    /// The entry called `name`.
    pub fn get(&self, name: &str) -> Option<&Value> {
        self.tensors.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
}

fn format_err(path: &Path, msg: impl Into<String>) -> ModelError {
    ModelError::Format {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

/// Reads a safetensors file (f32, f16, bf16, f64 floats; i64 and i32 integers).
pub fn read_safetensors(path: &Path) -> Result<Checkpoint, ModelError> {
    // Read, not mapped: every tensor is copied out anyway, and a map of a file that another
    // process changes would be undefined behaviour.
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    parse_safetensors(&bytes, path)
}

/// Parses safetensors bytes; `path` names them in errors.
pub fn parse_safetensors(bytes: &[u8], path: &Path) -> Result<Checkpoint, ModelError> {
    check_offsets(bytes).map_err(|msg| format_err(path, msg))?;
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| format_err(path, format!("not a safetensors file: {e}")))?;
    let (_, meta) =
        SafeTensors::read_metadata(bytes).map_err(|e| format_err(path, e.to_string()))?;
    let mut entries: Vec<(String, TensorView<'_>)> = st.tensors();
    // File order (by data offset), so listings read like the file.
    entries.sort_by_key(|(_, v)| v.data().as_ptr() as usize);
    let mut tensors = Vec::with_capacity(entries.len());
    let mut stored_bytes = HashMap::new();
    for (name, v) in entries {
        stored_bytes.insert(name.clone(), v.data().len());
        let value = convert(&name, &v)
            .map_err(|msg| format_err(path, format!("tensor `{name}`: {msg}")))?;
        tensors.push((name, value));
    }
    Ok(Checkpoint {
        tensors,
        metadata: meta.metadata().clone().unwrap_or_default(),
        stored_bytes,
    })
}

/// The mean of checkpoints with the same tensors (names, kinds and shapes, in any order):
/// every float tensor averaged element by element in f64, integer tensors taken from the
/// last. Weight averaging of a run's last epochs smooths their epoch-to-epoch swings.
pub fn average(cks: &[Checkpoint]) -> Result<Checkpoint, ModelError> {
    let last = cks
        .last()
        .ok_or_else(|| ModelError::Arg("nothing to average".into()))?;
    let mut out = Checkpoint {
        metadata: last.metadata.clone(),
        ..Default::default()
    };
    for (name, v) in &last.tensors {
        let value = match v {
            Value::F32(t) => {
                let mut sum = vec![0f64; t.numel()];
                for ck in cks {
                    match ck.get(name) {
                        Some(Value::F32(u)) if u.dims() == t.dims() => sum
                            .iter_mut()
                            .zip(u.data())
                            .for_each(|(s, &x)| *s += x as f64),
                        _ => return Err(ModelError::BadTensor {
                            name: name.clone(),
                            msg: "missing, or of another kind or shape, in a checkpoint to average"
                                .into(),
                        }),
                    }
                }
                let n = cks.len() as f64;
                Value::F32(Tensor::from_vec(
                    t.shape(),
                    sum.into_iter().map(|s| (s / n) as f32).collect(),
                )?)
            }
            other => other.clone(),
        };
        out.tensors.push((name.clone(), value));
    }
    if let Some(ck) = cks.iter().find(|c| c.tensors.len() != last.tensors.len()) {
        let extra = ck.tensors.iter().find(|(n, _)| last.get(n).is_none());
        return Err(ModelError::Arg(format!(
            "checkpoints to average hold different tensors{}",
            extra.map_or(String::new(), |(n, _)| format!(" (`{n}`)"))
        )));
    }
    Ok(out)
}

/// Every tensor's data must end within the file. Checked before the `safetensors` crate sees
/// the header: its 0.8 validation adds the largest end offset to the header length unchecked,
/// which overflows (a panic in debug builds) for offsets near 2^64.
fn check_offsets(bytes: &[u8]) -> Result<(), String> {
    let n = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        .ok_or("not a safetensors file: shorter than its 8-byte header length")?;
    let header = usize::try_from(n)
        .ok()
        .and_then(|n| bytes.get(8..8usize.checked_add(n)?))
        .ok_or_else(|| {
            format!(
                "not a safetensors file: header of {n} bytes in a file of {}",
                bytes.len()
            )
        })?;
    let Ok(serde_json::Value::Object(entries)) = serde_json::from_slice(header) else {
        // Left for the parser to name.
        return Ok(());
    };
    let data = (bytes.len() - 8 - header.len()) as u64;
    for (name, e) in &entries {
        if let Some(offsets) = e.get("data_offsets").and_then(|o| o.as_array()) {
            if offsets.iter().any(|o| o.as_u64().is_none_or(|o| o > data)) {
                return Err(format!(
                    "tensor `{name}`: data offsets {offsets:?} beyond the file's {data} data bytes"
                ));
            }
        }
    }
    Ok(())
}

fn convert(name: &str, v: &TensorView<'_>) -> Result<Value, String> {
    let (shape, b) = (v.shape().to_vec(), v.data());
    let floats = |vals: Vec<f32>| -> Result<Value, String> {
        let s = Shape::new(&shape).map_err(|e| format!("{e}"))?;
        Tensor::from_vec(s, vals)
            .map(Value::F32)
            .map_err(|e| format!("{e}"))
    };
    let _ = name;
    match v.dtype() {
        Dtype::F32 => floats(
            b.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        ),
        Dtype::F16 => floats(
            b.chunks_exact(2)
                .map(|c| f16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
        ),
        Dtype::BF16 => floats(
            b.chunks_exact(2)
                .map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
        ),
        Dtype::F64 => floats(
            b.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32)
                .collect(),
        ),
        Dtype::I64 => Ok(Value::I64 {
            shape,
            data: b
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
                .collect(),
        }),
        Dtype::I32 => Ok(Value::I64 {
            shape,
            data: b
                .chunks_exact(4)
                .map(|c| i32::from_le_bytes(c.try_into().unwrap()) as i64)
                .collect(),
        }),
        d => Err(format!("unsupported dtype {d:?}")),
    }
}

/// One tensor ready to serialise.
struct Raw {
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl View for &Raw {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// Serialises `ck` to safetensors bytes, floats stored as `store`.
pub fn to_safetensors_bytes(ck: &Checkpoint, store: StoreAs) -> Result<Vec<u8>, ModelError> {
    let raws: Vec<(String, Raw)> = ck
        .tensors
        .iter()
        .map(|(name, v)| {
            let raw = match v {
                Value::F32(t) => match store {
                    StoreAs::F32 => Raw {
                        dtype: Dtype::F32,
                        shape: t.dims().to_vec(),
                        bytes: t.data().iter().flat_map(|x| x.to_le_bytes()).collect(),
                    },
                    StoreAs::F16 => Raw {
                        dtype: Dtype::F16,
                        shape: t.dims().to_vec(),
                        bytes: t.to_f16().iter().flat_map(|x| x.to_le_bytes()).collect(),
                    },
                },
                Value::I64 { shape, data } => Raw {
                    dtype: Dtype::I64,
                    shape: shape.clone(),
                    bytes: data.iter().flat_map(|x| x.to_le_bytes()).collect(),
                },
            };
            (name.clone(), raw)
        })
        .collect();
    let meta = (!ck.metadata.is_empty()).then(|| ck.metadata.clone());
    safetensors::serialize(raws.iter().map(|(n, r)| (n.as_str(), r)), meta)
        .map_err(|e| ModelError::Arg(format!("safetensors serialisation: {e}")))
}

/// Writes `ck` to `path` atomically (temporary file, fsync, rename).
pub fn write_safetensors(ck: &Checkpoint, store: StoreAs, path: &Path) -> Result<(), ModelError> {
    let bytes = to_safetensors_bytes(ck, store)?;
    write_atomic(path, &bytes)
}

/// Writes `bytes` to `path` through a temporary file in the same folder, synced, and a rename:
/// a process killed at any point leaves `path` as it was or wholly new.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| ModelError::Arg(format!("{}: not a file path", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let io = |e| ModelError::io(&tmp, e);
    let mut f = std::fs::File::create(&tmp).map_err(io)?;
    f.write_all(bytes).map_err(io)?;
    f.sync_all().map_err(io)?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| ModelError::io(path, e))?;
    // The rename itself reaches the disk only with the folder (on Linux; elsewhere a folder
    // cannot be opened to sync, and the rename is as durable as the platform makes it).
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The first bytes of a zip archive, which a PyTorch `.pth` file is.
const ZIP_MAGIC: &[u8] = b"PK\x03\x04";

/// Reads a checkpoint in either format, told apart by their first bytes: a PyTorch `.pth`
/// (a zip archive; feature `pth`) or safetensors.
pub fn read_checkpoint(path: &Path) -> Result<Checkpoint, ModelError> {
    let mut head = [0u8; 4];
    let n = std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
        .map_err(|e| ModelError::io(path, e))?;
    if head[..n] == *ZIP_MAGIC {
        read_pth_checkpoint(path)
    } else {
        read_safetensors(path)
    }
}

/// [`read_checkpoint`] of a file's bytes; `label` names it in errors.
pub fn parse_checkpoint(bytes: &[u8], label: &str) -> Result<Checkpoint, ModelError> {
    if bytes.starts_with(ZIP_MAGIC) {
        #[cfg(feature = "pth")]
        {
            let list = crate::pth::read_pth_bytes(bytes, label)
                .map_err(|e| format_err(Path::new(label), e.to_string()))?;
            return pth_checkpoint(list, Path::new(label));
        }
        #[cfg(not(feature = "pth"))]
        return Err(no_pth(Path::new(label)));
    }
    parse_safetensors(bytes, Path::new(label))
}

#[cfg(not(feature = "pth"))]
fn no_pth(path: &Path) -> ModelError {
    format_err(
        path,
        "a PyTorch .pth file, and this build has no .pth reader (cargo feature `pth`)",
    )
}

/// A `.pth` state_dict as a [`Checkpoint`]: floats widened or narrowed to f32, integers kept.
pub fn read_pth_checkpoint(path: &Path) -> Result<Checkpoint, ModelError> {
    #[cfg(feature = "pth")]
    {
        let list = crate::pth::read_pth(path).map_err(|e| format_err(path, e.to_string()))?;
        pth_checkpoint(list, path)
    }
    #[cfg(not(feature = "pth"))]
    Err(no_pth(path))
}

#[cfg(feature = "pth")]
fn pth_checkpoint(list: Vec<crate::pth::PthTensor>, path: &Path) -> Result<Checkpoint, ModelError> {
    use crate::pth::PthData;
    let mut ck = Checkpoint::default();
    for t in list {
        let bytes;
        let value = match t.data {
            PthData::F32(v) => {
                bytes = 4 * v.len();
                floats(path, &t.name, &t.shape, v)?
            }
            PthData::F64(v) => {
                bytes = 8 * v.len();
                floats(
                    path,
                    &t.name,
                    &t.shape,
                    v.into_iter().map(|x| x as f32).collect(),
                )?
            }
            PthData::F16(v) => {
                bytes = 2 * v.len();
                floats(
                    path,
                    &t.name,
                    &t.shape,
                    v.into_iter().map(|x| f16::from_bits(x).to_f32()).collect(),
                )?
            }
            PthData::BF16(v) => {
                bytes = 2 * v.len();
                floats(
                    path,
                    &t.name,
                    &t.shape,
                    v.into_iter()
                        .map(|x| half::bf16::from_bits(x).to_f32())
                        .collect(),
                )?
            }
            PthData::I64(v) => {
                bytes = 8 * v.len();
                Value::I64 {
                    shape: t.shape.clone(),
                    data: v,
                }
            }
            PthData::I32(v) => {
                bytes = 4 * v.len();
                Value::I64 {
                    shape: t.shape.clone(),
                    data: v.into_iter().map(i64::from).collect(),
                }
            }
            _ => {
                return Err(format_err(
                    path,
                    format!("tensor `{}`: unsupported dtype for a model weight", t.name),
                ))
            }
        };
        ck.stored_bytes.insert(t.name.clone(), bytes);
        ck.tensors.push((t.name, value));
    }
    Ok(ck)
}

#[cfg(feature = "pth")]
fn floats(path: &Path, name: &str, shape: &[usize], v: Vec<f32>) -> Result<Value, ModelError> {
    let s = Shape::new(shape).map_err(|e| format_err(path, format!("tensor `{name}`: {e}")))?;
    Tensor::from_vec(s, v)
        .map(Value::F32)
        .map_err(|e| format_err(path, format!("tensor `{name}`: {e}")))
}
