//! The two wire formats of ROS messages: CDR (ROS 2: an encapsulation header, then the fields
//! aligned to their size from the end of that header, either byte order) and the ROS 1
//! serialization (little endian, packed, strings without a terminator, a `seq` in the header).

use std::fmt;

/// How a message's bytes are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Wire {
    /// OMG CDR as ROS 2 writes it (`cdr` in MCAP and rosbag2 metadata).
    Cdr,
    /// The ROS 1 serialization (`.bag` files, `ros1` in MCAP).
    Ros1,
}

/// A message that does not parse: what was expected, and where in the message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WireError {
    /// Byte offset in the message (from its first byte, the CDR encapsulation header included).
    pub offset: usize,
    /// What could not be read there.
    pub what: String,
}

impl fmt::Display for WireError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (at byte {} of the message)", self.what, self.offset)
    }
}

impl std::error::Error for WireError {}

/// Reads the fields of one message in order.
#[derive(Clone, Debug)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Where alignment is counted from (just after the CDR encapsulation header).
    origin: usize,
    big_endian: bool,
    /// Largest alignment a primitive gets: 8 in classic CDR, 4 in XCDR2, 1 (none) in ROS 1.
    max_align: usize,
    ros1: bool,
}

impl<'a> Reader<'a> {
    /// A reader of `buf` in `wire` format; for CDR, checks and consumes the 4-byte
    /// encapsulation header (plain CDR or XCDR2 of either byte order; parameter lists and
    /// delimited types are refused).
    pub fn new(buf: &'a [u8], wire: Wire) -> Result<Self, WireError> {
        match wire {
            Wire::Ros1 => Ok(Reader {
                buf,
                pos: 0,
                origin: 0,
                big_endian: false,
                max_align: 1,
                ros1: true,
            }),
            Wire::Cdr => {
                let Some(h) = buf.get(..4) else {
                    return Err(WireError {
                        offset: 0,
                        what: format!(
                            "{} bytes, shorter than the 4-byte CDR encapsulation header",
                            buf.len()
                        ),
                    });
                };
                let (big_endian, max_align) = match [h[0], h[1]] {
                    [0, 0] => (true, 8),
                    [0, 1] => (false, 8),
                    // XCDR2 plain (final) types: 8-byte primitives aligned to 4.
                    [0, 6] => (true, 4),
                    [0, 7] => (false, 4),
                    id => {
                        return Err(WireError {
                            offset: 0,
                            what: format!(
                                "CDR encapsulation 0x{:02x}{:02x}: this reader takes plain CDR \
                                 (0x0000, 0x0001) and XCDR2 (0x0006, 0x0007)",
                                id[0], id[1]
                            ),
                        })
                    }
                };
                Ok(Reader {
                    buf,
                    pos: 4,
                    origin: 4,
                    big_endian,
                    max_align,
                    ros1: false,
                })
            }
        }
    }

    /// Whether this is the ROS 1 layout (a `seq` in headers, unsigned seconds).
    pub fn is_ros1(&self) -> bool {
        self.ros1
    }

    /// Bytes read so far, from the start of the message.
    pub fn position(&self) -> usize {
        self.pos
    }

    fn err(&self, what: impl Into<String>) -> WireError {
        WireError {
            offset: self.pos,
            what: what.into(),
        }
    }

