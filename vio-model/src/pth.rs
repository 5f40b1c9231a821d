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

use std::collections::{HashMap, HashSet};
use std::path::Path;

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
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// The file is a pre-1.6 `torch.save` (a bare pickle stream, not a zip).
    #[error(
        "{file}: legacy (pre-1.6, non-zip) torch.save format is not supported; \
         re-save it with a current torch"
    )]
    Legacy { file: String },
    /// The zip structure is broken or truncated.
    #[error("{file}: bad zip: {what}")]
    Zip { file: String, what: String },
    /// A needed entry is compressed; torch never does this, so the file was repacked.
    #[error(
        "{file}: zip entry `{entry}` is compressed (method {method}); only STORED entries \
         are supported"
    )]
    Compressed {
        file: String,
        entry: String,
        method: u16,
    },
    /// A needed entry's bytes do not match its CRC-32: the file is corrupt.
    #[error("{file}: zip entry `{entry}` is corrupt: CRC-32 is {actual:#010x}, expected {expected:#010x}")]
    Crc {
        file: String,
        entry: String,
        expected: u32,
        actual: u32,
    },
    /// An entry the checkpoint refers to is not in the archive.
    #[error("{file}: missing record `{record}`")]
    MissingRecord { file: String, record: String },
    /// The pickle uses an opcode outside the set `torch.save` emits.
    #[error("{file}: data.pkl offset {pos}: unsupported pickle opcode {opcode:#04x}")]
    UnsupportedOpcode {
        file: String,
        pos: usize,
        opcode: u8,
    },
    /// The pickle is malformed (truncated, stack underflow, wrong argument types, ...).
    #[error("{file}: data.pkl offset {pos}: {what}")]
    Pickle {
        file: String,
        pos: usize,
        what: String,
    },
    /// A tensor's storage class is one this reader does not decode (complex, quantized, ...).
    #[error("{file}: tensor `{tensor}` has unsupported storage type `{storage}`")]
    UnsupportedDtype {
        file: String,
        tensor: String,
        storage: String,
    },
    /// A tensor's size, stride or offset is invalid.
    #[error("{file}: tensor `{tensor}`: {what}")]
    Tensor {
        file: String,
        tensor: String,
        what: String,
    },
    /// A tensor addresses bytes past the end of its storage.
    #[error(
        "{file}: tensor `{tensor}` needs {needed} bytes but storage `{record}` has {available}"
    )]
    StorageTooSmall {
        file: String,
        tensor: String,
        record: String,
        needed: u128,
        available: usize,
    },
    /// The pickled object is not a state_dict, nor a dict wrapping one.
    #[error("{file}: no state_dict found: {what}")]
    NoStateDict { file: String, what: String },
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
    let root = vm.run()?;
    let dict = find_state_dict(&vm.objs, root, label)?;
    let mut out = Vec::new();
    let mut budget = output_budget(bytes.len());
    for &(k, v) in &dict.items {
        let Obj::Tensor(spec) = &vm.objs[v] else {
            continue;
        };
        let name = match &vm.objs[k] {
            Obj::Str(s) => s.clone(),
            other => {
                return Err(PthError::NoStateDict {
                    file: label.to_string(),
                    what: format!("a tensor is stored under a {} key", other.kind()),
                })
            }
        };
        let t = materialize(
            &mut archive,
            &vm.objs,
            &prefix,
            big_endian,
            &mut budget,
            name,
            spec,
        )?;
        out.push(t);
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Zip

/// Little-endian reads at an offset, `None` past the end.
fn le_u16(b: &[u8], at: usize) -> Option<u16> {
    let s = b.get(at..at.checked_add(2)?)?;
    Some(u16::from_le_bytes([s[0], s[1]]))
}

fn le_u32(b: &[u8], at: usize) -> Option<u32> {
    let s = b.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

fn le_u64(b: &[u8], at: usize) -> Option<u64> {
    let s = b.get(at..at.checked_add(8)?)?;
    let mut a = [0u8; 8];
    a.copy_from_slice(s);
    Some(u64::from_le_bytes(a))
}

const CRC_TABLE: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

fn crc32(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in data {
        c = CRC_TABLE[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8);
    }
    !c
}

/// One central-directory entry.
struct Entry {
    name: String,
    method: u16,
    flags: u16,
    crc: u32,
    compressed: u64,
    uncompressed: u64,
    local_offset: u64,
}

/// The zip's central directory, with each entry's data located and checked on first use.
struct Archive<'a> {
    file: &'a str,
    bytes: &'a [u8],
    entries: Vec<Entry>,
    index: HashMap<String, usize>,
    verified: HashSet<usize>,
}

impl<'a> Archive<'a> {
    fn err(&self, what: impl Into<String>) -> PthError {
        PthError::Zip {
            file: self.file.to_string(),
            what: what.into(),
        }
    }

    fn open(bytes: &'a [u8], file: &'a str) -> Result<Self, PthError> {
        let mut a = Archive {
            file,
            bytes,
            entries: Vec::new(),
            index: HashMap::new(),
            verified: HashSet::new(),
        };
        let b = bytes;
        // End of central directory: 22 bytes plus a comment of up to 64 KiB, at the very end.
        const EOCD: u32 = 0x0605_4b50;
        let lowest = b.len().saturating_sub(22 + 0xffff);
        let mut eocd = None;
        let mut p = b.len().checked_sub(22);
        while let Some(pos) = p {
            if pos < lowest {
                break;
            }
            if le_u32(b, pos) == Some(EOCD) {
                let comment = le_u16(b, pos + 20).unwrap_or(u16::MAX) as usize;
                if pos + 22 + comment <= b.len() {
                    eocd = Some(pos);
                    break;
                }
            }
            p = pos.checked_sub(1);
        }
        let Some(eocd) = eocd else {
            return Err(a.err("no end-of-central-directory record (not a zip, or truncated)"));
        };
        let short = || a.err("end-of-central-directory record is truncated");
        let mut count = le_u16(b, eocd + 10).ok_or_else(short)? as u64;
        let mut cd_size = le_u32(b, eocd + 12).ok_or_else(short)? as u64;
        let mut cd_offset = le_u32(b, eocd + 16).ok_or_else(short)? as u64;
        if count == 0xffff || cd_size == 0xffff_ffff || cd_offset == 0xffff_ffff {
            // Zip64: a locator just before the EOCD points at the 64-bit record.
            let loc = eocd
                .checked_sub(20)
                .filter(|&l| le_u32(b, l) == Some(0x0706_4b50))
                .ok_or_else(|| {
                    a.err("zip64 sizes without a zip64 end-of-central-directory locator")
                })?;
            let rec = le_u64(b, loc + 8).ok_or_else(|| a.err("zip64 locator is truncated"))?;
            let rec = usize::try_from(rec)
                .ok()
                .filter(|&r| le_u32(b, r) == Some(0x0606_4b50))
                .ok_or_else(|| {
                    a.err(format!(
                        "no zip64 end-of-central-directory record at offset {rec}"
                    ))
                })?;
            let short64 = || a.err("zip64 end-of-central-directory record is truncated");
            count = le_u64(b, rec + 32).ok_or_else(short64)?;
            cd_size = le_u64(b, rec + 40).ok_or_else(short64)?;
            cd_offset = le_u64(b, rec + 48).ok_or_else(short64)?;
        }
        let cd_start = usize::try_from(cd_offset).ok();
        let cd_end = cd_start.and_then(|s| s.checked_add(usize::try_from(cd_size).ok()?));
        let (Some(cd_start), Some(cd_end)) = (cd_start, cd_end) else {
            return Err(a.err("central directory offset overflows"));
        };
        if cd_end > b.len() {
            return Err(a.err(format!(
                "central directory (offset {cd_start}, {cd_size} bytes) runs past the end of the \
                 {}-byte file",
                b.len()
            )));
        }
        let cd = &b[cd_start..cd_end];
        let mut at = 0usize;
        let mut entries = Vec::with_capacity((count as usize).min(cd.len() / 46));
        for i in 0..count {
            let bad = |what: &str| format!("central directory entry {i}: {what}");
            if le_u32(cd, at) != Some(0x0201_4b50) {
                return Err(a.err(bad("bad signature or truncated")));
            }
            let hdr = cd.get(at..at + 46).ok_or_else(|| a.err(bad("truncated")))?;
            let u16_at = |o: usize| u16::from_le_bytes([hdr[o], hdr[o + 1]]);
            let u32_at =
                |o: usize| u32::from_le_bytes([hdr[o], hdr[o + 1], hdr[o + 2], hdr[o + 3]]);
            let flags = u16_at(8);
            let method = u16_at(10);
            let crc = u32_at(16);
            let mut compressed = u32_at(20) as u64;
            let mut uncompressed = u32_at(24) as u64;
            let name_len = u16_at(28) as usize;
            let extra_len = u16_at(30) as usize;
            let comment_len = u16_at(32) as usize;
            let mut local_offset = u32_at(42) as u64;
            let name_start = at + 46;
            let extra_start = name_start + name_len;
            let next = extra_start + extra_len + comment_len;
            let name = cd
                .get(name_start..extra_start)
                .ok_or_else(|| a.err(bad("name is truncated")))?;
            let name = String::from_utf8_lossy(name).into_owned();
            let mut extra = cd
                .get(extra_start..extra_start + extra_len)
                .ok_or_else(|| a.err(bad("extra field is truncated")))?;
            // Zip64 extended information replaces the saturated 32-bit fields, in order.
            while extra.len() >= 4 {
                let id = u16::from_le_bytes([extra[0], extra[1]]);
                let len = u16::from_le_bytes([extra[2], extra[3]]) as usize;
                let body = extra
                    .get(4..4 + len)
                    .ok_or_else(|| a.err(bad("extra field is truncated")))?;
                if id == 0x0001 {
                    let mut k = 0;
                    let mut take = |v: &mut u64| -> Result<(), PthError> {
                        if *v == 0xffff_ffff {
                            *v = le_u64(body, k)
                                .ok_or_else(|| a.err(bad("zip64 extra field is truncated")))?;
                            k += 8;
                        }
                        Ok(())
                    };
                    take(&mut uncompressed)?;
                    take(&mut compressed)?;
                    take(&mut local_offset)?;
                }
                extra = &extra[4 + len..];
            }
            if next > cd.len() {
                return Err(a.err(bad("comment is truncated")));
            }
            at = next;
            entries.push(Entry {
                name,
                method,
                flags,
                crc,
                compressed,
                uncompressed,
                local_offset,
            });
        }
        for (i, e) in entries.iter().enumerate() {
            a.index.insert(e.name.clone(), i);
        }
        a.entries = entries;
        Ok(a)
    }

    /// The pickle entry, `<dir>/data.pkl`, whatever the top-level directory is called.
    fn data_pkl_name(&self) -> Result<String, PthError> {
        self.entries
            .iter()
            .map(|e| &e.name)
            .find(|n| {
                n.strip_suffix("/data.pkl")
                    .is_some_and(|dir| !dir.is_empty() && !dir.contains('/'))
            })
            .cloned()
            .ok_or_else(|| PthError::MissingRecord {
                file: self.file.to_string(),
                record: "<archive>/data.pkl".to_string(),
            })
    }

    fn record(&mut self, name: &str) -> Result<&'a [u8], PthError> {
        self.try_record(name)?
            .ok_or_else(|| PthError::MissingRecord {
                file: self.file.to_string(),
                record: name.to_string(),
            })
    }

    /// The bytes of entry `name`, `None` if there is no such entry.
    fn try_record(&mut self, name: &str) -> Result<Option<&'a [u8]>, PthError> {
        let Some(&i) = self.index.get(name) else {
            return Ok(None);
        };
        let e = &self.entries[i];
        let bad = |what: String| PthError::Zip {
            file: self.file.to_string(),
            what: format!("entry `{name}`: {what}"),
        };
        if e.flags & 1 != 0 {
            return Err(bad("is encrypted".to_string()));
        }
        if e.method != 0 {
            return Err(PthError::Compressed {
                file: self.file.to_string(),
                entry: name.to_string(),
                method: e.method,
            });
        }
        if e.compressed != e.uncompressed {
            return Err(bad(format!(
                "STORED but compressed size {} differs from size {}",
                e.compressed, e.uncompressed
            )));
        }
        let b = self.bytes;
        let lo = usize::try_from(e.local_offset)
            .ok()
            .filter(|&lo| le_u32(b, lo) == Some(0x0403_4b50))
            .ok_or_else(|| bad(format!("no local file header at offset {}", e.local_offset)))?;
        let (Some(name_len), Some(extra_len)) = (le_u16(b, lo + 26), le_u16(b, lo + 28)) else {
            return Err(bad("local file header is truncated".to_string()));
        };
        let name_start = lo + 30;
        let data_start = name_start + name_len as usize + extra_len as usize;
        if b.get(name_start..name_start + name_len as usize) != Some(name.as_bytes()) {
            return Err(bad("local file header names a different entry".to_string()));
        }
        let data = usize::try_from(e.uncompressed)
            .ok()
            .and_then(|n| b.get(data_start..data_start.checked_add(n)?))
            .ok_or_else(|| {
                bad(format!(
                    "{} bytes at offset {data_start} run past the end of the {}-byte file",
                    e.uncompressed,
                    b.len()
                ))
            })?;
        if !self.verified.contains(&i) {
            let actual = crc32(data);
            if actual != e.crc {
                return Err(PthError::Crc {
                    file: self.file.to_string(),
                    entry: name.to_string(),
                    expected: e.crc,
                    actual,
                });
            }
            self.verified.insert(i);
        }
        Ok(Some(data))
    }
}

