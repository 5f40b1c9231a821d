//! ROS 2 bags in MCAP storage. The `mcap` crate's sans-io [`LinearReader`] frames the file's
//! records front to back (the magic, then `opcode: u8, length: u64, body`), fed from a
//! buffered file at most a megabyte at a time, with whole chunks handed over as records
//! (`emit_chunks`); this module parses the records it needs itself (schemas, channels,
//! messages, statistics, chunks) and uncompresses chunks itself (zstd with the `zstd` crate,
//! lz4 frames with `lz4_flex`, the CRC checked), every length checked against the bytes there
//! before anything is allocated for it. The crate's own record parsers reserve string lengths
//! as declared (4 GiB from a 20-byte record) and its in-chunk reader trusts record lengths
//! inside uncompressed chunks (an overflow a fuzzer found at once), hence this split.
//!
//! Memory holds one chunk (compressed and uncompressed, each bounded by
//! [`super::ReadOptions::max_record_bytes`]) and the read buffers, whatever the size of the
//! file. Topics come from the summary section at the file's end when there is one, else from
//! a scan of the whole file.
//!
//! Messages come in file order. rosbag2's writers (and `rosbags`, and `mcap` by default) write
//! them in log-time order within a file; MCAP lets chunks overlap in time, which this reader
//! does not re-sort beyond the stamp-order merge of [`super::Events`]. A file cut short is read
//! up to its last whole record, inside the chunk it was cut in too.

use super::error::{BagError, Truncation};
use super::wire::{Reader, Wire, WireError};
use super::{Input, RawMsg, RawStream, StreamTopic, TopicInfo};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use std::collections::HashMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// The bytes every MCAP file starts and ends with.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Bytes read from the file at a time.
const READ_BLOCK: usize = 1 << 20;

/// Record opcodes.
mod op {
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const STATISTICS: u8 = 0x0B;
}

fn wire_of(encoding: &str) -> Option<Wire> {
    match encoding {
        "cdr" => Some(Wire::Cdr),
        "ros1" => Some(Wire::Ros1),
        _ => None,
    }
}

fn mcap_error(path: &Path, offset: u64, e: McapError, limit: usize) -> BagError {
    match e {
        McapError::RecordTooLarge { opcode, len } => BagError::TooLarge {
            path: path.into(),
            offset,
            what: match opcode {
                op::MESSAGE => "message record",
                op::CHUNK => "chunk",
                _ => "record",
            },
            len,
            limit: limit as u64,
        },
        McapError::Io(e) => BagError::io(path, e),
        e => BagError::format(path, Some(offset), format!("MCAP: {e}")),
    }
}

fn reader_options(limit: usize) -> LinearReaderOptions {
    LinearReaderOptions::default()
        .with_emit_chunks(true)
        .with_record_length_limit(limit)
}

/// The little-endian, packed fields of an MCAP record (strings are `u32` length and bytes,
/// as in ROS 1).
fn fields(body: &[u8]) -> Reader<'_> {
    Reader::new(body, Wire::Ros1).expect("ROS 1 readers take any bytes")
}

fn record_error(path: &Path, offset: u64, what: &str, e: WireError) -> BagError {
    BagError::format(
        path,
        Some(offset),
        format!("MCAP {what} record: {}", e.what),
    )
}

/// A channel record: id, schema id, topic, message encoding (its metadata map is not read).
fn parse_channel(body: &[u8]) -> Result<(u16, u16, String, String), WireError> {
    let mut r = fields(body);
    Ok((
        r.u16("channel id")?,
        r.u16("schema id")?,
        r.string("topic")?,
        r.string("message encoding")?,
    ))
}

/// A schema record's id and name.
fn parse_schema(body: &[u8]) -> Result<(u16, String), WireError> {
    let mut r = fields(body);
    Ok((r.u16("schema id")?, r.string("schema name")?))
}

/// A statistics record's message counts per channel.
fn parse_statistics(body: &[u8]) -> Result<HashMap<u16, u64>, WireError> {
    let mut r = fields(body);
    r.u64("message count")?;
    r.u16("schema count")?;
    for what in [
        "channel count",
        "attachment count",
        "metadata count",
        "chunk count",
    ] {
        r.u32(what)?;
    }
    r.u64("message start time")?;
    r.u64("message end time")?;
    let map = r.bytes("channel message counts")?;
    if map.len() % 10 != 0 {
        return Err(WireError {
            offset: r.position(),
            what: format!(
                "channel message counts of {} bytes, not 10 an entry",
                map.len()
            ),
        });
    }
    Ok(map
        .chunks_exact(10)
        .map(|e| {
            (
                u16::from_le_bytes([e[0], e[1]]),
                u64::from_le_bytes(e[2..].try_into().unwrap()),
            )
        })
        .collect())
}

