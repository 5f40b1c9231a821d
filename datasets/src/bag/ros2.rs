//! ROS 2 bags in MCAP storage: the files' records read front to back with the `mcap` crate's
//! sans-io [`LinearReader`], fed from a buffered file a megabyte at a time. Chunks are
//! decompressed record by record (zstd and lz4 through the crate's codecs), so memory holds
//! one record (bounded by [`super::ReadOptions::max_record_bytes`]) and the read buffers,
//! whatever the size of the file. Topics come from the summary section at the file's end
//! when there is one, else from a scan of the whole file.
//!
//! Messages come in file order. rosbag2's writers (and `rosbags`, and `mcap` by default) write
//! them in log-time order within a file; MCAP lets chunks overlap in time, which this reader
//! does not re-sort beyond the stamp-order merge of [`super::Events`].

use super::error::{BagError, Truncation};
use super::wire::Wire;
use super::{Input, RawMsg, RawStream, StreamTopic, TopicInfo};
use mcap::records::op;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// The bytes every MCAP file starts and ends with.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Bytes read from the file at a time.
const READ_BLOCK: usize = 1 << 20;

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
            what: if opcode == op::MESSAGE {
                "message record"
            } else {
                "record"
            },
            len,
            limit: limit as u64,
        },
        McapError::ChunkTooLarge(len) => BagError::TooLarge {
            path: path.into(),
            offset,
            what: "chunk",
            len,
            limit: limit as u64,
        },
        McapError::UnsupportedCompression(c) => BagError::Compression {
            path: path.into(),
            offset,
            compression: c,
        },
        McapError::Io(e) => BagError::io(path, e),
        e => BagError::format(path, Some(offset), format!("MCAP: {e}")),
    }
}

/// One MCAP file being read.
struct Part {
    path: PathBuf,
    file: std::io::BufReader<Box<dyn super::ReadSeek>>,
    reader: LinearReader,
    /// Bytes handed to the reader so far.
    read: u64,
    /// Schema id -> (name, encoding).
    schemas: HashMap<u16, String>,
    /// Channel id -> index in the stream's table, `None` for channels not read.
    channels: HashMap<u16, Option<usize>>,
}

impl Part {
    fn open(input: &Input, i: usize, limit: usize) -> Result<Part, BagError> {
        let (r, path, _) = input.open(i)?;
        Ok(Part {
            path,
            file: std::io::BufReader::with_capacity(READ_BLOCK, r),
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_validate_chunk_crcs(true)
                    .with_record_length_limit(limit),
            ),
            read: 0,
            schemas: HashMap::new(),
            channels: HashMap::new(),
        })
    }

    /// Feeds up to `want` more bytes (at most a block) to the reader; 0 at the end of the file.
    fn feed(&mut self, want: usize) -> Result<usize, BagError> {
        let buf = self.reader.insert(want.clamp(1, READ_BLOCK));
        let got = loop {
            match self.file.read(buf) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(BagError::io(&self.path, e)),
            }
        };
        self.reader.notify_read(got);
        self.read += got as u64;
        Ok(got)
    }
}

