//! `perceive --bag` on bags written by Python's rosbag (tests/ros/scene_bag.py) from the scene
//! of tests/it/ros_scene.rs: a real photo before a plane whose geometry gives the truth. The
//! people must be the photo's, on the plane and facing its way, with 16UC1 and 32FC1 depth,
//! aligned and unaligned, from uncompressed, bz2 and lz4 bags; `--out-bag` must be a bag ROS's
//! own rosbag reads with the generated classes; bad bags must get clear errors, never panics.

use std::path::Path;
use std::process::{Command, Output};

use roslibrust::RosMessageType;
use serde_json::Value;

use super::common::{code, json_lines, root, run, stderr};
use super::ros_scene::{
    Plane, angle_diff_deg, detected, faces_like_the_photo, quaternion_yaw_deg, scene_dir, surface, xyz,
};
use super::rosenv::{python_msgs, serial};
use pepper_kit::bag::{BagWriter, Time};
use pepper_kit::ros::msgs::people_det_msgs;

const PLANE: Plane = Plane { yaw_deg: 30.0, distance_m: 2.5 };

/// `scene_bag.py ARGS` with the generated message classes; its JSON output.
fn scene_bag(args: &[&str]) -> Value {
    let o = Command::new("/usr/bin/python3")
        .env("PYTHONPATH", python_msgs())
        .arg(root().join("tests/ros/scene_bag.py"))
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "scene_bag.py {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("scene_bag.py prints JSON")
}

/// Writes a bag of the scene in `scene` to `out` with the extra `scene_bag.py write` flags.
fn write_bag(scene: &Path, out: &Path, flags: &[&str]) -> Value {
    let mut args = vec!["write", scene.to_str().unwrap(), out.to_str().unwrap()];
    args.extend(flags);
    scene_bag(&args)
}

fn perceive(bag: &Path, flags: &[&str]) -> Output {
    let mut args = vec!["perceive", "--json", "--bag", bag.to_str().unwrap()];
    args.extend(flags);
    run(&args)
}

/// The FrameState lines and the summary of a `perceive --bag --json` run.
fn frames_and_summary(o: &Output) -> (Vec<Value>, Value) {
    assert_eq!(code(o), 0, "perceive --bag failed: {}", stderr(o));
    let lines = json_lines(o);
    let summary = lines.iter().find_map(|l| l.get("summary")).cloned().expect("a summary line");
    (lines.into_iter().filter(|l| l.get("people").is_some()).collect(), summary)
}

/// The worst position error (m) and torso yaw error (degrees) of a frame's people, asserting
/// they are within 3 cm of the plane and 5 degrees of its facing.
fn check_people(frame: &Value, label: &str) -> (f64, f64) {
    let facing = PLANE.facing_yaw_deg();
    let (mut pos_err, mut yaw_err) = (0f64, 0f64);
    for p in frame["people"].as_array().unwrap() {
        let pos = xyz(&p["position"]);
        let d = PLANE.distance_from(surface(pos)).abs();
        assert!(d < 0.03, "{label}: position {pos:?} is {d:.3} m off the plane");
        let torso = p["torso_yaw_deg"].as_f64().unwrap_or_else(|| panic!("{label}: torso unknown: {p}"));
        let e = angle_diff_deg(torso, facing);
        assert!(faces_like_the_photo(torso, facing), "{label}: torso yaw {torso:.1} (the plane faces {facing:.1})");
        (pos_err, yaw_err) = (pos_err.max(d), yaw_err.max(e));
    }
    (pos_err, yaw_err)
}

