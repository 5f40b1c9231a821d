//! MATLAB v5 `.mat` files: enough for the released KITTI IMU (`imus/NN.mat`) and for writing
//! files of the same shape.
//!
//! Layout (MathWorks, "MAT-File Format", level 5): a 128-byte header (116 bytes of text, 8 bytes
//! of subsystem offset, a 2-byte version 0x0100 and a 2-byte endian indicator that reads `IM`
//! in a little-endian file), then data elements. Each element has an 8-byte tag (type, byte
//! count) and its data padded to 8 bytes, or, when the data fit in 4 bytes, a "small" 4-byte
//! tag (count in the upper, type in the lower 16 bits) followed by the data in the same 8
//! bytes. A variable is an `miMATRIX` element (array flags, dimensions, name, real part,
//! optionally imaginary part), possibly zlib-compressed inside an `miCOMPRESSED` element.

use crate::error::{DataError, Result};
use std::io::Read;
use std::path::Path;

/// A numeric MATLAB array as f64, column-major as MATLAB stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct MatArray {
    /// The variable's name in the file.
    pub name: String,
    /// Dimensions in MATLAB's order: rows, columns, then any further ones.
    pub dims: Vec<usize>,
    /// Values column-major (the first dimension varies fastest); of a complex array the real part.
    pub data: Vec<f64>,
}

impl MatArray {
    /// A `rows.len() x C` matrix named `name` from row-major rows.
    pub fn from_rows<const C: usize>(name: &str, rows: &[[f64; C]]) -> MatArray {
        let n = rows.len();
        MatArray {
            name: name.to_string(),
            dims: vec![n, C],
            data: (0..C)
                .flat_map(|c| rows.iter().map(move |r| r[c]))
                .collect(),
        }
    }

    /// The rows of a 2-D `r x C` array, or `None` when the array is not 2-D with `C` columns.
    pub fn to_rows<const C: usize>(&self) -> Option<Vec<[f64; C]>> {
        let [r, c] = self.dims[..] else { return None };
        if c != C || self.data.len() != r * c {
            return None;
        }
        Some(
            (0..r)
                .map(|i| std::array::from_fn(|j| self.data[j * r + i]))
                .collect(),
        )
    }
}

// Data types (the `mi*` constants of the format).
const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;

// Array classes (`mx*_CLASS`): 1..=5 are cell, struct, object, char and sparse, which this
// reader skips; 6..=15 are the numeric classes.
const MX_DOUBLE: u8 = 6;
const MX_UINT64: u8 = 15;

const HEADER: usize = 128;

/// Most bytes one compressed element may inflate to (256 MiB; the KITTI IMU files hold about
/// 2 MB). Deflate expands at most 1032:1, so an element also may not claim more than that
/// ratio of its compressed size.
pub const MAX_INFLATED: u64 = 256 << 20;
/// Most bytes the arrays of one file may take as f64 values (256 MiB), counted after
/// widening: a small stored type cannot make the reader allocate eight times its size
/// unchecked.
pub const MAX_DECODED: u64 = 256 << 20;
const MAX_INFLATE_RATIO: u64 = 1032;

/// Which arrays a parse decodes.
#[derive(Clone, Copy)]
enum Want<'a> {
    All,
    /// Only this one; the others are skipped before their values are decoded.
    Named(&'a str),
    /// None: names and dimensions only (values left empty).
    Names,
}

/// Reads every numeric array of a MATLAB v5 file; arrays of other classes are skipped.
pub fn read_mat(path: &Path) -> Result<Vec<MatArray>> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse_mat(&bytes, path)
}

/// Reads the numeric array `name` of a MATLAB v5 file, decoding no other array's values.
pub fn mat_variable(path: &Path, name: &str) -> Result<MatArray> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    if let Some(a) = parse(&bytes, path, Want::Named(name))?.into_iter().next() {
        return Ok(a);
    }
    let arrays = parse(&bytes, path, Want::Names)?;
    let names: Vec<String> = arrays.iter().map(|a| format!("`{}`", a.name)).collect();
    Err({
        DataError::parse(
            path,
            None,
            format!(
                "no numeric variable `{name}` (it has {})",
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            ),
        )
    })
}

