//! The zip container of a `.pth`: the central directory, and each STORED entry's bytes located,
//! bounds-checked and CRC-checked on first use.
//!
//! Work is linear in the file: the end record is searched within its last 64 KiB + 22 bytes,
//! every central-directory entry consumes at least 46 bytes of the directory, and the bytes
//! checked against CRCs are counted: entries of a well-formed archive do not overlap, so a
//! total beyond the file's length (entries nested in one another, each re-read for its CRC)
//! is refused rather than hashed over and over.

use super::PthError;
use std::collections::{HashMap, HashSet};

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
pub(super) struct Archive<'a> {
    pub(super) file: &'a str,
    pub(super) bytes: &'a [u8],
    entries: Vec<Entry>,
    index: HashMap<String, usize>,
    verified: HashSet<usize>,
    /// Bytes checked against CRCs so far, at most the file's length.
    crc_bytes: usize,
}

impl<'a> Archive<'a> {
    fn err(&self, what: impl Into<String>) -> PthError {
        PthError::Zip {
            file: self.file.to_string(),
            what: what.into(),
        }
    }

    pub(super) fn open(bytes: &'a [u8], file: &'a str) -> Result<Self, PthError> {
        let mut a = Archive {
            file,
            bytes,
            entries: Vec::new(),
            index: HashMap::new(),
            verified: HashSet::new(),
            crc_bytes: 0,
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
    pub(super) fn data_pkl_name(&self) -> Result<String, PthError> {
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

    pub(super) fn record(&mut self, name: &str) -> Result<&'a [u8], PthError> {
        self.try_record(name)?
            .ok_or_else(|| PthError::MissingRecord {
                file: self.file.to_string(),
                record: name.to_string(),
            })
    }

    /// The bytes of entry `name`, `None` if there is no such entry.
    pub(super) fn try_record(&mut self, name: &str) -> Result<Option<&'a [u8]>, PthError> {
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
            self.crc_bytes = self.crc_bytes.saturating_add(data.len());
            if self.crc_bytes > b.len() {
                return Err(bad(format!(
                    "entries read so far add up to {} bytes, more than the {}-byte file: \
                     entries overlap",
                    self.crc_bytes,
                    b.len()
                )));
            }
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