/// Uncompresses a chunk record's body into `out` (cleared first). `partial`: the body is
/// what a file cut short holds of the chunk, and whatever uncompresses of it is kept
/// (unchecked: its records are parsed as far as they are whole).
fn load_chunk(
    path: &Path,
    offset: u64,
    body: &[u8],
    limit: usize,
    out: &mut Vec<u8>,
    partial: bool,
) -> Result<(), BagError> {
    let bad = |e: WireError| record_error(path, offset, "chunk", e);
    let mut r = fields(body);
    r.u64("message start time").map_err(bad)?;
    r.u64("message end time").map_err(bad)?;
    let size = r.u64("uncompressed size").map_err(bad)?;
    let crc = r.u32("uncompressed CRC").map_err(bad)?;
    let compression = r.string("compression").map_err(bad)?;
    let csize = r.u64("compressed size").map_err(bad)?;
    let mut data = r.rest();
    if partial {
        data = &data[..data.len().min(csize as usize)];
    } else if csize > data.len() as u64 {
        return Err(BagError::format(
            path,
            Some(offset),
            format!(
                "MCAP chunk of {csize} compressed bytes in a record with {} left",
                data.len()
            ),
        ));
    }
    let data = &data[..data.len().min(csize as usize)];
    if size > limit as u64 {
        return Err(BagError::TooLarge {
            path: path.into(),
            offset,
            what: "chunk (uncompressed)",
            len: size,
            limit: limit as u64,
        });
    }
    out.clear();
    // The buffer grows with what the data really uncompress to (at most `size + 1` bytes
    // read): a small chunk claiming a large size allocates nothing for the claim.
    let res = match compression.as_str() {
        "" => {
            out.extend_from_slice(data);
            Ok(0)
        }
        "zstd" => zstd::stream::read::Decoder::with_buffer(data)
            .and_then(|d| d.take(size + 1).read_to_end(out)),
        "lz4" => lz4_flex::frame::FrameDecoder::new(data)
            .take(size + 1)
            .read_to_end(out),
        _ => {
            return Err(BagError::Compression {
                path: path.into(),
                offset,
                compression,
            })
        }
    };
    if partial {
        out.truncate(size as usize);
        return Ok(());
    }
    if let Err(e) = res {
        return Err(BagError::format(
            path,
            Some(offset),
            format!("MCAP {compression} chunk does not uncompress: {e}"),
        ));
    }
    if out.len() as u64 != size {
        return Err(BagError::format(
            path,
            Some(offset),
            format!(
                "MCAP chunk uncompresses to {}{} bytes, its header says {size}",
                out.len().min(size as usize),
                if out.len() as u64 > size { "+" } else { "" }
            ),
        ));
    }
    if crc != 0 && crc32fast::hash(out) != crc {
        return Err(BagError::format(
            path,
            Some(offset),
            "MCAP chunk CRC does not match its records",
        ));
    }
    Ok(())
}

/// The topics a stream reads, as its channels declare them.
struct Table {
    topics: Vec<StreamTopic>,
    by_name: HashMap<String, usize>,
    want: Option<Vec<String>>,
}

/// One MCAP file being read.
struct Part {
    path: PathBuf,
    file: std::io::BufReader<Box<dyn super::ReadSeek>>,
    reader: LinearReader,
    /// Bytes handed to the reader so far.
    read: u64,
    /// Schema id -> name.
    schemas: HashMap<u16, String>,
    /// Channel id -> index in the stream's table, `None` for channels not read.
    channels: HashMap<u16, Option<usize>>,
    /// The current chunk's records, uncompressed, and the offset of the next one.
    chunk: Vec<u8>,
    chunk_at: usize,
    /// File offset of the current chunk, for errors.
    chunk_offset: u64,
    /// Offset of the next top-level record.
    next_record: u64,
    /// The file's length.
    len: u64,
    /// Whether the file ended early: what is left is the salvaged part of a cut chunk.
    ended: bool,
}

impl Part {
    fn open(input: &Input, i: usize, limit: usize) -> Result<Part, BagError> {
        let (r, path, len) = input.open(i)?;
        Ok(Part {
            path,
            len,
            next_record: MAGIC.len() as u64,
            ended: false,
            file: std::io::BufReader::with_capacity(READ_BLOCK, r),
            reader: LinearReader::new_with_options(reader_options(limit)),
            read: 0,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            chunk: Vec::new(),
            chunk_at: 0,
            chunk_offset: 0,
        })
    }
}

