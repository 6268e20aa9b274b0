//! Writing a bag like Python's `rosbag.Bag(path, 'w')`: the magic, a bag header padded to 4096
//! bytes, uncompressed chunks (each followed by its index data records), then the connection and
//! chunk info records, and the bag header rewritten to point at them. The bag is written to a
//! hidden temporary file beside the target and renamed into place by [`BagWriter::finish`], so an
//! interrupted write leaves no half bag.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::record::{self, header_bytes, record_bytes, time_bytes};
use super::{Connection, Time};
use crate::error::{Error, Result};

/// Chunks are closed once they hold this many bytes (rosbag's default chunk_threshold).
const CHUNK_THRESHOLD: usize = 768 * 1024;

struct OpenChunk {
    data: Vec<u8>,
    /// Per connection: (time, offset in the chunk) of each message.
    index: BTreeMap<u32, Vec<(Time, u32)>>,
    start: Time,
    end: Time,
}

struct WrittenChunk {
    pos: u64,
    start: Time,
    end: Time,
    counts: Vec<(u32, u32)>,
}

/// Writes a bag; call [`finish`](BagWriter::finish) to complete it (dropping it unfinished
/// removes the temporary file).
pub struct BagWriter {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
    pos: u64,
    connections: Vec<Connection>,
    /// Connections whose record has been written into a chunk.
    announced: Vec<bool>,
    chunk: Option<OpenChunk>,
    chunks: Vec<WrittenChunk>,
    chunk_threshold: usize,
}

impl BagWriter {
    /// Starts a bag at `path` (written to a temporary file in the same folder until `finish`).
    pub fn create(path: impl AsRef<Path>) -> Result<BagWriter> {
        let path = path.as_ref().to_path_buf();
        let name = path
            .file_name()
            .ok_or_else(|| Error::input(&path, "is not a file name").with_hint("give the bag's file path"))?;
        let tmp = path.with_file_name(format!(".{}.{}.partial", name.to_string_lossy(), std::process::id()));
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        let mut w = BagWriter {
            path,
            tmp,
            file: Some(BufWriter::new(file)),
            pos: 0,
            connections: Vec::new(),
            announced: Vec::new(),
            chunk: None,
            chunks: Vec::new(),
            chunk_threshold: CHUNK_THRESHOLD,
        };
        w.put(record::MAGIC)?;
        let header = w.bag_header(0);
        w.put(&header)?;
        Ok(w)
    }

    /// Closes chunks once they hold `bytes` (default 768 KiB, like rosbag).
    pub fn set_chunk_threshold(&mut self, bytes: usize) {
        self.chunk_threshold = bytes.max(1);
    }

    /// Adds a connection (a topic with its message type) and returns its id for [`write`](Self::write).
    pub fn add_connection(&mut self, topic: &str, msg_type: &str, md5sum: &str, definition: &str) -> u32 {
        let id = self.connections.len() as u32;
        self.connections.push(Connection {
            id,
            topic: topic.to_string(),
            msg_type: msg_type.to_string(),
            md5sum: md5sum.to_string(),
            message_definition: definition.to_string(),
            callerid: None,
            latching: false,
        });
        self.announced.push(false);
        id
    }

    /// Sets the publishing node and latching of a connection (recorded in its connection header).
    pub fn set_publisher(&mut self, conn: u32, callerid: Option<&str>, latching: bool) -> Result<()> {
        let c = self.connections.get_mut(conn as usize).ok_or_else(|| unknown(conn))?;
        c.callerid = callerid.map(str::to_string);
        c.latching = latching;
        Ok(())
    }

