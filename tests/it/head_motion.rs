//! People in base_link while the head moves (issue 12): a standing person seen by the
//! synthetic camera on Pepper's head while the head pans from -30 to +30 degrees (and, once,
//! pitches from -10 to +10) must stay put in base_link, through `perceive --frames` with a
//! joints file and through the bag replay with recorded /joint_states; without the joints the
//! same scene moves by much more (so the check can fail).
//!
//! The truth is independent of the code under test: the head's kinematics are composed here a
//! second time from the URDF's numbers (HeadYaw about z at (-0.038, 0, 0.1699) m from torso =
//! base_link, HeadPitch about y), and the simulator renders the person from the camera's pose
//! in base_link so composed (its own projection maths).

use std::collections::HashMap;
use std::f64::consts::PI;
use std::path::Path;

use nalgebra::{Rotation3, Vector3};
use roslibrust::RosMessageType;
use serde_json::Value;

use crate::common::{code, json_lines, run, stderr};
use crate::synthetic::body::Pose;
use crate::synthetic::recording::camera_info_yaml;
use crate::synthetic::{SensorNoise, Simulator, at, d435_intrinsics};
use pepper_kit::bag::{BagWriter, Time};
use pepper_kit::perception::Person2D;
use pepper_kit::perception::frames::OutputFrame;
use pepper_kit::perception::pipeline::{FrameState, PerceiveParams};
use pepper_kit::ros::frame::Detect;
use pepper_kit::ros::msgs::{sensor_msgs, std_msgs};
use pepper_kit::ros::replay::{ReplayOptions, encode, replay};
use pepper_kit::ros::settings::RosSettings;

/// HeadYaw's origin in torso (= base_link), from pepper_description's URDF.
const PIVOT: [f64; 3] = [-0.038, 0.0, 0.1699];
/// The calibration: camera_link in Head, 5 cm ahead and 24 cm above the pivot, 8 degrees down.
const MOUNT: [f64; 3] = [0.05, 0.0, 0.24];
const MOUNT_DOWN_DEG: f64 = 8.0;
/// base_link above the floor (only sets the camera's height above it, about 1.23 m).
const BASE_HEIGHT_M: f64 = 0.82;
/// Where the person stands, base_link, metres.
const PERSON: [f64; 2] = [3.0, 0.1];
/// Frames of a sweep, at 20 fps, from this stamp.
pub const FRAMES: usize = 60;
pub const FPS: f64 = 20.0;
pub const T0: f64 = 50.0;

/// The camera: 1280x720 with a 88 degree horizontal field of view (the D435i's depth camera has
/// 87; its colour camera's 69 would cut the person at the image's edge at +-30 degrees of pan).
pub fn intrinsics() -> pepper_kit::perception::camera::Intrinsics {
    let mut i = d435_intrinsics(1.0);
    (i.fx, i.fy) = (660.0, 660.0);
    i
}

/// The extrinsics file the calibration writes: camera_link in Head.
pub fn extrinsics_yaml() -> String {
    extrinsics_yaml_looking_down(MOUNT_DOWN_DEG)
}

/// [`extrinsics_yaml`] with the camera looking `down_deg` down.
pub fn extrinsics_yaml_looking_down(down_deg: f64) -> String {
    format!(
        "parent: Head\nchild: camera_link\ntranslation: [{}, {}, {}]\nrotation_rpy_deg: [0, {down_deg}, 0]\n",
        MOUNT[0], MOUNT[1], MOUNT[2]
    )
}

/// The head's angles (radians) at time `t` seconds after T0.
#[derive(Clone, Copy)]
pub enum Sweep {
    /// HeadYaw from -30 to +30 degrees (a half cosine over the sweep), pitch 0.
    Pan,
    /// HeadPitch from -10 to +10 degrees, yaw 10 degrees.
    Tilt,
}

impl Sweep {
    pub fn at(self, t: f64) -> (f64, f64) {
        let duration = FRAMES as f64 / FPS;
        let s = -(PI * t.clamp(0.0, duration) / duration).cos();
        match self {
            Sweep::Pan => (30f64.to_radians() * s, 0.0),
            Sweep::Tilt => (10f64.to_radians(), 10f64.to_radians() * s),
        }
    }
}