impl Part {
    /// Where the file ends inside a chunk record: loads the part of the chunk that is there.
    fn salvage(&mut self, limit: usize) -> Result<(), BagError> {
        let at = self.next_record;
        if self.len < at + 9 {
            return Ok(());
        }
        let io = |e| BagError::io(&self.path, e);
        let mut head = [0u8; 9];
        self.file.seek(SeekFrom::Start(at)).map_err(io)?;
        self.file.read_exact(&mut head).map_err(io)?;
        if head[0] != op::CHUNK {
            return Ok(());
        }
        let declared = u64::from_le_bytes(head[1..].try_into().unwrap());
        let n = declared.min(self.len - at - 9).min(limit as u64) as usize;
        let mut body = Vec::new();
        body.try_reserve_exact(n).map_err(|_| BagError::TooLarge {
            path: self.path.clone(),
            offset: at,
            what: "chunk (allocation failed)",
            len: n as u64,
            limit: limit as u64,
        })?;
        (&mut self.file)
            .take(n as u64)
            .read_to_end(&mut body)
            .map_err(io)?;
        load_chunk(&self.path, at, &body, limit, &mut self.chunk, true)?;
        self.chunk_at = 0;
        self.chunk_offset = at;
        Ok(())
    }
}

/// Feeds up to `want` more bytes (at most a block) from `file` to `reader`.
fn feed(
    reader: &mut LinearReader,
    file: &mut impl Read,
    path: &Path,
    want: usize,
) -> Result<usize, BagError> {
    let buf = reader.insert(want.clamp(1, READ_BLOCK));
    let got = loop {
        match file.read(buf) {
            Ok(n) => break n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(BagError::io(path, e)),
        }
    };
    reader.notify_read(got);
    Ok(got)
}

/// Handles a schema, channel or message record; gives a read topic's message as (table
/// index, log time).
fn handle(
    path: &Path,
    offset: u64,
    opcode: u8,
    body: &[u8],
    schemas: &mut HashMap<u16, String>,
    channels: &mut HashMap<u16, Option<usize>>,
    table: &mut Table,
) -> Result<Option<(usize, u64)>, BagError> {
    match opcode {
        op::SCHEMA => {
            let (id, name) =
                parse_schema(body).map_err(|e| record_error(path, offset, "schema", e))?;
            schemas.insert(id, name);
        }
        op::CHANNEL => {
            let (id, schema, topic, encoding) =
                parse_channel(body).map_err(|e| record_error(path, offset, "channel", e))?;
            let wanted = table.want.as_ref().is_none_or(|w| w.contains(&topic));
            let idx = wanted.then(|| {
                let msg_type = schemas.get(&schema).cloned().unwrap_or_default();
                *table.by_name.entry(topic.clone()).or_insert_with(|| {
                    table.topics.push(StreamTopic {
                        topic,
                        msg_type,
                        wire: wire_of(&encoding),
                        encoding,
                    });
                    table.topics.len() - 1
                })
            });
            channels.insert(id, idx);
        }
        op::MESSAGE => {
            if body.len() < 22 {
                return Err(BagError::format(
                    path,
                    Some(offset),
                    format!("MCAP message record of {} bytes", body.len()),
                ));
            }
            let channel = u16::from_le_bytes([body[0], body[1]]);
            let log_time = u64::from_le_bytes(body[6..14].try_into().unwrap());
            match channels.get(&channel) {
                Some(Some(idx)) => return Ok(Some((*idx, log_time))),
                Some(None) => {}
                None => {
                    return Err(BagError::format(
                        path,
                        Some(offset),
                        format!("MCAP message on channel {channel}, never declared"),
                    ))
                }
            }
        }
        _ => {}
    }
    Ok(None)
}

/// The messages of one or more MCAP files (the parts of a rosbag2 directory, in order).
pub(crate) struct McapStream {
    input: Input,
    next_part: usize,
    part: Option<Part>,
    /// Bytes of the parts finished.
    done: u64,
    table: Table,
    /// A message read outside a chunk.
    msg: Vec<u8>,
    limit: usize,
    truncation: Option<Truncation>,
}

impl McapStream {
    /// Reads the topics named in `want` (all, for `None`) from every part of `input`.
    pub(crate) fn new(input: Input, want: Option<Vec<String>>, limit: usize) -> Self {
        McapStream {
            input,
            next_part: 0,
            part: None,
            done: 0,
            table: Table {
                topics: Vec::new(),
                by_name: HashMap::new(),
                want,
            },
            msg: Vec::new(),
            limit,
            truncation: None,
        }
    }
}

