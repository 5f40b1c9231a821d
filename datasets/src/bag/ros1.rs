//! ROS 1 bags, format 2.0, read with a reader of this crate's own: the records front to back,
//! one chunk in memory at a time (uncompressed, `bz2` through the pure-Rust `bzip2` backend,
//! `lz4` frames through `lz4_flex`), every length checked against what the file holds and
//! against [`super::ReadOptions::max_record_bytes`] before anything is allocated for it.
//!
//! The format: `#ROSBAG V2.0\n`, then records of `header_len: u32`, a header of
//! `len: u32, name=value` fields (`op` says which record), `data_len: u32` and the data. A
//! bag header (op 3) says where the index starts (`index_pos`, 0 while the bag is being
//! written); chunks (op 5) hold connection (op 7) and message (op 2) records, each followed by
//! index data (op 4); after `index_pos` come the connections again and one chunk info (op 6)
//! a chunk, with message counts. A bag without a valid index (cut short: power loss, a partial
//! copy) is read record by record up to where the records stop; `rosbag`'s open chunk, whose
//! header still says zero bytes, is read through its records as they lie in the file.

use super::error::{BagError, Truncation};
use super::wire::Wire;
use super::{Input, RawMsg, RawStream, ReadSeek, StreamTopic, TopicInfo};
use std::collections::HashMap;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::PathBuf;

/// The line every ROS 1 bag of format 2.0 starts with.
pub const MAGIC: &[u8; 13] = b"#ROSBAG V2.0\n";
/// The largest record header read (headers are a few fields; connection definitions are in
/// the data, not the header).
const MAX_HEADER: u64 = 1 << 20;

/// Record opcodes.
mod op {
    pub const MSG_DATA: u8 = 0x02;
    pub const BAG_HEADER: u8 = 0x03;
    pub const INDEX_DATA: u8 = 0x04;
    pub const CHUNK: u8 = 0x05;
    pub const CHUNK_INFO: u8 = 0x06;
    pub const CONNECTION: u8 = 0x07;
}

/// The fields of a record header this reader uses.
#[derive(Default, Debug)]
struct Fields {
    op: Option<u8>,
    conn: Option<u32>,
    topic: Option<String>,
    time: Option<u64>,
    compression: Option<String>,
    size: Option<u32>,
    index_pos: Option<u64>,
    count: Option<u32>,
    /// From a connection record's data: the message type.
    msg_type: Option<String>,
}

fn le_u32(v: &[u8]) -> Option<u32> {
    Some(u32::from_le_bytes(v.try_into().ok()?))
}

fn le_u64(v: &[u8]) -> Option<u64> {
    Some(u64::from_le_bytes(v.try_into().ok()?))
}

/// Parses `len: u32, name=value` fields (a record header, or a connection record's data).
fn parse_fields(mut b: &[u8]) -> Result<Fields, String> {
    let mut f = Fields::default();
    while !b.is_empty() {
        let Some(n) = b.get(..4).and_then(le_u32) else {
            return Err(format!("{} stray bytes after the header fields", b.len()));
        };
        let n = n as usize;
        let Some(field) = b.get(4..4 + n.min(b.len())).filter(|s| s.len() == n) else {
            return Err(format!(
                "a header field of {n} bytes, {} left in the header",
                b.len() - 4
            ));
        };
        b = &b[4 + n..];
        let Some(eq) = field.iter().position(|&c| c == b'=') else {
            return Err("a header field without '='".into());
        };
        let (name, value) = (&field[..eq], &field[eq + 1..]);
        let text = || String::from_utf8_lossy(value).into_owned();
        match name {
            b"op" => f.op = value.first().copied().filter(|_| value.len() == 1),
            b"conn" => f.conn = le_u32(value),
            b"topic" => f.topic = Some(text()),
            b"time" => f.time = le_u64(value),
            b"compression" => f.compression = Some(text()),
            b"size" => f.size = le_u32(value),
            b"index_pos" => f.index_pos = le_u64(value),
            b"count" => f.count = le_u32(value),
            b"type" => f.msg_type = Some(text()),
            _ => {}
        }
    }
    Ok(f)
}

