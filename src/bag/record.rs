//! The record layer of the ROS bag 2.0 format: op codes, record headers (`name=value` fields),
//! little-endian field values, splitting a buffer into records, and writing records.
//!
//! Everything here is bounds-checked and returns a plain problem text (`Err(String)`): the
//! reader adds the file, the byte offset and the record kind around it.

use super::Time;

/// The first bytes of a ROS bag 2.0 file.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// The size rosbag pads the bag header record to (header plus data, without the two lengths).
pub const BAG_HEADER_LEN: usize = 4096;

pub const OP_MSG_DATA: u8 = 0x02;
pub const OP_BAG_HEADER: u8 = 0x03;
pub const OP_INDEX_DATA: u8 = 0x04;
pub const OP_CHUNK: u8 = 0x05;
pub const OP_CHUNK_INFO: u8 = 0x06;
pub const OP_CONNECTION: u8 = 0x07;

/// The name of a record kind, for messages.
pub fn op_name(op: u8) -> String {
    match op {
        OP_MSG_DATA => "message data".into(),
        OP_BAG_HEADER => "bag header".into(),
        OP_INDEX_DATA => "index data".into(),
        OP_CHUNK => "chunk".into(),
        OP_CHUNK_INFO => "chunk info".into(),
        OP_CONNECTION => "connection".into(),
        other => format!("unknown (op 0x{other:02x})"),
    }
}

/// The fields of a record header (or of a connection header), in file order.
#[derive(Debug, Default, Clone)]
pub struct Header {
    fields: Vec<(String, Vec<u8>)>,
}

impl Header {
    /// Parses `len name=value` fields filling `bytes` exactly.
    pub fn parse(bytes: &[u8]) -> Result<Header, String> {
        let mut fields = Vec::new();
        let mut pos = 0usize;
        while pos < bytes.len() {
            let len = read_u32(bytes, pos).ok_or_else(|| format!("a header field length is cut at byte {pos}"))?;
            let start = pos + 4;
            let end = start
                .checked_add(len as usize)
                .filter(|&e| e <= bytes.len())
                .ok_or_else(|| format!("a header field of {len} bytes runs past the header's {} bytes", bytes.len()))?;
            let field = &bytes[start..end];
            let eq = field
                .iter()
                .position(|&b| b == b'=')
                .ok_or_else(|| format!("header field '{}' has no '='", String::from_utf8_lossy(field)))?;
            let name = std::str::from_utf8(&field[..eq])
                .map_err(|_| format!("header field name '{}' is not text", String::from_utf8_lossy(&field[..eq])))?;
            fields.push((name.to_string(), field[eq + 1..].to_vec()));
            pos = end;
        }
        Ok(Header { fields })
    }

    /// The raw value of a field.
    pub fn get(&self, name: &str) -> Option<&[u8]> {
        self.fields.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_slice())
    }

    fn fixed<const N: usize>(&self, name: &str) -> Result<[u8; N], String> {
        let v = self.get(name).ok_or_else(|| format!("the '{name}' field is missing"))?;
        v.try_into().map_err(|_| format!("the '{name}' field has {} bytes, not {N}", v.len()))
    }

    /// The record's op code.
    pub fn op(&self) -> Result<u8, String> {
        Ok(self.fixed::<1>("op")?[0])
    }

    pub fn u32(&self, name: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.fixed(name)?))
    }

    pub fn u64(&self, name: &str) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.fixed(name)?))
    }

    pub fn time(&self, name: &str) -> Result<Time, String> {
        let b: [u8; 8] = self.fixed(name)?;
        Ok(time_from(&b))
    }

    /// A text field (UTF-8).
    pub fn string(&self, name: &str) -> Result<String, String> {
        let v = self.get(name).ok_or_else(|| format!("the '{name}' field is missing"))?;
        String::from_utf8(v.to_vec()).map_err(|_| format!("the '{name}' field is not UTF-8 text"))
    }

    /// A text field that may be absent.
    pub fn opt_string(&self, name: &str) -> Result<Option<String>, String> {
        match self.get(name) {
            None => Ok(None),
            Some(_) => self.string(name).map(Some),
        }
    }
}

/// A little-endian u32 at `pos`, if the buffer holds it.
pub fn read_u32(buf: &[u8], pos: usize) -> Option<u32> {
    let b = buf.get(pos..pos.checked_add(4)?)?;
    Some(u32::from_le_bytes(b.try_into().ok()?))
}

/// A ROS time from its 8 bytes (seconds then nanoseconds).
pub fn time_from(b: &[u8; 8]) -> Time {
    Time { secs: u32::from_le_bytes([b[0], b[1], b[2], b[3]]), nsecs: u32::from_le_bytes([b[4], b[5], b[6], b[7]]) }
}

/// One record inside a buffer (a decompressed chunk).
#[derive(Debug)]
pub struct Slice<'a> {
    pub header: Header,
    pub data: &'a [u8],
    /// Where the next record starts.
    pub next: usize,
}

/// The record starting at `pos` of `buf`.
pub fn record_at(buf: &[u8], pos: usize) -> Result<Slice<'_>, String> {
    let hlen = read_u32(buf, pos).ok_or("the header length is cut off")? as usize;
    let hstart = pos + 4;
    let hend = hstart
        .checked_add(hlen)
        .filter(|&e| e <= buf.len())
        .ok_or_else(|| format!("its header length {hlen} runs past the end ({} bytes left)", buf.len() - hstart))?;
    let header = Header::parse(&buf[hstart..hend])?;
    let dlen = read_u32(buf, hend).ok_or("the data length is cut off")? as usize;
    let dstart = hend + 4;
    let dend = dstart
        .checked_add(dlen)
        .filter(|&e| e <= buf.len())
        .ok_or_else(|| format!("its data length {dlen} runs past the end ({} bytes left)", buf.len() - dstart))?;
    Ok(Slice { header, data: &buf[dstart..dend], next: dend })
}

/// Header bytes (without the length prefix) of `fields`.
pub fn header_bytes(fields: &[(&str, &[u8])]) -> Vec<u8> {
    let mut out = Vec::new();
    for (name, value) in fields {
        let len = (name.len() + 1 + value.len()) as u32;
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.push(b'=');
        out.extend_from_slice(value);
    }
    out
}

/// A whole record: header length, header, data length, data.
pub fn record_bytes(fields: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
    let header = header_bytes(fields);
    let mut out = Vec::with_capacity(8 + header.len() + data.len());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out
}

/// The 8 bytes of a ROS time.
pub fn time_bytes(t: Time) -> [u8; 8] {
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&t.secs.to_le_bytes());
    b[4..].copy_from_slice(&t.nsecs.to_le_bytes());
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bag_header_fields_round_trip() {
        let rec = record_bytes(&[("op", &[OP_CONNECTION]), ("conn", &7u32.to_le_bytes()), ("topic", b"/a=b")], b"xy");
        let r = record_at(&rec, 0).unwrap();
        assert_eq!(r.header.op().unwrap(), OP_CONNECTION);
        assert_eq!(r.header.u32("conn").unwrap(), 7);
        assert_eq!(r.header.string("topic").unwrap(), "/a=b");
        assert_eq!(r.data, b"xy");
        assert_eq!(r.next, rec.len());
        assert!(r.header.u64("conn").unwrap_err().contains("not 8"));
        assert!(record_at(&rec[..rec.len() - 1], 0).unwrap_err().contains("runs past the end"));
    }
}
