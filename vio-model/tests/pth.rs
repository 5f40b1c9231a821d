//! The `.pth` reader against the released UL-VIO checkpoint, with its safetensors twin (parsed
//! here by hand) as the independent answer; against damaged copies of it, which must fail
//! cleanly; and against tiny hand-built archives for strides, offsets, dtypes and errors.

#![cfg(feature = "pth")]

use std::collections::HashMap;
use std::path::PathBuf;
use vio_model::pth::{read_pth, read_pth_bytes, PthData, PthError, PthTensor};

mod pth_writer;
use pth_writer::*;

fn weights() -> PathBuf {
    test_support::shared_root().join("weights")
}

/// The real checkpoint's bytes, or `None` when it is not on this machine
/// ([`test_support::shared`]).
fn real_pth() -> Option<Vec<u8>> {
    let p = test_support::shared("weights/model_ulvio_v1.pth")?;
    Some(std::fs::read(&p).unwrap())
}

// ---------------------------------------------------------------------------------------------
// A tiny JSON reader, enough for a safetensors header.

#[derive(Debug)]
enum Json {
    Obj(Vec<(String, Json)>),
    Arr(Vec<Json>),
    Str(String),
    Num(f64),
    Other,
}

struct JsonParser<'a> {
    b: &'a [u8],
    i: usize,
}

impl JsonParser<'_> {
    fn ws(&mut self) {
        while self.i < self.b.len() && self.b[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }

    fn eat(&mut self, c: u8) {
        self.ws();
        assert_eq!(
            self.b[self.i], c,
            "JSON: expected `{}` at {}",
            c as char, self.i
        );
        self.i += 1;
    }

    fn string(&mut self) -> String {
        self.eat(b'"');
        let mut s = String::new();
        loop {
            let c = self.b[self.i];
            self.i += 1;
            match c {
                b'"' => return s,
                b'\\' => {
                    let e = self.b[self.i];
                    self.i += 1;
                    match e {
                        b'n' => s.push('\n'),
                        b't' => s.push('\t'),
                        b'u' => {
                            let hex = std::str::from_utf8(&self.b[self.i..self.i + 4]).unwrap();
                            s.push(char::from_u32(u32::from_str_radix(hex, 16).unwrap()).unwrap());
                            self.i += 4;
                        }
                        other => s.push(other as char),
                    }
                }
                _ => {
                    // Copy a whole UTF-8 sequence.
                    let start = self.i - 1;
                    while self.i < self.b.len() && (self.b[self.i] & 0xc0) == 0x80 {
                        self.i += 1;
                    }
                    s.push_str(std::str::from_utf8(&self.b[start..self.i]).unwrap());
                }
            }
        }
    }

    fn value(&mut self) -> Json {
        self.ws();
        match self.b[self.i] {
            b'{' => {
                self.i += 1;
                let mut items = Vec::new();
                self.ws();
                if self.b[self.i] == b'}' {
                    self.i += 1;
                    return Json::Obj(items);
                }
                loop {
                    let k = self.string();
                    self.eat(b':');
                    items.push((k, self.value()));
                    self.ws();
                    self.i += 1;
                    if self.b[self.i - 1] == b'}' {
                        return Json::Obj(items);
                    }
                }
            }
            b'[' => {
                self.i += 1;
                let mut items = Vec::new();
                self.ws();
                if self.b[self.i] == b']' {
                    self.i += 1;
                    return Json::Arr(items);
                }
                loop {
                    items.push(self.value());
                    self.ws();
                    self.i += 1;
                    if self.b[self.i - 1] == b']' {
                        return Json::Arr(items);
                    }
                }
            }
            b'"' => Json::Str(self.string()),
            b't' | b'f' | b'n' => {
                while self.i < self.b.len() && self.b[self.i].is_ascii_alphabetic() {
                    self.i += 1;
                }
                Json::Other
            }
            _ => {
                let start = self.i;
                while self.i < self.b.len() && b"+-.eE0123456789".contains(&self.b[self.i]) {
                    self.i += 1;
                }
                let s = std::str::from_utf8(&self.b[start..self.i]).unwrap();
                Json::Num(s.parse().unwrap())
            }
        }
    }
}