// ---------------------------------------------------------------------------------------------
// Pickle

type Id = usize;

/// A dict in insertion order (Python's, and so the state_dict's), with an index for the keys
/// that can be compared without Python semantics.
#[derive(Default)]
struct Dict {
    items: Vec<(Id, Id)>,
    index: HashMap<Key, usize>,
}

#[derive(PartialEq, Eq, Hash)]
enum Key {
    Str(String),
    Int(i64),
}

/// Element types of torch storages.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Dtype {
    F32,
    F64,
    F16,
    BF16,
    I64,
    I32,
    I16,
    I8,
    U8,
    Bool,
}

impl Dtype {
    fn from_storage(name: &str) -> Option<Dtype> {
        Some(match name {
            "FloatStorage" => Dtype::F32,
            "DoubleStorage" => Dtype::F64,
            "HalfStorage" => Dtype::F16,
            "BFloat16Storage" => Dtype::BF16,
            "LongStorage" => Dtype::I64,
            "IntStorage" => Dtype::I32,
            "ShortStorage" => Dtype::I16,
            "CharStorage" => Dtype::I8,
            "ByteStorage" | "UntypedStorage" => Dtype::U8,
            "BoolStorage" => Dtype::Bool,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Dtype::F64 | Dtype::I64 => 8,
            Dtype::F32 | Dtype::I32 => 4,
            Dtype::F16 | Dtype::BF16 | Dtype::I16 => 2,
            Dtype::I8 | Dtype::U8 | Dtype::Bool => 1,
        }
    }
}

/// A tensor as `_rebuild_tensor_v2` describes it, checked when it is materialised.
struct TensorSpec {
    storage: Id,
    offset: i64,
    size: Vec<i64>,
    stride: Vec<i64>,
}

/// A pickled value. Containers refer to other values by their index in the arena, so a dict
/// memoised before its items are set (as every pickler does) is shared, not copied.
enum Obj {
    None,
    Bool(bool),
    Int(i64),
    Float,
    Str(String),
    Bytes,
    Tuple(Vec<Id>),
    List(Vec<Id>),
    Dict(Dict),
    Set(Vec<Id>),
    Global {
        module: String,
        name: String,
    },
    Storage {
        type_name: String,
        key: String,
    },
    Tensor(TensorSpec),
    /// An instance of a class this reader does not interpret (kept so the rest still loads).
    Opaque(String),
}

impl Obj {
    fn kind(&self) -> &'static str {
        match self {
            Obj::None => "None",
            Obj::Bool(_) => "bool",
            Obj::Int(_) => "int",
            Obj::Float => "float",
            Obj::Str(_) => "str",
            Obj::Bytes => "bytes",
            Obj::Tuple(_) => "tuple",
            Obj::List(_) => "list",
            Obj::Dict(_) => "dict",
            Obj::Set(_) => "set",
            Obj::Global { .. } => "global",
            Obj::Storage { .. } => "storage",
            Obj::Tensor(_) => "tensor",
            Obj::Opaque(_) => "object",
        }
    }