/// The messages of one or more MCAP files (the parts of a rosbag2 directory, in order).
pub(crate) struct McapStream {
    input: Input,
    next_part: usize,
    part: Option<Part>,
    /// Bytes of the parts finished.
    done: u64,
    table: Vec<StreamTopic>,
    by_name: HashMap<String, usize>,
    want: Option<Vec<String>>,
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
            table: Vec::new(),
            by_name: HashMap::new(),
            want,
            msg: Vec::new(),
            limit,
            truncation: None,
        }
    }

    fn channel(&mut self, data: &[u8]) -> Result<(), BagError> {
        let part = self.part.as_mut().expect("a part is open");
        let ch = match mcap::parse_record(op::CHANNEL, data) {
            Ok(mcap::records::Record::Channel(c)) => c,
            Ok(_) => unreachable!("parse_record gives the record of its opcode"),
            Err(e) => return Err(mcap_error(&part.path, part.read, e, self.limit)),
        };
        let wanted = self
            .want
            .as_ref()
            .is_none_or(|w| w.iter().any(|t| *t == ch.topic));
        let idx = if wanted {
            let msg_type = part.schemas.get(&ch.schema_id).cloned().unwrap_or_default();
            Some(*self.by_name.entry(ch.topic.clone()).or_insert_with(|| {
                self.table.push(StreamTopic {
                    topic: ch.topic.clone(),
                    msg_type,
                    encoding: ch.message_encoding.clone(),
                    wire: wire_of(&ch.message_encoding),
                });
                self.table.len() - 1
            }))
        } else {
            None
        };
        part.channels.insert(ch.id, idx);
        Ok(())
    }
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
            let offset = part.read;
            match part.reader.next_event() {
                None => {
                    self.done += part.read;
                    self.part = None;
                }
                Some(Err(McapError::UnexpectedEof)) => {
                    if self.truncation.is_none() {
                        self.truncation = Some(Truncation {
                            file: part.path.clone(),
                            offset: part.read,
                            reason: "no summary or footer: the file ends inside the data section"
                                .into(),
                        });
                    }
                    self.done += part.read;
                    self.part = None;
                }
                Some(Err(e)) => return Err(mcap_error(&part.path, offset, e, self.limit)),
                Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                    part.feed(n)?;
                }
                Some(Ok(LinearReadEvent::Record { opcode, data })) => match opcode {
                    op::SCHEMA => match mcap::parse_record(op::SCHEMA, data) {
                        Ok(mcap::records::Record::Schema { header, .. }) => {
                            part.schemas.insert(header.id, header.name);
                        }
                        Ok(_) => unreachable!("parse_record gives the record of its opcode"),
                        Err(e) => return Err(mcap_error(&part.path, offset, e, self.limit)),
                    },
                    op::CHANNEL => {
                        let data = data.to_vec();
                        self.channel(&data)?;
                    }
                    op::MESSAGE => {
                        if data.len() < 22 {
                            return Err(BagError::format(
                                &part.path,
                                Some(offset),
                                format!("MCAP message record of {} bytes", data.len()),
                            ));
                        }
                        let channel = u16::from_le_bytes([data[0], data[1]]);
                        let log_time = u64::from_le_bytes(data[6..14].try_into().unwrap());
                        match part.channels.get(&channel) {
                            Some(Some(idx)) => {
                                let idx = *idx;
                                self.msg.clear();
                                self.msg.extend_from_slice(&data[22..]);
                                break (idx, log_time);
                            }
                            Some(None) => {}
                            None => {
                                return Err(BagError::format(
                                    &part.path,
                                    Some(offset),
                                    format!("MCAP message on channel {channel}, never declared"),
                                ))
                            }
                        }
                    }
                    _ => {}
                },
            }
        };
        let t = &self.table[found.0];
        Ok(Some(RawMsg {
            topic: found.0,
            name: &t.topic,
            wire: t.wire,
            log_time: found.1,
            data: &self.msg,
        }))
    }

    fn topics(&self) -> &[StreamTopic] {
        &self.table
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
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_record_length_limit(limit),
    );
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: Vec<mcap::records::Channel> = Vec::new();
    let mut counts: Option<BTreeMap<u16, u64>> = None;
    let mut read = start;
    while let Some(ev) = reader.next_event() {
        let ev = ev.map_err(|e| mcap_error(&path, read, e, limit))?;
        match ev {
            LinearReadEvent::ReadRequest(n) => {
                let buf = reader.insert(n.clamp(1, READ_BLOCK));
                let got = file.read(buf).map_err(io)?;
                reader.notify_read(got);
                read += got as u64;
            }
            LinearReadEvent::Record { opcode, data } => {
                let rec = match opcode {
                    op::SCHEMA | op::CHANNEL | op::STATISTICS => {
                        mcap::parse_record(opcode, data)
                            .map_err(|e| mcap_error(&path, read, e, limit))?
                    }
                    op::FOOTER => break,
                    _ => continue,
                };
                match rec {
                    mcap::records::Record::Schema { header, .. } => {
                        schemas.insert(header.id, header.name);
                    }
                    mcap::records::Record::Channel(c) => channels.push(c),
                    mcap::records::Record::Statistics(s) => counts = Some(s.channel_message_counts),
                    _ => {}
                }
            }
        }
    }
    let mut topics: Vec<TopicInfo> = Vec::new();
    for c in channels {
        let count = counts.as_ref().map(|m| m.get(&c.id).copied().unwrap_or(0));
        if let Some(t) = topics.iter_mut().find(|t| t.topic == c.topic) {
            t.count = t.count.zip(count).map(|(a, b)| a + b);
            continue;
        }
        let msg_type = schemas.get(&c.schema_id).cloned().unwrap_or_default();
        topics.push(TopicInfo::new(c.topic, msg_type, c.message_encoding, count));
    }
    Ok(Some(topics))
}
