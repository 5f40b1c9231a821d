//! Reader for PyTorch `.pth` checkpoints, so released weights load without Python or torch.
//!
//! Since torch 1.6 `torch.save` writes a zip archive (every entry STORED, i.e. uncompressed):
//! `<archive>/data.pkl` is a pickle of the saved object, in which every tensor is a call to
//! `torch._utils._rebuild_tensor_v2(storage, offset, size, stride, ...)` and every storage is a
//! persistent id `('storage', torch.FloatStorage, key, location, numel)` whose bytes are the
//! entry `<archive>/data/<key>`. This module parses the zip and runs a small pickle machine
//! that understands exactly those objects and treats every other class as an opaque value;
//! nothing from the file is ever executed.
//!
//! All input is untrusted: every offset and length is checked, each CRC-32 is verified, and
//! anything unexpected is a [`PthError`] naming the file, never a panic.
//!
//! Reading takes time and memory linear in the file. The pickle machine adds at most one
//! value per opcode and shares every value it reuses (see `pickle`); the CRC checks read each
//! byte of the file at most once; and the tensors built, which views can make larger than the
//! file, are held to a budget of four times the file plus 1 MiB (values, shapes and names
//! together), past which the reader returns [`PthError::Tensor`] rather than expand.

mod pickle;
mod tensor;
mod zip;

use pickle::{Obj, Vm};
use std::path::Path;
use tensor::Builder;
use zip::Archive;

/// One tensor read from a checkpoint, always materialised as a contiguous row-major array.
#[derive(Debug, Clone, PartialEq)]
pub struct PthTensor {
    /// The state_dict key, e.g. `visual_encoder.conv1.conv.weight`.
    pub name: String,
    /// The tensor's size; empty for a 0-d (scalar) tensor such as `num_batches_tracked`.
    pub shape: Vec<usize>,
    /// The values in row-major order, `shape.iter().product()` of them.
    pub data: PthData,
}

/// Tensor values in the storage's own dtype: nothing is converted, so a caller sees exactly
/// what was saved. Half-precision values are kept as their raw bit patterns.
#[derive(Debug, Clone, PartialEq)]
pub enum PthData {
    /// `torch.float32` (`FloatStorage`).
    F32(Vec<f32>),
    /// `torch.float64` (`DoubleStorage`).
    F64(Vec<f64>),
    /// `torch.float16` (`HalfStorage`), IEEE binary16 bits.
    F16(Vec<u16>),
    /// `torch.bfloat16` (`BFloat16Storage`), the upper 16 bits of an f32.
    BF16(Vec<u16>),
    /// `torch.int64` (`LongStorage`).
    I64(Vec<i64>),
    /// `torch.int32` (`IntStorage`).
    I32(Vec<i32>),
    /// `torch.int16` (`ShortStorage`).
    I16(Vec<i16>),
    /// `torch.int8` (`CharStorage`).
    I8(Vec<i8>),
    /// `torch.uint8` (`ByteStorage`, or an `UntypedStorage`).
    U8(Vec<u8>),
    /// `torch.bool` (`BoolStorage`).
    Bool(Vec<bool>),
}

impl PthData {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            PthData::F32(v) => v.len(),
            PthData::F64(v) => v.len(),
            PthData::F16(v) | PthData::BF16(v) => v.len(),
            PthData::I64(v) => v.len(),
            PthData::I32(v) => v.len(),
            PthData::I16(v) => v.len(),
            PthData::I8(v) => v.len(),
            PthData::U8(v) => v.len(),
            PthData::Bool(v) => v.len(),
        }
    }

    /// True when the tensor has no elements (some dimension is 0).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The dtype as safetensors spells it (`F32`, `I64`, ...), handy for messages and checks.
    pub fn dtype_name(&self) -> &'static str {
        match self {
            PthData::F32(_) => "F32",
            PthData::F64(_) => "F64",
            PthData::F16(_) => "F16",
            PthData::BF16(_) => "BF16",
            PthData::I64(_) => "I64",
            PthData::I32(_) => "I32",
            PthData::I16(_) => "I16",
            PthData::I8(_) => "I8",
            PthData::U8(_) => "U8",
            PthData::Bool(_) => "BOOL",
        }
    }
}

