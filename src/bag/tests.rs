//! Unit tests of the bag reader and writer on bags the writer makes (the integration tests
//! check both against Python's rosbag).

use super::*;

fn string_msg(s: &str) -> Vec<u8> {
    let mut v = (s.len() as u32).to_le_bytes().to_vec();
    v.extend_from_slice(s.as_bytes());
    v
}

/// A bag with two topics, times written slightly out of order, in many small chunks.
fn sample(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("sample.bag");
    let mut w = BagWriter::create(&path).unwrap();
    w.set_chunk_threshold(300);
    let a = w.add_connection("/a", "std_msgs/String", "992ce8a1687cec8c8bd883ec73ca41d1", "string data\n");
    let b = w.add_connection("/b", "std_msgs/String", "992ce8a1687cec8c8bd883ec73ca41d1", "string data\n");
    w.set_publisher(b, Some("/talker"), true).unwrap();
    for i in 0..100u32 {
        // pairs swapped: 1, 0, 3, 2, ...
        let k = i ^ 1;
        let conn = if k % 3 == 0 { b } else { a };
        w.write(conn, Time::new(100 + k / 10, (k % 10) * 100_000_000), &string_msg(&format!("m{k}"))).unwrap();
    }
    assert_eq!(w.finish().unwrap(), path);
    path
}

#[test]
fn bag_writer_output_reads_back_in_time_order() {
    let dir = tempfile::tempdir().unwrap();
    let path = sample(dir.path());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file is left");
    let bag = Bag::open(&path).unwrap();
    assert_eq!(bag.connections().len(), 2);
    let b = &bag.connections()[1];
    assert_eq!((b.topic.as_str(), b.callerid.as_deref(), b.latching), ("/b", Some("/talker"), true));
    assert!(bag.chunks().len() > 5);
    let all: Vec<RawMessage> = bag.messages(&[]).collect::<Result<_, _>>().unwrap();
    assert_eq!(all.len(), 100);
    for (k, m) in all.iter().enumerate() {
        assert_eq!(m.data, string_msg(&format!("m{k}")));
        assert_eq!(m.time, Time::new(100 + k as u32 / 10, (k as u32 % 10) * 100_000_000));
    }
    let only_b: Vec<RawMessage> = bag.messages(&["/b"]).collect::<Result<_, _>>().unwrap();
    assert_eq!(only_b.len(), 34);
    assert!(only_b.iter().all(|m| m.topic == "/b" && m.conn_id == 1));
    let i = info(&bag);
    assert_eq!(i.messages, 100);
    assert_eq!(i.topics.iter().map(|t| t.messages).collect::<Vec<_>>(), vec![66, 34]);
    assert_eq!(i.start, Some(100.0));
    assert!((i.duration - 9.9).abs() < 1e-9);
    assert_eq!(i.compression[0].name, "none");
}

#[test]
fn bag_reader_refuses_foreign_and_damaged_files_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let path = sample(dir.path());
    let good = std::fs::read(&path).unwrap();
    let bad = dir.path().join("bad.bag");
    let err = |bytes: &[u8]| {
        std::fs::write(&bad, bytes).unwrap();
        let e = match Bag::open(&bad) {
            Err(e) => e,
            Ok(bag) => bag.messages(&[]).find_map(|m| m.err()).expect("an error"),
        };
        assert_eq!(e.exit_code(), 2);
        assert!(e.hint().is_some(), "{e}");
        let text = e.to_string();
        assert!(text.contains("bad.bag"), "{text}");
        text
    };
    assert!(err(b"#ROSBAG V1.2\nxxxxxxxx").contains("format 1.2"));
    assert!(err(b"PK\x03\x04 not a bag").contains("not a ROS bag"));
    assert!(err(b"#ROSB").contains("truncated"));
    assert!(err(&good[..good.len() - 10]).contains("runs past the end"));
    assert!(err(&good[..5000]).contains("outside the file"));
    // The first chunk's compression renamed to something unknown.
    let at = good.windows(16).position(|w| w == b"compression=none").unwrap();
    let mut unknown = good.clone();
    unknown[at + 12..at + 16].copy_from_slice(b"zstd");
    let text = err(&unknown);
    assert!(text.contains("compression 'zstd' is unknown") && text.contains("chunk at byte 4117"), "{text}");
    // No index (an interrupted recording).
    let mut noindex = good.clone();
    let at = noindex.windows(10).position(|w| w == b"index_pos=").unwrap() + 10;
    noindex[at..at + 8].fill(0);
    assert!(err(&noindex).contains("no index"));
}

#[test]
fn bag_writer_dropped_unfinished_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = BagWriter::create(dir.path().join("x.bag")).unwrap();
    let c = w.add_connection("/a", "std_msgs/String", "992ce8a1687cec8c8bd883ec73ca41d1", "string data\n");
    w.write(c, Time::new(1, 0), &string_msg("hi")).unwrap();
    assert!(w.write(9, Time::new(1, 0), b"").is_err());
    drop(w);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn bag_writer_empty_bag_reads_back_empty() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.bag");
    let mut w = BagWriter::create(&path).unwrap();
    w.add_connection("/a", "std_msgs/String", "992ce8a1687cec8c8bd883ec73ca41d1", "string data\n");
    w.finish().unwrap();
    let bag = Bag::open(&path).unwrap();
    assert_eq!((bag.connections().len(), bag.chunks().len()), (1, 0));
    assert_eq!(bag.messages(&[]).count(), 0);
    let i = info(&bag);
    assert_eq!((i.messages, i.start, i.duration), (0, None, 0.0));
    assert_eq!(i.topics[0].messages, 0);
}