/// The camera in base_link at these joint angles: its position, its yaw and how far it looks
/// down (degrees), composed from the URDF: base_link <- Rz(yaw) Ry(pitch) at the pivot <- the mount.
pub fn camera_in_base(yaw: f64, pitch: f64) -> (Vector3<f64>, f64, f64) {
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw) * Rotation3::from_axis_angle(&Vector3::y_axis(), pitch);
    let c = Vector3::from(PIVOT) + r * Vector3::from(MOUNT);
    (c, yaw.to_degrees(), pitch.to_degrees() + MOUNT_DOWN_DEG)
}

/// The colour camera (the image's and the aligned depth's origin) in base_link at these joint
/// angles: 15 mm to camera_link's left, which the pitches keep and the yaw turns.
pub fn color_camera_in_base(yaw: f64, pitch: f64) -> Vector3<f64> {
    let (c, _, _) = camera_in_base(yaw, pitch);
    let left = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw) * Vector3::y();
    c + left * crate::synthetic::COLOR_LEFT_OF_CAMERA_LINK_M
}

/// One simulated frame of the sweep: the stamp, detections, depth and the person's pelvis in base_link.
pub struct HeadFrame {
    pub stamp: f64,
    pub detections: Vec<Person2D>,
    pub depth: pepper_kit::perception::depth::DepthImage,
    pub pelvis: Vector3<f64>,
}

/// The frames of a sweep: the person stands at PERSON facing the robot, the head moves.
pub fn simulate(sweep: Sweep, seed: u64) -> Vec<HeadFrame> {
    let noise = SensorNoise { hole_rate: 0.01, miss_rate: 0.0, ..SensorNoise::default() };
    let mut sim = Simulator::new(intrinsics(), noise, seed);
    (0..FRAMES)
        .map(|i| {
            let t = i as f64 / FPS;
            let (yaw, pitch) = sweep.at(t);
            let (_, yaw_deg, down_deg) = camera_in_base(yaw, pitch);
            let c = color_camera_in_base(yaw, pitch);
            sim.yaw_deg = yaw_deg as f32;
            sim.pitch_deg = -down_deg as f32; // the simulator's pitch is positive looking up
            sim.height_m = (c.z + BASE_HEIGHT_M) as f32;
            // The simulator's world is level at the camera, axes along base_link's.
            let pose = Pose::standing(at((PERSON[0] - c.x) as f32, (PERSON[1] - c.y) as f32), 180.0, 180.0);
            let f = sim.frame(&[pose], false, 6.0);
            let p = f.truth[0].pelvis;
            HeadFrame {
                stamp: T0 + t,
                detections: f.detections,
                depth: f.depth,
                pelvis: Vector3::new(p.x as f64, p.y as f64, p.z as f64) + c,
            }
        })
        .collect()
}

/// The joints file of a sweep: 15 Hz, from 0.2 s before the first frame to 0.2 s after the last.
pub fn joints_csv(sweep: Sweep) -> String {
    let mut text = String::from("stamp,HeadYaw,HeadPitch\n");
    for (stamp, (yaw, pitch)) in joint_samples(sweep) {
        text.push_str(&format!("{stamp:.6},{yaw:.6},{pitch:.6}\n"));
    }
    text
}

/// naoqi_driver's rate: samples (stamp, angles) around the sweep, not on the frames' stamps.
pub fn joint_samples(sweep: Sweep) -> Vec<(f64, (f64, f64))> {
    let duration = FRAMES as f64 / FPS;
    let n = ((duration + 0.4) * 15.0) as usize;
    (0..=n).map(|k| T0 - 0.2 + k as f64 / 15.0).map(|t| (t, sweep.at(t - T0))).collect()
}

/// Writes the sweep as a frame folder with its detections (and joints.csv if `joints`).
fn write_folder(dir: &Path, frames: &[HeadFrame], sweep: Sweep, joints: bool) {
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    std::fs::write(dir.join("camera_info.yaml"), camera_info_yaml(&intrinsics())).unwrap();
    let (mut stamps, mut dets) = (String::new(), String::new());
    let intr = intrinsics();
    for (i, f) in frames.iter().enumerate() {
        let name = format!("{i:06}");
        f.depth.save(&dir.join("depth").join(format!("{name}.png"))).unwrap();
        stamps.push_str(&format!("{name} {:.6}\n", f.stamp));
        let line = serde_json::json!({"frame": name, "stamp": f.stamp, "width": intr.width, "height": intr.height, "people": f.detections});
        dets.push_str(&format!("{line}\n"));
    }
    std::fs::write(dir.join("stamps.txt"), stamps).unwrap();
    std::fs::write(dir.join("detections.jsonl"), dets).unwrap();
    if joints {
        std::fs::write(dir.join("joints.csv"), joints_csv(sweep)).unwrap();
    }
}