    /// The kind, with the class name for opaque objects.
    fn describe(&self) -> String {
        match self {
            Obj::Opaque(class) => format!("an object of `{class}`"),
            o => format!("a {}", o.kind()),
        }
    }
}

/// How deep `_rebuild_from_type_v2` may nest calls; torch uses one level.
const MAX_CALL_DEPTH: usize = 8;

/// A pickle machine restricted to building data: globals are names, calls to known torch
/// functions build tensors, calls to anything else build [`Obj::Opaque`].
struct Vm<'a> {
    file: &'a str,
    data: &'a [u8],
    pos: usize,
    /// Position of the opcode being executed, for messages.
    op_pos: usize,
    objs: Vec<Obj>,
    stack: Vec<Id>,
    marks: Vec<usize>,
    memo: HashMap<u64, Id>,
}

type PResult<T> = Result<T, PthError>;

impl<'a> Vm<'a> {
    fn new(data: &'a [u8], file: &'a str) -> Self {
        Vm {
            file,
            data,
            pos: 0,
            op_pos: 0,
            objs: Vec::new(),
            stack: Vec::new(),
            marks: Vec::new(),
            memo: HashMap::new(),
        }
    }

    fn err(&self, what: impl Into<String>) -> PthError {
        PthError::Pickle {
            file: self.file.to_string(),
            pos: self.op_pos,
            what: what.into(),
        }
    }

