//! Reading a bag: [`Bag::open`] checks the magic, reads the bag header, the index (connection
//! and chunk info records at `index_pos`) and every chunk's header; [`Bag::messages`]
//! decompresses chunks as it goes and merges their messages into time order.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, HashSet};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::record::{self, Header, op_name};
use super::{Connection, RawMessage, Time};
use crate::error::{Error, Result};

const HINT_CORRUPT: &str = "the bag is corrupt or truncated: copy it again from the robot, or try `rosbag reindex FILE` \
     (it rebuilds the index) or `rosbag check FILE`";
const HINT_FORMAT: &str = "give a ROS1 bag of format 2.0, as `rosbag record` writes; convert an older bag with \
     `rosbag filter OLD.bag NEW.bag True`";

/// One chunk of the bag, from its chunk info record and its chunk header.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct ChunkInfo {
    /// The byte offset of the chunk record.
    pub pos: u64,
    pub start: Time,
    pub end: Time,
    /// Messages per connection id.
    pub counts: Vec<(u32, u32)>,
    /// `none`, `bz2` or `lz4`.
    pub compression: String,
    /// The chunk's bytes in the file.
    pub compressed_size: u64,
    /// The chunk's bytes once decompressed.
    pub uncompressed_size: u32,
}

/// An open bag: its index, read by [`Bag::open`].
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    size: u64,
    connections: Vec<Connection>,
    by_id: HashMap<u32, usize>,
    chunks: Vec<ChunkInfo>,
}

/// A record read from the file.
struct FileRecord {
    header: Header,
    data: Vec<u8>,
    data_len: u64,
    next: u64,
}

/// The file being read, with its size for bounds checks.
struct Source<'p> {
    path: &'p Path,
    file: &'p mut File,
    size: u64,
}

impl Source<'_> {
    fn read_at(&mut self, pos: u64, buf: &mut [u8]) -> Result<(), String> {
        self.file.seek(SeekFrom::Start(pos)).map_err(|e| format!("cannot seek to byte {pos}: {e}"))?;
        self.file.read_exact(buf).map_err(|e| format!("cannot read {} bytes at byte {pos}: {e}", buf.len()))
    }

    fn u32_at(&mut self, pos: u64, what: &str) -> Result<u32, String> {
        if pos.saturating_add(4) > self.size {
            return Err(format!("the file ends before its {what} (at byte {pos}, file size {})", self.size));
        }
        let mut b = [0u8; 4];
        self.read_at(pos, &mut b)?;
        Ok(u32::from_le_bytes(b))
    }

    /// The record at `pos`; its data is read only when `with_data`.
    fn record(&mut self, pos: u64, with_data: bool) -> Result<FileRecord, String> {
        let hlen = self.u32_at(pos, "header length")? as u64;
        let hpos = pos + 4;
        if hlen > self.size - hpos {
            return Err(format!(
                "its header length {hlen} runs past the end of the file ({} bytes left)",
                self.size - hpos
            ));
        }
        let mut hbuf = vec![0u8; hlen as usize];
        self.read_at(hpos, &mut hbuf)?;
        let header = Header::parse(&hbuf)?;
        let dlen = self.u32_at(hpos + hlen, "data length")? as u64;
        let dpos = hpos + hlen + 4;
        if dlen > self.size - dpos {
            return Err(format!(
                "its data length {dlen} runs past the end of the file ({} bytes left)",
                self.size - dpos
            ));
        }
        let mut data = Vec::new();
        if with_data {
            data = vec![0u8; dlen as usize];
            self.read_at(dpos, &mut data)?;
        }
        Ok(FileRecord { header, data, data_len: dlen, next: dpos + dlen })
    }

    fn bad(&self, what: impl std::fmt::Display, problem: impl std::fmt::Display) -> Error {
        Error::input(self.path, format!("{what}: {problem}")).with_hint(HINT_CORRUPT)
    }

    /// The record at `pos`, which must be of kind `op`.
    fn expect(&mut self, pos: u64, op: u8, with_data: bool) -> Result<FileRecord> {
        let what = format!("the {} record at byte {pos}", op_name(op));
        let r = self.record(pos, with_data).map_err(|p| self.bad(&what, p))?;
        let got = r.header.op().map_err(|p| self.bad(&what, p))?;
        if got != op {
            return Err(self.bad(&what, format!("found a {} record instead", op_name(got))));
        }
        Ok(r)
    }
}