/// Where a message found lies.
enum Found {
    /// In the current chunk, at this range of it.
    Chunk(usize, u64, std::ops::Range<usize>),
    /// In `msg`.
    Top(usize, u64),
}

impl RawStream for McapStream {
    fn next_msg(&mut self) -> Result<Option<RawMsg<'_>>, BagError> {
        let found = loop {
            let Some(part) = self.part.as_mut() else {
                if self.next_part >= self.input.len() {
                    return Ok(None);
                }
                self.part = Some(Part::open(&self.input, self.next_part, self.limit)?);
                self.next_part += 1;
                continue;
            };
            // The records of the current chunk first.
            if part.chunk_at < part.chunk.len() {
                let at = part.chunk_at;
                let rest = &part.chunk[at..];
                let len = rest
                    .get(1..9)
                    .map(|l| u64::from_le_bytes(l.try_into().unwrap()))
                    .filter(|&l| l <= (rest.len() - 9) as u64);
                let Some(len) = len else {
                    if part.ended {
                        // The salvaged chunk ends in a record cut short.
                        part.chunk.clear();
                        part.chunk_at = 0;
                        continue;
                    }
                    return Err(BagError::format(
                        &part.path,
                        Some(part.chunk_offset),
                        format!(
                            "a record at byte {at} of an MCAP chunk runs past its {} bytes",
                            part.chunk.len()
                        ),
                    ));
                };
                let body = at + 9..at + 9 + len as usize;
                part.chunk_at = body.end;
                let opcode = rest[0];
                if let Some((idx, t)) = handle(
                    &part.path,
                    part.chunk_offset,
                    opcode,
                    &part.chunk[body.clone()],
                    &mut part.schemas,
                    &mut part.channels,
                    &mut self.table,
                )? {
                    break Found::Chunk(idx, t, body.start + 22..body.end);
                }
                continue;
            }
            if part.ended {
                self.done += part.len;
                self.part = None;
                continue;
            }
            let offset = part.next_record;
            match part.reader.next_event() {
                None => {
                    self.done += part.read;
                    self.part = None;
                }
                Some(Err(McapError::UnexpectedEof)) => {
                    if self.truncation.is_none() {
                        self.truncation = Some(Truncation {
                            file: part.path.clone(),
                            offset: part.next_record,
                            reason: "no summary or footer: the file ends before its end magic"
                                .into(),
                        });
                    }
                    part.ended = true;
                    part.salvage(self.limit)?;
                }
                Some(Err(e)) => return Err(mcap_error(&part.path, offset, e, self.limit)),
                Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                    part.read += feed(&mut part.reader, &mut part.file, &part.path, n)? as u64;
                }
                Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                    part.next_record += 9 + data.len() as u64;
                    if opcode == op::CHUNK {
                        load_chunk(&part.path, offset, data, self.limit, &mut part.chunk, false)?;
                        part.chunk_at = 0;
                        part.chunk_offset = offset;
                        continue;
                    }
                    if let Some((idx, t)) = handle(
                        &part.path,
                        offset,
                        opcode,
                        data,
                        &mut part.schemas,
                        &mut part.channels,
                        &mut self.table,
                    )? {
                        self.msg.clear();
                        self.msg.extend_from_slice(&data[22..]);
                        break Found::Top(idx, t);
                    }
                }
            }
        };
        let (idx, log_time, data) = match found {
            Found::Chunk(i, t, range) => {
                let part = self.part.as_ref().expect("a part is open");
                (i, t, &part.chunk[range])
            }
            Found::Top(i, t) => (i, t, &self.msg[..]),
        };
        let t = &self.table.topics[idx];
        Ok(Some(RawMsg {
            topic: idx,
            name: &t.topic,
            wire: t.wire,
            log_time,
            data,
        }))
    }

    fn topics(&self) -> &[StreamTopic] {
        &self.table.topics
    }

    fn bytes_read(&self) -> u64 {
        self.done + self.part.as_ref().map_or(0, |p| p.read)
    }

    fn truncation(&self) -> Option<&Truncation> {
        self.truncation.as_ref()
    }
}

