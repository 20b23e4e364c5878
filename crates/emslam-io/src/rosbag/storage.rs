//! The two rosbag2 storage formats, behind one pass over the messages: MCAP
//! (through the `mcap` crate's streaming reader, so memory stays bounded whatever
//! the file's size, and files without a summary section still read) and SQLite3
//! `.db3` (through `rusqlite` with its bundled SQLite, opened read-only).
//!
//! [`read_file`] lists every topic with its type and message count, and hands the
//! messages of the topics asked for to a callback in the file's order. The format
//! is told by the file's first bytes, not its name. rosbag2's own compression
//! (`compression_mode: FILE` or `MESSAGE`, always zstd) is undone here.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

use mcap::records::op;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::BagError;
use super::metadata::Compression;

/// What a storage file says about one topic.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// Message type, e.g. `sensor_msgs/msg/LaserScan`.
    pub type_name: String,
    /// Serialization (`cdr` for every ROS 2 middleware).
    pub encoding: String,
    /// Messages on it in this file.
    pub messages: u64,
}

/// One message handed to the callback of [`read_file`].
pub struct RawMessage<'a> {
    /// The topic.
    pub topic: &'a TopicInfo,
    /// The serialized message (decompressed if rosbag2 compressed it).
    pub data: &'a [u8],
}

/// The storage formats, by their first bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// MCAP (`\x89MCAP0\r\n`).
    Mcap,
    /// SQLite 3 (`SQLite format 3\0`).
    Sqlite,
}

impl Format {
    /// rosbag2's `storage_identifier` for the format.
    pub fn name(self) -> &'static str {
        match self {
            Format::Mcap => "mcap",
            Format::Sqlite => "sqlite3",
        }
    }
}

const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";
const ZSTD_MAGIC: &[u8] = &[0x28, 0xb5, 0x2f, 0xfd];

/// Largest record (or decompressed chunk, or rosbag2-compressed message) accepted,
/// so that a corrupt length field is an error, not an allocation of exabytes.
const RECORD_LIMIT: usize = 1 << 30;

/// How a file ended when reading stopped early (only with `tolerate_damage`).
#[derive(Clone, Debug, PartialEq)]
pub struct Damage {
    /// The storage file.
    pub path: PathBuf,
    /// What was wrong, with the byte offset where it was noticed.
    pub message: String,
}

/// What [`read_file`] found.
#[derive(Debug)]
pub struct FileSummary {
    /// The format.
    pub format: Format,
    /// Every topic in the file.
    pub topics: Vec<TopicInfo>,
    /// Set when the file is damaged and reading stopped there (with `tolerate_damage`).
    pub damage: Option<Damage>,
}