impl Bag {
    /// Opens a bag and reads its index.
    pub fn open(path: impl AsRef<Path>) -> Result<Bag> {
        let path = path.as_ref();
        let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
        let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let mut src = Source { path, file: &mut file, size };
        check_magic(&mut src)?;
        let start = record::MAGIC.len() as u64;
        let head = src.expect(start, record::OP_BAG_HEADER, false)?;
        let what = format!("the bag header record at byte {start}");
        let field = |r: Result<u64, String>| r.map_err(|p| src.bad(&what, p));
        let index_pos = field(head.header.u64("index_pos"))?;
        let conn_count = field(head.header.u32("conn_count").map(u64::from))?;
        let chunk_count = field(head.header.u32("chunk_count").map(u64::from))?;
        if index_pos == 0 {
            return Err(Error::input(path, format!("{what}: the bag has no index (its recording was interrupted?)"))
                .with_hint("rebuild the index with `rosbag reindex FILE`, then try again"));
        }
        if index_pos < head.next || index_pos > src.size {
            return Err(src.bad(&what, format!("its index_pos {index_pos} is outside the file ({} bytes)", src.size)));
        }

        let mut pos = index_pos;
        let mut connections = Vec::with_capacity(conn_count.min(1024) as usize);
        let mut by_id = HashMap::new();
        for _ in 0..conn_count {
            let r = src.expect(pos, record::OP_CONNECTION, true)?;
            let conn = connection(&r).map_err(|p| src.bad(format!("the connection record at byte {pos}"), p))?;
            if by_id.insert(conn.id, connections.len()).is_some() {
                return Err(src.bad(
                    format!("the connection record at byte {pos} (topic {})", conn.topic),
                    format!("connection id {} appears twice", conn.id),
                ));
            }
            connections.push(conn);
            pos = r.next;
        }

        let mut chunks = Vec::with_capacity(chunk_count.min(1024) as usize);
        for _ in 0..chunk_count {
            let what = format!("the chunk info record at byte {pos}");
            let r = src.expect(pos, record::OP_CHUNK_INFO, true)?;
            let info = chunk_info(&r).map_err(|p| src.bad(&what, p))?;
            if let Some((id, _)) = info.counts.iter().find(|(id, _)| !by_id.contains_key(id)) {
                return Err(
                    src.bad(&what, format!("it counts messages of connection {id}, which the index does not list"))
                );
            }
            if info.pos < head.next || info.pos >= index_pos {
                return Err(src.bad(&what, format!("its chunk_pos {} is outside the chunk area", info.pos)));
            }
            chunks.push(info);
            pos = r.next;
        }
        for c in &mut chunks {
            let r = src.expect(c.pos, record::OP_CHUNK, false)?;
            let what = format!("the chunk record at byte {}", c.pos);
            c.compression = r.header.string("compression").map_err(|p| src.bad(&what, p))?;
            c.uncompressed_size = r.header.u32("size").map_err(|p| src.bad(&what, p))?;
            c.compressed_size = r.data_len;
        }
        Ok(Bag { path: path.to_path_buf(), size: src.size, connections, by_id, chunks })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's size in bytes.
    pub fn size(&self) -> u64 {
        self.size
    }

    /// The connections, in index order.
    pub fn connections(&self) -> &[Connection] {
        &self.connections
    }

    /// The connection with this id.
    pub fn connection(&self, id: u32) -> Option<&Connection> {
        self.by_id.get(&id).map(|&i| &self.connections[i])
    }

    /// The chunks, in index order.
    pub fn chunks(&self) -> &[ChunkInfo] {
        &self.chunks
    }

    /// The messages on `topics` (every topic when empty), in time order; equal times keep their
    /// order in the file. Iteration stops after the first error.
    pub fn messages(&self, topics: &[&str]) -> Messages<'_> {
        let wanted: Option<HashSet<u32>> = (!topics.is_empty())
            .then(|| self.connections.iter().filter(|c| topics.contains(&c.topic.as_str())).map(|c| c.id).collect());
        let mut order: Vec<usize> = (0..self.chunks.len())
            .filter(|&i| wanted.as_ref().is_none_or(|w| self.chunks[i].counts.iter().any(|(id, _)| w.contains(id))))
            .collect();
        order.sort_by_key(|&i| (self.chunks[i].start, self.chunks[i].pos));
        let file = File::open(&self.path).map_err(|e| Some(Error::io(&self.path, e)));
        Messages { bag: self, file, wanted, order, next_chunk: 0, heap: BinaryHeap::new(), done: false }
    }

