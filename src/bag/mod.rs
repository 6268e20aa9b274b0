//! ROS1 bag files, format 2.0 (what `rosbag record` writes since ROS Groovy).
//!
//! - [`Bag`] reads one: the bag header, the connections and chunk infos of its index, then the
//!   messages chunk by chunk (compression `none`, `bz2` or `lz4`), merged into time order like
//!   Python's `rosbag.Bag.read_messages`. A corrupt, truncated or foreign file is an
//!   [`Error::BadInput`](crate::Error::BadInput) naming the file, the record and its byte offset;
//!   the reader never panics and never allocates more than the file (or a chunk's declared size)
//!   holds.
//! - [`BagWriter`] writes one (uncompressed chunks with their index, like `rosbag`), into a
//!   temporary file renamed into place by [`BagWriter::finish`].
//! - [`info`] summarises a bag like `rosbag info`.
//!
//! Submodules: `record` (the record layer), `reader`, `writer`, `summary` (`info`).

mod reader;
mod record;
mod summary;
mod writer;

use serde::Serialize;

pub use reader::{Bag, ChunkInfo, Messages};
pub use summary::{BagInfo, CompressionInfo, TopicInfo, info};
pub use writer::BagWriter;

/// A ROS time: seconds and nanoseconds since the epoch (ordered by seconds, then nanoseconds).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct Time {
    pub secs: u32,
    pub nsecs: u32,
}

impl Time {
    pub fn new(secs: u32, nsecs: u32) -> Self {
        Time { secs, nsecs }
    }

    /// Seconds as a float.
    pub fn as_f64(self) -> f64 {
        self.secs as f64 + self.nsecs as f64 * 1e-9
    }
}

/// A connection: one publisher's topic and message type, from its connection record.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Connection {
    /// The connection id the message records refer to.
    pub id: u32,
    pub topic: String,
    /// The message type, e.g. `sensor_msgs/Image`.
    #[serde(rename = "type")]
    pub msg_type: String,
    pub md5sum: String,
    /// The full message definition (with its dependencies), as `gendeps --cat` prints it.
    pub message_definition: String,
    /// The publishing node, when recorded.
    pub callerid: Option<String>,
    /// Whether the publisher latched the topic.
    pub latching: bool,
}

/// One message as stored: its connection, receive time and serialized body.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawMessage {
    pub topic: String,
    pub conn_id: u32,
    pub time: Time,
    /// The serialized ROS message (without a length prefix).
    pub data: Vec<u8>,
}

#[cfg(test)]
mod tests;
