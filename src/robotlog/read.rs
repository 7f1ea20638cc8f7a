//! Walking an MCAP file's records, from the spec (<https://mcap.dev/spec>): the magic,
//! then `opcode u8, length u64, body` records; chunks hold compressed runs of schema,
//! channel and message records. Every length is checked against what is left of its
//! container before anything is allocated or sliced, so a damaged file is an error
//! naming the file and the byte offset, never a panic or a huge allocation.
//!
//! A file cut off mid-recording (a robot that lost power: no summary, a partial last
//! record) is not an error: the walk stops before the incomplete record and reports
//! where ([`WalkEnd::cut_at`]); everything complete before it is used.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use mcap::records::op;

use crate::error::{Error, Result};

/// Largest chunk (compressed or not) or top-level record body read into memory: 1 GiB.
/// rosbag2 writes chunks of about 1 MiB; a single 64x2048 cloud is 2-6 MiB.
pub const MAX_RECORD_BYTES: u64 = 1 << 30;

/// Where a message's bytes are in a log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Loc {
    /// Index of the MCAP file (a rosbag2 folder may hold several).
    pub file: u32,
    /// File offset of the chunk record's body, or `u64::MAX` outside chunks.
    pub chunk: u64,
    /// Byte offset of the message data in the file (outside chunks) or in the
    /// decompressed chunk.
    pub offset: u64,
    /// Length of the message data.
    pub len: u64,
}

/// A schema record.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SchemaRec {
    /// `sensor_msgs/msg/PointCloud2`, ...
    pub name: String,
    /// `ros2msg`, `ros1msg`, ...
    pub encoding: String,
    /// The message definition.
    pub data: Vec<u8>,
}

/// A channel record with its schema (empty when the channel has none).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChannelRec {
    /// The channel id in its file.
    pub id: u16,
    /// Topic name.
    pub topic: String,
    /// `cdr`, `ros1`, `json`, ...
    pub message_encoding: String,
    /// Channel metadata (rosbag2: `offered_qos_profiles`).
    pub metadata: BTreeMap<String, String>,
    /// The channel's schema.
    pub schema: SchemaRec,
}

/// A message as the walk found it.
pub struct MessageRec<'a> {
    /// Its channel.
    pub channel: &'a ChannelRec,
    /// `sequence` of the record.
    pub sequence: u32,
    /// The record's log time, ns.
    pub log_time: u64,
    /// The record's publish time, ns.
    pub publish_time: u64,
    /// The serialized message.
    pub data: &'a [u8],
    /// Where it is.
    pub loc: Loc,
}

/// How a walk ended.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WalkEnd {
    /// Byte offset of an incomplete record at the end of the file, if the file was cut.
    pub cut_at: Option<u64>,
    /// Whether the data section ended properly (a DataEnd or Footer record was seen).
    pub complete: bool,
}

/// A bounded little-endian reader over a record body.
struct Body<'a> {
    b: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Body<'a> {
    fn take(&mut self, n: u64) -> std::result::Result<&'a [u8], String> {
        let left = (self.b.len() - self.pos) as u64;
        if n > left {
            return Err(format!(
                "{} record: a field of {n} bytes at byte {} overruns the record's {} bytes",
                self.what,
                self.pos,
                self.b.len()
            ));
        }
        let s = &self.b[self.pos..self.pos + n as usize];
        self.pos += n as usize;
        Ok(s)
    }
    fn u16(&mut self) -> std::result::Result<u16, String> {
        Ok(u16::from_le_bytes(
            self.take(2)?.try_into().unwrap_or_default(),
        ))
    }
    fn u32(&mut self) -> std::result::Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().unwrap_or_default(),
        ))
    }
    fn u64(&mut self) -> std::result::Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().unwrap_or_default(),
        ))
    }
    fn string(&mut self) -> std::result::Result<String, String> {
        let n = self.u32()? as u64;
        let what = self.what;
        String::from_utf8(self.take(n)?.to_vec())
            .map_err(|_| format!("{what} record: a string is not UTF-8"))
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = &self.b[self.pos..];
        self.pos = self.b.len();
        s
    }
}

fn body<'a>(b: &'a [u8], what: &'static str) -> Body<'a> {
    Body { b, pos: 0, what }
}