/// A point given as `[x, y, z]` (a FrameState's) or `{"x", "y", "z"}` (a ROS message's).
fn xyz(v: &Value) -> Vector3<f64> {
    Vector3::from(crate::ros_scene::xyz(v))
}

/// The reported positions of the one tracked person, frame by frame, with each frame's JSON.
fn positions(frames: &[Value]) -> Vec<(Vector3<f64>, Value)> {
    frames
        .iter()
        .filter_map(|f| {
            let people = f["people"].as_array().unwrap();
            assert!(people.len() <= 1, "one person stands there: {f}");
            people.first().map(|p| (xyz(&p["position"]), f.clone()))
        })
        .collect()
}

/// The largest distance of a position from their mean, and the mean.
pub fn max_deviation(ps: &[Vector3<f64>]) -> (f64, Vector3<f64>) {
    let mean = ps.iter().sum::<Vector3<f64>>() / ps.len() as f64;
    (ps.iter().map(|p| (p - mean).norm()).fold(0.0, f64::max), mean)
}

fn perceive_folder(dir: &Path, ext: &Path, extra: &[&str]) -> std::process::Output {
    let (frames, dets) = (dir.to_str().unwrap(), dir.join("detections.jsonl"));
    let mut args =
        vec!["perceive", "--json", "--frames", frames, "--detections", dets.to_str().unwrap(), "--extrinsics"];
    args.push(ext.to_str().unwrap());
    args.extend_from_slice(extra);
    run(&args)
}

/// Checks a sweep's reported people against the truth; returns the max deviation (m).
fn check_still(label: &str, lines: &[Value], truth: &[HeadFrame], sweep: Sweep) -> f64 {
    let stamps: HashMap<String, usize> = (0..truth.len()).map(|i| (format!("{:.3}", truth[i].stamp), i)).collect();
    let found = positions(lines);
    assert!(found.len() >= FRAMES - 5, "{label}: the person is tracked in {} of {FRAMES} frames", found.len());
    let ps: Vec<Vector3<f64>> = found.iter().map(|(p, _)| *p).collect();
    let (dev, mean) = max_deviation(&ps);
    if std::env::var("HEAD_DEBUG").is_ok() {
        for (p, f) in &found {
            eprintln!("{} {:.3?} head {}", f["stamp"], p.as_slice(), f["head"]["yaw_deg"]);
        }
    }
    let pelvis = truth[0].pelvis;
    let off = (mean - pelvis).xy().norm();
    eprintln!(
        "{label}: max deviation {dev:.4} m over {} frames; mean {:.3?} vs truth pelvis {:.3?} ({off:.3} m horizontally)",
        ps.len(),
        mean.as_slice(),
        pelvis.as_slice()
    );
    assert!(dev < 0.03, "{label}: the standing person moves by {dev:.3} m in base_link while the head turns");
    assert!(off < 0.10, "{label}: mean position {mean:?} is {off:.3} m from the pelvis {pelvis:?}");
    for (p, frame) in &found {
        assert_eq!(frame["frame_id"], "base_link", "{label}");
        let i = stamps[&format!("{:.3}", frame["stamp"].as_f64().unwrap())];
        let (yaw, pitch) = sweep.at(truth[i].stamp - T0);
        let head = &frame["head"];
        let got = (head["yaw_deg"].as_f64().unwrap(), head["pitch_deg"].as_f64().unwrap());
        assert!(
            (got.0 - yaw.to_degrees()).abs() < 0.05 && (got.1 - pitch.to_degrees()).abs() < 0.05,
            "{label}: head {got:?} at {}, the sweep says ({:.2}, {:.2})",
            truth[i].stamp,
            yaw.to_degrees(),
            pitch.to_degrees()
        );
        // Distances and the field of view use this frame's camera position.
        let c = color_camera_in_base(yaw, pitch);
        let person = &frame["people"][0];
        let d = person["distance_m"].as_f64().unwrap();
        assert!((d - (p - c).xy().norm()).abs() < 0.002, "{label}: distance {d} from a camera not at {c:?}");
        assert_eq!(person["robot_in_fov"], true, "{label}: facing the robot: {person}");
    }
    dev
}

