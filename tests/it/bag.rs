//! ROS1 bags against ROS's own tools: bags written by Python's rosbag (`tests/ros/make_bag.py`,
//! uncompressed, bz2 and lz4) must read back with exactly the connections, times and bytes
//! rosbag reports; bags written by `BagWriter` must be read by Python's rosbag and `rosbag info`;
//! `bag info` on the command line; and mutated bags must give clean errors, never a panic.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use pepper_kit::bag::{Bag, BagWriter, RawMessage, info};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::common;

const PYTHON: &str = "/usr/bin/python3";

struct Fixture {
    compression: &'static str,
    path: PathBuf,
    manifest: Value,
}

fn script() -> PathBuf {
    common::root().join("tests/ros/make_bag.py")
}

/// Fails (never skips) when Debian's ROS Python packages are missing.
fn require_ros() {
    let ok = Command::new(PYTHON)
        .args(["-c", "import rosbag, std_msgs.msg, sensor_msgs.msg"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok,
        "{PYTHON} cannot import rosbag, std_msgs and sensor_msgs: run `bash tests/setup.sh` \
         (it installs python3-rosbag, python3-std-msgs, python3-sensor-msgs from tests/apt-packages.txt)"
    );
}

fn python_json(args: &[&str]) -> Value {
    let o = Command::new(PYTHON).arg(script()).args(args).output().expect("python3 runs");
    assert!(o.status.success(), "make_bag.py {args:?} failed:\n{}", common::stderr(&o));
    serde_json::from_slice(&o.stdout).expect("make_bag.py prints JSON")
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("bag-{}", std::process::id()))
}

/// Bags written by Python's rosbag, once per test run: none, bz2, lz4.
fn fixtures() -> &'static [Fixture] {
    static F: OnceLock<Vec<Fixture>> = OnceLock::new();
    F.get_or_init(|| {
        require_ros();
        let dir = dir();
        // Earlier runs' folders (the target folder is shared): those older than an hour go.
        for e in std::fs::read_dir(env!("CARGO_TARGET_TMPDIR")).into_iter().flatten().flatten() {
            let old = e.metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok());
            if e.file_name().to_string_lossy().starts_with("bag-") && old > Some(Duration::from_secs(3600)) {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
        std::fs::create_dir_all(&dir).unwrap();
        ["none", "bz2", "lz4"]
            .into_iter()
            .map(|c| {
                let path = dir.join(format!("python-{c}.bag"));
                let manifest = python_json(&["write", path.to_str().unwrap(), "--compression", c]);
                Fixture { compression: c, path, manifest }
            })
            .collect()
    })
}

fn sha256(data: &[u8]) -> String {
    Sha256::digest(data).iter().map(|b| format!("{b:02x}")).collect()
}

/// Checks `got` against a manifest's message list.
fn check_messages(bag: &Bag, got: &[RawMessage], want: &[&Value], label: &str) {
    assert_eq!(got.len(), want.len(), "{label}: message count");
    for (i, (m, w)) in got.iter().zip(want).enumerate() {
        let conn = bag.connection(m.conn_id).expect("known connection");
        let have = serde_json::json!({
            "topic": m.topic, "type": conn.msg_type, "md5sum": conn.md5sum, "secs": m.time.secs,
            "nsecs": m.time.nsecs, "len": m.data.len(), "sha256": sha256(&m.data),
        });
        assert_eq!(&have, *w, "{label}: message {i}");
    }
}

fn check_connections(bag: &Bag, manifest: &Value, label: &str) {
    let want = manifest["connections"].as_array().unwrap();
    assert_eq!(bag.connections().len(), want.len(), "{label}: connections");
    for w in want {
        let c = bag.connection(w["id"].as_u64().unwrap() as u32).expect("connection listed");
        let have = serde_json::json!({
            "id": c.id, "topic": c.topic, "type": c.msg_type, "md5sum": c.md5sum,
            "message_definition": c.message_definition, "callerid": c.callerid, "latching": c.latching,
        });
        assert_eq!(&have, w, "{label}: connection {}", c.id);
    }
}