/// 16UC1 (bz2) and 32FC1 (lz4) aligned depth and unaligned 16UC1 depth (uncompressed) give the
/// photo's people on the plane, facing its way; a 1000x unit mix-up would put them 2.5 km away.
#[test]
fn perceive_bag_tracks_the_photo_people_for_every_depth_kind() {
    let _one = serial();
    let scene = scene_dir(PLANE);
    let people = detected();
    assert!(people.len() >= 2, "zidane.jpg has two people: {people:?}");
    let dir = tempfile::tempdir().unwrap();
    let mut positions: Vec<Vec<[f64; 3]>> = Vec::new();
    for (label, flags, mode) in [
        ("16UC1 bz2", &["--depth-encoding", "16UC1", "--compression", "bz2"][..], "aligned"),
        ("32FC1 lz4", &["--depth-encoding", "32FC1", "--compression", "lz4"][..], "aligned"),
        ("unaligned 16UC1", &["--unaligned", "--depth-encoding", "16UC1"][..], "unaligned"),
    ] {
        let bag = dir.path().join(format!("{}.bag", label.replace(' ', "_")));
        write_bag(scene.path(), &bag, flags);
        let (frames, summary) = frames_and_summary(&perceive(&bag, &["--depth-mode", mode]));
        assert_eq!(frames.len(), 12, "{label}: every pair is processed: {summary}");
        assert_eq!(summary["pairs_processed"], 12, "{label}: {summary}");
        assert_eq!(summary["messages_refused"], 0, "{label}: {summary}");
        assert_eq!(summary["frames_dropped"], 0, "{label}: {summary}");
        // The stamps are the images' own (1/10 s apart from BASE + 0.1 s).
        let stamp = frames[0]["stamp"].as_f64().unwrap();
        assert!((stamp - 1_700_000_000.1).abs() < 1e-6, "{label}: stamp {stamp}");
        let last = frames.last().unwrap();
        assert_eq!(last["people"].as_array().unwrap().len(), people.len(), "{label}: everyone detected is tracked");
        let (pos_err, yaw_err) = check_people(last, label);
        eprintln!(
            "{label}: {} people, worst plane distance {pos_err:.4} m, torso yaw {yaw_err:.2} deg from the plane's (not the photo's) facing",
            people.len()
        );
        let mut got: Vec<[f64; 3]> = last["people"].as_array().unwrap().iter().map(|p| xyz(&p["position"])).collect();
        got.sort_by(|a, b| a[1].total_cmp(&b[1]));
        positions.push(got);
    }
    // Unaligned depth, registered per keypoint, places people where aligned depth does.
    for (a, b) in positions[0].iter().zip(&positions[2]) {
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        eprintln!("aligned vs unaligned: {d:.4} m");
        assert!(d < 0.02, "aligned {a:?} and unaligned {b:?} differ by {d:.3} m");
    }
}