    fn take(&mut self, n: usize) -> PResult<&'a [u8]> {
        let data = self.data;
        let s = self
            .pos
            .checked_add(n)
            .and_then(|end| data.get(self.pos..end))
            .ok_or_else(|| self.err("pickle is truncated"))?;
        self.pos += n;
        Ok(s)
    }

    fn take_arr<const N: usize>(&mut self) -> PResult<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn u8(&mut self) -> PResult<u8> {
        Ok(self.take_arr::<1>()?[0])
    }

    fn u16(&mut self) -> PResult<u16> {
        Ok(u16::from_le_bytes(self.take_arr()?))
    }

    fn u32(&mut self) -> PResult<u32> {
        Ok(u32::from_le_bytes(self.take_arr()?))
    }

    fn u64(&mut self) -> PResult<u64> {
        Ok(u64::from_le_bytes(self.take_arr()?))
    }

    /// A length argument, which must fit in what is left of the pickle.
    fn len_arg(&mut self, n: u64) -> PResult<usize> {
        usize::try_from(n)
            .ok()
            .filter(|&n| n <= self.data.len() - self.pos.min(self.data.len()))
            .ok_or_else(|| self.err(format!("length {n} runs past the end of the pickle")))
    }

    fn line(&mut self) -> PResult<String> {
        let rest = self.data.get(self.pos..).unwrap_or(&[]);
        let n = rest
            .iter()
            .position(|&c| c == b'\n')
            .ok_or_else(|| self.err("unterminated GLOBAL name"))?;
        let s = std::str::from_utf8(&rest[..n])
            .map_err(|_| self.err("GLOBAL name is not UTF-8"))?
            .to_string();
        self.pos += n + 1;
        Ok(s)
    }

    fn str_arg(&mut self, n: usize) -> PResult<String> {
        let b = self.take(n)?;
        std::str::from_utf8(b)
            .map(str::to_string)
            .map_err(|_| self.err("string is not valid UTF-8"))
    }

    fn alloc(&mut self, o: Obj) -> Id {
        self.objs.push(o);
        self.objs.len() - 1
    }

    fn push(&mut self, o: Obj) {
        let id = self.alloc(o);
        self.stack.push(id);
    }

    /// The bottom of the current mark frame: pops may not go below it.
    fn floor(&self) -> usize {
        self.marks.last().copied().unwrap_or(0)
    }

    fn pop(&mut self) -> PResult<Id> {
        if self.stack.len() <= self.floor() {
            return Err(self.err("stack underflow"));
        }
        self.stack.pop().ok_or_else(|| self.err("stack underflow"))
    }

    fn peek(&self) -> PResult<Id> {
        if self.stack.len() <= self.floor() {
            return Err(self.err("stack underflow"));
        }
        self.stack
            .last()
            .copied()
            .ok_or_else(|| self.err("stack underflow"))
    }

    fn pop_mark(&mut self) -> PResult<Vec<Id>> {
        let m = self
            .marks
            .pop()
            .ok_or_else(|| self.err("no MARK on the stack"))?;
        Ok(self.stack.split_off(m.min(self.stack.len())))
    }

    fn int_of(&self, id: Id, what: &str) -> PResult<i64> {
        match &self.objs[id] {
            Obj::Int(i) => Ok(*i),
            Obj::Bool(b) => Ok(*b as i64),
            o => Err(self.err(format!("{what} is a {}, expected an int", o.kind()))),
        }
    }

    fn ints_of(&self, id: Id, what: &str) -> PResult<Vec<i64>> {
        match &self.objs[id] {
            Obj::Tuple(v) | Obj::List(v) => v.iter().map(|&i| self.int_of(i, what)).collect(),
            o => Err(self.err(format!("{what} is a {}, expected a tuple", o.kind()))),
        }
    }

    fn set_item(&mut self, dict: Id, k: Id, v: Id) -> PResult<()> {
        let key = match &self.objs[k] {
            Obj::Str(s) => Some(Key::Str(s.clone())),
            Obj::Int(i) => Some(Key::Int(*i)),
            _ => None,
        };
        match &mut self.objs[dict] {
            Obj::Dict(d) => {
                match key {
                    Some(key) => match d.index.get(&key) {
                        Some(&slot) => d.items[slot].1 = v,
                        None => {
                            d.index.insert(key, d.items.len());
                            d.items.push((k, v));
                        }
                    },
                    None => d.items.push((k, v)),
                }
                Ok(())
            }
            Obj::Opaque(_) => Ok(()),
            o => {
                let kind = o.kind();
                Err(self.err(format!("SETITEM on a {kind}")))
            }
        }
    }

    fn extend(&mut self, list: Id, items: Vec<Id>) -> PResult<()> {
        match &mut self.objs[list] {
            Obj::List(l) | Obj::Set(l) => {
                l.extend(items);
                Ok(())
            }
            Obj::Opaque(_) => Ok(()),
            o => {
                let kind = o.kind();
                Err(self.err(format!("APPEND to a {kind}")))
            }
        }
    }

    /// `BINPERSID`: torch's persistent id for a storage.
    fn persistent_load(&mut self, pid: Id) -> PResult<Obj> {
        let Obj::Tuple(t) = &self.objs[pid] else {
            return Err(self.err(format!(
                "persistent id is a {}, expected a tuple",
                self.objs[pid].kind()
            )));
        };
        let t = t.clone();
        if t.len() < 5 || !matches!(&self.objs[t[0]], Obj::Str(s) if s == "storage") {
            return Err(self.err("persistent id is not ('storage', type, key, location, numel)"));
        }
        let type_name = match &self.objs[t[1]] {
            Obj::Global { module, name } => format!("{module}.{name}"),
            o => return Err(self.err(format!("storage type is a {}, expected a class", o.kind()))),
        };
        let key = match &self.objs[t[2]] {
            Obj::Str(s) => s.clone(),
            Obj::Int(i) => i.to_string(),
            o => return Err(self.err(format!("storage key is a {}, expected a str", o.kind()))),
        };
        Ok(Obj::Storage { type_name, key })
    }

    /// `REDUCE`: the calls torch.save emits; any other callable yields an opaque object.
    fn call(&mut self, func: Id, args: Id, depth: usize) -> PResult<Id> {
        let (module, name) = match &self.objs[func] {
            Obj::Global { module, name } => (module.clone(), name.clone()),
            o => {
                let what = format!("call of a {}", o.kind());
                return Ok(self.alloc(Obj::Opaque(what)));
            }
        };
        let args = match &self.objs[args] {
            Obj::Tuple(v) => v.clone(),
            o => {
                return Err(self.err(format!(
                    "arguments of {module}.{name} are a {}, not a tuple",
                    o.kind()
                )))
            }
        };
        let arg = |i: usize| {
            args.get(i).copied().ok_or_else(|| {
                self.err(format!(
                    "{module}.{name} needs at least {} arguments",
                    i + 1
                ))
            })
        };
        match (module.as_str(), name.as_str()) {
            ("collections", "OrderedDict") | ("builtins", "dict") if args.is_empty() => {
                Ok(self.alloc(Obj::Dict(Dict::default())))
            }
            ("torch._utils", "_rebuild_tensor_v2") | ("torch._utils", "_rebuild_tensor") => {
                let storage = arg(0)?;
                if !matches!(self.objs[storage], Obj::Storage { .. }) {
                    return Err(self.err(format!(
                        "{name}: storage argument is a {}",
                        self.objs[storage].kind()
                    )));
                }
                let offset = self.int_of(arg(1)?, "storage_offset")?;
                let size = self.ints_of(arg(2)?, "size")?;
                let stride = self.ints_of(arg(3)?, "stride")?;
                Ok(self.alloc(Obj::Tensor(TensorSpec {
                    storage,
                    offset,
                    size,
                    stride,
                })))
            }
            // nn.Parameter pickles as its data plus flags that do not matter here.
            ("torch._utils", "_rebuild_parameter")
            | ("torch._utils", "_rebuild_parameter_with_state") => arg(0),
            // Tensor subclasses: `(func, new_type, args, state)`; the data is `func(*args)`.
            ("torch._tensor", "_rebuild_from_type_v2")
            | ("torch._tensor", "_rebuild_from_type") => {
                if depth >= MAX_CALL_DEPTH {
                    return Err(self.err(format!("{name} nested too deeply")));
                }
                let (f, a) = (arg(0)?, arg(2)?);
                self.call(f, a, depth + 1)
            }
            _ => Ok(self.alloc(Obj::Opaque(format!("{module}.{name}")))),
        }
    }

    /// Runs the pickle to its STOP and returns the value it leaves.
    fn run(&mut self) -> PResult<Id> {
        loop {
            self.op_pos = self.pos;
            let op = self.u8()?;
            match op {
                0x80 => {
                    // PROTO
                    let v = self.u8()?;
                    if v > 5 {
                        return Err(self.err(format!("pickle protocol {v} is not supported")));
                    }
                }
                0x95 => {
                    // FRAME: framing is transparent to a reader holding the whole pickle.
                    self.u64()?;
                }
                b'.' => return self.pop(),                 // STOP
                b'(' => self.marks.push(self.stack.len()), // MARK
                b'0' => {
                    // POP (of a MARK, too)
                    if self.stack.len() == self.floor() && !self.marks.is_empty() {
                        self.marks.pop();
                    } else {
                        self.pop()?;
                    }
                }
                b'1' => {
                    self.pop_mark()?; // POP_MARK
                }
                b'2' => {
                    let top = self.peek()?; // DUP
                    self.stack.push(top);
                }
                b'N' => self.push(Obj::None),
                0x88 => self.push(Obj::Bool(true)),
                0x89 => self.push(Obj::Bool(false)),
                b'J' => {
                    let v = i32::from_le_bytes(self.take_arr()?);
                    self.push(Obj::Int(v as i64));
                }
                b'K' => {
                    let v = self.u8()?;
                    self.push(Obj::Int(v as i64));
                }
                b'M' => {
                    let v = self.u16()?;
                    self.push(Obj::Int(v as i64));
                }
                0x8a | 0x8b => {
                    // LONG1, LONG4: little-endian two's complement of n bytes.
                    let n = if op == 0x8a {
                        self.u8()? as u64
                    } else {
                        let n = i32::from_le_bytes(self.take_arr()?);
                        u64::try_from(n).map_err(|_| self.err("negative LONG4 length"))?
                    };
                    let n = self.len_arg(n)?;
                    let b = self.take(n)?;
                    let neg = b.last().is_some_and(|&x| x & 0x80 != 0);
                    let fill = if neg { 0xff } else { 0 };
                    if b.iter().skip(8).any(|&x| x != fill) {
                        return Err(self.err("integer does not fit in 64 bits"));
                    }
                    let mut a = [fill; 8];
                    for (d, s) in a.iter_mut().zip(b) {
                        *d = *s;
                    }
                    let v = i64::from_le_bytes(a);
                    if n > 8 && (v < 0) != neg {
                        return Err(self.err("integer does not fit in 64 bits"));
                    }
                    self.push(Obj::Int(v));
                }
                b'G' => {
                    self.take(8)?; // BINFLOAT: no float matters to a state_dict's tensors
                    self.push(Obj::Float);
                }
                b'X' | 0x8c | 0x8d => {
                    // BINUNICODE, SHORT_BINUNICODE, BINUNICODE8
                    let n = match op {
                        b'X' => self.u32()? as u64,
                        0x8c => self.u8()? as u64,
                        _ => self.u64()?,
                    };
                    let n = self.len_arg(n)?;
                    let s = self.str_arg(n)?;
                    self.push(Obj::Str(s));
                }
                b'T' | b'U' => {
                    // BINSTRING, SHORT_BINSTRING: Python 2 str, decoded as UTF-8 like torch.load.
                    let n = if op == b'T' {
                        let n = i32::from_le_bytes(self.take_arr()?);
                        u64::try_from(n).map_err(|_| self.err("negative BINSTRING length"))?
                    } else {
                        self.u8()? as u64
                    };
                    let n = self.len_arg(n)?;
                    let b = self.take(n)?;
                    let o = match std::str::from_utf8(b) {
                        Ok(s) => Obj::Str(s.to_string()),
                        Err(_) => Obj::Bytes,
                    };
                    self.push(o);
                }
                b'B' | b'C' | 0x8e => {
                    // BINBYTES, SHORT_BINBYTES, BINBYTES8
                    let n = match op {
                        b'B' => self.u32()? as u64,
                        b'C' => self.u8()? as u64,
                        _ => self.u64()?,
                    };
                    let n = self.len_arg(n)?;
                    self.take(n)?;
                    self.push(Obj::Bytes);
                }
                b')' => self.push(Obj::Tuple(Vec::new())),
                b't' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Tuple(items));
                }
                0x85..=0x87 => {
                    // TUPLE1..3
                    let n = (op - 0x84) as usize;
                    let mut items = vec![0; n];
                    for slot in items.iter_mut().rev() {
                        *slot = self.pop()?;
                    }
                    self.push(Obj::Tuple(items));
                }
                b']' => self.push(Obj::List(Vec::new())),
                b'l' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::List(items));
                }
                b'a' => {
                    let v = self.pop()?;
                    let list = self.peek()?;
                    self.extend(list, vec![v])?;
                }
                b'e' => {
                    let items = self.pop_mark()?;
                    let list = self.peek()?;
                    self.extend(list, items)?;
                }
                b'}' => self.push(Obj::Dict(Dict::default())),
                b'd' | b'u' => {
                    // DICT, SETITEMS
                    let items = self.pop_mark()?;
                    if items.len() % 2 != 0 {
                        return Err(self.err("odd number of items for a dict"));
                    }
                    let dict = if op == b'd' {
                        let id = self.alloc(Obj::Dict(Dict::default()));
                        self.stack.push(id);
                        id
                    } else {
                        self.peek()?
                    };
                    for kv in items.chunks_exact(2) {
                        self.set_item(dict, kv[0], kv[1])?;
                    }
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    let dict = self.peek()?;
                    self.set_item(dict, k, v)?;
                }
                0x8f => self.push(Obj::Set(Vec::new())), // EMPTY_SET
                0x90 => {
                    let items = self.pop_mark()?; // ADDITEMS
                    let set = self.peek()?;
                    self.extend(set, items)?;
                }
                0x91 => {
                    let items = self.pop_mark()?; // FROZENSET
                    self.push(Obj::Set(items));
                }
                b'c' => {
                    let module = self.line()?;
                    let name = self.line()?;
                    self.push(Obj::Global { module, name });
                }
                0x93 => {
                    // STACK_GLOBAL
                    let name = self.pop()?;
                    let module = self.pop()?;
                    let (Obj::Str(module), Obj::Str(name)) = (&self.objs[module], &self.objs[name])
                    else {
                        return Err(self.err("STACK_GLOBAL needs two strings"));
                    };
                    let o = Obj::Global {
                        module: module.clone(),
                        name: name.clone(),
                    };
                    self.push(o);
                }
                b'Q' => {
                    let pid = self.pop()?;
                    let o = self.persistent_load(pid)?;
                    self.push(o);
                }
                b'R' => {
                    let args = self.pop()?;
                    let func = self.pop()?;
                    let id = self.call(func, args, 0)?;
                    self.stack.push(id);
                }
                0x81 | 0x92 => {
                    // NEWOBJ, NEWOBJ_EX: an instance of a class; its contents do not matter.
                    if op == 0x92 {
                        self.pop()?;
                    }
                    self.pop()?;
                    let cls = self.pop()?;
                    let what = match &self.objs[cls] {
                        Obj::Global { module, name } => format!("{module}.{name}"),
                        o => o.kind().to_string(),
                    };
                    self.push(Obj::Opaque(what));
                }
                b'b' => {
                    // BUILD: sets attributes (an OrderedDict's `_metadata`), which we ignore.
                    self.pop()?;
                    self.peek()?;
                }
                b'q' | b'r' | 0x94 => {
                    // BINPUT, LONG_BINPUT, MEMOIZE
                    let key = match op {
                        b'q' => self.u8()? as u64,
                        b'r' => self.u32()? as u64,
                        _ => self.memo.len() as u64,
                    };
                    let top = self.peek()?;
                    self.memo.insert(key, top);
                }
                b'h' | b'j' => {
                    // BINGET, LONG_BINGET
                    let key = if op == b'h' {
                        self.u8()? as u64
                    } else {
                        self.u32()? as u64
                    };
                    let id = *self
                        .memo
                        .get(&key)
                        .ok_or_else(|| self.err(format!("memo key {key} is not set")))?;
                    self.stack.push(id);
                }
                _ => {
                    return Err(PthError::UnsupportedOpcode {
                        file: self.file.to_string(),
                        pos: self.op_pos,
                        opcode: op,
                    })
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Tensors

/// The dict whose values are the checkpoint's tensors: the root, or one it wraps.
fn find_state_dict<'o>(objs: &'o [Obj], root: Id, file: &str) -> Result<&'o Dict, PthError> {
    let tensors = |id: Id| match &objs[id] {
        Obj::Dict(d)
            if d.items
                .iter()
                .any(|&(_, v)| matches!(objs[v], Obj::Tensor(_))) =>
        {
            Some(d)
        }
        _ => None,
    };
    let none = |what: String| PthError::NoStateDict {
        file: file.to_string(),
        what,
    };
    let Obj::Dict(d) = &objs[root] else {
        return Err(none(format!(
            "the checkpoint holds {}, not a dict",
            objs[root].describe()
        )));
    };
    if let Some(d) = tensors(root) {
        return Ok(d);
    }
    let key_of = |k: Id| match &objs[k] {
        Obj::Str(s) => Some(s.as_str()),
        _ => None,
    };
    for wanted in ["state_dict", "model_state_dict", "model", "net", "module"] {
        if let Some(&(_, v)) = d.items.iter().find(|&&(k, _)| key_of(k) == Some(wanted)) {
            if let Some(d) = tensors(v) {
                return Ok(d);
            }
        }
    }
    let mut candidates = d.items.iter().filter_map(|&(_, v)| tensors(v));
    match (candidates.next(), candidates.next()) {
        (Some(v), None) => Ok(v),
        (Some(_), Some(_)) => Err(none(
            "the top-level dict holds several dicts of tensors and none is called `state_dict`"
                .to_string(),
        )),
        (None, _) => Err(none("no dict of tensors in the checkpoint".to_string())),
    }
}