/// The chunk header fields this reader uses.
struct ChunkHead {
    uncompressed_size: u64,
    uncompressed_crc: u32,
    compression: String,
    data_start: usize,
    compressed_size: u64,
}

fn parse_chunk_head(b: &[u8]) -> std::result::Result<ChunkHead, String> {
    let mut r = body(b, "chunk");
    r.u64()?; // message_start_time
    r.u64()?; // message_end_time
    let uncompressed_size = r.u64()?;
    let uncompressed_crc = r.u32()?;
    let compression = r.string()?;
    let compressed_size = r.u64()?;
    let data_start = r.pos;
    r.take(compressed_size)?;
    Ok(ChunkHead {
        uncompressed_size,
        uncompressed_crc,
        compression,
        data_start,
        compressed_size,
    })
}

/// Decompresses a chunk's records (`buf` is reused between chunks).
fn decompress(b: &[u8], head: &ChunkHead, out: &mut Vec<u8>) -> std::result::Result<(), String> {
    if head.uncompressed_size > MAX_RECORD_BYTES {
        return Err(format!(
            "chunk claims {} uncompressed bytes, more than the {MAX_RECORD_BYTES}-byte limit",
            head.uncompressed_size
        ));
    }
    let data = &b[head.data_start..head.data_start + head.compressed_size as usize];
    let size = head.uncompressed_size as usize;
    out.clear();
    match head.compression.as_str() {
        "" => out.extend_from_slice(data),
        "zstd" => {
            out.reserve(size);
            let mut d = zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?;
            d.decompress_to_buffer(data, out)
                .map_err(|e| format!("zstd data does not decompress: {e}"))?;
        }
        "lz4" => {
            let mut d = lz4::Decoder::new(data).map_err(|e| format!("lz4: {e}"))?;
            (&mut d)
                .take(size as u64 + 1)
                .read_to_end(out)
                .map_err(|e| format!("lz4 data does not decompress: {e}"))?;
        }
        other => {
            return Err(format!(
                "chunk compression `{other}` is not one this reader knows (none, zstd, lz4)"
            ))
        }
    }
    if out.len() != size {
        return Err(format!(
            "chunk decompresses to {} bytes, its header says {size}",
            out.len()
        ));
    }
    if head.uncompressed_crc != 0 {
        let crc = crc32fast::hash(out);
        if crc != head.uncompressed_crc {
            return Err(format!(
                "chunk CRC mismatch (stored {:08x}, computed {crc:08x})",
                head.uncompressed_crc
            ));
        }
    }
    Ok(())
}

/// Schemas and channels of one file, by id.
#[derive(Default)]
struct Registry {
    schemas: BTreeMap<u16, SchemaRec>,
    channels: BTreeMap<u16, ChannelRec>,
}

/// What the walk reports to its caller.
pub enum Visit<'a> {
    /// A channel was defined (in file order, again only when its record changes).
    Channel {
        /// The file number given to [`walk`].
        file: u32,
        /// The channel.
        channel: &'a ChannelRec,
    },
    /// A message.
    Message(MessageRec<'a>),
}