/// Parses the bytes of a MATLAB v5 file; `path` names them in errors.
pub fn parse_mat(bytes: &[u8], path: &Path) -> Result<Vec<MatArray>> {
    parse(bytes, path, Want::All)
}

fn parse(bytes: &[u8], path: &Path, want: Want<'_>) -> Result<Vec<MatArray>> {
    let bad = |msg: String| DataError::parse(path, None, msg);
    if bytes.len() < HEADER {
        return Err(bad(format!(
            "{} bytes, shorter than the 128-byte MAT-file header",
            bytes.len()
        )));
    }
    let big = match &bytes[126..128] {
        b"IM" => false,
        b"MI" => true,
        _ => return Err(bad("not a MATLAB v5 file (no endian indicator)".into())),
    };
    let version = Bytes { big }.u16(&bytes[124..126]);
    if version != 0x0100 {
        return Err(bad(format!(
            "MAT-file version {version:#06x}, only 0x0100 (v5..v7) is read (v7.3 is HDF5)"
        )));
    }
    let mut out = Vec::new();
    // The f64 values of every array read count against one limit, however small their
    // stored type (an int8 array widens eightfold).
    let mut budget = MAX_DECODED;
    let mut walker = Elements::new(&bytes[HEADER..], HEADER, big, true);
    while let Some(el) = walker.next_element().map_err(bad)? {
        match el.ty {
            MI_MATRIX => out
                .extend(parse_matrix(el.data, el.start + 8, big, want, &mut budget).map_err(bad)?),
            MI_COMPRESSED => {
                let inner = inflate(el.data, el.start, Bytes { big }).map_err(bad)?;
                let mut w = Elements::new(&inner, 0, big, false);
                while let Some(e) = w.next_element().map_err(|m| {
                    bad(format!(
                        "in the compressed element at byte {}: {m}",
                        el.start
                    ))
                })? {
                    if e.ty == MI_MATRIX {
                        let m = parse_matrix(e.data, e.start + 8, big, want, &mut budget).map_err(
                            |m| {
                                bad(format!(
                                    "in the compressed element at byte {}: {m}",
                                    el.start
                                ))
                            },
                        )?;
                        out.extend(m);
                    }
                }
            }
            // MATLAB writes nothing else at the top level: anything else is a corrupt file.
            ty => {
                return Err(bad(format!(
                    "byte {}: element of type {ty} at the top level (expected miMATRIX or \
                     miCOMPRESSED)",
                    el.start
                )))
            }
        }
    }
    Ok(out)
}

/// Decompresses an `miCOMPRESSED` payload: a zlib stream holding whole elements. The inner tag
/// declares the size, so a corrupt stream cannot make the reader allocate without bound.
fn inflate(data: &[u8], at: usize, order: Bytes) -> std::result::Result<Vec<u8>, String> {
    let fail = |e: std::io::Error| format!("compressed element at byte {at}: {e}");
    let mut dec = flate2::read::ZlibDecoder::new(data);
    let mut tag = [0u8; 8];
    dec.read_exact(&mut tag).map_err(fail)?;
    // A small inner element needs no more than its 8 bytes.
    let declared = if order.u32(&tag[..4]) >> 16 != 0 {
        0
    } else {
        order.u32(&tag[4..]) as u64
    };
    // Read up to 8 bytes past the element (room for padding): asking for more than the element
    // makes the decoder reach the stream's end and verify its checksum.
    let most = MAX_INFLATED.min(MAX_INFLATE_RATIO * data.len() as u64 + 64);
    if declared > most {
        return Err(format!(
            "compressed element at byte {at}: its {} bytes claim {declared} bytes inflated \
             (at most {most})",
            data.len()
        ));
    }
    let limit = declared + 8;
    let mut out = tag.to_vec();
    (&mut dec).take(limit).read_to_end(&mut out).map_err(fail)?;
    if (out.len() as u64) < declared + 8 {
        return Err(format!(
            "compressed element at byte {at}: the stream ends after {} of {} bytes",
            out.len(),
            declared + 8
        ));
    }
    Ok(out)
}

