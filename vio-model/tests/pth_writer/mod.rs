//! A tiny zip and pickle writer for building `.pth` archives in tests, shared by the test
//! binaries that need one.
#![allow(dead_code)]

pub fn crc32(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A zip of `(name, data, method)` entries, data stored as given (the method is only a label).
pub fn zip(entries: &[(&str, &[u8], u16)]) -> Vec<u8> {
    zip_opts(entries, false)
}

/// [`zip`], or with `zip64` the layout of archives past 4 GiB: saturated 32-bit fields, the
/// real values in zip64 extra fields and a zip64 end-of-central-directory record.
pub fn zip_opts(entries: &[(&str, &[u8], u16)], zip64: bool) -> Vec<u8> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    let sat = |v: u32| if zip64 { u32::MAX } else { v };
    for &(name, data, method) in entries {
        let offset = out.len() as u32;
        let crc = crc32(data);
        let fixed = |sig: u32, v: &mut Vec<u8>| {
            let central = sig == 0x0201_4b50;
            v.extend(sig.to_le_bytes());
            if central {
                v.extend(45u16.to_le_bytes()); // version made by
            }
            v.extend(45u16.to_le_bytes()); // version needed
            v.extend(0u16.to_le_bytes()); // flags
            v.extend(method.to_le_bytes());
            v.extend([0u8; 4]); // time, date
            v.extend(crc.to_le_bytes());
            let len = if central {
                sat(data.len() as u32)
            } else {
                data.len() as u32
            };
            v.extend(len.to_le_bytes());
            v.extend(len.to_le_bytes());
            v.extend((name.len() as u16).to_le_bytes());
            let extra = if central && zip64 { 28u16 } else { 0 };
            v.extend(extra.to_le_bytes());
        };
        fixed(0x0403_4b50, &mut out);
        out.extend(name.as_bytes());
        out.extend(data);
        fixed(0x0201_4b50, &mut central);
        central.extend([0u8; 10]); // comment length, disk, internal and external attributes
        central.extend(sat(offset).to_le_bytes());
        central.extend(name.as_bytes());
        if zip64 {
            central.extend(1u16.to_le_bytes());
            central.extend(24u16.to_le_bytes());
            central.extend((data.len() as u64).to_le_bytes());
            central.extend((data.len() as u64).to_le_bytes());
            central.extend((offset as u64).to_le_bytes());
        }
    }
    let cd_offset = out.len() as u32;
    out.extend(&central);
    if zip64 {
        let record = out.len() as u64;
        out.extend(0x0606_4b50u32.to_le_bytes());
        out.extend(44u64.to_le_bytes());
        out.extend(45u16.to_le_bytes());
        out.extend(45u16.to_le_bytes());
        out.extend([0u8; 8]); // disk numbers
        out.extend((entries.len() as u64).to_le_bytes());
        out.extend((entries.len() as u64).to_le_bytes());
        out.extend((central.len() as u64).to_le_bytes());
        out.extend((cd_offset as u64).to_le_bytes());
        out.extend(0x0706_4b50u32.to_le_bytes());
        out.extend(0u32.to_le_bytes());
        out.extend(record.to_le_bytes());
        out.extend(1u32.to_le_bytes());
    }
    let count = if zip64 {
        u16::MAX
    } else {
        entries.len() as u16
    };
    out.extend(0x0605_4b50u32.to_le_bytes());
    out.extend([0u8; 4]);
    out.extend(count.to_le_bytes());
    out.extend(count.to_le_bytes());
    out.extend(sat(central.len() as u32).to_le_bytes());
    out.extend(sat(cd_offset).to_le_bytes());
    out.extend(0u16.to_le_bytes());
    out
}

/// Protocol-2 pickle fragments, written the way `torch.save` writes them.
#[derive(Default)]
pub struct Pickle(pub Vec<u8>);

impl Pickle {
    pub fn op(mut self, b: &[u8]) -> Self {
        self.0.extend(b);
        self
    }
    pub fn global(self, module: &str, name: &str) -> Self {
        self.op(format!("c{module}\n{name}\n").as_bytes())
    }
    pub fn str(mut self, s: &str) -> Self {
        self.0.push(b'X');
        self.0.extend((s.len() as u32).to_le_bytes());
        self.0.extend(s.as_bytes());
        self
    }
    pub fn int(mut self, v: i64) -> Self {
        match v {
            0..=255 => self.0.extend([b'K', v as u8]),
            _ if i32::try_from(v).is_ok() => {
                self.0.push(b'J');
                self.0.extend((v as i32).to_le_bytes());
            }
            _ => {
                self.0.extend([0x8a, 8]); // LONG1
                self.0.extend(v.to_le_bytes());
            }
        }
        self
    }
    pub fn ints(self, v: &[i64]) -> Self {
        v.iter().fold(self.op(b"("), |p, &x| p.int(x)).op(b"t")
    }
    pub fn ordered_dict(self) -> Self {
        self.global("collections", "OrderedDict").op(b")R")
    }
    /// `_rebuild_tensor_v2(('storage', torch.<ty>, key, 'cpu', numel), offset, size, stride,
    /// False, OrderedDict())`.
    pub fn tensor(
        self,
        ty: &str,
        key: &str,
        numel: i64,
        offset: i64,
        size: &[i64],
        stride: &[i64],
    ) -> Self {
        self.global("torch._utils", "_rebuild_tensor_v2")
            .op(b"((")
            .str("storage")
            .global("torch", ty)
            .str(key)
            .str("cpu")
            .int(numel)
            .op(b"tQ")
            .int(offset)
            .ints(size)
            .ints(stride)
            .op(b"\x89")
            .ordered_dict()
            .op(b"tR")
    }
}

pub fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A state_dict of `(name, tensor fragment)`, with the `_metadata` attribute torch adds.
pub fn state_dict(items: Vec<(&str, Pickle)>) -> Vec<u8> {
    let mut p = Pickle::default()
        .op(b"\x80\x02")
        .ordered_dict()
        .op(b"q\x01(");
    for (name, t) in items {
        p = p.str(name).op(&t.0);
    }
    p.op(b"u}").str("_metadata").ordered_dict().op(b"sb.").0
}

/// Storage 0 holds 0.0, 1.0, ..., 9.0.
pub fn ten_floats() -> Vec<u8> {
    f32s(&(0..10).map(|i| i as f32).collect::<Vec<_>>())
}
