//! Building the state_dict's tensors from their descriptions: each view checked against its
//! storage and against a budget, then copied out in row-major order.

use super::pickle::{Heap, Id, Obj, StorageKey, TensorSpec, MAX_DIMS};
use super::zip::Archive;
use super::{PthData, PthError, PthTensor};
use std::collections::HashMap;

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

/// How many bytes the tensors of a `file_len`-byte checkpoint may take once built: four times
/// the file, plus 1 MiB. Each tensor is charged its values, its shape, its name and its own
/// record, whatever its storage.
///
/// Views make the output larger than the file (tied weights share one storage, a stride-0
/// expansion repeats elements, an empty tensor costs a name and a shape), but a real
/// state_dict stays within a small multiple of it; without a bound, a small hostile file of
/// views could demand any amount of memory.
pub(super) fn output_budget(file_len: usize) -> u128 {
    4 * file_len as u128 + (1 << 20)
}

/// Builds tensors from one archive and one pickle's heap, charging each to the budget.
pub(super) struct Builder<'a, 'h> {
    pub(super) archive: Archive<'a>,
    pub(super) heap: &'h Heap,
    /// `<archive>/`, the folder every entry is in.
    pub(super) prefix: String,
    pub(super) big_endian: bool,
    pub(super) budget: u128,
    /// Each storage's bytes, looked up (and CRC-checked) once per key.
    storages: HashMap<StorageKey, &'a [u8]>,
}

impl<'a, 'h> Builder<'a, 'h> {
    pub(super) fn new(
        archive: Archive<'a>,
        heap: &'h Heap,
        prefix: String,
        big_endian: bool,
    ) -> Self {
        let budget = output_budget(archive.bytes.len());
        Builder {
            archive,
            heap,
            prefix,
            big_endian,
            budget,
            storages: HashMap::new(),
        }
    }

    fn record_name(&self, key: StorageKey) -> String {
        match key {
            StorageKey::Str(s) => format!("{}data/{}", self.prefix, self.heap.str(s)),
            StorageKey::Int(i) => format!("{}data/{i}", self.prefix),
        }
    }

    fn storage(&mut self, key: StorageKey) -> Result<&'a [u8], PthError> {
        if let Some(&b) = self.storages.get(&key) {
            return Ok(b);
        }
        let b = self.archive.record(&self.record_name(key))?;
        self.storages.insert(key, b);
        Ok(b)
    }

    /// The items of a size or stride tuple, at most [`MAX_DIMS`] of them.
    fn dims(&self, id: Id, what: &str) -> Result<Vec<i64>, String> {
        let items = match self.heap.get(id) {
            Obj::Tuple(v) | Obj::List(v) => v,
            o => return Err(format!("{what} is a {}, expected a tuple", o.kind())),
        };
        if items.len() > MAX_DIMS {
            return Err(format!(
                "{what} has {} dimensions, more than {MAX_DIMS}",
                items.len()
            ));
        }
        items
            .iter()
            .map(|&i| match self.heap.get(i) {
                Obj::Int(v) => Ok(*v),
                Obj::Bool(b) => Ok(*b as i64),
                o => Err(format!("{what} holds a {}, expected ints", o.kind())),
            })
            .collect()
    }

    /// Checks a tensor's view against its storage and the budget and copies it out in
    /// row-major order.
    pub(super) fn tensor(&mut self, name: &str, spec: &TensorSpec) -> Result<PthTensor, PthError> {
        let file = self.archive.file;
        let bad = |what: String| PthError::Tensor {
            file: file.to_string(),
            tensor: name.to_string(),
            what,
        };
        let Obj::Storage { class, key } = *self.heap.get(spec.storage) else {
            return Err(bad("storage is not a storage".to_string()));
        };
        let (module, class_name) = self.heap.global_name(class).unwrap_or(("", ""));
        let dtype = Some(class_name)
            .filter(|_| module == "torch")
            .and_then(Dtype::from_storage)
            .ok_or_else(|| PthError::UnsupportedDtype {
                file: file.to_string(),
                tensor: name.to_string(),
                storage: format!("{module}.{class_name}"),
            })?;
        let size = self.dims(spec.size, "size").map_err(bad)?;
        let stride = self.dims(spec.stride, "stride").map_err(bad)?;
        if size.len() != stride.len() {
            return Err(bad(format!(
                "size has {} dimensions but stride has {}",
                size.len(),
                stride.len()
            )));
        }
        let to_usize = |v: i64, what: &str| {
            usize::try_from(v).map_err(|_| bad(format!("{what} {v} is negative or too large")))
        };
        let offset = to_usize(spec.offset, "storage offset")?;
        let shape = size
            .iter()
            .map(|&s| to_usize(s, "size"))
            .collect::<Result<Vec<_>, _>>()?;
        let stride = stride
            .iter()
            .map(|&s| to_usize(s, "stride"))
            .collect::<Result<Vec<_>, _>>()?;
        let numel = shape
            .iter()
            .try_fold(1usize, |n, &s| n.checked_mul(s))
            .ok_or_else(|| bad(format!("size {shape:?} overflows")))?;
        let bytes = self.storage(key)?;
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
                    tensor: name.to_string(),
                    record: self.record_name(key),
                    needed,
                    available: bytes.len(),
                });
            }
        }
        let cost = numel as u128 * esize as u128
            + 8 * shape.len() as u128
            + name.len() as u128
            + std::mem::size_of::<PthTensor>() as u128;
        if cost > self.budget {
            let len = self.archive.bytes.len();
            return Err(bad(format!(
                "its {numel} elements would take the checkpoint's tensors past {} bytes in \
                 memory, more than any real checkpoint of {len} bytes (views sharing storages); \
                 refusing to expand",
                output_budget(len),
            )));
        }
        self.budget -= cost;
        let g = Gather {
            bytes,
            offset,
            shape: &shape,
            stride: &stride,
            numel,
            big_endian: self.big_endian,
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
        Ok(PthTensor {
            name: name.to_string(),
            shape,
            data,
        })
    }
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