/// Reads one storage file, calling `on_message` for each message whose topic
/// `wanted` accepts, in file order.
///
/// With `tolerate_damage`, a truncated or corrupt MCAP stops the pass where the
/// damage starts (reported in [`FileSummary::damage`]) instead of failing it.
pub fn read_file(
    path: &Path,
    compression: Compression,
    tolerate_damage: bool,
    wanted: &dyn Fn(&TopicInfo) -> bool,
    on_message: &mut dyn FnMut(RawMessage<'_>) -> Result<(), BagError>,
) -> Result<FileSummary, BagError> {
    let io_err = |source| BagError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut magic = [0u8; 16];
    let n = read_prefix(path, &mut magic).map_err(io_err)?;
    let magic = &magic[..n];
    if compression == Compression::File || magic.starts_with(ZSTD_MAGIC) {
        // The whole file is one zstd stream: undo it into a temporary file (SQLite
        // needs a file; MCAP then streams as usual) and read that.
        let tmp = decompress_to_temp(path)?;
        let mut summary = read_file(
            tmp.path(),
            Compression::None,
            tolerate_damage,
            wanted,
            on_message,
        )
        .map_err(|e| e.with_path(path, tmp.path()))?;
        if let Some(d) = &mut summary.damage {
            d.path = path.to_path_buf();
        }
        return Ok(summary);
    }
    let message_compressed = compression == Compression::Message;
    if magic.starts_with(mcap::MAGIC) {
        read_mcap(
            path,
            message_compressed,
            tolerate_damage,
            wanted,
            on_message,
        )
    } else if magic.starts_with(SQLITE_MAGIC) {
        read_sqlite(path, message_compressed, wanted, on_message)
    } else {
        Err(BagError::Format {
            path: path.display().to_string(),
            message: format!(
                "neither MCAP nor SQLite 3 (first bytes {}): not a rosbag2 storage file",
                magic
                    .iter()
                    .take(8)
                    .map(|b| format!("{b:02x}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            ),
        })
    }
}

fn read_prefix(path: &Path, buf: &mut [u8]) -> io::Result<usize> {
    let mut f = File::open(path)?;
    let mut n = 0;
    while n < buf.len() {
        match f.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

fn decompress_to_temp(path: &Path) -> Result<tempfile::NamedTempFile, BagError> {
    let fail = |message: String| BagError::Format {
        path: path.display().to_string(),
        message,
    };
    let file = File::open(path).map_err(|source| BagError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let mut tmp = tempfile::NamedTempFile::new().map_err(|source| BagError::Io {
        path: std::env::temp_dir().display().to_string(),
        source,
    })?;
    let mut decoder = zstd::stream::read::Decoder::new(file)
        .map_err(|e| fail(format!("cannot start zstd decompression: {e}")))?;
    io::copy(&mut decoder, tmp.as_file_mut())
        .map_err(|e| fail(format!("truncated or corrupt zstd file: {e}")))?;
    Ok(tmp)
}

/// Undoes rosbag2's per-message compression.
fn decompress_message(data: &[u8]) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    zstd::stream::read::Decoder::new(data)
        .map_err(|e| e.to_string())?
        .take(RECORD_LIMIT as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("corrupt zstd message: {e}"))?;
    if out.len() > RECORD_LIMIT {
        return Err(format!("message decompresses to over {RECORD_LIMIT} bytes"));
    }
    Ok(out)
}

/// A channel of an MCAP file, as far as the file has told us.
struct McapChannel {
    topic: TopicInfo,
    wanted: bool,
}

fn read_mcap(
    path: &Path,
    message_compressed: bool,
    tolerate_damage: bool,
    wanted: &dyn Fn(&TopicInfo) -> bool,
    on_message: &mut dyn FnMut(RawMessage<'_>) -> Result<(), BagError>,
) -> Result<FileSummary, BagError> {
    let name = path.display().to_string();
    let mut file = File::open(path).map_err(|source| BagError::Io {
        path: name.clone(),
        source,
    })?;
    let file_len = file.metadata().map(|m| m.len()).unwrap_or(0);
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(RECORD_LIMIT)
            .with_validate_chunk_crcs(true),
    );
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, McapChannel> = BTreeMap::new();
    let mut fed: u64 = 0;
    let mut damage = None;
    let mut buffer;
    loop {
        let event = match reader.next_event() {
            None => break,
            Some(Ok(event)) => event,
            Some(Err(e)) => {
                let message = describe_mcap_error(&e, fed, file_len);
                if tolerate_damage {
                    damage = Some(Damage {
                        path: path.to_path_buf(),
                        message,
                    });
                    break;
                }
                return Err(BagError::Format {
                    path: name,
                    message,
                });
            }
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let buf = reader.insert(need.clamp(1, 1 << 22));
                let n = file.read(buf).map_err(|source| BagError::Io {
                    path: name.clone(),
                    source,
                })?;
                reader.notify_read(n);
                fed += n as u64;
            }
            LinearReadEvent::Record { data, opcode } => {
                let bad_record = |what: &str, e: &dyn std::fmt::Display| BagError::Format {
                    path: name.clone(),
                    message: format!("corrupt MCAP {what} record near byte {fed}: {e}"),
                };
                match opcode {
                    op::SCHEMA => match mcap::parse_record(opcode, data) {
                        Ok(mcap::records::Record::Schema { header, .. }) => {
                            schemas.insert(header.id, header.name);
                        }
                        Ok(_) => {}
                        Err(e) => return Err(bad_record("schema", &e)),
                    },
                    op::CHANNEL => match mcap::parse_record(opcode, data) {
                        Ok(mcap::records::Record::Channel(c)) => {
                            let topic = TopicInfo {
                                name: c.topic,
                                type_name: schemas.get(&c.schema_id).cloned().unwrap_or_default(),
                                encoding: c.message_encoding,
                                messages: 0,
                            };
                            let is_wanted = wanted(&topic);
                            // A repeated channel record (summary section) keeps its count.
                            channels.entry(c.id).or_insert(McapChannel {
                                topic,
                                wanted: is_wanted,
                            });
                        }
                        Ok(_) => {}
                        Err(e) => return Err(bad_record("channel", &e)),
                    },
                    op::MESSAGE => {
                        // channel_id u16, sequence u32, log_time u64, publish_time u64.
                        let Some(id) = data.get(..2).map(|b| u16::from_le_bytes([b[0], b[1]]))
                        else {
                            return Err(bad_record("message", &"shorter than its header"));
                        };
                        let Some(channel) = channels.get_mut(&id) else {
                            return Err(bad_record(
                                "message",
                                &format!("channel {id} was never declared"),
                            ));
                        };
                        channel.topic.messages += 1;
                        if !channel.wanted {
                            continue;
                        }
                        let payload = match mcap::parse_record(opcode, data) {
                            Ok(mcap::records::Record::Message { data, .. }) => data,
                            Ok(_) => continue,
                            Err(e) => return Err(bad_record("message", &e)),
                        };
                        let payload: &[u8] = if message_compressed {
                            buffer =
                                decompress_message(&payload).map_err(|e| BagError::Format {
                                    path: name.clone(),
                                    message: format!(
                                        "{} message {}: {e}",
                                        channel.topic.name, channel.topic.messages
                                    ),
                                })?;
                            &buffer
                        } else {
                            &payload
                        };
                        on_message(RawMessage {
                            topic: &channel.topic,
                            data: payload,
                        })?;
                    }
                    _ => {}
                }
            }
        }
    }
    Ok(FileSummary {
        format: Format::Mcap,
        topics: channels.into_values().map(|c| c.topic).collect(),
        damage,
    })
}

fn describe_mcap_error(e: &mcap::McapError, fed: u64, file_len: u64) -> String {
    match e {
        mcap::McapError::UnexpectedEof => format!(
            "the file ends in the middle of a record ({file_len} bytes): truncated, e.g. by a \
             recorder that was killed (`mcap recover` can rebuild what is left)"
        ),
        mcap::McapError::UnsupportedCompression(c) => format!(
            "chunks compressed with `{c}`, which this build does not read (only zstd, \
             rosbag2's default; `mcap compress` or `ros2 bag convert` can recompress)"
        ),
        other => format!("corrupt MCAP near byte {fed} of {file_len}: {other}"),
    }
}

fn read_sqlite(
    path: &Path,
    message_compressed: bool,
    wanted: &dyn Fn(&TopicInfo) -> bool,
    on_message: &mut dyn FnMut(RawMessage<'_>) -> Result<(), BagError>,
) -> Result<FileSummary, BagError> {
    use rusqlite::{Connection, OpenFlags};
    let name = path.display().to_string();
    let db = |e: rusqlite::Error| BagError::Format {
        path: name.clone(),
        message: format!("SQLite: {e}"),
    };
    let conn = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(db)?;
    let mut topics: BTreeMap<i64, TopicInfo> = BTreeMap::new();
    {
        let mut stmt = conn
            .prepare("SELECT id, name, type, serialization_format FROM topics")
            .map_err(|e| BagError::Format {
                path: name.clone(),
                message: format!("not a rosbag2 database (no usable `topics` table): {e}"),
            })?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    TopicInfo {
                        name: r.get(1)?,
                        type_name: r.get(2)?,
                        encoding: r.get(3)?,
                        messages: 0,
                    },
                ))
            })
            .map_err(db)?;
        for row in rows {
            let (id, t) = row.map_err(db)?;
            topics.insert(id, t);
        }
    }
    let mut stmt = conn
        .prepare("SELECT topic_id, data FROM messages ORDER BY timestamp, id")
        .map_err(|e| BagError::Format {
            path: name.clone(),
            message: format!("not a rosbag2 database (no usable `messages` table): {e}"),
        })?;
    let wanted_ids: BTreeMap<i64, bool> = topics.iter().map(|(&id, t)| (id, wanted(t))).collect();
    let mut rows = stmt.query([]).map_err(db)?;
    let mut buffer;
    while let Some(row) = rows.next().map_err(db)? {
        let topic_id: i64 = row.get(0).map_err(db)?;
        let Some(topic) = topics.get_mut(&topic_id) else {
            return Err(BagError::Format {
                path: name.clone(),
                message: format!("a message refers to topic id {topic_id}, not in `topics`"),
            });
        };
        topic.messages += 1;
        if !wanted_ids.get(&topic_id).copied().unwrap_or(false) {
            continue;
        }
        let data = row
            .get_ref(1)
            .map_err(db)?
            .as_blob()
            .map_err(|e| BagError::Format {
                path: name.clone(),
                message: format!(
                    "{} message {}: data is not a blob: {e}",
                    topic.name, topic.messages
                ),
            })?;
        let data: &[u8] = if message_compressed {
            buffer = decompress_message(data).map_err(|e| BagError::Format {
                path: name.clone(),
                message: format!("{} message {}: {e}", topic.name, topic.messages),
            })?;
            &buffer
        } else {
            data
        };
        on_message(RawMessage { topic, data })?;
    }
    Ok(FileSummary {
        format: Format::Sqlite,
        topics: topics.into_values().collect(),
        damage: None,
    })
}