/// The topics of one MCAP file from its summary section (schemas, channels, statistics),
/// `Ok(None)` when it has no footer or no summary (a file cut short, or written without one).
pub(crate) fn summary_topics(
    input: &Input,
    i: usize,
    limit: usize,
) -> Result<Option<Vec<TopicInfo>>, BagError> {
    let (mut r, path, len) = input.open(i)?;
    let io = |e| BagError::io(&path, e);
    // Footer record: opcode, length 20, summary start, summary offset start, CRC; then magic.
    const TAIL: u64 = 1 + 8 + 20 + 8;
    if len < 8 + TAIL {
        return Ok(None);
    }
    let mut tail = [0u8; TAIL as usize];
    r.seek(SeekFrom::Start(len - TAIL)).map_err(io)?;
    r.read_exact(&mut tail).map_err(io)?;
    if &tail[29..] != MAGIC
        || tail[0] != op::FOOTER
        || u64::from_le_bytes(tail[1..9].try_into().unwrap()) != 20
    {
        return Ok(None);
    }
    let start = u64::from_le_bytes(tail[9..17].try_into().unwrap());
    if start == 0 {
        return Ok(None);
    }
    if start < 8 || start > len - TAIL {
        return Err(BagError::format(
            &path,
            Some(len - TAIL),
            format!("MCAP footer puts the summary at byte {start}, outside the file"),
        ));
    }
    r.seek(SeekFrom::Start(start)).map_err(io)?;
    let mut file = std::io::BufReader::with_capacity(READ_BLOCK, r.take(len - start));
    let mut reader =
        LinearReader::new_with_options(reader_options(limit).with_skip_start_magic(true));
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: Vec<(u16, u16, String, String)> = Vec::new();
    let mut counts: Option<HashMap<u16, u64>> = None;
    let mut read = start;
    while let Some(ev) = reader.next_event() {
        match ev.map_err(|e| mcap_error(&path, read, e, limit))? {
            LinearReadEvent::ReadRequest(n) => {
                read += feed(&mut reader, &mut file, &path, n)? as u64;
            }
            LinearReadEvent::Record { opcode, data } => match opcode {
                op::SCHEMA => {
                    let (id, name) =
                        parse_schema(data).map_err(|e| record_error(&path, read, "schema", e))?;
                    schemas.insert(id, name);
                }
                op::CHANNEL => channels.push(
                    parse_channel(data).map_err(|e| record_error(&path, read, "channel", e))?,
                ),
                op::STATISTICS => {
                    counts = Some(
                        parse_statistics(data)
                            .map_err(|e| record_error(&path, read, "statistics", e))?,
                    )
                }
                op::FOOTER => break,
                _ => {}
            },
        }
    }
    let mut topics: Vec<TopicInfo> = Vec::new();
    for (id, schema, topic, encoding) in channels {
        let count = counts.as_ref().map(|m| m.get(&id).copied().unwrap_or(0));
        if let Some(t) = topics.iter_mut().find(|t| t.topic == topic) {
            t.count = t.count.zip(count).map(|(a, b)| a + b);
            continue;
        }
        let msg_type = schemas.get(&schema).cloned().unwrap_or_default();
        topics.push(TopicInfo::new(topic, msg_type, encoding, count));
    }
    Ok(Some(topics))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![opcode];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    fn string(s: &str) -> Vec<u8> {
        let mut b = (s.len() as u32).to_le_bytes().to_vec();
        b.extend_from_slice(s.as_bytes());
        b
    }

    #[test]
    fn record_lengths_inside_chunks_and_strings_are_bounded() {
        // A channel record whose topic claims 4 GiB: an error, not an allocation.
        let mut ch = vec![1, 0, 1, 0];
        ch.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse_channel(&ch).is_err());
        // An uncompressed chunk holding a record whose length runs past the chunk.
        let mut inner = record(op::SCHEMA, &[1, 0]);
        inner[1..9].copy_from_slice(&1000u64.to_le_bytes());
        let mut chunk = Vec::new();
        for v in [0u64, 0, inner.len() as u64] {
            chunk.extend_from_slice(&v.to_le_bytes());
        }
        chunk.extend_from_slice(&0u32.to_le_bytes());
        chunk.extend_from_slice(&string(""));
        chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
        chunk.extend_from_slice(&inner);
        let mut file = MAGIC.to_vec();
        file.extend_from_slice(&record(0x01, &[string("ros2"), string("x")].concat()));
        file.extend_from_slice(&record(op::CHUNK, &chunk));
        let input = Input::Bytes {
            name: "c.mcap".into(),
            data: file.into(),
        };
        let mut s = McapStream::new(input, None, 1 << 20);
        let e = s.next_msg().err().expect("an error").to_string();
        assert!(e.contains("runs past"), "{e}");
        // A chunk whose uncompressed size is over the limit.
        let mut out = Vec::new();
        chunk[16..24].copy_from_slice(&(1u64 << 40).to_le_bytes());
        let e = load_chunk(Path::new("c"), 0, &chunk, 1 << 20, &mut out, false).unwrap_err();
        assert!(matches!(e, BagError::TooLarge { .. }), "{e}");
    }
}