/// Why a checkpoint could not be read. Every variant names the file (the `label` given to
/// [`read_pth_bytes`]) so a message is useful on its own.
#[derive(Debug, thiserror::Error)]
pub enum PthError {
    /// The file could not be read from disk.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The file is a pre-1.6 `torch.save` (a bare pickle stream, not a zip).
    #[error(
        "{file}: legacy (pre-1.6, non-zip) torch.save format is not supported; \
         re-save it with a current torch"
    )]
    Legacy {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
    },
    /// The zip structure is broken or truncated.
    #[error("{file}: bad zip: {what}")]
    Zip {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// What is wrong, e.g. which central directory entry is truncated.
        what: String,
    },
    /// A needed entry is compressed; torch never does this, so the file was repacked.
    #[error(
        "{file}: zip entry `{entry}` is compressed (method {method}); only STORED entries \
         are supported"
    )]
    Compressed {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// The entry's name in the archive, e.g. `archive/data/0`.
        entry: String,
        /// The zip compression method number (8 is deflate; STORED is 0).
        method: u16,
    },
    /// A needed entry's bytes do not match its CRC-32: the file is corrupt.
    #[error("{file}: zip entry `{entry}` is corrupt: CRC-32 is {actual:#010x}, expected {expected:#010x}")]
    Crc {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// The entry's name in the archive.
        entry: String,
        /// The CRC-32 the central directory records for the entry.
        expected: u32,
        /// The CRC-32 of the bytes actually in the file.
        actual: u32,
    },
    /// An entry the checkpoint refers to is not in the archive.
    #[error("{file}: missing record `{record}`")]
    MissingRecord {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// The entry sought, e.g. `<archive>/data.pkl` or `archive/data/3`.
        record: String,
    },
    /// The pickle uses an opcode outside the set `torch.save` emits.
    #[error("{file}: data.pkl offset {pos}: unsupported pickle opcode {opcode:#04x}")]
    UnsupportedOpcode {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// Byte offset of the opcode in `data.pkl`.
        pos: usize,
        /// The opcode byte.
        opcode: u8,
    },
    /// The pickle is malformed (truncated, stack underflow, wrong argument types, ...).
    #[error("{file}: data.pkl offset {pos}: {what}")]
    Pickle {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// Byte offset in `data.pkl` of the opcode that failed.
        pos: usize,
        /// What is wrong, e.g. a stack underflow.
        what: String,
    },
    /// A tensor's storage class is one this reader does not decode (complex, quantized, ...).
    #[error("{file}: tensor `{tensor}` has unsupported storage type `{storage}`")]
    UnsupportedDtype {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// The tensor's state_dict key.
        tensor: String,
        /// The storage class as `module.Class`, e.g. `torch.ComplexFloatStorage`.
        storage: String,
    },
    /// A tensor's size, stride or offset is invalid.
    #[error("{file}: tensor `{tensor}`: {what}")]
    Tensor {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// The tensor's state_dict key.
        tensor: String,
        /// What is invalid, e.g. its size or stride, or the size budget exceeded.
        what: String,
    },
    /// A tensor addresses bytes past the end of its storage.
    #[error(
        "{file}: tensor `{tensor}` needs {needed} bytes but storage `{record}` has {available}"
    )]
    StorageTooSmall {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// The tensor's state_dict key.
        tensor: String,
        /// The storage's entry in the archive, `<archive>/data/<key>`.
        record: String,
        /// Bytes the tensor's offset, size and stride reach, from the storage's start.
        needed: u128,
        /// Bytes the entry holds.
        available: usize,
    },
    /// The pickled object is not a state_dict, nor a dict wrapping one.
    #[error("{file}: no state_dict found: {what}")]
    NoStateDict {
        /// The file: its path, or the label given to [`read_pth_bytes`].
        file: String,
        /// Why none was found, e.g. `no dict of tensors in the checkpoint`.
        what: String,
    },
}

/// Reads every tensor of the state_dict saved in `path`, in the state_dict's order.
///
/// The file may hold the state_dict itself or a dict wrapping it (under `state_dict`,
/// `model_state_dict`, `model`, `net` or `module`, or as the only dict of tensors). Entries of
/// the state_dict that are not tensors are skipped.
pub fn read_pth(path: &Path) -> Result<Vec<PthTensor>, PthError> {
    let label = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| PthError::Io {
        file: label.clone(),
        source,
    })?;
    read_pth_bytes(&bytes, &label)
}

/// [`read_pth`] on a checkpoint already in memory; `label` names it in error messages.
pub fn read_pth_bytes(bytes: &[u8], label: &str) -> Result<Vec<PthTensor>, PthError> {
    read_counting(bytes, label, &mut 0)
}

