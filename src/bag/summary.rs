//! [`info`]: what `rosbag info` tells about a bag (time span, size, message counts, compression,
//! topics with their types), from the bag's index alone.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{Bag, Time};

/// A bag's summary.
#[derive(Clone, Debug, Serialize)]
pub struct BagInfo {
    pub path: String,
    /// The bag format version (always `2.0`).
    pub version: String,
    /// Seconds from the first to the last message (0 for an empty bag).
    pub duration: f64,
    /// The first message's time, seconds since the epoch.
    pub start: Option<f64>,
    /// The last message's time.
    pub end: Option<f64>,
    /// The file's size in bytes.
    pub size: u64,
    pub messages: u64,
    pub chunks: usize,
    /// Per compression: chunks and bytes.
    pub compression: Vec<CompressionInfo>,
    /// Per topic, sorted by name.
    pub topics: Vec<TopicInfo>,
}

/// The chunks of one compression.
#[derive(Clone, Debug, Serialize, PartialEq, Eq)]
pub struct CompressionInfo {
    /// `none`, `bz2` or `lz4`.
    pub name: String,
    pub chunks: usize,
    /// Bytes in the file.
    pub compressed: u64,
    /// Bytes once decompressed.
    pub uncompressed: u64,
}

/// One topic.
#[derive(Clone, Debug, Serialize, PartialEq, Eq)]
pub struct TopicInfo {
    pub topic: String,
    /// The message type (of its first connection).
    #[serde(rename = "type")]
    pub msg_type: String,
    pub md5sum: String,
    pub messages: u64,
    pub connections: usize,
}

/// Summarises an open bag.
pub fn info(bag: &Bag) -> BagInfo {
    let mut per_conn: BTreeMap<u32, u64> = BTreeMap::new();
    let mut span: Option<(Time, Time)> = None;
    let mut compression: Vec<CompressionInfo> = Vec::new();
    for c in bag.chunks() {
        let n: u64 = c.counts.iter().map(|(_, n)| u64::from(*n)).sum();
        for (id, n) in &c.counts {
            *per_conn.entry(*id).or_default() += u64::from(*n);
        }
        if n > 0 {
            span = Some(match span {
                None => (c.start, c.end),
                Some((s, e)) => (s.min(c.start), e.max(c.end)),
            });
        }
        let entry = match compression.iter_mut().find(|x| x.name == c.compression) {
            Some(x) => x,
            None => {
                compression.push(CompressionInfo {
                    name: c.compression.clone(),
                    chunks: 0,
                    compressed: 0,
                    uncompressed: 0,
                });
                compression.last_mut().expect("just pushed")
            }
        };
        entry.chunks += 1;
        entry.compressed += c.compressed_size;
        entry.uncompressed += u64::from(c.uncompressed_size);
    }
    let mut topics: BTreeMap<&str, TopicInfo> = BTreeMap::new();
    for c in bag.connections() {
        let t = topics.entry(&c.topic).or_insert_with(|| TopicInfo {
            topic: c.topic.clone(),
            msg_type: c.msg_type.clone(),
            md5sum: c.md5sum.clone(),
            messages: 0,
            connections: 0,
        });
        t.messages += per_conn.get(&c.id).copied().unwrap_or(0);
        t.connections += 1;
    }
    let (start, end) = match span {
        Some((s, e)) => (Some(s.as_f64()), Some(e.as_f64())),
        None => (None, None),
    };
    BagInfo {
        path: bag.path().display().to_string(),
        version: "2.0".into(),
        duration: span.map(|(s, e)| (e.as_f64() - s.as_f64()).max(0.0)).unwrap_or(0.0),
        start,
        end,
        size: bag.size(),
        messages: per_conn.values().sum(),
        chunks: bag.chunks().len(),
        compression,
        topics: topics.into_values().collect(),
    }
}