    /// Reads and decompresses one chunk: its messages (of the wanted connections), in file order.
    fn load_chunk(&self, file: &mut File, chunk: &ChunkInfo, wanted: Option<&HashSet<u32>>) -> Result<Vec<RawMessage>> {
        let mut src = Source { path: &self.path, file, size: self.size };
        let r = src.expect(chunk.pos, record::OP_CHUNK, true)?;
        let mut topics: Vec<&str> =
            chunk.counts.iter().filter_map(|(id, _)| self.connection(*id)).map(|c| c.topic.as_str()).collect();
        topics.dedup();
        let what = format!("the {} chunk at byte {} (topics {})", chunk.compression, chunk.pos, topics.join(", "));
        let data = decompress(&chunk.compression, r.data, chunk.uncompressed_size).map_err(|(p, hint)| {
            let e = src.bad(&what, p);
            if let Some(h) = hint { e.with_hint(h) } else { e }
        })?;
        let mut out = Vec::new();
        let mut at = 0usize;
        while at < data.len() {
            let rec =
                record::record_at(&data, at).map_err(|p| src.bad(format!("the record at offset {at} of {what}"), p))?;
            let op = rec.header.op().map_err(|p| src.bad(format!("the record at offset {at} of {what}"), p))?;
            match op {
                record::OP_CONNECTION => {}
                record::OP_MSG_DATA => {
                    let in_what = |topic: Option<&str>| {
                        let t = topic.map(|t| format!(" (topic {t})")).unwrap_or_default();
                        format!("the message data record at offset {at} of {what}{t}")
                    };
                    let id = rec.header.u32("conn").map_err(|p| src.bad(in_what(None), p))?;
                    let conn = self.connection(id).ok_or_else(|| {
                        src.bad(in_what(None), format!("it names connection {id}, which the index does not list"))
                    })?;
                    let time = rec.header.time("time").map_err(|p| src.bad(in_what(Some(&conn.topic)), p))?;
                    if wanted.is_none_or(|w| w.contains(&id)) {
                        out.push(RawMessage { topic: conn.topic.clone(), conn_id: id, time, data: rec.data.to_vec() });
                    }
                }
                other => {
                    return Err(src.bad(
                        format!("the record at offset {at} of {what}"),
                        format!("a {} record cannot be inside a chunk", op_name(other)),
                    ));
                }
            }
            at = rec.next;
        }
        Ok(out)
    }
}

fn check_magic(src: &mut Source) -> Result<()> {
    let mut head = [0u8; 13];
    let n = (src.size as usize).min(head.len());
    src.read_at(0, &mut head[..n]).map_err(|p| src.bad("the file's first bytes", p))?;
    let head = &head[..n];
    if head == record::MAGIC {
        return Ok(());
    }
    if record::MAGIC.starts_with(head) {
        return Err(Error::input(src.path, format!("the file is truncated: it has only {n} bytes, not a bag header"))
            .with_hint("copy the bag again; the recording may not have started"));
    }
    if head.starts_with(b"#ROSBAG V") {
        let version: String = String::from_utf8_lossy(&head[9..]).chars().take_while(|c| *c != '\n').collect();
        return Err(Error::input(
            src.path,
            format!("this is a ROS bag of format {version}; pepper-kit reads format 2.0"),
        )
        .with_hint(HINT_FORMAT));
    }
    Err(Error::input(src.path, "not a ROS bag: the file does not start with `#ROSBAG V2.0`").with_hint(HINT_FORMAT))
}

fn connection(r: &FileRecord) -> Result<Connection, String> {
    let id = r.header.u32("conn")?;
    let topic = r.header.string("topic")?;
    let ch = Header::parse(&r.data).map_err(|p| format!("its connection header (topic {topic}): {p}"))?;
    let with_topic = |p: String| format!("its connection header (topic {topic}): {p}");
    Ok(Connection {
        id,
        msg_type: ch.string("type").map_err(with_topic)?,
        md5sum: ch.string("md5sum").map_err(with_topic)?,
        message_definition: ch.string("message_definition").map_err(with_topic)?,
        callerid: ch.opt_string("callerid").map_err(with_topic)?,
        latching: ch.get("latching").is_some_and(|v| v == b"1"),
        topic,
    })
}