/// [`read_pth_bytes`], setting `work` to how many times the pickle's values were looked at (the
/// measure the linear-work tests hold to).
fn read_counting(bytes: &[u8], label: &str, work: &mut u64) -> Result<Vec<PthTensor>, PthError> {
    if !bytes.starts_with(b"PK") && bytes.first() == Some(&0x80) {
        return Err(PthError::Legacy {
            file: label.to_string(),
        });
    }
    let mut archive = Archive::open(bytes, label)?;
    let pkl_name = archive.data_pkl_name()?;
    let prefix = pkl_name
        .strip_suffix("data.pkl")
        .unwrap_or_default()
        .to_string();
    let big_endian = match archive.try_record(&format!("{prefix}byteorder"))? {
        None => false,
        Some(b) => match b.strip_suffix(b"\n").unwrap_or(b) {
            b"little" => false,
            b"big" => true,
            other => {
                return Err(PthError::Zip {
                    file: label.to_string(),
                    what: format!(
                        "`{prefix}byteorder` says `{}`, expected `little` or `big`",
                        String::from_utf8_lossy(other)
                    ),
                })
            }
        },
    };
    let pickle = archive.record(&pkl_name)?;
    let mut vm = Vm::new(pickle, label);
    let root = vm.run();
    let heap = &vm.heap;
    let dict = root.and_then(|root| heap.find_state_dict(root, label));
    *work = heap.visits();
    let dict = dict?;
    let mut b = Builder::new(archive, heap, prefix, big_endian);
    let mut out = Vec::new();
    for &(k, v) in &dict.items {
        let Obj::Tensor(spec) = heap.get(v) else {
            continue;
        };
        let name = match heap.get(k) {
            Obj::Str(s) => heap.str(*s),
            other => {
                return Err(PthError::NoStateDict {
                    file: label.to_string(),
                    what: format!("a tensor is stored under a {} key", other.kind()),
                })
            }
        };
        out.push(b.tensor(name, spec)?);
    }
    *work = heap.visits();
    Ok(out)
}

/// The tests' zip and pickle writer, shared with the integration tests.
#[cfg(test)]
#[path = "../../tests/pth_writer/mod.rs"]
mod pth_writer;

#[cfg(test)]
mod tests {
    use super::pth_writer::*;

    /// The reader's work (values looked at) on the pickle built for `n`, and on the one for 4n.
    fn work_at(n: usize, build: impl Fn(usize) -> Vec<u8>) -> (u64, u64) {
        let work = |n| {
            let z = zip(&[
                ("archive/data.pkl", &build(n), 0),
                ("archive/data/0", &ten_floats(), 0),
            ]);
            let mut w = 0;
            let _ = super::read_counting(&z, "crafted.pth", &mut w);
            w
        };
        (work(n), work(4 * n))
    }

    /// Linear work: four times the input costs about four times the work (a reader comparing
    /// every entry with every entry would cost sixteen).
    fn assert_linear(what: &str, (small, large): (u64, u64)) {
        let ratio = large as f64 / small as f64;
        println!("{what}: work {small} -> {large} for 4x the input ({ratio:.2}x)");
        assert!(small > 0 && ratio < 5.0, "{what}: work grew {ratio:.2}x");
    }

    #[test]
    fn a_state_dict_of_many_tensors_is_read_in_linear_work() {
        assert_linear(
            "state_dict",
            work_at(500, |n| {
                let names: Vec<String> = (0..n).map(|i| format!("layer{i}.weight")).collect();
                state_dict(
                    names
                        .iter()
                        .map(|k| {
                            let t =
                                Pickle::default().tensor("FloatStorage", "0", 10, 0, &[10], &[1]);
                            (k.as_str(), t)
                        })
                        .collect(),
                )
            }),
        );
    }

    #[test]
    fn a_dict_shared_by_every_item_is_searched_in_linear_work() {
        // d = {k0: None, ...}; root = {j0: d, j1: d, ...}: no tensors anywhere, so the search
        // for a state_dict looks at every item of the root (and must not look into d each time).
        assert_linear(
            "shared dict",
            work_at(1000, |n| {
                let mut p = Pickle::default().op(b"\x80\x02}").op(b"q\x00(");
                for i in 0..n {
                    p = p.str(&format!("k{i}")).op(b"N");
                }
                p = p.op(b"u0}(");
                for i in 0..n {
                    p = p.str(&format!("j{i}")).op(b"h\x00");
                }
                p.op(b"u.").0
            }),
        );
    }

    #[test]
    fn a_key_set_over_and_over_is_linear_work() {
        // {x: t} with x set n times over: each SETITEM finds the slot by its index.
        assert_linear(
            "repeated key",
            work_at(1000, |n| {
                let mut p = Pickle::default().op(b"\x80\x02").ordered_dict().op(b"(");
                for _ in 0..n {
                    p = p.str("x").tensor("FloatStorage", "0", 10, 0, &[10], &[1]);
                }
                p.op(b"u.").0
            }),
        );
    }
}