/// Through `perceive --frames` with joints.csv: the person stays within 3 cm in base_link while
/// the head pans -30..+30 degrees (and pitches -10..+10); without joints.csv the head is taken
/// as still, the output says so, and the person sweeps across the room.
#[test]
fn a_standing_person_stays_put_in_base_link_while_the_head_turns() {
    let dir = tempfile::tempdir().unwrap();
    let ext = dir.path().join("extrinsics.yaml");
    std::fs::write(&ext, extrinsics_yaml()).unwrap();
    for (label, sweep) in [("pan", Sweep::Pan), ("tilt", Sweep::Tilt)] {
        let truth = simulate(sweep, 7);
        let folder = dir.path().join(label);
        write_folder(&folder, &truth, sweep, true);
        let out = perceive_folder(&folder, &ext, &[]);
        assert_eq!(code(&out), 0, "{label}: {}", stderr(&out));
        let lines = json_lines(&out);
        assert_eq!(lines.len(), FRAMES);
        assert_eq!(lines[0]["head"]["source"], "joints.csv");
        check_still(&format!("{label}, joints.csv"), &lines, &truth, sweep);

        // The same frames without the joints: still head, said so, and the person moves.
        std::fs::remove_file(folder.join("joints.csv")).unwrap();
        let out = perceive_folder(&folder, &ext, &[]);
        assert_eq!(code(&out), 0, "{}", stderr(&out));
        assert!(stderr(&out).contains("no joints.csv: the head is taken as still"), "{}", stderr(&out));
        let lines = json_lines(&out);
        assert!(lines.iter().all(|l| l["head"]["source"] == "still (no joints.csv)"), "{}", lines[0]);
        let ps: Vec<Vector3<f64>> = positions(&lines).into_iter().map(|(p, _)| p).collect();
        let (dev, _) = max_deviation(&ps);
        eprintln!("{label}, no joints: max deviation {dev:.3} m");
        let expected = if matches!(sweep, Sweep::Pan) { 0.8 } else { 0.3 };
        assert!(dev > expected, "{label}: without joints the person should sweep with the head ({dev:.3} m)");
    }
}

/// A joints file that is malformed, in degrees, out of order or too short is refused naming the
/// file and the line (or the frame), exit code 2, never a panic.
#[test]
fn bad_joints_files_are_refused_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let ext = dir.path().join("extrinsics.yaml");
    std::fs::write(&ext, extrinsics_yaml()).unwrap();
    let truth: Vec<HeadFrame> = simulate(Sweep::Pan, 3).into_iter().take(6).collect();
    write_folder(dir.path(), &truth, Sweep::Pan, false);
    let joints = dir.path().join("joints.csv");
    let header = "stamp,HeadYaw,HeadPitch\n";
    for (text, wants) in [
        (format!("{header}50.0,0.1,0.0\n50.1,abc,0.0\n"), &["joints.csv", "line 3", "HeadYaw = 'abc'"][..]),
        (format!("{header}50.0,-30,0\n50.1,30,0\n"), &["line 2", "outside the URDF", "degrees"]),
        (format!("{header}50.0,0,0\n50.2,0,0\n50.1,0,0\n"), &["line 4", "must increase"]),
        ("time;yaw\n1;2\n".to_string(), &["line 1", "no column stamp"]),
        // Covers only the first frame: frame 000004 (0.2 s later) is 0.2+ s from it.
        (format!("{header}49.9,0,0\n50.0,0,0\n"), &["frame 00000", "away", "joints_tolerance_s"]),
    ] {
        std::fs::write(&joints, &text).unwrap();
        let out = perceive_folder(dir.path(), &ext, &[]);
        let err = stderr(&out);
        assert_eq!(code(&out), 2, "{text}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        for w in wants {
            assert!(err.contains(w), "{text}: wants {w:?} in: {err}");
        }
    }
    // --head-still is checked, and contradicts a joints file.
    let out = perceive_folder(dir.path(), &ext, &["--head-still", "0,-10"]);
    assert_eq!(code(&out), 2, "{}", stderr(&out));
    assert!(stderr(&out).contains("both give the head's angles"), "{}", stderr(&out));
    std::fs::remove_file(&joints).unwrap();
    let out = perceive_folder(dir.path(), &ext, &["--head-still", "200,0"]);
    assert_eq!(code(&out), 2, "{}", stderr(&out));
    let out = perceive_folder(dir.path(), &ext, &["--head-still", "-20,5"]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let head = &json_lines(&out)[0]["head"];
    assert!((head["yaw_deg"].as_f64().unwrap() + 20.0).abs() < 1e-9, "{head}");
}