fn chunk_info(r: &FileRecord) -> Result<ChunkInfo, String> {
    let ver = r.header.u32("ver")?;
    if ver != 1 {
        return Err(format!("chunk info version {ver} is unknown (rosbag writes 1)"));
    }
    let count = r.header.u32("count")? as usize;
    if count.checked_mul(8) != Some(r.data.len()) {
        return Err(format!("it counts {count} connections but holds {} bytes, not {count} x 8", r.data.len()));
    }
    let counts = r
        .data
        .chunks_exact(8)
        .map(|b| (u32::from_le_bytes([b[0], b[1], b[2], b[3]]), u32::from_le_bytes([b[4], b[5], b[6], b[7]])))
        .collect();
    Ok(ChunkInfo {
        pos: r.header.u64("chunk_pos")?,
        start: r.header.time("start_time")?,
        end: r.header.time("end_time")?,
        counts,
        compression: String::new(),
        compressed_size: 0,
        uncompressed_size: 0,
    })
}

/// Decompresses a chunk to exactly `size` bytes; on failure, the problem and maybe a hint.
fn decompress(compression: &str, data: Vec<u8>, size: u32) -> Result<Vec<u8>, (String, Option<String>)> {
    let size = size as usize;
    let limited = |mut r: Box<dyn Read + '_>| -> Result<Vec<u8>, (String, Option<String>)> {
        // Grow with what really comes out, never trusting the declared size for the allocation.
        let mut out = Vec::with_capacity(size.min(16 << 20));
        (&mut r)
            .take(size as u64 + 1)
            .read_to_end(&mut out)
            .map_err(|e| (format!("it does not decompress: {e}"), None))?;
        Ok(out)
    };
    let out = match compression {
        "none" => data,
        "bz2" => limited(Box::new(bzip2::read::BzDecoder::new(data.as_slice())))?,
        "lz4" => limited(Box::new(lz4_flex::frame::FrameDecoder::new(data.as_slice())))?,
        other => {
            return Err((
                format!("its compression '{}' is unknown", other.escape_debug()),
                Some(
                    "pepper-kit reads chunks compressed with none, bz2 or lz4; \
                     recompress the bag with `rosbag compress --lz4 FILE` or `rosbag decompress FILE`"
                        .into(),
                ),
            ));
        }
    };
    if out.len() != size {
        let more = if out.len() > size { "more than" } else { "only" };
        return Err((
            format!("it decompresses to {more} {} bytes, its header says {size}", out.len().min(size + 1)),
            None,
        ));
    }
    Ok(out)
}

/// A loaded chunk's messages still to come (reversed, so the next one is last), keyed by the
/// next one's time and the chunk's place in the read order.
struct Pending {
    key: (Time, usize),
    rest: Vec<RawMessage>,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Pending {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.key.cmp(&other.key)
    }
}

/// The messages of a bag in time order: chunks are loaded in order of their start time, as soon
/// as they may hold the next message, and merged.
pub struct Messages<'a> {
    bag: &'a Bag,
    file: std::result::Result<File, Option<Error>>,
    wanted: Option<HashSet<u32>>,
    order: Vec<usize>,
    next_chunk: usize,
    heap: BinaryHeap<Reverse<Pending>>,
    done: bool,
}

impl Messages<'_> {
    fn fail(&mut self, e: Error) -> Option<Result<RawMessage>> {
        self.done = true;
        Some(Err(e))
    }
}

impl Iterator for Messages<'_> {
    type Item = Result<RawMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        loop {
            let head = self.heap.peek().map(|Reverse(p)| p.key.0);
            if let Some(&i) = self.order.get(self.next_chunk) {
                let chunk = &self.bag.chunks[i];
                if head.is_none_or(|t| chunk.start <= t) {
                    let seq = self.next_chunk;
                    self.next_chunk += 1;
                    let file = match &mut self.file {
                        Ok(f) => f,
                        Err(e) => {
                            let e = e.take().unwrap_or_else(|| Error::input(&self.bag.path, "cannot be opened"));
                            return self.fail(e);
                        }
                    };
                    let loaded = self.bag.load_chunk(file, chunk, self.wanted.as_ref());
                    match loaded {
                        Ok(mut msgs) => {
                            msgs.sort_by_key(|m| m.time);
                            msgs.reverse();
                            if let Some(t) = msgs.last().map(|m| m.time) {
                                self.heap.push(Reverse(Pending { key: (t, seq), rest: msgs }));
                            }
                        }
                        Err(e) => return self.fail(e),
                    }
                    continue;
                }
            }
            let Reverse(mut p) = self.heap.pop()?;
            let m = p.rest.pop()?;
            if let Some(t) = p.rest.last().map(|n| n.time) {
                p.key.0 = t;
                self.heap.push(Reverse(p));
            }
            return Some(Ok(m));
        }
    }
}