    /// Writes one serialized message (without a length prefix) received at `time`.
    pub fn write(&mut self, conn: u32, time: Time, data: &[u8]) -> Result<()> {
        let idx = conn as usize;
        if idx >= self.connections.len() {
            return Err(unknown(conn));
        }
        if data.len() > (u32::MAX as usize) - 64 {
            return Err(Error::usage(format!("a message of {} bytes is too big for a bag record", data.len())));
        }
        let mut rec = Vec::new();
        if !self.announced[idx] {
            rec = connection_record(&self.connections[idx]);
            self.announced[idx] = true;
        }
        let msg = record_bytes(
            &[("op", &[record::OP_MSG_DATA]), ("conn", &conn.to_le_bytes()), ("time", &time_bytes(time))],
            data,
        );
        if self.chunk.as_ref().is_some_and(|c| c.data.len() + rec.len() + msg.len() > u32::MAX as usize) {
            self.close_chunk()?;
        }
        let chunk = self.chunk.get_or_insert_with(|| OpenChunk {
            data: Vec::new(),
            index: BTreeMap::new(),
            start: time,
            end: time,
        });
        chunk.data.extend_from_slice(&rec);
        let offset = chunk.data.len() as u32;
        chunk.data.extend_from_slice(&msg);
        chunk.index.entry(conn).or_default().push((time, offset));
        chunk.start = chunk.start.min(time);
        chunk.end = chunk.end.max(time);
        if chunk.data.len() >= self.chunk_threshold {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Completes the bag: the last chunk, the index, the bag header; then renames it into place.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.close_chunk()?;
        let index_pos = self.pos;
        for c in self.connections.clone() {
            self.put(&connection_record(&c))?;
        }
        let infos: Vec<Vec<u8>> = self
            .chunks
            .iter()
            .map(|c| {
                let data: Vec<u8> =
                    c.counts.iter().flat_map(|(id, n)| id.to_le_bytes().into_iter().chain(n.to_le_bytes())).collect();
                record_bytes(
                    &[
                        ("op", &[record::OP_CHUNK_INFO]),
                        ("ver", &1u32.to_le_bytes()),
                        ("chunk_pos", &c.pos.to_le_bytes()),
                        ("start_time", &time_bytes(c.start)),
                        ("end_time", &time_bytes(c.end)),
                        ("count", &(c.counts.len() as u32).to_le_bytes()),
                    ],
                    &data,
                )
            })
            .collect();
        for rec in infos {
            self.put(&rec)?;
        }
        let header = self.bag_header(index_pos);
        let mut file = self.file.take().ok_or_else(|| Error::runtime("bag writer", "already finished"))?;
        let done = (|| {
            let io = |e| Error::io(&self.tmp, e);
            file.seek(SeekFrom::Start(record::MAGIC.len() as u64)).map_err(io)?;
            file.write_all(&header).map_err(io)?;
            let file = file.into_inner().map_err(|e| io(e.into_error()))?;
            file.sync_all().map_err(io)?;
            drop(file);
            std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))
        })();
        if let Err(e) = done {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(e);
        }
        Ok(self.path.clone())
    }

    fn bag_header(&self, index_pos: u64) -> Vec<u8> {
        let header = header_bytes(&[
            ("op", &[record::OP_BAG_HEADER]),
            ("index_pos", &index_pos.to_le_bytes()),
            ("conn_count", &(self.connections.len() as u32).to_le_bytes()),
            ("chunk_count", &(self.chunks.len() as u32).to_le_bytes()),
        ]);
        let padding = vec![b' '; record::BAG_HEADER_LEN.saturating_sub(header.len())];
        let mut out = Vec::with_capacity(record::BAG_HEADER_LEN + 8);
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        out.extend_from_slice(&header);
        out.extend_from_slice(&(padding.len() as u32).to_le_bytes());
        out.extend_from_slice(&padding);
        out
    }

    fn put(&mut self, bytes: &[u8]) -> Result<()> {
        let file = self.file.as_mut().ok_or_else(|| Error::runtime("bag writer", "already finished"))?;
        file.write_all(bytes).map_err(|e| Error::io(&self.tmp, e))?;
        self.pos += bytes.len() as u64;
        Ok(())
    }

    fn close_chunk(&mut self) -> Result<()> {
        let Some(chunk) = self.chunk.take() else { return Ok(()) };
        let pos = self.pos;
        let size = (chunk.data.len() as u32).to_le_bytes();
        let rec = record_bytes(&[("op", &[record::OP_CHUNK]), ("compression", b"none"), ("size", &size)], &[]);
        // The chunk record's data is the chunk itself: write its header, then the bytes.
        self.put(&rec[..rec.len() - 4])?;
        self.put(&size)?;
        self.put(&chunk.data)?;
        let mut counts = Vec::new();
        for (conn, entries) in &chunk.index {
            let data: Vec<u8> =
                entries.iter().flat_map(|(t, off)| time_bytes(*t).into_iter().chain(off.to_le_bytes())).collect();
            let rec = record_bytes(
                &[
                    ("op", &[record::OP_INDEX_DATA]),
                    ("ver", &1u32.to_le_bytes()),
                    ("conn", &conn.to_le_bytes()),
                    ("count", &(entries.len() as u32).to_le_bytes()),
                ],
                &data,
            );
            self.put(&rec)?;
            counts.push((*conn, entries.len() as u32));
        }
        self.chunks.push(WrittenChunk { pos, start: chunk.start, end: chunk.end, counts });
        Ok(())
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

fn unknown(conn: u32) -> Error {
    Error::usage(format!("bag writer: no connection {conn} (add it with add_connection first)"))
}

/// A connection record: topic and id in the header, the connection header as data.
fn connection_record(c: &Connection) -> Vec<u8> {
    let mut fields: Vec<(&str, &[u8])> = vec![
        ("topic", c.topic.as_bytes()),
        ("type", c.msg_type.as_bytes()),
        ("md5sum", c.md5sum.as_bytes()),
        ("message_definition", c.message_definition.as_bytes()),
    ];
    if let Some(id) = &c.callerid {
        fields.push(("callerid", id.as_bytes()));
    }
    if c.latching {
        fields.push(("latching", b"1"));
    }
    let data = header_bytes(&fields);
    record_bytes(
        &[("op", &[record::OP_CONNECTION]), ("topic", c.topic.as_bytes()), ("conn", &c.id.to_le_bytes())],
        &data,
    )
}