/// A ROS 1 time field (`sec: u32, nsec: u32`) as nanoseconds.
fn time_nanos(t: u64) -> u64 {
    let (sec, nsec) = (t & 0xffff_ffff, t >> 32);
    sec * 1_000_000_000 + nsec
}

/// A record's place in the file.
struct Record {
    fields: Fields,
    /// Offset of the record.
    pos: u64,
    /// Offset of its data.
    data_pos: u64,
    data_len: u64,
}

/// Where a record ends relative to the file.
enum Next {
    Record(Record),
    /// No more records: the end of the data (the index, or the end of the file).
    End,
    /// A record that runs past the end of the file, at this offset.
    Cut(u64, String),
}

/// The messages of a ROS 1 bag.
pub(crate) struct Ros1Stream {
    path: PathBuf,
    file: BufReader<Box<dyn ReadSeek>>,
    len: u64,
    /// Offset of the next top-level record.
    pos: u64,
    /// Where the messages end: the index's offset, or the file's length.
    end: u64,
    indexed: bool,
    conns: HashMap<u32, Option<usize>>,
    table: Vec<StreamTopic>,
    by_name: HashMap<String, usize>,
    want: Option<Vec<String>>,
    /// The current chunk, uncompressed, and the offset of its next record.
    chunk: Vec<u8>,
    chunk_at: usize,
    /// File offset of the current chunk's record, for errors.
    chunk_pos: u64,
    /// Whether the chunk ran past the end of the file (its records are read up to the cut).
    chunk_cut: bool,
    limit: usize,
    truncation: Option<Truncation>,
    done: bool,
}

impl Ros1Stream {
    /// Opens a bag, reads its header and, when it has a valid index, its connections.
    pub(crate) fn open(
        input: &Input,
        want: Option<Vec<String>>,
        limit: usize,
    ) -> Result<Ros1Stream, BagError> {
        let (r, path, len) = input.open(0)?;
        let mut s = Ros1Stream {
            path,
            file: BufReader::with_capacity(1 << 20, r),
            len,
            pos: 0,
            end: len,
            indexed: false,
            conns: HashMap::new(),
            table: Vec::new(),
            by_name: HashMap::new(),
            want,
            chunk: Vec::new(),
            chunk_at: 0,
            chunk_pos: 0,
            chunk_cut: false,
            limit,
            truncation: None,
            done: false,
        };
        let mut magic = [0u8; 13];
        s.read_exact_at(0, &mut magic)
            .map_err(|_| BagError::format(&s.path, Some(0), "shorter than a ROS 1 bag's magic"))?;
        if &magic != MAGIC {
            return Err(BagError::format(
                &s.path,
                Some(0),
                "not a ROS 1 bag of format 2.0",
            ));
        }
        s.pos = 13;
        let header = match s.next_record()? {
            Next::Record(r) if r.fields.op == Some(op::BAG_HEADER) => r,
            Next::Record(r) => {
                return Err(BagError::format(
                    &s.path,
                    Some(r.pos),
                    format!("the first record is op {:?}, not a bag header", r.fields.op),
                ))
            }
            Next::End | Next::Cut(..) => {
                s.truncation = Some(Truncation {
                    file: s.path.clone(),
                    offset: 13,
                    reason: "the file ends inside the bag header".into(),
                });
                s.done = true;
                return Ok(s);
            }
        };
        s.pos = header.data_pos + header.data_len;
        let index_pos = header.fields.index_pos.unwrap_or(0);
        if index_pos >= s.pos && index_pos < len {
            s.indexed = true;
            s.end = index_pos;
            // The connections are all in the index: read them now, so that every chunk's
            // messages are known whatever order the connection records inside chunks come in.
            let mut at = index_pos;
            while at < len {
                let rec = match s.record_at(at)? {
                    Next::Record(r) if r.data_pos + r.data_len <= len => r,
                    Next::End => break,
                    // An index cut short (a partial copy): read the bag as one without.
                    Next::Record(_) | Next::Cut(..) => {
                        s.indexed = false;
                        s.end = len;
                        s.conns.clear();
                        s.table.clear();
                        s.by_name.clear();
                        break;
                    }
                };
                at = rec.data_pos + rec.data_len;
                if rec.fields.op == Some(op::CONNECTION) {
                    let data = s.read_data(&rec)?;
                    s.connection(&rec.fields, &data)?;
                }
            }
        }
        Ok(s)
    }

