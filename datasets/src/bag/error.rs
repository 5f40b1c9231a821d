//! What goes wrong reading a bag: every error names the file, and the topic and time where
//! there is one.

use super::TopicInfo;
use std::path::PathBuf;

/// An error reading or writing a recording.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not a recording this crate reads (what it is, where that can be told).
    #[error("{}: {msg}", path.display())]
    Unrecognised {
        /// The path given.
        path: PathBuf,
        /// What was found instead.
        msg: String,
    },
    /// The container (MCAP records, ROS 1 records and chunks) is malformed at `offset`.
    #[error("{}{}: {msg}", path.display(), offset.map(|o| format!(" at byte {o}")).unwrap_or_default())]
    Format {
        /// The file.
        path: PathBuf,
        /// Byte offset in the file, where known.
        offset: Option<u64>,
        /// What is wrong there.
        msg: String,
    },
    /// A record or chunk declares a length over the reader's limit (refused before any
    /// allocation for it).
    #[error("{}: at byte {offset}: a {what} of {len} bytes, over the limit of {limit}", path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Byte offset of the record.
        offset: u64,
        /// What kind of record.
        what: &'static str,
        /// The declared length.
        len: u64,
        /// The limit ([`super::ReadOptions::max_record_bytes`]).
        limit: u64,
    },
    /// A chunk compressed in a way this reader does not know.
    #[error("{}: at byte {offset}: chunk compression {compression:?} is not supported (ROS 1: none, bz2, lz4; MCAP: none, zstd, lz4)", path.display())]
    Compression {
        /// The file.
        path: PathBuf,
        /// Byte offset of the chunk.
        offset: u64,
        /// The chunk's compression name.
        compression: String,
    },
    /// A message on a read topic that does not decode.
    #[error("{}: {topic} at {time:.9} s: {msg}", path.display())]
    Message {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's log (receive) time, seconds.
        time: f64,
        /// What is wrong with it.
        msg: String,
    },
    /// An image whose encoding (or compressed format) cannot be turned into a frame.
    #[error("{}: {topic} at {time:.9} s: image encoding {encoding:?} is not readable (raw: mono8, mono16, rgb8, bgr8, rgba8, bgra8; compressed: jpeg, png)", path.display())]
    Encoding {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's header stamp, seconds.
        time: f64,
        /// The encoding or format string.
        encoding: String,
    },
    /// A header stamp earlier than the previous one on the same topic.
    #[error("{}: {topic}: stamp {time:.9} s goes back from {previous:.9} s", path.display())]
    StampBackwards {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The offending stamp, seconds.
        time: f64,
        /// The stamp before it on the topic, seconds.
        previous: f64,
    },
    /// The topics cannot be chosen (none or several of a kind, or a named one missing or of the
    /// wrong type); lists what the recording holds.
    #[error("{}: {msg}; the recording holds:\n{}", path.display(), list_topics(topics))]
    Topics {
        /// The recording.
        path: PathBuf,
        /// What could not be chosen.
        msg: String,
        /// Every topic in the recording.
        topics: Vec<TopicInfo>,
    },
    /// A read topic without a single message.
    #[error("{}: topic {topic} has no messages{}", path.display(), if *truncated { " before the recording's cut" } else { "" })]
    EmptyTopic {
        /// The recording.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Whether the recording was cut short.
        truncated: bool,
    },
}

/// One line a topic: name, type, message count.
pub fn list_topics(topics: &[TopicInfo]) -> String {
    if topics.is_empty() {
        return "  (no topics)".into();
    }
    topics
        .iter()
        .map(|t| {
            format!(
                "  {}  {}  {}",
                t.topic,
                t.msg_type,
                t.count
                    .map(|c| format!("{c} messages"))
                    .unwrap_or_else(|| "? messages".into())
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

impl BagError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        BagError::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn format(
        path: impl Into<PathBuf>,
        offset: Option<u64>,
        msg: impl Into<String>,
    ) -> Self {
        BagError::Format {
            path: path.into(),
            offset,
            msg: msg.into(),
        }
    }
}

impl From<BagError> for crate::DataError {
    /// Keeps the message (file, topic, time) as a parse error of the recording.
    fn from(e: BagError) -> Self {
        match e {
            BagError::Io { path, source } => crate::DataError::Io { path, source },
            e => {
                let path = match &e {
                    BagError::Unrecognised { path, .. }
                    | BagError::Format { path, .. }
                    | BagError::TooLarge { path, .. }
                    | BagError::Compression { path, .. }
                    | BagError::Message { path, .. }
                    | BagError::Encoding { path, .. }
                    | BagError::StampBackwards { path, .. }
                    | BagError::Topics { path, .. }
                    | BagError::EmptyTopic { path, .. } => path.clone(),
                    BagError::Io { path, .. } => path.clone(),
                };
                let msg = e.to_string();
                let prefix = format!("{}: ", path.display());
                crate::DataError::parse(
                    path,
                    None,
                    msg.strip_prefix(&prefix).unwrap_or(&msg).to_string(),
                )
            }
        }
    }
}

/// Where a recording cut short (no index or summary: a recording stopped by power loss, or a
/// partial copy) ends: everything before it was read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Truncation {
    /// The file that ends early.
    pub file: PathBuf,
    /// Bytes of it that were read (up to the last whole record).
    pub offset: u64,
    /// What was missing there.
    pub reason: String,
}

impl std::fmt::Display for Truncation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} is cut short: read up to byte {} ({})",
            self.file.display(),
            self.offset,
            self.reason
        )
    }
}