fn rosbag_info_yaml(path: &Path) -> serde_yaml_ng::Value {
    common::require_tool("rosbag", "python3-rosbag");
    let o = Command::new("rosbag").args(["info", "--yaml"]).arg(path).output().expect("rosbag runs");
    assert!(o.status.success(), "rosbag info {} failed:\n{}", path.display(), common::stderr(&o));
    serde_yaml_ng::from_slice(&o.stdout).expect("rosbag info --yaml prints YAML")
}

#[test]
fn bag_reader_matches_python_rosbag() {
    for f in fixtures() {
        let label = format!("{} bag", f.compression);
        let bag = Bag::open(&f.path).unwrap_or_else(|e| panic!("{label}: {e}"));
        check_connections(&bag, &f.manifest, &label);
        assert!(bag.chunks().len() > 20, "{label}: many small chunks");
        assert!(bag.chunks().iter().all(|c| c.compression == f.compression), "{label}: chunk compression");
        let want: Vec<&Value> = f.manifest["messages"].as_array().unwrap().iter().collect();
        assert_eq!(want.len(), 320);
        let got: Vec<RawMessage> = bag.messages(&[]).collect::<Result<_, _>>().unwrap();
        check_messages(&bag, &got, &want, &label);
        // A topic filter keeps the others' order.
        let topics = ["/chatter", "/camera/color/camera_info"];
        let got: Vec<RawMessage> = bag.messages(&topics).collect::<Result<_, _>>().unwrap();
        let want_some: Vec<&Value> =
            want.iter().copied().filter(|w| topics.contains(&w["topic"].as_str().unwrap())).collect();
        check_messages(&bag, &got, &want_some, &format!("{label}, two topics"));

        // The summary agrees with `rosbag info` (whose start is its first chunk's, not the first
        // message's, when a bag was written out of order: ours is the first message's).
        let i = info(&bag);
        let y = rosbag_info_yaml(&f.path);
        assert_eq!(i.messages, y["messages"].as_u64().unwrap(), "{label}: messages");
        assert_eq!(i.size, y["size"].as_u64().unwrap(), "{label}: size");
        assert_eq!(i.compression.len(), 1);
        assert_eq!(i.compression[0].name, y["compression"].as_str().unwrap(), "{label}: compression");
        if f.compression != "none" {
            assert_eq!(i.compression[0].uncompressed, y["uncompressed"].as_u64().unwrap(), "{label}: uncompressed");
            assert_eq!(i.compression[0].compressed, y["compressed"].as_u64().unwrap(), "{label}: compressed");
        }
        assert!((i.end.unwrap() - y["end"].as_f64().unwrap()).abs() < 1e-6, "{label}: end");
        let first = &want[0];
        let t0 = first["secs"].as_f64().unwrap() + first["nsecs"].as_f64().unwrap() * 1e-9;
        assert!((i.start.unwrap() - t0).abs() < 1e-6, "{label}: start");
        let ytopics = y["topics"].as_sequence().unwrap();
        assert_eq!(i.topics.len(), ytopics.len());
        for (t, yt) in i.topics.iter().zip(ytopics) {
            assert_eq!(t.topic, yt["topic"].as_str().unwrap());
            assert_eq!(t.msg_type, yt["type"].as_str().unwrap());
            assert_eq!(t.messages, yt["messages"].as_u64().unwrap());
            assert_eq!(t.connections, 1);
        }
    }
}