/// `--out-bag` holds every input message on its original connection and the output topics;
/// ROS's rosbag reads it, and /humans/fov deserializes with the generated people_det_msgs
/// class (right MD5 sum) giving the people of the JSON lines, stamped at the colour bag time.
#[test]
fn perceive_out_bag_is_read_by_python_rosbag() {
    let _one = serial();
    let scene = scene_dir(PLANE);
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.bag");
    let written = write_bag(scene.path(), &input, &["--unaligned", "--depth-encoding", "32FC1"]);
    let out = dir.path().join("out.bag");
    std::fs::write(&out, "an old file, replaced at the end").unwrap();
    let o = perceive(&input, &["--depth-mode", "unaligned", "--out-bag", out.to_str().unwrap()]);
    let (frames, summary) = frames_and_summary(&o);
    assert_eq!(frames.len(), 12, "{summary}");
    let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(leftovers.len(), 2, "no temporary file is left: {leftovers:?}");

    let read = scene_bag(&["read", out.to_str().unwrap()]);
    // The input topics are all still there, with their counts and connections.
    for (topic, n) in written["topics"].as_object().unwrap() {
        assert_eq!(&read["counts"][topic], n, "{topic}: {read}");
    }
    let ext = &read["connections"]["/camera/extrinsics/depth_to_color"];
    assert_eq!(ext["latching"], true, "the latched extrinsics stay latched: {ext}");
    assert_eq!(ext["callerid"], "/camera/realsense2_camera");
    assert_eq!(read["connections"]["/camera/color/image_raw"]["type"], "sensor_msgs/Image");
    // The outputs.
    let md5 = people_det_msgs::HumanDetectionFovArray::DESCRIPTION.md5sum;
    assert_eq!(read["class_md5"], md5);
    let fov_conn = &read["connections"]["/humans/fov"];
    assert_eq!(
        (fov_conn["type"].as_str(), fov_conn["md5sum"].as_str()),
        (Some("people_det_msgs/HumanDetectionFovArray"), Some(md5))
    );
    for topic in ["/humans/bodies/tracked", "/tf", "/pepper_kit/markers", "/pepper_kit/turned_away"] {
        assert!(read["counts"][topic].as_u64().unwrap_or(0) > 0, "nothing on {topic}: {}", read["counts"]);
    }
    let counts = read["counts"].as_object().unwrap();
    let bodies = counts.keys().filter(|t| t.starts_with("/humans/bodies/b") && t.ends_with("/skeleton2d")).count();
    let positions = counts.keys().filter(|t| t.starts_with("/humans/bodies/b") && t.ends_with("/position")).count();
    assert!(bodies >= 2 && positions == bodies, "{counts:?}");
    // /humans/fov: one message per frame, the same people and positions as the JSON lines.
    let fov = read["fov"].as_array().unwrap();
    assert_eq!(fov.len(), frames.len());
    let mut worst = 0f64;
    for (m, f) in fov.iter().zip(&frames) {
        assert_eq!(m["md5sum"], md5);
        let stamp = f["stamp"].as_f64().unwrap();
        assert!(
            (m["stamp"].as_f64().unwrap() - stamp).abs() < 1e-6 && (m["time"].as_f64().unwrap() - stamp).abs() < 1e-6
        );
        assert_eq!(m["frame_id"], "camera_link");
        let (mp, fp) = (m["people"].as_array().unwrap(), f["people"].as_array().unwrap());
        assert_eq!(mp.len(), fp.len());
        for (a, b) in mp.iter().zip(fp) {
            assert_eq!(a["person_ID"], b["id"]);
            let (pa, pb) = (xyz(&a["position"]), xyz(&b["position"]));
            for i in 0..3 {
                worst = worst.max((pa[i] - pb[i]).abs());
            }
            let yaw = quaternion_yaw_deg(&a["body_orientation"]).expect("torso known");
            assert!(angle_diff_deg(yaw, b["torso_yaw_deg"].as_f64().unwrap()) < 0.01);
        }
    }
    assert!(worst < 1e-5, "positions differ by {worst}");
    check_people(frames.last().unwrap(), "out-bag");
    // ROS's own tool accepts it.
    let info = Command::new("/usr/bin/rosbag").args(["info", out.to_str().unwrap()]).output().unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        info.status.success()
            && text.contains("/humans/fov")
            && text.contains("people_det_msgs/HumanDetectionFovArray"),
        "{text}"
    );
    // The input bag is never overwritten.
    let same = perceive(&input, &["--depth-mode", "unaligned", "--out-bag", input.to_str().unwrap()]);
    assert_eq!(code(&same), 2, "{}", stderr(&same));
    assert!(stderr(&same).contains("is the input bag"), "{}", stderr(&same));
}

fn expect_error(o: &Output, label: &str, wanted: &[&str]) -> String {
    let err = stderr(o);
    assert_eq!(code(o), 2, "{label}: exit code; stderr:\n{err}");
    assert!(!err.contains("panicked"), "{label}: {err}");
    for w in wanted {
        assert!(err.contains(w), "{label}: {w:?} not in:\n{err}");
    }
    eprintln!("{label}:\n{err}");
    err
}