/// Reads integers in the file's byte order.
#[derive(Clone, Copy)]
struct Bytes {
    big: bool,
}

impl Bytes {
    fn u16(self, b: &[u8]) -> u16 {
        let a = [b[0], b[1]];
        if self.big {
            u16::from_be_bytes(a)
        } else {
            u16::from_le_bytes(a)
        }
    }
    fn u32(self, b: &[u8]) -> u32 {
        let a = [b[0], b[1], b[2], b[3]];
        if self.big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        }
    }
}

/// One data element: its type, its data (without padding) and the offset of its tag.
struct Element<'a> {
    ty: u32,
    data: &'a [u8],
    start: usize,
}

/// Walks the data elements of a buffer. `base` is the buffer's offset in the file (for error
/// messages); `top` marks the top level of a file, where `miCOMPRESSED` elements are not
/// padded to 8 bytes.
struct Elements<'a> {
    buf: &'a [u8],
    pos: usize,
    base: usize,
    order: Bytes,
    top: bool,
}

impl<'a> Elements<'a> {
    fn new(buf: &'a [u8], base: usize, big: bool, top: bool) -> Self {
        Elements {
            buf,
            pos: 0,
            base,
            order: Bytes { big },
            top,
        }
    }

    /// The next element, `None` at the end of the buffer.
    fn next_element(&mut self) -> std::result::Result<Option<Element<'a>>, String> {
        let rest = &self.buf[self.pos..];
        let start = self.base + self.pos;
        if rest.is_empty() {
            return Ok(None);
        }
        if rest.len() < 8 {
            return Err(format!(
                "byte {start}: truncated element tag ({} of 8 bytes)",
                rest.len()
            ));
        }
        let first = self.order.u32(&rest[..4]);
        if first >> 16 != 0 {
            // Small element: count in the upper 16 bits, data in the next 4 bytes.
            let (ty, n) = (first & 0xffff, (first >> 16) as usize);
            if n > 4 {
                return Err(format!(
                    "byte {start}: small element of type {ty} claims {n} bytes (at most 4)"
                ));
            }
            self.pos += 8;
            return Ok(Some(Element {
                ty,
                data: &rest[4..4 + n],
                start,
            }));
        }
        let ty = first;
        let n = self.order.u32(&rest[4..8]) as usize;
        if n > rest.len() - 8 {
            return Err(format!(
                "byte {start}: element of type {ty} declares {n} bytes, only {} remain \
                 (truncated file?)",
                rest.len() - 8
            ));
        }
        let padded = if self.top && ty == MI_COMPRESSED {
            n
        } else {
            n.div_ceil(8) * 8
        };
        // The last element of a buffer may omit its padding.
        self.pos = (self.pos + 8 + padded).min(self.buf.len());
        Ok(Some(Element {
            ty,
            data: &rest[8..8 + n],
            start,
        }))
    }

    /// The next element, which must exist and be of type `want` (one of `want`).
    fn expect(&mut self, what: &str, want: &[u32]) -> std::result::Result<Element<'a>, String> {
        let at = self.base + self.pos;
        let el = self
            .next_element()?
            .ok_or_else(|| format!("byte {at}: the array ends before its {what}"))?;
        if !want.contains(&el.ty) {
            return Err(format!(
                "byte {}: {what} has data type {}, expected one of {want:?}",
                el.start, el.ty
            ));
        }
        Ok(el)
    }
}