#[test]
fn bag_writer_output_is_read_by_python_rosbag() {
    let src_fixture = fixtures().iter().find(|f| f.compression == "lz4").unwrap();
    let src = Bag::open(&src_fixture.path).unwrap();
    let out = dir().join("written-by-pepper-kit.bag");
    let mut w = BagWriter::create(&out).unwrap();
    w.set_chunk_threshold(4096);
    for c in src.connections() {
        let id = w.add_connection(&c.topic, &c.msg_type, &c.md5sum, &c.message_definition);
        assert_eq!(id, c.id);
        w.set_publisher(id, c.callerid.as_deref(), c.latching).unwrap();
    }
    for m in src.messages(&[]) {
        let m = m.unwrap();
        w.write(m.conn_id, m.time, &m.data).unwrap();
    }
    assert_eq!(w.finish().unwrap(), out);

    // Python's rosbag reads exactly what was written (read_messages raw and deserialized).
    let manifest = python_json(&["read", out.to_str().unwrap()]);
    assert_eq!(manifest, src_fixture.manifest, "Python's rosbag reads our bag as the original");
    // `rosbag info` accepts it.
    let y = rosbag_info_yaml(&out);
    assert_eq!(y["messages"].as_u64(), Some(320));
    assert_eq!(y["indexed"].as_bool(), Some(true));
    assert_eq!(y["compression"].as_str(), Some("none"));
    let o = Command::new("rosbag").args(["info"]).arg(&out).output().unwrap();
    assert!(o.status.success() && common::stdout(&o).contains("/chatter"), "{}", common::stderr(&o));
    // And our reader reads it back the same.
    let bag = Bag::open(&out).unwrap();
    check_connections(&bag, &src_fixture.manifest, "our bag");
    let got: Vec<RawMessage> = bag.messages(&[]).collect::<Result<_, _>>().unwrap();
    let want: Vec<&Value> = src_fixture.manifest["messages"].as_array().unwrap().iter().collect();
    check_messages(&bag, &got, &want, "our bag");
}

#[test]
fn bag_info_command_prints_a_table_and_json() {
    let f = fixtures().iter().find(|f| f.compression == "bz2").unwrap();
    let path = f.path.to_str().unwrap();
    let o = common::run(&["bag", "info", path]);
    assert_eq!(common::code(&o), 0, "{}", common::stderr(&o));
    let text = common::stdout(&o);
    for want in ["messages:    320", "compression: bz2", "/camera/color/image_raw", "sensor_msgs/CameraInfo"] {
        assert!(text.contains(want), "missing {want:?} in:\n{text}");
    }
    let o = common::run(&["--json", "bag", "info", path]);
    assert_eq!(common::code(&o), 0, "{}", common::stderr(&o));
    let j = &common::json_lines(&o)[0];
    assert_eq!(j["messages"], 320);
    assert_eq!(j["version"], "2.0");
    assert_eq!(j["compression"][0]["name"], "bz2");
    assert_eq!(j["topics"].as_array().unwrap().len(), 3);
    assert_eq!(j["topics"][2]["topic"], "/chatter");
    assert_eq!(j["topics"][2]["type"], "std_msgs/String");
    assert_eq!(j["topics"][2]["messages"], 160);

    // Not a bag: exit 2, the file and what to do.
    let o = common::run(&["--json", "bag", "info", "README.md"]);
    assert_eq!(common::code(&o), 2);
    let j = &common::json_lines(&o)[0];
    assert!(j["error"].as_str().unwrap().contains("README.md: not a ROS bag"), "{j}");
    assert!(j["hint"].as_str().unwrap().contains("format 2.0"), "{j}");
}

/// Offsets of the length fields of the records (and header fields) in `buf` from `pos`, the
/// record starts, and the data ranges of chunk records.
fn layout(
    buf: &[u8],
    mut pos: usize,
    lens: &mut Vec<usize>,
    starts: &mut Vec<usize>,
    chunks: &mut Vec<(usize, usize)>,
) {
    let u32_at = |p: usize| buf.get(p..p + 4).map(|b| u32::from_le_bytes(b.try_into().unwrap()) as usize);
    while let Some(hlen) = u32_at(pos) {
        starts.push(pos);
        lens.push(pos);
        let h = pos + 4;
        let mut f = h;
        while f < h + hlen {
            lens.push(f);
            f += 4 + u32_at(f).unwrap();
        }
        let header = &buf[h..h + hlen];
        let Some(dlen) = u32_at(h + hlen) else { break };
        lens.push(h + hlen);
        let d = h + hlen + 4;
        if header.windows(4).any(|w| w == b"op=\x05") {
            chunks.push((d, d + dlen));
            if header.windows(16).any(|w| w == b"compression=none") {
                layout(&buf[..d + dlen], d, lens, starts, chunks);
            }
        }
        pos = d + dlen;
    }
}