/// Returns recorded detections by frame: the frame's index is the first pixel of its mono8
/// colour image (the network is not what is tested here).
struct Recorded(Vec<Vec<Person2D>>);

impl Detect for Recorded {
    fn detect(&mut self, image: &image::RgbImage) -> pepper_kit::error::Result<Vec<Person2D>> {
        Ok(self.0[image.get_pixel(0, 0)[0] as usize].clone())
    }
}

fn ros_time(t: f64) -> Time {
    Time::new(t.floor() as u32, ((t - t.floor()) * 1e9).round() as u32)
}

fn header(t: f64, frame_id: &str) -> std_msgs::Header {
    let stamp =
        roslibrust::codegen::integral_types::Time { secs: t.floor() as _, nsecs: ((t - t.floor()) * 1e9).round() as _ };
    std_msgs::Header { seq: 0, stamp, frame_id: frame_id.to_string() }
}

/// Writes the sweep as a bag: mono8 colour (the frame index in its first pixel), 16UC1 aligned
/// depth, camera_info, and with `joints` naoqi_driver-like /joint_states at 15 Hz (with other
/// joints around the head's, as the driver publishes them).
pub fn write_bag(path: &Path, frames: &[HeadFrame], sweep: Sweep, joints: bool) {
    fn conn<T: RosMessageType>(w: &mut BagWriter, topic: &str) -> u32 {
        let d = T::DESCRIPTION;
        w.add_connection(topic, d.ros_type_name, d.md5sum, d.definition)
    }
    let intr = intrinsics();
    let mut w = BagWriter::create(path).unwrap();
    let colour = conn::<sensor_msgs::Image>(&mut w, "/camera/color/image_raw");
    let depth = conn::<sensor_msgs::Image>(&mut w, "/camera/aligned_depth_to_color/image_raw");
    let info = conn::<sensor_msgs::CameraInfo>(&mut w, "/camera/color/camera_info");
    let js = conn::<sensor_msgs::JointState>(&mut w, "/joint_states");
    let mut records: Vec<(f64, u32, Vec<u8>)> = Vec::new();
    let k = [intr.fx as f64, 0.0, intr.ppx as f64, 0.0, intr.fy as f64, intr.ppy as f64, 0.0, 0.0, 1.0];
    let ci = sensor_msgs::CameraInfo {
        header: header(T0 - 0.5, "camera_color_optical_frame"),
        width: intr.width,
        height: intr.height,
        distortion_model: "plumb_bob".into(),
        D: vec![0.0; 5],
        K: k,
        R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P: [k[0], 0.0, k[2], 0.0, 0.0, k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0],
        ..Default::default()
    };
    records.push((T0 - 0.5, info, encode(&ci).unwrap()));
    for (i, f) in frames.iter().enumerate() {
        let mut mono = vec![0u8; (intr.width * intr.height) as usize];
        mono[0] = i as u8;
        let img = sensor_msgs::Image {
            header: header(f.stamp, "camera_color_optical_frame"),
            height: intr.height,
            width: intr.width,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: intr.width,
            data: mono,
        };
        let pepper_kit::perception::depth::DepthData::U16 { data, .. } = &f.depth.data else { panic!("16-bit depth") };
        let d = sensor_msgs::Image {
            header: header(f.stamp, "camera_color_optical_frame"),
            height: intr.height,
            width: intr.width,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: intr.width * 2,
            data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
        };
        // The images reach the recorder 40 ms after their stamp.
        records.push((f.stamp + 0.04, colour, encode(&img).unwrap()));
        records.push((f.stamp + 0.04, depth, encode(&d).unwrap()));
    }
    if joints {
        for (t, (yaw, pitch)) in joint_samples(sweep) {
            let m = sensor_msgs::JointState {
                header: header(t, ""),
                name: ["HeadYaw", "HeadPitch", "HipRoll", "KneePitch"].iter().map(|s| s.to_string()).collect(),
                position: vec![yaw, pitch, 0.0, 0.0],
                velocity: vec![],
                effort: vec![],
            };
            records.push((t + 0.01, js, encode(&m).unwrap()));
        }
    }
    records.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (t, c, bytes) in records {
        w.write(c, ros_time(t), &bytes).unwrap();
    }
    w.finish().unwrap();
}