    fn read_exact_at(&mut self, pos: u64, buf: &mut [u8]) -> std::io::Result<()> {
        self.file.seek(SeekFrom::Start(pos))?;
        self.file.read_exact(buf)
    }

    fn io(&self, e: std::io::Error) -> BagError {
        BagError::io(&self.path, e)
    }

    /// The record at `pos` (its header read, its data not).
    fn record_at(&mut self, pos: u64) -> Result<Next, BagError> {
        if pos >= self.len {
            return Ok(Next::End);
        }
        let past = |what: &str, need: u64, s: &Self| {
            Next::Cut(
                pos,
                format!(
                    "a record at byte {pos} whose {what} runs past the end of the file ({need} \
                     bytes wanted, {} left)",
                    s.len - pos
                ),
            )
        };
        if self.len - pos < 4 {
            return Ok(past("header length", 4, self));
        }
        let mut b4 = [0u8; 4];
        self.read_exact_at(pos, &mut b4).map_err(|e| self.io(e))?;
        let hl = u32::from_le_bytes(b4) as u64;
        if self.len - pos - 4 < hl + 4 {
            return Ok(past("header", hl + 8, self));
        }
        if hl > MAX_HEADER {
            return Err(BagError::TooLarge {
                path: self.path.clone(),
                offset: pos,
                what: "record header",
                len: hl,
                limit: MAX_HEADER,
            });
        }
        let mut h = vec![0u8; hl as usize + 4];
        self.file.read_exact(&mut h).map_err(|e| self.io(e))?;
        let dl = u32::from_le_bytes(h[hl as usize..].try_into().unwrap()) as u64;
        let data_pos = pos + 8 + hl;
        let fields = parse_fields(&h[..hl as usize])
            .map_err(|m| BagError::format(&self.path, Some(pos), m))?;
        if self.len - data_pos < dl {
            return Ok(if fields.op == Some(op::CHUNK) {
                // A chunk cut short: its records up to the cut are still read.
                Next::Record(Record {
                    fields,
                    pos,
                    data_pos,
                    data_len: dl,
                })
            } else {
                past("data", 8 + hl + dl, self)
            });
        }
        Ok(Next::Record(Record {
            fields,
            pos,
            data_pos,
            data_len: dl,
        }))
    }

    fn next_record(&mut self) -> Result<Next, BagError> {
        if self.pos >= self.end {
            return Ok(Next::End);
        }
        self.record_at(self.pos)
    }

    /// Reads a record's data (bounded by the limit and by what the file holds).
    fn read_data(&mut self, rec: &Record) -> Result<Vec<u8>, BagError> {
        let n = rec.data_len.min(self.len - rec.data_pos);
        self.check_len(rec.pos, "record", rec.data_len)?;
        let mut v = Vec::new();
        v.try_reserve_exact(n as usize)
            .map_err(|_| BagError::TooLarge {
                path: self.path.clone(),
                offset: rec.pos,
                what: "record (allocation failed)",
                len: n,
                limit: self.limit as u64,
            })?;
        self.file
            .seek(SeekFrom::Start(rec.data_pos))
            .map_err(|e| self.io(e))?;
        (&mut self.file)
            .take(n)
            .read_to_end(&mut v)
            .map_err(|e| self.io(e))?;
        if (v.len() as u64) < n {
            return Err(BagError::format(
                &self.path,
                Some(rec.pos),
                "the file ended while reading a record",
            ));
        }
        Ok(v)
    }

    fn check_len(&self, pos: u64, what: &'static str, len: u64) -> Result<(), BagError> {
        if len > self.limit as u64 {
            return Err(BagError::TooLarge {
                path: self.path.clone(),
                offset: pos,
                what,
                len,
                limit: self.limit as u64,
            });
        }
        Ok(())
    }