/// One inner record (top level or inside a chunk): registers schemas and channels,
/// hands messages and new channels to `visit`.
fn record(
    reg: &mut Registry,
    opcode: u8,
    b: &[u8],
    loc: Loc,
    visit: &mut dyn FnMut(Visit<'_>) -> Result<()>,
    at: &dyn Fn(String) -> Error,
) -> Result<()> {
    match opcode {
        op::SCHEMA => {
            let mut r = body(b, "schema");
            let id = r.u16().map_err(at)?;
            let name = r.string().map_err(at)?;
            let encoding = r.string().map_err(at)?;
            let n = r.u32().map_err(at)? as u64;
            let data = r.take(n).map_err(at)?.to_vec();
            reg.schemas.insert(
                id,
                SchemaRec {
                    name,
                    encoding,
                    data,
                },
            );
        }
        op::CHANNEL => {
            let mut r = body(b, "channel");
            let id = r.u16().map_err(at)?;
            let schema_id = r.u16().map_err(at)?;
            let topic = r.string().map_err(at)?;
            let message_encoding = r.string().map_err(at)?;
            let map_len = r.u32().map_err(at)? as u64;
            let mut m = body(r.take(map_len).map_err(at)?, "channel metadata");
            let mut metadata = BTreeMap::new();
            while m.pos < m.b.len() {
                let k = m.string().map_err(at)?;
                metadata.insert(k, m.string().map_err(at)?);
            }
            let schema = match schema_id {
                0 => SchemaRec::default(),
                s => reg.schemas.get(&s).cloned().ok_or_else(|| {
                    at(format!(
                        "channel `{topic}` names schema {s}, which is not defined before it"
                    ))
                })?,
            };
            let ch = ChannelRec {
                id,
                topic,
                message_encoding,
                metadata,
                schema,
            };
            if reg.channels.get(&id) != Some(&ch) {
                reg.channels.insert(id, ch);
                visit(Visit::Channel {
                    file: loc.file,
                    channel: &reg.channels[&id],
                })?;
            }
        }
        op::MESSAGE => {
            let mut r = body(b, "message");
            let channel_id = r.u16().map_err(at)?;
            let sequence = r.u32().map_err(at)?;
            let log_time = r.u64().map_err(at)?;
            let publish_time = r.u64().map_err(at)?;
            let start = r.pos as u64;
            let data = r.rest();
            let channel = reg.channels.get(&channel_id).ok_or_else(|| {
                at(format!(
                    "a message names channel {channel_id}, which is not defined before it"
                ))
            })?;
            let loc = Loc {
                offset: loc.offset + start,
                len: data.len() as u64,
                ..loc
            };
            visit(Visit::Message(MessageRec {
                channel,
                sequence,
                log_time,
                publish_time,
                data,
                loc,
            }))?;
        }
        _ => {} // indexes, attachments, metadata: not needed here
    }
    Ok(())
}

/// Walks every record of the MCAP file `path` (file number `file` of its log), calling
/// `visit` for each channel and message, chunks decompressed.
pub fn walk(
    path: &Path,
    file: u32,
    visit: &mut dyn FnMut(Visit<'_>) -> Result<()>,
) -> Result<WalkEnd> {
    let f = File::open(path).map_err(|e| Error::io(path, e))?;
    let len = f.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut rd = BufReader::with_capacity(1 << 16, f);
    let mut magic = [0u8; 8];
    if len < 8 || rd.read_exact(&mut magic).is_err() || magic != mcap::MAGIC {
        return Err(Error::format(
            path,
            "is not an MCAP file (no MCAP magic at its start)",
        ));
    }
    let mut reg = Registry::default();
    let (mut pos, mut buf, mut chunk) = (8u64, Vec::new(), Vec::new());
    loop {
        if pos == len {
            return Ok(WalkEnd {
                cut_at: None,
                complete: false,
            });
        }
        if len - pos < 9 {
            return Ok(WalkEnd {
                cut_at: Some(pos),
                complete: false,
            });
        }
        let mut head = [0u8; 9];
        rd.read_exact(&mut head).map_err(|e| Error::io(path, e))?;
        let opcode = head[0];
        let n = u64::from_le_bytes(head[1..].try_into().unwrap_or_default());
        let body_at = pos + 9;
        if n > len - body_at {
            return Ok(WalkEnd {
                cut_at: Some(pos),
                complete: false,
            });
        }
        if matches!(opcode, op::DATA_END | op::FOOTER) {
            return Ok(WalkEnd {
                cut_at: None,
                complete: true,
            });
        }
        let at = |m: String| Error::format(path, format!("record at byte {pos}: {m}"));
        if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE | op::CHUNK) {
            rd.seek_relative(n as i64).map_err(|e| Error::io(path, e))?;
            pos = body_at + n;
            continue;
        }
        if n > MAX_RECORD_BYTES {
            return Err(at(format!(
                "{n} bytes, more than the {MAX_RECORD_BYTES}-byte limit"
            )));
        }
        buf.resize(n as usize, 0);
        rd.read_exact(&mut buf).map_err(|e| Error::io(path, e))?;
        if opcode == op::CHUNK {
            let bad = |m: String| Error::format(path, format!("corrupt chunk at byte {pos}: {m}"));
            let ch = parse_chunk_head(&buf).map_err(bad)?;
            decompress(&buf, &ch, &mut chunk).map_err(bad)?;
            walk_chunk(
                &mut reg,
                &chunk,
                Loc {
                    file,
                    chunk: body_at,
                    offset: 0,
                    len: 0,
                },
                visit,
                &bad,
            )?;
        } else {
            let loc = Loc {
                file,
                chunk: u64::MAX,
                offset: body_at,
                len: 0,
            };
            record(&mut reg, opcode, &buf, loc, visit, &at)?;
        }
        pos = body_at + n;
    }
}

/// The records of one decompressed chunk.
fn walk_chunk(
    reg: &mut Registry,
    chunk: &[u8],
    loc: Loc,
    visit: &mut dyn FnMut(Visit<'_>) -> Result<()>,
    bad: &dyn Fn(String) -> Error,
) -> Result<()> {
    let mut p = 0usize;
    while p < chunk.len() {
        let head = chunk
            .get(p..p + 9)
            .ok_or_else(|| bad(format!("a record header at byte {p} is cut off")))?;
        let n = u64::from_le_bytes(head[1..].try_into().unwrap_or_default());
        let start = p + 9;
        if n > (chunk.len() - start) as u64 {
            return Err(bad(format!(
                "a record of {n} bytes at byte {p} overruns the chunk"
            )));
        }
        let b = &chunk[start..start + n as usize];
        let inner = |m: String| bad(format!("record at byte {p} of the chunk: {m}"));
        record(
            reg,
            head[0],
            b,
            Loc {
                offset: start as u64,
                ..loc
            },
            visit,
            &inner,
        )?;
        p = start + n as usize;
    }
    Ok(())
}

/// Reads one message's bytes by its [`Loc`]; a chunk is decompressed once and kept in
/// `cache` for the next message of the same chunk.
pub struct MessageReader {
    cached: Option<(u32, u64)>,
    raw: Vec<u8>,
    chunk: Vec<u8>,
    file: Option<(u32, File)>,
}

impl MessageReader {
    /// An empty reader.
    pub fn new() -> Self {
        Self {
            cached: None,
            raw: Vec::new(),
            chunk: Vec::new(),
            file: None,
        }
    }

    /// The bytes at `loc` in `path` (file number `loc.file`).
    pub fn read(&mut self, path: &Path, loc: Loc) -> Result<&[u8]> {
        if !matches!(&self.file, Some((i, _)) if *i == loc.file) {
            self.file = Some((loc.file, File::open(path).map_err(|e| Error::io(path, e))?));
            self.cached = None;
        }
        let Some((_, f)) = self.file.as_mut() else {
            return Err(Error::format(path, "could not be opened"));
        };
        let io = |e| Error::io(path, e);
        let changed = || Error::format(path, "changed while it was being read");
        if loc.chunk == u64::MAX {
            if loc.len > MAX_RECORD_BYTES {
                return Err(changed());
            }
            f.seek(SeekFrom::Start(loc.offset)).map_err(io)?;
            self.raw.resize(loc.len as usize, 0);
            f.read_exact(&mut self.raw).map_err(io)?;
            self.cached = None;
            return Ok(&self.raw);
        }
        if self.cached != Some((loc.file, loc.chunk)) {
            self.cached = None;
            let mut n = [0u8; 8];
            f.seek(SeekFrom::Start(loc.chunk - 8)).map_err(io)?;
            f.read_exact(&mut n).map_err(io)?;
            let n = u64::from_le_bytes(n);
            if n > MAX_RECORD_BYTES {
                return Err(changed());
            }
            self.raw.resize(n as usize, 0);
            f.read_exact(&mut self.raw).map_err(io)?;
            let bad = |m: String| {
                Error::format(
                    path,
                    format!("corrupt chunk at byte {}: {m}", loc.chunk - 9),
                )
            };
            let head = parse_chunk_head(&self.raw).map_err(bad)?;
            decompress(&self.raw, &head, &mut self.chunk).map_err(bad)?;
            self.cached = Some((loc.file, loc.chunk));
        }
        let end = loc
            .offset
            .checked_add(loc.len)
            .filter(|&e| e <= self.chunk.len() as u64);
        let end = end.ok_or_else(changed)?;
        Ok(&self.chunk[loc.offset as usize..end as usize])
    }
}

impl Default for MessageReader {
    fn default() -> Self {
        Self::new()
    }
}