/// Parses the content of an `miMATRIX` element that starts at file offset `base`. Returns
/// `None` for arrays that are not numeric (cell, struct, object, char, sparse); of complex
/// arrays only the real part is kept.
fn parse_matrix(
    buf: &[u8],
    base: usize,
    big: bool,
    want: Want<'_>,
    budget: &mut u64,
) -> std::result::Result<Option<MatArray>, String> {
    if buf.is_empty() {
        // MATLAB writes empty miMATRIX elements for empty cells.
        return Ok(None);
    }
    let order = Bytes { big };
    let mut w = Elements::new(buf, base, big, false);
    let flags = w.expect("array flags", &[MI_UINT32])?;
    if flags.data.len() < 8 {
        return Err(format!(
            "byte {}: array flags have {} bytes, expected 8",
            flags.start,
            flags.data.len()
        ));
    }
    let class = (order.u32(&flags.data[..4]) & 0xff) as u8;
    if !(MX_DOUBLE..=MX_UINT64).contains(&class) {
        return Ok(None);
    }
    let dims_el = w.expect("dimensions", &[MI_INT32])?;
    let dims = dims_el
        .data
        .chunks_exact(4)
        .map(|b| {
            let d = order.u32(b) as i32;
            usize::try_from(d).map_err(|_| format!("byte {}: dimension {d}", dims_el.start))
        })
        .collect::<std::result::Result<Vec<usize>, String>>()?;
    if dims.len() < 2 || !dims_el.data.chunks_exact(4).remainder().is_empty() {
        return Err(format!(
            "byte {}: {} bytes of dimensions, expected at least 2 int32 values",
            dims_el.start,
            dims_el.data.len()
        ));
    }
    let count = dims
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(|| format!("byte {}: dimensions {dims:?} overflow", dims_el.start))?;
    let name_el = w.expect("name", &[MI_INT8, MI_UINT8])?;
    let name = String::from_utf8_lossy(name_el.data)
        .trim_end_matches('\0')
        .to_string();
    match want {
        Want::Named(n) if n != name => return Ok(None),
        Want::Names => {
            return Ok(Some(MatArray {
                name,
                dims,
                data: vec![],
            }))
        }
        _ => {}
    }
    let real = w.expect(
        "real part",
        &[
            MI_INT8, MI_UINT8, MI_INT16, MI_UINT16, MI_INT32, MI_UINT32, MI_SINGLE, MI_DOUBLE,
            MI_INT64, MI_UINT64,
        ],
    )?;
    let data = decode_numeric(real.ty, real.data, order, budget)
        .map_err(|why| format!("byte {}: `{name}`: {why}", real.start))?;
    if data.len() != count {
        return Err(format!(
            "byte {}: `{name}` has {} values, its dimensions {dims:?} need {count}",
            real.start,
            data.len()
        ));
    }
    Ok(Some(MatArray { name, dims, data }))
}

/// Converts numeric element data to f64, its widened size taken from `budget` (bytes left);
/// an error when the length is not a whole number of values, the type is not numeric, the
/// widened values exceed the budget, or their memory cannot be had.
fn decode_numeric(
    ty: u32,
    b: &[u8],
    o: Bytes,
    budget: &mut u64,
) -> std::result::Result<Vec<f64>, String> {
    let size = match ty {
        MI_INT8 | MI_UINT8 => 1,
        MI_INT16 | MI_UINT16 => 2,
        MI_INT32 | MI_UINT32 | MI_SINGLE => 4,
        MI_DOUBLE | MI_INT64 | MI_UINT64 => 8,
        _ => return Err(format!("{} bytes of non-numeric type {ty}", b.len())),
    };
    if !b.chunks_exact(size).remainder().is_empty() {
        return Err(format!(
            "{} bytes of type {ty}, not a whole number of {size}-byte values",
            b.len()
        ));
    }
    let n = b.len() / size;
    let widened = 8 * n as u64;
    if widened > *budget {
        return Err(format!(
            "{n} values of {size} bytes widen to {widened} bytes as f64, over the {} bytes \
             left of the reader's limit ({MAX_DECODED})",
            *budget
        ));
    }
    *budget -= widened;
    let mut out = Vec::new();
    out.try_reserve_exact(n)
        .map_err(|e| format!("{widened} bytes for {n} values: {e}"))?;
    let word = |c: &[u8]| -> u64 {
        let v = c.iter().fold(0u64, |a, &x| (a << 8) | x as u64);
        if o.big {
            v
        } else {
            v.swap_bytes() >> (64 - 8 * size)
        }
    };
    out.extend(b.chunks_exact(size).map(|c| {
        let v = word(c);
        match ty {
            MI_INT8 => v as u8 as i8 as f64,
            MI_UINT8 => v as u8 as f64,
            MI_INT16 => v as u16 as i16 as f64,
            MI_UINT16 => v as u16 as f64,
            MI_INT32 => v as u32 as i32 as f64,
            MI_UINT32 => v as u32 as f64,
            MI_SINGLE => f32::from_bits(v as u32) as f64,
            MI_DOUBLE => f64::from_bits(v),
            MI_INT64 => v as i64 as f64,
            _ => v as f64,
        }
    }));
    Ok(out)
}