/// A missing topic, a wrong depth mode, a yuv422 colour stream, a topic of another type, a
/// truncated bag and files that are no bags: exit 2 with an error naming the topic, the
/// message or the record, and no panic; an existing output bag is left as it was.
#[test]
fn perceive_bag_refuses_bad_bags_clearly() {
    let _one = serial();
    let scene = scene_dir(PLANE);
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name);

    write_bag(scene.path(), &p("nodepth.bag"), &["--count", "2", "--no-depth"]);
    let old = p("old.bag");
    std::fs::write(&old, "kept").unwrap();
    let o = perceive(&p("nodepth.bag"), &["--out-bag", old.to_str().unwrap()]);
    expect_error(
        &o,
        "no depth",
        &[
            "/camera/aligned_depth_to_color/image_raw",
            "image topics: /camera/color/image_raw",
            "ros.aligned_depth_topic",
        ],
    );
    assert_eq!(std::fs::read_to_string(&old).unwrap(), "kept", "a failed run leaves the output as it was");

    write_bag(scene.path(), &p("unaligned.bag"), &["--count", "2", "--unaligned"]);
    expect_error(&perceive(&p("unaligned.bag"), &[]), "aligned mode on unaligned depth", &["--depth-mode unaligned"]);

    write_bag(scene.path(), &p("yuv.bag"), &["--count", "3", "--colour-encoding", "yuv422"]);
    let err = expect_error(
        &perceive(&p("yuv.bag"), &[]),
        "yuv422",
        &["/camera/color/image_raw", "yuv422", "3 pairs refused"],
    );
    assert!(err.matches("yuv422").count() <= 2, "the refusal is said once (and in the error): {err}");

    // A colour topic holding std_msgs/String (written with our writer): named with its time.
    let mut w = BagWriter::create(p("string.bag")).unwrap();
    let c = w.add_connection(
        "/camera/color/image_raw",
        "std_msgs/String",
        "992ce8a1687cec8c8bd883ec73ca41d1",
        "string data\n",
    );
    let d = w.add_connection(
        "/camera/aligned_depth_to_color/image_raw",
        "std_msgs/String",
        "992ce8a1687cec8c8bd883ec73ca41d1",
        "string data\n",
    );
    let i = w.add_connection(
        "/camera/color/camera_info",
        "std_msgs/String",
        "992ce8a1687cec8c8bd883ec73ca41d1",
        "string data\n",
    );
    for conn in [i, c, d] {
        w.write(conn, Time::new(1_700_000_001, 250_000_000), b"\x05\x00\x00\x00hello").unwrap();
    }
    w.finish().unwrap();
    expect_error(
        &perceive(&p("string.bag"), &[]),
        "wrong type",
        &["/camera/color/camera_info at 1700000001.250000000", "std_msgs/String"],
    );

    // A bag cut in half, an empty file and a text file.
    write_bag(scene.path(), &p("good.bag"), &["--count", "2"]);
    let bytes = std::fs::read(p("good.bag")).unwrap();
    std::fs::write(p("cut.bag"), &bytes[..bytes.len() / 2]).unwrap();
    expect_error(&perceive(&p("cut.bag"), &[]), "truncated", &["cut.bag"]);
    std::fs::write(p("empty.bag"), "").unwrap();
    expect_error(&perceive(&p("empty.bag"), &[]), "empty", &["empty.bag"]);
    std::fs::write(p("text.bag"), "this is not a bag\n").unwrap();
    expect_error(&perceive(&p("text.bag"), &[]), "not a bag", &["text.bag"]);
}

/// A camera pitched down 15 degrees, its D435i accelerometer recorded in the bag: people come
/// out in the level frame, each keypoint the camera_link one turned by the pitch (computed here
/// from the definition: camera_link's forward is (cos p, 0, sin p) in the level frame).
#[test]
fn a_recorded_accelerometer_levels_the_output_frame() {
    let _one = serial();
    let scene = scene_dir(PLANE);
    let dir = tempfile::tempdir().unwrap();
    let pitch = -15f64.to_radians();
    // What the accelerometer reads at rest in the optical frame: the reaction to gravity, up.
    let accel = format!("0,{},{}", -9.81 * pitch.cos(), 9.81 * pitch.sin());
    let (plain, tilted) = (dir.path().join("plain.bag"), dir.path().join("tilted.bag"));
    write_bag(scene.path(), &plain, &[]);
    let topics = write_bag(scene.path(), &tilted, &["--accel", &accel]);
    assert_eq!(topics["topics"]["/camera/accel/sample"], 60, "{topics}");
    let (a, _) = frames_and_summary(&perceive(&plain, &[]));
    let (b, summary) = frames_and_summary(&perceive(&tilted, &[]));
    assert_eq!(b.len(), a.len(), "{summary}");
    let (la, lb) = (a.last().unwrap(), b.last().unwrap());
    assert_eq!(la["frame_id"], "camera_link");
    assert_eq!(lb["frame_id"], "camera_level");
    let (pa, pb) = (la["people"].as_array().unwrap(), lb["people"].as_array().unwrap());
    assert_eq!(pa.len(), pb.len());
    let mut compared = 0;
    for (p, q) in pa.iter().zip(pb) {
        for name in ["nose", "left_shoulder", "right_shoulder"] {
            let (k, l) = (&p["keypoints_3d"][name], &q["keypoints_3d"][name]);
            if k.is_null() || l.is_null() {
                continue;
            }
            let [x, y, z] = xyz(k);
            let want = [x * pitch.cos() - z * pitch.sin(), y, x * pitch.sin() + z * pitch.cos()];
            let got = xyz(l);
            for i in 0..3 {
                assert!((got[i] - want[i]).abs() < 2e-3, "{name}: {got:?} vs {want:?}");
            }
            compared += 1;
        }
    }
    assert!(compared >= 4, "only {compared} keypoints compared");
}