/// How many bytes the tensors of a `file_len`-byte checkpoint may take once materialised.
///
/// Views make the output larger than the file (tied weights share one storage, a stride-0
/// expansion repeats elements), but a real state_dict stays within a small multiple of it;
/// without a bound, a small hostile file of views could demand any amount of memory.
fn output_budget(file_len: usize) -> u128 {
    16 * file_len as u128 + (256 << 20)
}

/// Checks a tensor's view against its storage and copies it out in row-major order.
fn materialize(
    archive: &mut Archive,
    objs: &[Obj],
    prefix: &str,
    big_endian: bool,
    budget: &mut u128,
    name: String,
    spec: &TensorSpec,
) -> Result<PthTensor, PthError> {
    let file = archive.file;
    let bad = |what: String| PthError::Tensor {
        file: file.to_string(),
        tensor: name.clone(),
        what,
    };
    let Obj::Storage { type_name, key } = &objs[spec.storage] else {
        return Err(bad("storage is not a storage".to_string()));
    };
    let dtype = type_name
        .strip_prefix("torch.")
        .and_then(Dtype::from_storage)
        .ok_or_else(|| PthError::UnsupportedDtype {
            file: file.to_string(),
            tensor: name.clone(),
            storage: type_name.clone(),
        })?;
    if spec.size.len() != spec.stride.len() {
        return Err(bad(format!(
            "size has {} dimensions but stride has {}",
            spec.size.len(),
            spec.stride.len()
        )));
    }
    let to_usize = |v: i64, what: &str| {
        usize::try_from(v).map_err(|_| bad(format!("{what} {v} is negative or too large")))
    };
    let offset = to_usize(spec.offset, "storage offset")?;
    let shape = spec
        .size
        .iter()
        .map(|&s| to_usize(s, "size"))
        .collect::<Result<Vec<_>, _>>()?;
    let stride = spec
        .stride
        .iter()
        .map(|&s| to_usize(s, "stride"))
        .collect::<Result<Vec<_>, _>>()?;
    let numel = shape
        .iter()
        .try_fold(1usize, |n, &s| n.checked_mul(s))
        .ok_or_else(|| bad(format!("size {shape:?} overflows")))?;
    let record = format!("{prefix}data/{key}");
    let bytes = archive.record(&record)?;
    let esize = dtype.size();
    if numel > 0 {
        // The last element addressed, in saturating u128: any overflow is far past the end.
        let last = shape
            .iter()
            .zip(&stride)
            .map(|(&n, &s)| (n as u128 - 1) * s as u128)
            .fold(offset as u128, u128::saturating_add);
        let needed = last.saturating_add(1).saturating_mul(esize as u128);
        if needed > bytes.len() as u128 {
            return Err(PthError::StorageTooSmall {
                file: file.to_string(),
                tensor: name.clone(),
                record,
                needed,
                available: bytes.len(),
            });
        }
        let out_bytes = numel as u128 * esize as u128;
        if out_bytes > *budget {
            return Err(bad(format!(
                "its {numel} elements would take the checkpoint's tensors past {} bytes in \
                 memory, more than any real checkpoint of {} bytes (views sharing storages); \
                 refusing to expand",
                output_budget(archive.bytes.len()),
                archive.bytes.len()
            )));
        }
        *budget -= out_bytes;
    }
    let g = Gather {
        bytes,
        offset,
        shape: &shape,
        stride: &stride,
        numel,
        big_endian,
    };
    let data = match dtype {
        Dtype::F32 => g.run(f32::from_le_bytes).map(PthData::F32),
        Dtype::F64 => g.run(f64::from_le_bytes).map(PthData::F64),
        Dtype::F16 => g.run(u16::from_le_bytes).map(PthData::F16),
        Dtype::BF16 => g.run(u16::from_le_bytes).map(PthData::BF16),
        Dtype::I64 => g.run(i64::from_le_bytes).map(PthData::I64),
        Dtype::I32 => g.run(i32::from_le_bytes).map(PthData::I32),
        Dtype::I16 => g.run(i16::from_le_bytes).map(PthData::I16),
        Dtype::I8 => g.run(i8::from_le_bytes).map(PthData::I8),
        Dtype::U8 => g.run(u8::from_le_bytes).map(PthData::U8),
        Dtype::Bool => g.run(|[b]: [u8; 1]| b != 0).map(PthData::Bool),
    }
    .map_err(bad)?;
    Ok(PthTensor { name, shape, data })
}