/// Appends an element with an 8-byte tag and its data padded to 8 bytes (little-endian).
fn push_element(out: &mut Vec<u8>, ty: u32, data: &[u8]) {
    out.extend_from_slice(&ty.to_le_bytes());
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out.resize(out.len().div_ceil(8) * 8, 0);
}

/// Writes `arrays` as an uncompressed little-endian MATLAB v5 file of double matrices. Each
/// array needs at least 2 dimensions whose product is its length, and a non-empty ASCII name.
pub fn write_mat(path: &Path, arrays: &[MatArray]) -> Result<()> {
    let invalid = |msg: String| DataError::Invalid(format!("{}: {msg}", path.display()));
    let mut out = Vec::new();
    let mut text = format!(
        "MATLAB 5.0 MAT-file, Platform: {}, Created by: the ulvio datasets crate",
        std::env::consts::OS
    )
    .into_bytes();
    text.resize(116, b' ');
    out.extend_from_slice(&text);
    out.extend_from_slice(&[0; 8]);
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    for a in arrays {
        let count = a.dims.iter().try_fold(1usize, |p, &d| p.checked_mul(d));
        if a.dims.len() < 2 || count != Some(a.data.len()) {
            return Err(invalid(format!(
                "array `{}`: dimensions {:?} do not fit {} values (at least 2 dimensions)",
                a.name,
                a.dims,
                a.data.len()
            )));
        }
        if a.name.is_empty() || !a.name.is_ascii() || a.name.contains('\0') {
            return Err(invalid(format!(
                "array name `{}` is not a MATLAB name",
                a.name
            )));
        }
        let mut dims = Vec::with_capacity(4 * a.dims.len());
        for &d in &a.dims {
            let d = i32::try_from(d)
                .map_err(|_| invalid(format!("array `{}`: dimension {d} too large", a.name)))?;
            dims.extend_from_slice(&d.to_le_bytes());
        }
        let mut m = Vec::new();
        push_element(&mut m, MI_UINT32, &[MX_DOUBLE, 0, 0, 0, 0, 0, 0, 0]);
        push_element(&mut m, MI_INT32, &dims);
        push_element(&mut m, MI_INT8, a.name.as_bytes());
        let values: Vec<u8> = a.data.iter().flat_map(|v| v.to_le_bytes()).collect();
        push_element(&mut m, MI_DOUBLE, &values);
        if u32::try_from(m.len()).is_err() {
            return Err(invalid(format!("array `{}` exceeds 4 GiB", a.name)));
        }
        push_element(&mut out, MI_MATRIX, &m);
    }
    std::fs::write(path, out).map_err(|e| DataError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("ulvio-mat-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    /// A header written by hand: text, zero subsystem offset, version, endian indicator.
    fn header(big: bool) -> Vec<u8> {
        let mut h = vec![b' '; 116];
        h[..10].copy_from_slice(b"MATLAB 5.0");
        h.extend_from_slice(&[0; 8]);
        h.extend_from_slice(if big {
            &[1, 0, b'M', b'I']
        } else {
            &[0, 1, b'I', b'M']
        });
        h
    }

    #[test]
    fn write_then_read_round_trips_exactly() {
        let p = tmp("rt.mat");
        let a = MatArray::from_rows("imu", &[[1.0, -2.5], [3.25, 1e-300], [f64::MAX, 0.1]]);
        // Column-major: the first column is [1, 3.25, MAX].
        assert_eq!(a.data[..3], [1.0, 3.25, f64::MAX]);
        let b = MatArray {
            name: "cube".into(),
            dims: vec![2, 1, 3],
            data: vec![0.5, 1.5, 2.5, 3.5, 4.5, 5.5],
        };
        write_mat(&p, &[a.clone(), b.clone()]).unwrap();
        let back = read_mat(&p).unwrap();
        assert_eq!(back, vec![a.clone(), b]);
        assert_eq!(back[0].to_rows::<2>().unwrap()[2], [f64::MAX, 0.1]);
        assert!(back[1].to_rows::<3>().is_none());
        assert_eq!(mat_variable(&p, "imu").unwrap(), a);
        let e = mat_variable(&p, "imu_data_interp").unwrap_err().to_string();
        assert!(e.contains("rt.mat") && e.contains("`imu_data_interp`") && e.contains("`cube`"));
        let bad = MatArray {
            name: "x".into(),
            dims: vec![2, 2],
            data: vec![1.0; 3],
        };
        assert!(write_mat(&p, &[bad]).is_err());
        std::fs::remove_dir_all(p.parent().unwrap()).ok();
    }

    #[test]
    fn hand_built_file_with_small_elements_int16_storage_and_skipped_classes() {
        let mut f = header(false);
        // A char array "hi" (class 4), which the reader skips.
        let mut m = Vec::new();
        m.extend_from_slice(&[6, 0, 0, 0, 8, 0, 0, 0, 4, 0, 0, 0, 0, 0, 0, 0]);
        m.extend_from_slice(&[5, 0, 0, 0, 8, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]);
        m.extend_from_slice(&[1, 0, 1, 0, b's', 0, 0, 0]); // small name "s"
        m.extend_from_slice(&[4, 0, 4, 0, b'h', 0, b'i', 0]); // small miUINT16 data
        f.extend_from_slice(&[14, 0, 0, 0, m.len() as u8, 0, 0, 0]);
        f.extend_from_slice(&m);
        // A 1x3 double array named "v" stored as miINT16 [-3, 0, 700] with a small name.
        let mut m = Vec::new();
        m.extend_from_slice(&[6, 0, 0, 0, 8, 0, 0, 0, 6, 0, 0, 0, 0, 0, 0, 0]);
        m.extend_from_slice(&[5, 0, 0, 0, 8, 0, 0, 0, 1, 0, 0, 0, 3, 0, 0, 0]);
        m.extend_from_slice(&[1, 0, 1, 0, b'v', 0, 0, 0]);
        // 700 = 0x02bc; -3 = 0xfffd.
        m.extend_from_slice(&[3, 0, 0, 0, 6, 0, 0, 0, 0xfd, 0xff, 0, 0, 0xbc, 0x02, 0, 0]);
        f.extend_from_slice(&[14, 0, 0, 0, m.len() as u8, 0, 0, 0]);
        f.extend_from_slice(&m);
        let got = parse_mat(&f, Path::new("hand.mat")).unwrap();
        assert_eq!(
            got,
            vec![MatArray {
                name: "v".into(),
                dims: vec![1, 3],
                data: vec![-3.0, 0.0, 700.0],
            }]
        );
    }

    #[test]
    fn compressed_elements_claiming_more_than_they_can_hold_are_refused() {
        // An inner miMATRIX tag claiming 2 GB, then 100 KB of zeros: the stream could inflate
        // to that much, but not from 300 compressed bytes, and not past MAX_INFLATED anyway.
        for claim in [2_000_000_000u32, 400_000] {
            let mut inner = 14u32.to_le_bytes().to_vec();
            inner.extend(claim.to_le_bytes());
            inner.extend(vec![0u8; 100_000]);
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
            std::io::Write::write_all(&mut z, &inner).unwrap();
            let z = z.finish().unwrap();
            assert!(z.len() < 400);
            let mut f = header(false);
            f.extend_from_slice(&15u32.to_le_bytes());
            f.extend_from_slice(&(z.len() as u32).to_le_bytes());
            f.extend_from_slice(&z);
            let e = parse_mat(&f, Path::new("bomb.mat"))
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("bomb.mat") && e.contains("claim"),
                "{claim}: {e}"
            );
        }
    }

    #[test]
    fn big_endian_single_and_compressed() {
        // Big endian: a 1x2 single array [1.5, -2] named "ab".
        let mut m = Vec::new();
        m.extend_from_slice(&[0, 0, 0, 6, 0, 0, 0, 8, 0, 0, 0, 7, 0, 0, 0, 0]);
        m.extend_from_slice(&[0, 0, 0, 5, 0, 0, 0, 8, 0, 0, 0, 1, 0, 0, 0, 2]);
        m.extend_from_slice(&[0, 2, 0, 1, b'a', b'b', 0, 0]);
        // 1.5f32 = 0x3fc00000, -2f32 = 0xc0000000.
        m.extend_from_slice(&[0, 0, 0, 7, 0, 0, 0, 8, 0x3f, 0xc0, 0, 0, 0xc0, 0, 0, 0]);
        let mut inner = vec![0, 0, 0, 14, 0, 0, 0, m.len() as u8];
        inner.extend_from_slice(&m);
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        std::io::Write::write_all(&mut z, &inner).unwrap();
        let z = z.finish().unwrap();
        let mut f = header(true);
        f.extend_from_slice(&15u32.to_be_bytes());
        f.extend_from_slice(&(z.len() as u32).to_be_bytes());
        f.extend_from_slice(&z);
        let got = parse_mat(&f, Path::new("be.mat")).unwrap();
        assert_eq!(got[0].name, "ab");
        assert_eq!(got[0].data, vec![1.5, -2.0]);
        // Truncating the file anywhere is an error naming the file, except right after the
        // header, which leaves a valid file without variables.
        assert_eq!(
            parse_mat(&f[..HEADER], Path::new("be.mat")).unwrap(),
            vec![]
        );
        for n in (0..f.len()).filter(|&n| n != HEADER) {
            let e = parse_mat(&f[..n], Path::new("be.mat"))
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("be.mat"), "{n}: {e}");
        }
    }

    #[test]
    fn an_int8_array_that_would_widen_past_the_limit_is_refused_before_allocating() {
        // 40 M int8 values (40 MB inflated, within MAX_INFLATED) would be 320 MB as f64.
        let n: u32 = 40_000_000;
        let mut m = Vec::new();
        m.extend_from_slice(&[6, 0, 0, 0, 8, 0, 0, 0, 6, 0, 0, 0, 0, 0, 0, 0]);
        m.extend_from_slice(&[5, 0, 0, 0, 8, 0, 0, 0, 1, 0, 0, 0]);
        m.extend_from_slice(&n.to_le_bytes());
        m.extend_from_slice(&[1, 0, 1, 0, b'v', 0, 0, 0]);
        m.extend_from_slice(&1u32.to_le_bytes()); // miINT8
        m.extend_from_slice(&n.to_le_bytes());
        m.resize(m.len() + n as usize, 1);
        let mut inner = 14u32.to_le_bytes().to_vec();
        inner.extend((m.len() as u32).to_le_bytes());
        inner.extend_from_slice(&m);
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
        std::io::Write::write_all(&mut z, &inner).unwrap();
        let z = z.finish().unwrap();
        let mut f = header(false);
        f.extend_from_slice(&15u32.to_le_bytes());
        f.extend_from_slice(&(z.len() as u32).to_le_bytes());
        f.extend_from_slice(&z);
        let e = parse_mat(&f, Path::new("widen.mat"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("widen.mat") && e.contains("widen to 320000000 bytes"),
            "{e}"
        );
    }
}