/// One tensor of a safetensors file: dtype, shape and raw little-endian bytes.
struct StTensor {
    dtype: String,
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

fn read_safetensors_by_hand(bytes: &[u8]) -> HashMap<String, StTensor> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = &bytes[8..8 + n];
    let data = &bytes[8 + n..];
    let Json::Obj(items) = (JsonParser { b: header, i: 0 }).value() else {
        panic!("safetensors header is not an object")
    };
    let mut out = HashMap::new();
    for (name, v) in items {
        if name == "__metadata__" {
            continue;
        }
        let Json::Obj(fields) = v else {
            panic!("{name}: not an object")
        };
        let get = |k: &str| &fields.iter().find(|(f, _)| f == k).unwrap().1;
        let Json::Str(dtype) = get("dtype") else {
            panic!()
        };
        let Json::Arr(shape) = get("shape") else {
            panic!()
        };
        let Json::Arr(offs) = get("data_offsets") else {
            panic!()
        };
        let num = |j: &Json| match j {
            Json::Num(x) => *x as usize,
            other => panic!("{name}: {other:?} is not a number"),
        };
        let shape = shape.iter().map(num).collect();
        let (a, b) = (num(&offs[0]), num(&offs[1]));
        let t = StTensor {
            dtype: dtype.clone(),
            shape,
            bytes: data[a..b].to_vec(),
        };
        out.insert(name, t);
    }
    out
}