    /// Registers a connection record (`data` is its connection header).
    fn connection(&mut self, rec: &Fields, data: &[u8]) -> Result<(), BagError> {
        let conn = rec.conn.ok_or_else(|| {
            BagError::format(&self.path, Some(self.pos), "connection record without conn")
        })?;
        if self.conns.contains_key(&conn) {
            return Ok(());
        }
        let inner = parse_fields(data).map_err(|m| {
            BagError::format(
                &self.path,
                Some(self.pos),
                format!("connection {conn}: {m}"),
            )
        })?;
        let topic = rec.topic.clone().or(inner.topic).unwrap_or_default();
        let msg_type = inner.msg_type.unwrap_or_default();
        let wanted = self.want.as_ref().is_none_or(|w| w.contains(&topic));
        let idx = wanted.then(|| {
            *self.by_name.entry(topic.clone()).or_insert_with(|| {
                self.table.push(StreamTopic {
                    topic,
                    msg_type,
                    encoding: "ros1".into(),
                    wire: Some(Wire::Ros1),
                });
                self.table.len() - 1
            })
        });
        self.conns.insert(conn, idx);
        Ok(())
    }

    /// Uncompresses a chunk's data into `self.chunk`.
    fn load_chunk(&mut self, rec: &Record) -> Result<(), BagError> {
        let compression = rec.fields.compression.clone().unwrap_or_default();
        let size = rec.fields.size.unwrap_or(0) as u64;
        self.check_len(rec.pos, "chunk", rec.data_len)?;
        self.check_len(rec.pos, "chunk (uncompressed)", size)?;
        let cut = rec.data_len > self.len - rec.data_pos;
        if cut && compression != "none" {
            self.chunk.clear();
            self.chunk_cut = true;
            return Ok(());
        }
        let data = self.read_data(rec)?;
        self.chunk_pos = rec.pos;
        self.chunk_at = 0;
        self.chunk_cut = cut;
        let bad = |s: &Self, m: String| BagError::format(&s.path, Some(rec.pos), m);
        match compression.as_str() {
            "none" => {
                self.chunk = data;
                return Ok(());
            }
            "bz2" | "lz4" => {}
            _ => {
                return Err(BagError::Compression {
                    path: self.path.clone(),
                    offset: rec.pos,
                    compression,
                })
            }
        }
        // The buffer grows with what the data really decompress to (read at most `size + 1`
        // bytes): a small chunk that claims a large size allocates nothing for the claim.
        self.chunk.clear();
        let res = if compression == "bz2" {
            bzip2::read::BzDecoder::new(&data[..])
                .take(size + 1)
                .read_to_end(&mut self.chunk)
        } else {
            lz4_flex::frame::FrameDecoder::new(&data[..])
                .take(size + 1)
                .read_to_end(&mut self.chunk)
        };
        if let Err(e) = res {
            return Err(bad(
                self,
                format!("{compression} chunk does not decompress: {e}"),
            ));
        }
        if self.chunk.len() as u64 != size {
            return Err(bad(
                self,
                format!(
                    "{compression} chunk decompresses to {}{} bytes, its header says {size}",
                    self.chunk.len().min(size as usize),
                    if self.chunk.len() as u64 > size {
                        "+"
                    } else {
                        ""
                    }
                ),
            ));
        }
        Ok(())
    }

    fn cut(&mut self, offset: u64, reason: String) {
        if self.truncation.is_none() {
            self.truncation = Some(Truncation {
                file: self.path.clone(),
                offset,
                reason,
            });
        }
        self.done = true;
    }
}