#[test]
fn bag_reader_survives_fuzzed_bags() {
    struct Base {
        bytes: Vec<u8>,
        lens: Vec<usize>,
        starts: Vec<usize>,
        chunks: Vec<(usize, usize)>,
    }
    let bases: Vec<Base> = fixtures()
        .iter()
        .map(|f| {
            let bytes = std::fs::read(&f.path).unwrap();
            let (mut lens, mut starts, mut chunks) = (Vec::new(), Vec::new(), Vec::new());
            layout(&bytes, 13, &mut lens, &mut starts, &mut chunks);
            assert!(chunks.len() > 20 && lens.len() > 100, "the layout scan found the records");
            Base { bytes, lens, starts, chunks }
        })
        .collect();
    let path = dir().join("fuzzed.bag");
    let name = path.display().to_string();
    let mut rng = StdRng::seed_from_u64(0x0b16_ba95);
    let (max_runs, budget) = (4000usize, Duration::from_secs(18));
    let started = Instant::now();
    let (mut runs, mut opened, mut read_all, mut panics) = (0usize, 0usize, 0usize, Vec::new());
    while runs < max_runs && started.elapsed() < budget {
        let base = &bases[runs % bases.len()];
        let mut b = base.bytes.clone();
        let mut what = Vec::new();
        for _ in 0..rng.random_range(1..=3) {
            let len = b.len().max(1);
            match rng.random_range(0..7) {
                0 => {
                    let at = rng.random_range(0..len);
                    if let Some(x) = b.get_mut(at) {
                        *x ^= 1 << rng.random_range(0..8);
                    }
                    what.push(format!("flip@{at}"));
                }
                1 => {
                    let at = rng.random_range(0..len);
                    for x in b.iter_mut().skip(at).take(rng.random_range(1..9)) {
                        *x = rng.random();
                    }
                    what.push(format!("overwrite@{at}"));
                }
                2 => {
                    let to = rng.random_range(0..len);
                    b.truncate(to);
                    what.push(format!("truncate@{to}"));
                }
                3 | 4 => {
                    let at = base.lens[rng.random_range(0..base.lens.len())];
                    let v: u32 = match rng.random_range(0..5) {
                        0 => u32::MAX,
                        1 => u32::MAX - 3,
                        2 => 0x7fff_ffff,
                        3 => b.len() as u32 + 1,
                        _ => rng.random(),
                    };
                    if at + 4 <= b.len() {
                        b[at..at + 4].copy_from_slice(&v.to_le_bytes());
                    }
                    what.push(format!("length@{at}={v}"));
                }
                5 => {
                    let (s, e) = base.chunks[rng.random_range(0..base.chunks.len())];
                    let e = e.min(b.len());
                    let s = s.min(e);
                    let from = rng.random_range(s..=e);
                    b[from..e].fill(0);
                    what.push(format!("zero-chunk@{from}..{e}"));
                }
                _ => {
                    let to = base.starts[rng.random_range(0..base.starts.len())] + rng.random_range(0..12);
                    b.truncate(to);
                    what.push(format!("truncate-record@{to}"));
                }
            }
        }
        std::fs::write(&path, &b).unwrap();
        runs += 1;
        let outcome = std::panic::catch_unwind(|| match Bag::open(&path) {
            Err(e) => (false, false, Some(e)),
            Ok(bag) => {
                let _ = info(&bag);
                let err = bag.messages(&[]).find_map(|m| m.err());
                (true, err.is_none(), err)
            }
        });
        match outcome {
            Err(_) => {
                let keep = dir().join(format!("fuzz-panic-{runs}.bag"));
                std::fs::write(&keep, &b).unwrap();
                panics.push(format!("{} ({:?})", keep.display(), what));
            }
            Ok((o, all, err)) => {
                opened += o as usize;
                read_all += all as usize;
                if let Some(e) = err {
                    let text = e.to_string();
                    assert!(text.contains(&name), "the error names the file ({what:?}): {text}");
                    assert_eq!(e.exit_code(), 2, "a damaged bag is bad input ({what:?}): {text}");
                    assert!(e.hint().is_some(), "the error says what to do ({what:?}): {text}");
                }
            }
        }
    }
    println!(
        "bag fuzz: {runs} executions in {:.1} s, {opened} opened, {read_all} read to the end, {} panics",
        started.elapsed().as_secs_f64(),
        panics.len()
    );
    assert!(panics.is_empty(), "the reader panicked on: {panics:#?}");
    assert!(runs >= 1000, "only {runs} executions ran in the time budget");
}