fn le_bytes(d: &PthData) -> (&'static str, Vec<u8>) {
    match d {
        PthData::F32(v) => ("F32", v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        PthData::I64(v) => ("I64", v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        other => panic!("unexpected dtype {}", other.dtype_name()),
    }
}

// ---------------------------------------------------------------------------------------------
// The real checkpoint.

#[test]
fn real_checkpoint_matches_safetensors() {
    let Some(_) = real_pth() else { return };
    let st_bytes = std::fs::read(weights().join("ulvio_v1.safetensors"))
        .expect("the safetensors twin sits beside the .pth");
    let want = read_safetensors_by_hand(&st_bytes);
    let got = read_pth(&weights().join("model_ulvio_v1.pth")).unwrap();

    assert_eq!(got.len(), want.len(), "tensor count");
    assert_eq!(
        got[0].name, "visual_encoder.conv1.conv.weight",
        "pickle (dict) order"
    );
    let mut floats = 0;
    let mut seen = std::collections::HashSet::new();
    for t in &got {
        assert!(seen.insert(t.name.clone()), "duplicate `{}`", t.name);
        let w = want
            .get(&t.name)
            .unwrap_or_else(|| panic!("`{}` is not in the safetensors file", t.name));
        assert_eq!(t.shape, w.shape, "{}: shape", t.name);
        assert_eq!(
            t.data.len(),
            t.shape.iter().product::<usize>(),
            "{}: numel",
            t.name
        );
        let (dtype, bytes) = le_bytes(&t.data);
        assert_eq!(dtype, w.dtype, "{}: dtype", t.name);
        assert!(bytes == w.bytes, "{}: values differ", t.name);
        // Parameters are the float tensors that are not BatchNorm running statistics.
        let stat = t.name.ends_with(".running_mean") || t.name.ends_with(".running_var");
        if dtype == "F32" && !stat {
            floats += t.data.len();
        }
    }
    assert_eq!(
        floats, 893_976,
        "float parameter count (running statistics aside)"
    );

    let by_name = |n: &str| got.iter().find(|t| t.name == n).unwrap();
    assert_eq!(
        by_name("visual_encoder.conv1.conv.weight").shape,
        vec![8, 6, 5, 5]
    );
    let nbt = by_name("visual_encoder.conv1.norm.num_batches_tracked");
    assert!(nbt.shape.is_empty());
    assert!(matches!(&nbt.data, PthData::I64(v) if v.len() == 1));
}

#[test]
fn truncated_real_checkpoint_is_an_error() {
    let Some(bytes) = real_pth() else { return };
    let mut lengths: Vec<usize> = (0..bytes.len()).step_by(997).collect();
    lengths.extend(bytes.len().saturating_sub(100)..bytes.len());
    for len in lengths {
        match read_pth_bytes(&bytes[..len], "cut.pth") {
            Ok(t) => panic!("truncated to {len} bytes but read {} tensors", t.len()),
            Err(e) => assert!(e.to_string().starts_with("cut.pth: "), "{e}"),
        }
    }
}

#[test]
fn flipped_bytes_fail_or_change_nothing() {
    let Some(bytes) = real_pth() else { return };
    let baseline = read_pth_bytes(&bytes, "ok.pth").unwrap();
    let n = bytes.len();
    // Headers at the start, the central directory at the end, and a sample of the rest.
    let mut positions: Vec<usize> = (0..300).collect();
    positions.extend((n.saturating_sub(7000)..n).step_by(7));
    positions.extend((300..n).step_by(7919));
    let mut errors = 0;
    for &at in &positions {
        let mut b = bytes.clone();
        b[at] ^= 0xff;
        match read_pth_bytes(&b, "flip.pth") {
            Err(_) => errors += 1,
            // Only bytes nothing reads (timestamps, padding) may change; every read byte is
            // covered by a CRC or checked against the central directory.
            Ok(t) => assert!(t == baseline, "flip at {at} changed the tensors silently"),
        }
    }
    println!("{errors} of {} flips were errors", positions.len());
    assert!(errors * 2 > positions.len(), "most flips must be caught");
}

/// The real pickle (`archive/data.pkl`, the first entry) and its position in the file.
fn real_pickle(bytes: &[u8]) -> std::ops::Range<usize> {
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
    assert_eq!(&bytes[30..30 + u16_at(26)], b"archive/data.pkl");
    let start = 30 + u16_at(26) + u16_at(28);
    // torch writes a data descriptor after each entry.
    let len = bytes[start..]
        .windows(4)
        .position(|w| w == b"PK\x07\x08")
        .unwrap();
    assert_eq!(bytes[start + len - 1], b'.', "the pickle ends with STOP");
    start..start + len
}

#[test]
fn mutated_real_pickle_never_panics() {
    let Some(bytes) = real_pth() else { return };
    let pkl = real_pickle(&bytes);
    // Patch the pickle in place and fix its CRC, so the mutation reaches the pickle machine and
    // the tensor builder with all storages present.
    let mut cd = 0; // its central-directory entry, which holds the CRC
    loop {
        cd += bytes[cd..]
            .windows(4)
            .position(|w| w == b"PK\x01\x02")
            .unwrap();
        if &bytes[cd + 46..cd + 46 + 16] == b"archive/data.pkl" {
            break;
        }
        cd += 4;
    }
    let mut kinds: HashMap<String, usize> = HashMap::new();
    for at in pkl.clone().step_by(11) {
        for x in [0xff, 0x01] {
            let mut b = bytes.clone();
            b[at] ^= x;
            let crc = crc32(&b[pkl.clone()]);
            b[cd + 16..cd + 20].copy_from_slice(&crc.to_le_bytes());
            if let Err(e) = read_pth_bytes(&b, "m.pth") {
                let kind = format!("{e:?}");
                *kinds
                    .entry(kind[..kind.find(' ').unwrap_or(kind.len())].to_string())
                    .or_default() += 1;
            }
        }
    }
    println!("errors from in-place pickle mutations: {kinds:?}");

    // Every truncation and every single-byte flip of the pickle alone in a fresh archive (no
    // storages): the machine must run to an error, never a panic.
    let pickle = &bytes[pkl];
    for len in 0..pickle.len() {
        let z = zip(&[("archive/data.pkl", &pickle[..len], 0)]);
        assert!(read_pth_bytes(&z, "t.pth").is_err(), "pickle cut at {len}");
    }
    for at in 0..pickle.len() {
        let mut p = pickle.to_vec();
        p[at] ^= 0x55;
        let z = zip(&[("archive/data.pkl", &p, 0)]);
        assert!(read_pth_bytes(&z, "f.pth").is_err());
    }
}

#[test]
fn garbage_is_an_error() {
    let mut x = 0x1234_5678u32;
    for len in [0usize, 1, 4, 22, 100, 5000, 70_000] {
        let b: Vec<u8> = (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x as u8
            })
            .collect();
        assert!(read_pth_bytes(&b, "noise").is_err());
    }
    let e = read_pth_bytes(b"\x80\x02\x8a\x0al\xfc\x9cF\xf9 j\xa8P\x19.", "old.pth").unwrap_err();
    assert!(matches!(e, PthError::Legacy { .. }), "{e}");
    let e = read_pth(&weights().join("no-such-file.pth")).unwrap_err();
    assert!(matches!(e, PthError::Io { .. }), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Hand-built archives.

#[test]
fn tiny_archive_gathers_offsets_and_strides() {
    let t = Pickle::default();
    let pkl = state_dict(vec![
        // A 2x3 view at offset 2 with transposed strides: x[i][j] = s[2 + i + 2j].
        ("t", t.tensor("FloatStorage", "0", 10, 2, &[2, 3], &[1, 2])),
        // The same storage, contiguous from offset 1.
        (
            "c",
            Pickle::default().tensor("FloatStorage", "0", 10, 1, &[3, 2], &[2, 1]),
        ),
        // A broadcast (stride 0) row.
        (
            "b",
            Pickle::default().tensor("FloatStorage", "0", 10, 7, &[2, 2], &[0, 1]),
        ),
        (
            "n",
            Pickle::default().tensor("LongStorage", "1", 1, 0, &[], &[]),
        ),
        (
            "d",
            Pickle::default().tensor("DoubleStorage", "2", 2, 0, &[2], &[1]),
        ),
        (
            "h",
            Pickle::default().tensor("HalfStorage", "3", 2, 1, &[1], &[1]),
        ),
        (
            "e",
            Pickle::default().tensor("FloatStorage", "0", 10, 0, &[0, 4], &[4, 1]),
        ),
    ]);
    let long = 12345i64.to_le_bytes();
    let dbl: Vec<u8> = [0.5f64, -2.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let floats = ten_floats();
    let entries: [(&str, &[u8], u16); 6] = [
        ("mymodel/data.pkl", &pkl, 0),
        ("mymodel/data/0", &floats, 0),
        ("mymodel/data/1", &long, 0),
        ("mymodel/data/2", &dbl, 0),
        ("mymodel/data/3", &[0x00, 0x3c, 0x00, 0xc0], 0),
        ("mymodel/version", b"3\n", 0),
    ];
    let got = read_pth_bytes(&zip(&entries), "tiny.pth").unwrap();
    let got64 = read_pth_bytes(&zip_opts(&entries, true), "tiny64.pth").unwrap();
    assert!(got64 == got, "the zip64 layout reads the same");

    let names: Vec<&str> = got.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["t", "c", "b", "n", "d", "h", "e"], "dict order");
    let expect = |t: &PthTensor, shape: &[usize], data: PthData| {
        assert_eq!(t.shape, shape, "{}", t.name);
        assert_eq!(t.data, data, "{}", t.name);
    };
    expect(&got[0], &[2, 3], PthData::F32(vec![2., 4., 6., 3., 5., 7.]));
    expect(&got[1], &[3, 2], PthData::F32(vec![1., 2., 3., 4., 5., 6.]));
    expect(&got[2], &[2, 2], PthData::F32(vec![7., 8., 7., 8.]));
    expect(&got[3], &[], PthData::I64(vec![12345]));
    expect(&got[4], &[2], PthData::F64(vec![0.5, -2.0]));
    expect(&got[5], &[1], PthData::F16(vec![0xc000]));
    expect(&got[6], &[0, 4], PthData::F32(vec![]));
}

#[test]
fn wrapped_state_dict_and_parameters() {
    // {'epoch': 3, 'state_dict': OrderedDict(w=Parameter(...))}, as training scripts save.
    let param = Pickle::default()
        .global("torch._utils", "_rebuild_parameter")
        .op(b"(")
        .op(&Pickle::default()
            .tensor("FloatStorage", "0", 10, 4, &[2], &[3])
            .0)
        .op(b"\x88")
        .ordered_dict()
        .op(b"tR");
    let inner = Pickle::default()
        .ordered_dict()
        .op(b"(")
        .str("w")
        .op(&param.0)
        .op(b"u");
    let pkl = Pickle::default()
        .op(b"\x80\x02}q\x00(")
        .str("epoch")
        .int(3)
        .str("state_dict")
        .op(&inner.0)
        .op(b"u.")
        .0;
    let z = zip(&[
        ("archive/data.pkl", &pkl, 0),
        ("archive/data/0", &ten_floats(), 0),
    ]);
    let got = read_pth_bytes(&z, "wrapped.pth").unwrap();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].name, "w");
    assert_eq!(got[0].data, PthData::F32(vec![4., 7.]));
}

#[test]
fn tiny_archive_errors_name_the_problem() {
    let one = |ty: &str, key: &str, offset: i64, size: &[i64], stride: &[i64]| {
        state_dict(vec![(
            "x",
            Pickle::default().tensor(ty, key, 10, offset, size, stride),
        )])
    };
    let good = one("FloatStorage", "0", 0, &[2, 5], &[5, 1]);
    let msg = |z: Vec<u8>| read_pth_bytes(&z, "bad.pth").unwrap_err().to_string();

    let m = msg(zip(&[("archive/data.pkl", &good, 0)]));
    assert_eq!(m, "bad.pth: missing record `archive/data/0`");

    let m = msg(zip(&[
        ("archive/data.pkl", &good, 0),
        ("archive/data/0", &ten_floats()[..36], 0),
    ]));
    assert_eq!(
        m,
        "bad.pth: tensor `x` needs 40 bytes but storage `archive/data/0` has 36"
    );

    let past = one("FloatStorage", "0", 3, &[2, 2], &[1, 6]);
    let m = msg(zip(&[
        ("archive/data.pkl", &past, 0),
        ("archive/data/0", &ten_floats(), 0),
    ]));
    assert_eq!(
        m,
        "bad.pth: tensor `x` needs 44 bytes but storage `archive/data/0` has 40"
    );

    let neg = one("FloatStorage", "0", -1, &[2], &[1]);
    let m = msg(zip(&[
        ("archive/data.pkl", &neg, 0),
        ("archive/data/0", &ten_floats(), 0),
    ]));
    assert!(
        m.starts_with("bad.pth: tensor `x`: storage offset -1"),
        "{m}"
    );

    let cplx = one("ComplexFloatStorage", "0", 0, &[2], &[1]);
    let m = msg(zip(&[
        ("archive/data.pkl", &cplx, 0),
        ("archive/data/0", &ten_floats(), 0),
    ]));
    assert!(
        m.contains("unsupported storage type `torch.ComplexFloatStorage`"),
        "{m}"
    );

    let m = msg(zip(&[
        ("archive/data.pkl", &good, 8),
        ("archive/data/0", &ten_floats(), 0),
    ]));
    assert!(
        m.contains("`archive/data.pkl` is compressed (method 8)"),
        "{m}"
    );

    let mut bad_op = good.clone();
    bad_op.insert(2, b'I'); // INT, a text-protocol opcode torch never writes
    let m = msg(zip(&[
        ("archive/data.pkl", &bad_op, 0),
        ("archive/data/0", &ten_floats(), 0),
    ]));
    assert_eq!(
        m,
        "bad.pth: data.pkl offset 2: unsupported pickle opcode 0x49"
    );

    let m = msg(zip(&[("archive/x.bin", b"hello", 0)]));
    assert_eq!(m, "bad.pth: missing record `<archive>/data.pkl`");

    let mut z = zip(&[
        ("archive/data.pkl", &good, 0),
        ("archive/data/0", &ten_floats(), 0),
    ]);
    let at = z.windows(40).position(|w| w == ten_floats()).unwrap();
    z[at + 5] ^= 1; // inside storage 0
    assert!(msg(z).contains("zip entry `archive/data/0` is corrupt: CRC-32"));

    // Sizes and strides near i64::MAX must not overflow anything.
    let big = one("FloatStorage", "0", 0, &[1 << 40, 1 << 40], &[1, 1]);
    let m = msg(zip(&[
        ("archive/data.pkl", &big, 0),
        ("archive/data/0", &ten_floats(), 0),
    ]));
    assert!(m.ends_with("overflows"), "{m}");
    let far = one(
        "FloatStorage",
        "0",
        i64::MAX,
        &[3, 2],
        &[i64::MAX, i64::MAX],
    );
    let m = msg(zip(&[
        ("archive/data.pkl", &far, 0),
        ("archive/data/0", &ten_floats(), 0),
    ]));
    assert!(
        m.contains("needs ") && m.ends_with("but storage `archive/data/0` has 40"),
        "{m}"
    );

    // A stride-0 view of one float claiming 2^30 elements (4 GiB) is refused, not allocated.
    let huge = one("FloatStorage", "0", 0, &[1 << 30], &[0]);
    let m = msg(zip(&[
        ("archive/data.pkl", &huge, 0),
        ("archive/data/0", &ten_floats(), 0),
    ]));
    assert!(
        m.starts_with("bad.pth: tensor `x`: its 1073741824 elements")
            && m.ends_with("refusing to expand"),
        "{m}"
    );

    let list = Pickle::default().op(b"\x80\x02]q\x00.").0;
    let m = msg(zip(&[("archive/data.pkl", &list, 0)]));
    assert_eq!(
        m,
        "bad.pth: no state_dict found: the checkpoint holds a list, not a dict"
    );
}