impl RawStream for Ros1Stream {
    fn next_msg(&mut self) -> Result<Option<RawMsg<'_>>, BagError> {
        loop {
            if self.done {
                return Ok(None);
            }
            // The records of the current chunk first.
            if self.chunk_at < self.chunk.len() {
                let at = self.chunk_at;
                let rest = &self.chunk[at..];
                let parsed = (|| {
                    let hl = rest.get(..4).and_then(le_u32)? as usize;
                    let h = rest.get(4..4usize.checked_add(hl)?)?;
                    let dl_at = 4 + hl;
                    let dl = rest.get(dl_at..dl_at + 4).and_then(le_u32)? as usize;
                    let d0 = dl_at + 4;
                    rest.get(d0..d0.checked_add(dl)?)?;
                    Some((h, d0, dl))
                })();
                let Some((h, d0, dl)) = parsed else {
                    if self.chunk_cut {
                        let off = self.chunk_pos + at as u64;
                        self.cut(off, "the file ends inside a chunk".into());
                        continue;
                    }
                    return Err(BagError::format(
                        &self.path,
                        Some(self.chunk_pos),
                        format!(
                            "a record at byte {at} of the chunk runs past the chunk's {} bytes",
                            self.chunk.len()
                        ),
                    ));
                };
                let fields = parse_fields(h).map_err(|m| {
                    BagError::format(&self.path, Some(self.chunk_pos), format!("in a chunk: {m}"))
                })?;
                self.chunk_at = at + d0 + dl;
                let (s, e) = (at + d0, at + d0 + dl);
                match fields.op {
                    Some(op::CONNECTION) => {
                        let data = self.chunk[s..e].to_vec();
                        self.connection(&fields, &data)?;
                    }
                    Some(op::MSG_DATA) => {
                        let conn = fields.conn.unwrap_or(u32::MAX);
                        match self.conns.get(&conn) {
                            Some(Some(idx)) => {
                                let t = &self.table[*idx];
                                return Ok(Some(RawMsg {
                                    topic: *idx,
                                    name: &t.topic,
                                    wire: t.wire,
                                    log_time: time_nanos(fields.time.unwrap_or(0)),
                                    data: &self.chunk[s..e],
                                }));
                            }
                            Some(None) => {}
                            None => {
                                return Err(BagError::format(
                                    &self.path,
                                    Some(self.chunk_pos),
                                    format!("a message on connection {conn}, never declared"),
                                ))
                            }
                        }
                    }
                    _ => {}
                }
                continue;
            }
            if self.chunk_cut {
                let off = self.chunk_pos + self.chunk.len() as u64;
                self.cut(off, "the file ends inside a chunk".into());
                continue;
            }
            self.chunk.clear();
            self.chunk_at = 0;
            // The next record of the file.
            let rec = match self.next_record()? {
                Next::Record(r) => r,
                Next::End => {
                    if !self.indexed {
                        let pos = self.pos;
                        self.cut(pos, "no index: the bag was not closed".into());
                    }
                    self.done = true;
                    continue;
                }
                Next::Cut(off, msg) => {
                    if self.indexed {
                        return Err(BagError::format(&self.path, Some(off), msg));
                    }
                    self.cut(off, msg);
                    continue;
                }
            };
            self.pos = rec.data_pos.saturating_add(rec.data_len);
            match rec.fields.op {
                Some(op::CHUNK) => {
                    if rec.data_len > self.len - rec.data_pos && self.indexed {
                        return Err(BagError::format(
                            &self.path,
                            Some(rec.pos),
                            format!(
                                "a chunk of {} bytes at byte {} runs past the end of the file",
                                rec.data_len, rec.pos
                            ),
                        ));
                    }
                    self.load_chunk(&rec)?;
                }
                Some(op::CONNECTION) => {
                    let data = self.read_data(&rec)?;
                    self.connection(&rec.fields, &data)?;
                }
                // A message outside a chunk: what `rosbag` leaves of a chunk it was writing
                // when it stopped (the chunk's header still saying 0 bytes).
                Some(op::MSG_DATA) => {
                    let conn = rec.fields.conn.unwrap_or(u32::MAX);
                    if let Some(Some(_)) = self.conns.get(&conn) {
                        let data = self.read_data(&rec)?;
                        // Served from the chunk buffer as a one-record chunk.
                        let mut chunk = Vec::new();
                        let mut h = Vec::new();
                        put_field(&mut h, "op", &[op::MSG_DATA]);
                        put_field(&mut h, "conn", &conn.to_le_bytes());
                        put_field(&mut h, "time", &rec.fields.time.unwrap_or(0).to_le_bytes());
                        put_record(&mut chunk, &h, &data);
                        self.chunk = chunk;
                        self.chunk_pos = rec.pos;
                    } else if self.conns.get(&conn).is_none() {
                        return Err(BagError::format(
                            &self.path,
                            Some(rec.pos),
                            format!("a message on connection {conn}, never declared"),
                        ));
                    }
                }
                Some(op::BAG_HEADER) => {
                    return Err(BagError::format(
                        &self.path,
                        Some(rec.pos),
                        "a second bag header",
                    ))
                }
                // Index data, chunk infos, unknown records: skipped.
                Some(op::INDEX_DATA | op::CHUNK_INFO) | _ => {}
            }
        }
    }

    fn topics(&self) -> &[StreamTopic] {
        &self.table
    }

    fn bytes_read(&self) -> u64 {
        if self.done {
            self.len
        } else {
            self.pos.min(self.len)
        }
    }

    fn truncation(&self) -> Option<&Truncation> {
        self.truncation.as_ref()
    }
}