    fn align(&mut self, n: usize) -> Result<(), WireError> {
        let n = n.min(self.max_align);
        if n > 1 {
            let rel = self.pos - self.origin;
            let pad = (n - rel % n) % n;
            if self.buf.len() - self.pos < pad {
                return Err(self.err("message ends in alignment padding"));
            }
            self.pos += pad;
        }
        Ok(())
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], WireError> {
        if self.buf.len() - self.pos < n {
            return Err(self.err(format!(
                "message ends in {what}: {n} bytes wanted, {} left",
                self.buf.len() - self.pos
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], WireError> {
        self.align(N)?;
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.big_endian {
            a.reverse();
        }
        Ok(a)
    }

    /// A `uint8` (or `bool`, `char`).
    pub fn u8(&mut self, what: &str) -> Result<u8, WireError> {
        Ok(self.take(1, what)?[0])
    }

    /// A `uint32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, WireError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    /// An `int32`.
    pub fn i32(&mut self, what: &str) -> Result<i32, WireError> {
        Ok(i32::from_le_bytes(self.array(what)?))
    }

    /// A `float64`.
    pub fn f64(&mut self, what: &str) -> Result<f64, WireError> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }

    /// `N` consecutive `float64`s.
    pub fn f64s<const N: usize>(&mut self, what: &str) -> Result<[f64; N], WireError> {
        let mut v = [0.0; N];
        for x in &mut v {
            *x = self.f64(what)?;
        }
        Ok(v)
    }

    /// A `string`: CDR counts its terminating NUL in the length, ROS 1 has none. Bytes that are
    /// not UTF-8 are replaced (strings here are names and encodings, not data).
    pub fn string(&mut self, what: &str) -> Result<String, WireError> {
        let n = self.u32(what)? as usize;
        let mut s = self.take(n, what)?;
        if !self.ros1 {
            if let [head @ .., 0] = s {
                s = head;
            }
        }
        Ok(String::from_utf8_lossy(s).into_owned())
    }

    /// A `uint8[]` (a `sequence<uint8>` in CDR), borrowed from the message.
    pub fn bytes(&mut self, what: &str) -> Result<&'a [u8], WireError> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }
}

/// Writes the fields of one message in order (the inverse of [`Reader`]; little endian).
#[derive(Clone, Debug)]
pub struct Writer {
    buf: Vec<u8>,
    origin: usize,
    ros1: bool,
}

impl Writer {
    /// An empty message in `wire` format; CDR starts with the little-endian encapsulation
    /// header `00 01 00 00`.
    pub fn new(wire: Wire) -> Self {
        match wire {
            Wire::Ros1 => Writer {
                buf: Vec::new(),
                origin: 0,
                ros1: true,
            },
            Wire::Cdr => Writer {
                buf: vec![0, 1, 0, 0],
                origin: 4,
                ros1: false,
            },
        }
    }

    /// Whether this is the ROS 1 layout.
    pub fn is_ros1(&self) -> bool {
        self.ros1
    }

    fn align(&mut self, n: usize) {
        if !self.ros1 {
            while !(self.buf.len() - self.origin).is_multiple_of(n) {
                self.buf.push(0);
            }
        }
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Consecutive `float64`s.
    pub fn f64s(&mut self, v: &[f64]) {
        v.iter().for_each(|&x| self.f64(x));
    }

    /// A `string` (with its NUL in CDR).
    pub fn string(&mut self, s: &str) {
        if self.ros1 {
            self.u32(s.len() as u32);
            self.buf.extend_from_slice(s.as_bytes());
        } else {
            self.u32(s.len() as u32 + 1);
            self.buf.extend_from_slice(s.as_bytes());
            self.buf.push(0);
        }
    }

    /// A `uint8[]`.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }

    /// The message's bytes.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_from_after_the_header_in_both_byte_orders() {
        let mut w = Writer::new(Wire::Cdr);
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.u32(9);
        let le = w.finish();
        // header 4, u8 at 4, f64 aligned to 8 from the origin: at 4 + 8 = 12.
        assert_eq!(le.len(), 4 + 8 + 8 + 4 + 3 + 1 + 4);
        let mut r = Reader::new(&le, Wire::Cdr).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.f64("b").unwrap(), 1.5);
        assert_eq!(r.string("c").unwrap(), "ab");
        assert_eq!(r.u32("d").unwrap(), 9);

        let mut be = vec![0, 0, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0];
        be.extend_from_slice(&1.5f64.to_be_bytes());
        let mut r = Reader::new(&be, Wire::Cdr).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.f64("b").unwrap(), 1.5);
        assert!(r.u32("past the end").is_err());
    }

    #[test]
    fn ros1_is_packed_without_terminators() {
        let mut w = Writer::new(Wire::Ros1);
        w.u8(1);
        w.f64(2.0);
        w.string("xy");
        let b = w.finish();
        assert_eq!(b.len(), 1 + 8 + 4 + 2);
        let mut r = Reader::new(&b, Wire::Ros1).unwrap();
        assert_eq!(r.u8("").unwrap(), 1);
        assert_eq!(r.f64("").unwrap(), 2.0);
        assert_eq!(r.string("").unwrap(), "xy");
    }

    #[test]
    fn short_and_unknown_encapsulations_are_errors() {
        assert!(Reader::new(&[0, 1], Wire::Cdr).is_err());
        let e = Reader::new(&[0, 2, 0, 0], Wire::Cdr).unwrap_err();
        assert!(e.what.contains("0x0002"), "{e}");
        // A huge declared length is refused from what is there, not allocated.
        let mut r = Reader::new(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff], Wire::Cdr).unwrap();
        assert!(r.bytes("data").is_err());
    }
}