/// Copies a strided view of a storage into row-major order.
struct Gather<'a> {
    bytes: &'a [u8],
    offset: usize,
    shape: &'a [usize],
    stride: &'a [usize],
    numel: usize,
    big_endian: bool,
}

impl Gather<'_> {
    fn run<T, const N: usize>(&self, conv: impl Fn([u8; N]) -> T) -> Result<Vec<T>, String> {
        let mut out = Vec::new();
        out.try_reserve_exact(self.numel)
            .map_err(|_| format!("cannot allocate {} elements", self.numel))?;
        if self.numel == 0 {
            return Ok(out);
        }
        let read = |i: usize| -> Result<T, String> {
            let s = i
                .checked_mul(N)
                .and_then(|at| self.bytes.get(at..at.checked_add(N)?))
                .ok_or_else(|| format!("element {i} is outside the storage"))?;
            let mut a = [0u8; N];
            a.copy_from_slice(s);
            if self.big_endian {
                a.reverse();
            }
            Ok(conv(a))
        };
        let mut expected = 1usize;
        let mut contiguous = true;
        for (&n, &s) in self.shape.iter().zip(self.stride).rev() {
            if n != 1 && s != expected {
                contiguous = false;
            }
            expected = expected.saturating_mul(n);
        }
        if contiguous {
            for i in self.offset..self.offset + self.numel {
                out.push(read(i)?);
            }
            return Ok(out);
        }
        // Odometer over the multi-index, innermost dimension fastest. Wrapping arithmetic is
        // exact here: every index reached is within the bounds checked by the caller.
        let nd = self.shape.len();
        let mut idx = vec![0usize; nd];
        let mut at = self.offset;
        'outer: loop {
            out.push(read(at)?);
            let mut d = nd;
            loop {
                if d == 0 {
                    break 'outer;
                }
                d -= 1;
                idx[d] += 1;
                at = at.wrapping_add(self.stride[d]);
                if idx[d] < self.shape[d] {
                    break;
                }
                at = at.wrapping_sub(self.stride[d].wrapping_mul(self.shape[d]));
                idx[d] = 0;
            }
        }
        Ok(out)
    }
}