/// Appends a `len, name=value` field.
pub(crate) fn put_field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
    out.extend_from_slice(&((name.len() + 1 + value.len()) as u32).to_le_bytes());
    out.extend_from_slice(name.as_bytes());
    out.push(b'=');
    out.extend_from_slice(value);
}

/// Appends a record of `header` fields and `data`.
pub(crate) fn put_record(out: &mut Vec<u8>, header: &[u8], data: &[u8]) {
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

/// The topics of an indexed bag from its index (connections and chunk infos), `Ok(None)` for
/// a bag without a valid index.
pub(crate) fn index_topics(
    input: &Input,
    limit: usize,
) -> Result<Option<Vec<TopicInfo>>, BagError> {
    let mut s = Ros1Stream::open(input, None, limit)?;
    if !s.indexed {
        return Ok(None);
    }
    let mut counts: HashMap<u32, u64> = HashMap::new();
    let mut at = s.end;
    while at < s.len {
        let rec = match s.record_at(at)? {
            Next::Record(r) if r.data_pos + r.data_len <= s.len => r,
            Next::End => break,
            Next::Record(_) | Next::Cut(..) => return Ok(None),
        };
        at = rec.data_pos + rec.data_len;
        if rec.fields.op == Some(op::CHUNK_INFO) {
            let data = s.read_data(&rec)?;
            let n = rec.fields.count.unwrap_or(0) as usize;
            if data.len() < n.saturating_mul(8) {
                return Err(BagError::format(
                    &s.path,
                    Some(rec.pos),
                    format!("chunk info of {n} connections in {} bytes", data.len()),
                ));
            }
            for e in data.chunks_exact(8).take(n) {
                let conn = u32::from_le_bytes(e[..4].try_into().unwrap());
                let c = u32::from_le_bytes(e[4..].try_into().unwrap());
                *counts.entry(conn).or_default() += c as u64;
            }
        }
    }
    let mut per_topic = vec![0u64; s.table.len()];
    for (conn, idx) in &s.conns {
        if let Some(idx) = idx {
            per_topic[*idx] += counts.get(conn).copied().unwrap_or(0);
        }
    }
    Ok(Some(
        s.table
            .iter()
            .zip(per_topic)
            .map(|(t, c)| {
                TopicInfo::new(t.topic.clone(), t.msg_type.clone(), "ros1".into(), Some(c))
            })
            .collect(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::msg::{encode_imu, Header, Imu, Stamp};
    use crate::bag::{BagFormat, Event, ReadOptions, Recording, Selection};

    fn imu_msg(k: u32) -> Vec<u8> {
        encode_imu(
            &Imu {
                header: Header {
                    stamp: Stamp {
                        sec: 100,
                        nanosec: k * 1000,
                    },
                    frame_id: "imu".into(),
                },
                orientation: [0.0; 4],
                angular_velocity: [0.0; 3],
                linear_acceleration: [0.0, 0.0, 9.81],
            },
            Wire::Ros1,
        )
    }

    fn conn_record(out: &mut Vec<u8>) {
        let mut h = Vec::new();
        put_field(&mut h, "op", &[op::CONNECTION]);
        put_field(&mut h, "conn", &0u32.to_le_bytes());
        put_field(&mut h, "topic", b"/imu");
        let mut d = Vec::new();
        put_field(&mut d, "topic", b"/imu");
        put_field(&mut d, "type", b"sensor_msgs/Imu");
        put_record(out, &h, &d);
    }

    fn msg_record(out: &mut Vec<u8>, k: u32) {
        let mut h = Vec::new();
        put_field(&mut h, "op", &[op::MSG_DATA]);
        put_field(&mut h, "conn", &0u32.to_le_bytes());
        put_field(
            &mut h,
            "time",
            &(100u64 | ((k as u64 * 1000) << 32)).to_le_bytes(),
        );
        put_record(out, &h, &imu_msg(k));
    }

    /// A bag as `rosbag record` leaves it when the power goes: the header's `index_pos` still
    /// 0, the last chunk's header still saying 0 bytes, its records after it in the file.
    fn unclosed_bag(messages: u32) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        let mut h = Vec::new();
        put_field(&mut h, "op", &[op::BAG_HEADER]);
        put_field(&mut h, "index_pos", &0u64.to_le_bytes());
        put_field(&mut h, "conn_count", &0u32.to_le_bytes());
        put_field(&mut h, "chunk_count", &0u32.to_le_bytes());
        put_record(&mut b, &h, &vec![b' '; 4096 - 8 - h.len()]);
        let mut h = Vec::new();
        put_field(&mut h, "op", &[op::CHUNK]);
        put_field(&mut h, "compression", b"none");
        put_field(&mut h, "size", &0u32.to_le_bytes());
        put_record(&mut b, &h, &[]);
        conn_record(&mut b);
        for k in 0..messages {
            msg_record(&mut b, k);
        }
        b
    }

    fn read(b: Vec<u8>) -> (usize, Option<String>) {
        let rec =
            Recording::from_bytes(BagFormat::Ros1, "u.bag", b, ReadOptions::default()).unwrap();
        let sel = Selection {
            imu: Some("/imu".into()),
            ..Default::default()
        };
        let mut ev = rec.events(&sel).unwrap();
        let n = (&mut ev)
            .map(|e| match e.unwrap() {
                Event::Imu(s) => assert_eq!(s.values[2], 9.81),
                e => panic!("{e:?}"),
            })
            .count();
        (n, ev.summary().truncation.map(|t| t.reason))
    }

    #[test]
    fn an_unclosed_rosbag_is_read_through_its_open_chunk() {
        let b = unclosed_bag(5);
        let (n, cut) = read(b.clone());
        assert_eq!(n, 5);
        assert!(cut.unwrap().contains("no index"));
        // Cut in the middle of the last message too.
        let (n, cut) = read(b[..b.len() - 10].to_vec());
        assert_eq!(n, 4);
        assert!(cut.unwrap().contains("past the end"));
    }

    #[test]
    fn header_lengths_are_bounded_before_allocation() {
        let mut b = unclosed_bag(2);
        // The bag header claims a 3 GB header: past the end of the file, so a cut bag.
        b[13..17].copy_from_slice(&(3u32 << 30).to_le_bytes());
        let rec =
            Recording::from_bytes(BagFormat::Ros1, "u.bag", b.clone(), ReadOptions::default())
                .unwrap();
        assert!(rec.truncation().is_some() && rec.topics().is_empty());
        // Within the file but over the header limit: an error.
        let mut big = unclosed_bag(1);
        big[13..17].copy_from_slice(&((MAX_HEADER + 1) as u32).to_le_bytes());
        big.resize(big.len() + MAX_HEADER as usize + 16, 0);
        let e = Recording::from_bytes(BagFormat::Ros1, "u.bag", big, ReadOptions::default())
            .unwrap_err();
        assert!(matches!(e, BagError::TooLarge { .. }), "{e}");
        // Fields whose lengths run past the header.
        assert!(parse_fields(&[200, 0, 0, 0, b'o', b'p']).is_err());
        assert!(parse_fields(&[2, 0, 0, 0, b'o', b'p']).is_err());
        assert!(parse_fields(&[1, 0]).is_err());
    }
}