fn replay_states(bag: &Path, ext: &Path, frames: &[HeadFrame]) -> Vec<FrameState> {
    let opts = ReplayOptions {
        ros: RosSettings::default(),
        params: PerceiveParams::default(),
        frame: OutputFrame::from_extrinsics_file(ext).unwrap(),
        level_frame_id: "camera_level".into(),
        depth_scale: 0.001,
        out_bag: None,
        head_still: None,
        joints_tolerance_s: 0.2,
    };
    let detector = Recorded(frames.iter().map(|f| f.detections.clone()).collect());
    let mut states = Vec::new();
    replay(bag, &opts, Box::new(detector), &mut |p| states.push(p.state.clone())).unwrap();
    states
}

/// Through the bag replay (`perceive --bag`'s pipeline) with recorded /joint_states: the same
/// 3 cm during the pan; a bag without /joint_states takes the head as still and moves the
/// person. Then `perceive --bag --out-bag` itself: the head angles of each frame and the
/// calibration on a latched /tf_static in the output bag, read by ROS's own rosbag.
#[test]
fn perceive_bag_follows_the_recorded_joint_states() {
    let dir = tempfile::tempdir().unwrap();
    let ext = dir.path().join("extrinsics.yaml");
    std::fs::write(&ext, extrinsics_yaml()).unwrap();
    let truth = simulate(Sweep::Pan, 11);
    let bag = dir.path().join("pan.bag");
    write_bag(&bag, &truth, Sweep::Pan, true);
    let states = replay_states(&bag, &ext, &truth);
    assert_eq!(states.len(), FRAMES);
    let lines: Vec<Value> = states.iter().map(|s| serde_json::to_value(s).unwrap()).collect();
    assert_eq!(lines[0]["head"]["source"], "/joint_states");
    check_still("bag pan", &lines, &truth, Sweep::Pan);

    let still = dir.path().join("still.bag");
    write_bag(&still, &truth, Sweep::Pan, false);
    let states = replay_states(&still, &ext, &truth);
    let lines: Vec<Value> = states.iter().map(|s| serde_json::to_value(s).unwrap()).collect();
    assert_eq!(lines[0]["head"]["source"], "still (no /joint_states in the bag)");
    let (dev, _) = max_deviation(&positions(&lines).into_iter().map(|(p, _)| p).collect::<Vec<_>>());
    eprintln!("bag pan, no /joint_states: max deviation {dev:.3} m");
    assert!(dev > 0.8, "without joints the person should sweep with the head ({dev:.3} m)");

    // The command itself (the real network finds no one in the blank images).
    let out_bag = dir.path().join("out.bag");
    let o = run(&[
        "perceive",
        "--json",
        "--bag",
        bag.to_str().unwrap(),
        "--extrinsics",
        ext.to_str().unwrap(),
        "--out-bag",
        out_bag.to_str().unwrap(),
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let lines = json_lines(&o);
    let summary = lines.iter().find_map(|l| l.get("summary")).expect("a summary");
    assert_eq!(summary["joint_states"]["samples"], joint_samples(Sweep::Pan).len(), "{summary}");
    let frames: Vec<&Value> = lines.iter().filter(|l| l.get("head").is_some()).collect();
    assert_eq!(frames.len(), FRAMES);
    for f in &frames {
        let (yaw, _) = Sweep::Pan.at(f["stamp"].as_f64().unwrap() - T0);
        assert!((f["head"]["yaw_deg"].as_f64().unwrap() - yaw.to_degrees()).abs() < 0.05, "{f}");
    }
    let script = r#"
import json, sys, rosbag
b = rosbag.Bag(sys.argv[1])
out = {}
for c in b._get_connections(topics=['/tf_static']):
    v = c.header.get('latching')
    out['latching'] = v.decode() if isinstance(v, bytes) else v
    out['type'] = c.datatype
for topic, m, t in b.read_messages(topics=['/tf_static']):
    tr = m.transforms[0]
    out.setdefault('messages', []).append({'parent': tr.header.frame_id, 'child': tr.child_frame_id,
        't': [tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z],
        'q': [tr.transform.rotation.w, tr.transform.rotation.x, tr.transform.rotation.y, tr.transform.rotation.z]})
print(json.dumps(out))
"#;
    let py = std::process::Command::new("/usr/bin/python3")
        .env("PYTHONPATH", crate::rosenv::python_msgs())
        .args(["-c", script, out_bag.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let got: Value = serde_json::from_slice(&py.stdout).unwrap();
    assert_eq!(got["latching"], "1", "{got}");
    assert_eq!(got["type"], "tf2_msgs/TFMessage");
    let msgs = got["messages"].as_array().unwrap();
    assert_eq!(msgs.len(), 1, "once: {got}");
    check_mount_transform(&msgs[0], MOUNT_DOWN_DEG);
}

/// A Head -> camera_link transform (JSON: parent, child, t, q as w x y z) is the calibration
/// looking `down_deg` down.
pub fn check_mount_transform(m: &Value, down_deg: f64) {
    assert_eq!((m["parent"].as_str(), m["child"].as_str()), (Some("Head"), Some("camera_link")), "{m}");
    for (i, v) in MOUNT.iter().enumerate() {
        assert!((m["t"][i].as_f64().unwrap() - v).abs() < 1e-6, "{m}");
    }
    // rpy (0, 8, 0): a rotation of 8 degrees about y.
    let half = down_deg.to_radians() / 2.0;
    let want = [half.cos(), 0.0, half.sin(), 0.0];
    for (i, v) in want.iter().enumerate() {
        assert!((m["q"][i].as_f64().unwrap() - v).abs() < 1e-6, "{m}");
    }
}

/// The pose of camera_link in base_link at these angles, composed from the URDF's numbers, for
/// a mount looking `down_deg` down.
pub fn camera_pose_in_base(yaw: f64, pitch: f64, down_deg: f64) -> nalgebra::Isometry3<f64> {
    let (c, _, _) = camera_in_base(yaw, pitch);
    let r = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * nalgebra::UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch + down_deg.to_radians());
    nalgebra::Isometry3::from_parts(nalgebra::Translation3::from(c), r)
}

/// `run` with a calibration in Head against a real master: rospy publishes the photo scene of
/// tests/it/ros_scene.rs (a plane 2.5 m ahead of the camera) and naoqi_driver-like
/// /joint_states panning the head (HeadYaw = 30 deg sin(2 pi t / 20 s) at each message's stamp,
/// after three JointStates without the head's joints). The people come out in base_link where
/// the head's pose at their image's stamp puts the plane (each position, taken back into
/// camera_link with the test's own kinematics, lies on the plane), they sweep round with the
/// head, and `rostopic echo -n1 /tf_static` shows the calibration Head -> camera_link.
#[test]
fn run_places_people_in_base_link_from_joint_states() {
    use crate::ros_scene::{Plane, scene_dir};
    use crate::rosenv::{Master, assert_every_published_frame_arrived, lines, serial};
    use std::time::Duration;
    let _one = serial();
    let plane = Plane { yaw_deg: 30.0, distance_m: 2.5 };
    let scene = scene_dir(plane);
    let master = Master::start();
    let ext = master.home.path().join("extrinsics.yaml");
    // A level mount: the photo's plane is then vertical in base_link too, and a pelvis placed
    // below the neck (the photo shows no hips) stays on it.
    std::fs::write(&ext, extrinsics_yaml_looking_down(0.0)).unwrap();
    // A slow pan (9 deg/s at most): the scene turns with the camera, so the people move in
    // base_link (0.5 m/s at 3 m), and the tracker's filter must follow them without lag.
    let (amplitude, period) = (30f64.to_radians(), 20.0);
    let yaw_at = |t: f64| amplitude * (2.0 * PI * t / period).sin();
    let node = master.pepper_kit_run(&["--extrinsics", ext.to_str().unwrap()]);
    let joints = master.python("pub_joints.py", &["--duration", "25", "--period-s", "20", "--bad", "3"]);
    let mut echo = master.echo_until_idle(&["/humans/fov:people_det_msgs/HumanDetectionFovArray"]);
    echo.wait_for("ready", Duration::from_secs(30));
    let publisher = master
        .python("pub_frames.py", &[scene.path().to_str().unwrap(), "--rate", "5", "--count", "40"])
        .finish(Duration::from_secs(120));
    assert!(publisher.exited && publisher.status.success(), "pub_frames.py: {}", publisher.stderr);
    std::thread::sleep(Duration::from_millis(1500));
    // The latched calibration, as any ROS user would look at it (within 30 s: `rostopic echo`
    // waits for ever when nobody publishes, as when the node has died).
    let mut cmd = std::process::Command::new("/usr/bin/timeout");
    master.env(&mut cmd).args(["30", "/usr/bin/rostopic", "echo", "-n1", "/tf_static"]);
    let tf = cmd.output().unwrap();
    let tf_text = String::from_utf8_lossy(&tf.stdout).to_string();
    let echo = echo.finish(Duration::from_secs(90));
    node.sigterm();
    let node = node.finish(Duration::from_secs(10));
    let _ = joints.finish(Duration::ZERO);
    assert!(node.exited, "pepper-kit run did not stop on SIGTERM");

    // /tf_static: Head -> camera_link at the calibration.
    assert!(
        tf.status.success(),
        "rostopic echo /tf_static ({}): {}; node stderr:\n{}",
        tf.status,
        String::from_utf8_lossy(&tf.stderr),
        node.stderr
    );
    let field = |name: &str| -> Vec<f64> {
        let i = tf_text.find(&format!("{name}:")).unwrap_or_else(|| panic!("no {name} in {tf_text}"));
        tf_text[i..]
            .lines()
            .skip(1)
            .take(if name == "rotation" { 4 } else { 3 })
            .map(|l| l.split(':').nth(1).unwrap().trim().parse::<f64>().unwrap())
            .collect()
    };
    assert!(tf_text.contains("frame_id: \"Head\""), "{tf_text}");
    assert!(tf_text.contains("child_frame_id: \"camera_link\""), "{tf_text}");
    let (t, q) = (field("translation"), field("rotation")); // q: x y z w
    let m = serde_json::json!({"parent": "Head", "child": "camera_link", "t": t, "q": [q[3], q[0], q[1], q[2]]});
    check_mount_transform(&m, 0.0);

    // The people: in base_link, on the plane seen from the head's pose at their stamp.
    let fov: Vec<Value> =
        lines(&echo.stdout).into_iter().filter(|l| l["topic"] == "/humans/fov").map(|l| l["msg"].clone()).collect();
    let summary = lines(&node.stdout).into_iter().rev().find_map(|l| l.get("summary").cloned()).expect("a summary");
    assert_every_published_frame_arrived(&summary, fov.len(), 15, &echo.stdout, &node.stderr);
    let (mut worst, mut bearings) = (0f64, Vec::new());
    for m in &fov {
        assert_eq!(m["header"]["frame_id"], "base_link");
        let stamp = m["header"]["stamp"].as_f64().unwrap();
        let pose = camera_pose_in_base(yaw_at(stamp), 0.0, 0.0);
        let c = pose.translation.vector;
        for p in m["people"].as_array().unwrap() {
            let pos = xyz(&p["position"]);
            // The surface point the pelvis stands for: 0.1 m nearer the camera, horizontally.
            let h = Vector3::new(pos.x - c.x, pos.y - c.y, 0.0).normalize();
            let surface = pose.inverse() * nalgebra::Point3::from(pos - h * 0.1);
            let d = plane.distance_from([surface.x, surface.y, surface.z]).abs();
            worst = worst.max(d);
            if std::env::var("HEAD_DEBUG").is_ok() {
                eprintln!("{stamp:.3} yaw {:.1} id {} off {d:.3}", yaw_at(stamp).to_degrees(), p["person_ID"]);
            }
            assert!(
                d < 0.03,
                "at {stamp} (yaw {:.1} deg) {pos:?} is {d:.3} m off the plane",
                yaw_at(stamp).to_degrees()
            );
            bearings.push((pos.y - c.y).atan2(pos.x - c.x).to_degrees());
        }
    }
    let spread = bearings.iter().copied().fold(f64::MIN, f64::max) - bearings.iter().copied().fold(f64::MAX, f64::min);
    eprintln!(
        "live: {} frames, worst plane distance {worst:.4} m, people's bearings spread {spread:.1} deg",
        fov.len()
    );
    assert!(spread > 15.0, "the people turn with the head in base_link: bearings spread {spread:.1} deg");
    // The JointStates without the head were said and counted, and nothing stale was placed.
    assert!(node.stderr.contains("without HeadYaw"), "{}", node.stderr);
    assert!(summary["joint_states_refused"].as_u64().unwrap() >= 3, "{summary}");
    assert_eq!(summary["head"]["source"], "/joint_states", "{summary}");
}
