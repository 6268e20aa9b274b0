//! `pepper-kit run` against real ROS: Debian's rosmaster, rospy publishers of a RealSense-like
//! camera (tests/ros/pub_frames.py), typed rospy subscribers (tests/ros/echo.py, whose
//! connections check our MD5 sums) and `rostopic`. The scene is a real photo before a plane
//! whose geometry gives the truth (tests/it/ros_scene.rs).

use std::collections::HashMap;
use std::process::Command;
use std::time::{Duration, Instant};

use roslibrust::RosMessageType;
use serde_json::Value;

use super::common::root;
use super::ros_scene::{
    Plane, detected, faces_like_the_photo, looks_towards_the_camera, quaternion_yaw_deg, scene_dir, surface, xyz,
};
use super::rosenv::{Master, assert_every_published_frame_arrived, lines, python_msgs, require_ros, serial};
use pepper_kit::ros::msgs::{
    geometry_msgs, hri_msgs, people_det_msgs, realsense2_camera, sensor_msgs, std_msgs, tf2_msgs, visualization_msgs,
};

/// Our generated types' MD5 sums against the Python classes genpy makes from the same
/// definitions (and, for the standard messages, Debian's own shipped classes).
#[test]
fn message_md5_sums_are_what_ros_computes() {
    require_ros();
    fn desc<T: RosMessageType>() -> (&'static str, &'static str) {
        (T::DESCRIPTION.ros_type_name, T::DESCRIPTION.md5sum)
    }
    let ours: Vec<(&str, &str)> = vec![
        desc::<std_msgs::Header>(),
        desc::<sensor_msgs::Image>(),
        desc::<sensor_msgs::CameraInfo>(),
        desc::<geometry_msgs::PointStamped>(),
        desc::<tf2_msgs::TFMessage>(),
        desc::<visualization_msgs::MarkerArray>(),
        desc::<hri_msgs::IdsList>(),
        desc::<hri_msgs::Skeleton2D>(),
        desc::<people_det_msgs::HumanDetectionFovArray>(),
        desc::<people_det_msgs::HumanBodyJoints>(),
        desc::<people_det_msgs::HumanDetectionFov>(),
        desc::<people_det_msgs::Joint2D>(),
        desc::<realsense2_camera::Extrinsics>(),
    ];
    let script = "import importlib, sys\nfor t in sys.argv[1:]:\n    p, n = t.split('/')\n    print(t, getattr(importlib.import_module(p + '.msg'), n)._md5sum)\n";
    let out = Command::new("/usr/bin/python3")
        .env("PYTHONPATH", python_msgs())
        .args(["-c", script])
        .args(ours.iter().map(|(t, _)| *t))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let theirs: HashMap<String, String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_once(' ').map(|(a, b)| (a.to_string(), b.to_string())))
        .collect();
    for (t, md5) in &ours {
        assert_eq!(theirs.get(*t).map(String::as_str), Some(*md5), "{t}");
    }
    // And `rosmsg md5`, the command-line tool, agrees for the three packages we ship.
    for t in ["people_det_msgs/HumanDetectionFovArray", "hri_msgs/Skeleton2D", "realsense2_camera/Extrinsics"] {
        let out = Command::new("/usr/bin/rosmsg").env("PYTHONPATH", python_msgs()).args(["md5", t]).output().unwrap();
        let md5 = String::from_utf8_lossy(&out.stdout).trim().to_string();
        assert_eq!(Some(md5.as_str()), ours.iter().find(|(n, _)| *n == t).map(|(_, m)| *m), "rosmsg md5 {t}");
    }
    // The upstream packages' sums, computed by genpy from the original files (people_det_msgs
    // at bb1cb7428946, hri_msgs 0.9.0 at dd03e79c0670): the vendored copies are the originals.
    // HumanDetectionFovArray keeps the original's sum although `people` became an array: ROS's
    // MD5 text names a message-typed field by its type's sum and drops the `[]`.
    for (t, upstream) in [
        ("people_det_msgs/Joint2D", "0fcbf032a2f7252ed630eefe27d29754"),
        ("people_det_msgs/HumanBodyJoints", "ea9faf4008c3d1ea3b59158da247d2ba"),
        ("people_det_msgs/HumanDetectionFov", "d888bc46a6271b7afac38dbf9e9f12d3"),
        ("people_det_msgs/HumanDetectionFovArray", "7918f5a68505a72ab11b1241838dc293"),
        ("hri_msgs/IdsList", "84a63f55b5676f78b625e8a8bb809fe5"),
        ("hri_msgs/Skeleton2D", "efedc2dc59671380a1d9b497f0740be4"),
    ] {
        let ours = theirs.get(t).map(String::as_str);
        assert_eq!(ours, Some(upstream), "{t}: the vendored definition is not the upstream one");
    }
    // realsense-ros's own generated code gives this sum for its Extrinsics (ros1-legacy).
    assert_eq!(realsense2_camera::Extrinsics::DESCRIPTION.md5sum, "3627b43073f4cd5dd6dc179a49eda2ad");
    // The standard messages are Debian's files, byte for byte.
    for pkg in ["std_msgs", "geometry_msgs", "sensor_msgs", "tf2_msgs", "visualization_msgs"] {
        for e in std::fs::read_dir(root().join("src/ros/msg").join(pkg).join("msg")).unwrap() {
            let p = e.unwrap().path();
            let system = std::path::Path::new("/usr/share").join(pkg).join("msg").join(p.file_name().unwrap());
            assert_eq!(std::fs::read(&p).unwrap(), std::fs::read(&system).unwrap(), "{}", p.display());
        }
    }
    // The corrected array: an array of people, unlike the paper's single one.
    let def = people_det_msgs::HumanDetectionFovArray::DESCRIPTION.definition;
    assert!(def.lines().any(|l| l.trim() == "people_det_msgs/HumanDetectionFov[] people"), "{def}");
}

/// What a run saw: the echo's messages by topic, the node's stderr and JSON lines.
struct Run {
    topics: HashMap<String, Vec<Value>>,
    stderr: String,
    json: Vec<Value>,
    exited_in: Duration,
    exit_code: Option<i32>,
    sent_stamps: Vec<f64>,
    echo_stdout: String,
}

/// Everything one live run needs.
struct Live<'a> {
    master: &'a mut Master,
    node_args: Vec<String>,
    publisher_args: Vec<String>,
    echo_topics: Vec<String>,
    /// Start the master this long after the node (a late master), if set.
    master_late: Option<Duration>,
}

impl Live<'_> {
    fn go(self, scene: &std::path::Path) -> Run {
        let node_args: Vec<&str> = self.node_args.iter().map(String::as_str).collect();
        let node = self.master.pepper_kit_run(&node_args);
        if let Some(late) = self.master_late {
            std::thread::sleep(late);
            self.master.launch();
        }
        let echo_topics: Vec<&str> = self.echo_topics.iter().map(String::as_str).collect();
        let mut echo = self.master.echo_until_idle(&echo_topics);
        echo.wait_for("ready", Duration::from_secs(30));
        let mut pub_args = vec![scene.to_str().unwrap().to_string()];
        pub_args.extend(self.publisher_args.iter().cloned());
        let pub_args: Vec<&str> = pub_args.iter().map(String::as_str).collect();
        let publisher = self.master.python("pub_frames.py", &pub_args).finish(Duration::from_secs(120));
        assert!(publisher.exited && publisher.status.success(), "pub_frames.py: {}", publisher.stderr);
        let sent_stamps = lines(&publisher.stdout).iter().filter_map(|l| l["stamp"].as_f64()).collect();
        let echo = echo.finish(Duration::from_secs(90));
        node.sigterm();
        let t = Instant::now();
        let node = node.finish(Duration::from_secs(10));
        let exited_in = t.elapsed();
        assert!(node.exited, "pepper-kit run did not stop within 10 s of SIGTERM");
        let mut topics: HashMap<String, Vec<Value>> = HashMap::new();
        for l in lines(&echo.stdout) {
            if let Some(topic) = l["topic"].as_str() {
                topics.entry(topic.to_string()).or_default().push(l["msg"].clone());
            }
        }
        Run {
            topics,
            stderr: node.stderr,
            json: lines(&node.stdout),
            exited_in,
            exit_code: node.status.code(),
            sent_stamps,
            echo_stdout: echo.stdout,
        }
    }
}

impl Run {
    fn msgs(&self, topic: &str) -> &[Value] {
        self.topics.get(topic).map(Vec::as_slice).unwrap_or_default()
    }

    fn summary(&self) -> &Value {
        self.json.iter().rev().find_map(|l| l.get("summary")).unwrap_or_else(|| panic!("no summary: {}", self.stderr))
    }

    /// The people of the last people_det_msgs message, by ID.
    fn last_people(&self, topic: &str) -> Vec<Value> {
        let m = self.msgs(topic).last().unwrap_or_else(|| panic!("nothing on {topic}; node stderr:\n{}", self.stderr));
        m["people"].as_array().unwrap().clone()
    }
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

const OUTPUTS: [&str; 5] = [
    "/humans/fov:people_det_msgs/HumanDetectionFovArray",
    "/humans/bodies/tracked:hri_msgs/IdsList",
    "/pepper_kit/markers:visualization_msgs/MarkerArray",
    "/tf:tf2_msgs/TFMessage",
    "/pepper_kit/turned_away:hri_msgs/IdsList",
];

/// The photo's people, in front of a plane turned 30 degrees, are published on every output
/// topic with the image stamps, on the plane, facing the way the plane faces.
#[test]
fn run_publishes_the_people_of_a_real_photo() {
    let _one = serial();
    let plane = Plane { yaw_deg: 30.0, distance_m: 2.5 };
    let scene = scene_dir(plane);
    let mut master = Master::start();
    // rostopic (the real tool) sees our types while the node runs.
    let run = Live {
        master: &mut master,
        node_args: vec![],
        publisher_args: s(&["--rate", "5", "--count", "30"]),
        echo_topics: s(&OUTPUTS),
        master_late: None,
    }
    .go(scene.path());
    let people = detected();
    assert!(people.len() >= 2, "zidane.jpg has two people: {people:?}");

    // Stamps are the images' own.
    let fov = run.msgs("/humans/fov");
    assert_every_published_frame_arrived(run.summary(), fov.len(), 10, &run.echo_stdout, &run.stderr);
    for m in fov {
        let stamp = m["header"]["stamp"].as_f64().unwrap();
        assert!(run.sent_stamps.iter().any(|s| (s - stamp).abs() < 1e-6), "stamp {stamp} was never sent");
        assert_eq!(m["header"]["frame_id"], "camera_link");
    }
    let last = run.last_people("/humans/fov");
    assert_eq!(last.len(), people.len(), "everyone detected is tracked and published");
    let facing = plane.facing_yaw_deg();
    let mut ids = Vec::new();
    let mut gazes = 0;
    for p in &last {
        ids.push(format!("b{}", p["person_ID"]));
        // On the plane (within 3 cm) and facing as it does.
        let pos = xyz(&p["position"]);
        assert!(plane.distance_from(surface(pos)).abs() < 0.03, "position {pos:?} is off the plane");
        let torso = quaternion_yaw_deg(&p["body_orientation"]).expect("torso known");
        assert!(faces_like_the_photo(torso, facing), "torso yaw {torso:.1} (the plane faces {facing:.1})");
        // The gaze needs the face; where it is known, it faces the camera as in the photo.
        if let Some(gaze) = quaternion_yaw_deg(&p["head_orientation"]) {
            gazes += 1;
            assert!(looks_towards_the_camera(gaze), "gaze yaw {gaze:.1}");
        }
        // The joints are the detected keypoints (COCO order mapped to the paper's names).
        let j = &p["body_joints"];
        let nearest = people
            .iter()
            .min_by_key(|d| {
                let k = &d["keypoints"][0];
                ((k[0].as_f64().unwrap() - j["nose"]["x"].as_f64().unwrap()).abs() * 10.0) as i64
            })
            .unwrap();
        for (name, coco) in [("nose", 0), ("left_eye", 1), ("right_shoulder", 6), ("left_hip", 11), ("right_ankle", 16)]
        {
            let k = &nearest["keypoints"][coco];
            if k.is_null() {
                // Outside the image: not placed, and not visible in the message.
                assert_eq!(j[name]["visible"].as_f64(), Some(0.0), "{name}");
                continue;
            }
            let (x, y) = (k[0].as_f64().unwrap(), k[1].as_f64().unwrap());
            assert!((j[name]["x"].as_f64().unwrap() - x.floor()).abs() <= 1.0, "{name} x");
            assert!((j[name]["y"].as_f64().unwrap() - y.floor()).abs() <= 1.0, "{name} y");
        }
    }
    assert!(gazes >= 1, "nobody's gaze was estimated");
    // ROS4HRI: the same IDs, and a body frame and a gaze frame per person on /tf.
    let tracked = run.msgs("/humans/bodies/tracked").last().unwrap();
    let mut got: Vec<String> = tracked["ids"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().into()).collect();
    got.sort();
    ids.sort();
    assert_eq!(got, ids);
    let frames: Vec<String> = run
        .msgs("/tf")
        .iter()
        .flat_map(|m| m["transforms"].as_array().unwrap().clone())
        .map(|t| t["child_frame_id"].as_str().unwrap().to_string())
        .collect();
    for p in &last {
        let id = format!("b{}", p["person_ID"]);
        assert!(frames.contains(&format!("body_{id}")), "{frames:?}");
        let gaze_known = quaternion_yaw_deg(&p["head_orientation"]).is_some();
        assert_eq!(frames.contains(&format!("gaze_{id}")), gaze_known, "gaze_{id} on /tf iff its gaze is known");
    }
    // RViz markers: cleared, then skeleton, torso (green), gaze (red), field of view.
    let markers = run.msgs("/pepper_kit/markers").last().unwrap()["markers"].as_array().unwrap().clone();
    assert_eq!(markers[0]["action"], 3, "DELETEALL first");
    let by_ns = |ns: &str| markers.iter().filter(|m| m["ns"] == ns).cloned().collect::<Vec<_>>();
    assert_eq!(by_ns("skeleton").len(), people.len());
    assert!(by_ns("torso").iter().all(|m| m["type"] == 0 && m["color"]["g"] == 1.0 && m["color"]["r"] == 0.0));
    assert!(by_ns("gaze").iter().all(|m| m["type"] == 0 && m["color"]["r"] == 1.0 && m["color"]["g"] == 0.0));
    assert_eq!(by_ns("fov").len(), people.len());
    // The man on the right (Zidane) faces the camera and sees the robot; the one on the left
    // turns his head some 60 degrees towards him, at the edge of his field of view.
    let zidane = last.iter().min_by(|a, b| xyz(&a["position"])[1].total_cmp(&xyz(&b["position"])[1])).unwrap();
    let turned = run.msgs("/pepper_kit/turned_away").last().unwrap()["ids"].clone();
    assert!(!turned.as_array().unwrap().contains(&format!("b{}", zidane["person_ID"]).into()), "{turned}");
    // A clean stop on SIGTERM, with a summary.
    assert_eq!(run.exit_code, Some(0), "{}", run.stderr);
    assert!(run.exited_in < Duration::from_secs(2), "took {:?} to stop", run.exited_in);
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
}

/// A node started before its master, 32FC1 depth with bgr8 colour, a namespace and a
/// remapping, malformed depth messages, and a camera that stops for 4 s then comes back.
#[test]
fn run_survives_a_late_master_bad_messages_and_a_camera_that_stops() {
    let _one = serial();
    let plane = Plane { yaw_deg: -20.0, distance_m: 3.0 };
    let scene = scene_dir(plane);
    let mut master = Master::planned();
    let run = Live {
        master: &mut master,
        node_args: s(&["-v", "__ns:=/robot", "humans/fov:=/people_fov", "__name:=perception"]),
        publisher_args: s(&[
            "--prefix",
            "/robot/camera",
            "--colour-encoding",
            "bgr8",
            "--depth-encoding",
            "32FC1",
            "--garbage",
            "3",
            "--rate",
            "5",
            "--count",
            "24",
            "--pause-after",
            "8",
            "--pause-s",
            "4",
        ]),
        echo_topics: s(&[
            "/people_fov:people_det_msgs/HumanDetectionFovArray",
            "/robot/humans/bodies/tracked:hri_msgs/IdsList",
            "/robot/perception/markers:visualization_msgs/MarkerArray",
        ]),
        master_late: Some(Duration::from_secs(3)),
    }
    .go(scene.path());
    let err = &run.stderr;
    assert_eq!(err.matches("does not answer").count(), 1, "the late master is said once:\n{err}");
    assert!(err.contains("connected to the ROS master"), "{err}");
    assert_eq!(err.matches("bytes of data for").count(), 1, "malformed depth is said once:\n{err}");
    let back = err.find("frames are back").unwrap_or_else(|| panic!("the camera's return is not said:\n{err}"));
    assert_eq!(err[..back].matches("is the camera running").count(), 1, "the stop is said once:\n{err}");
    let summary = run.summary();
    assert!(summary["messages_refused"].as_u64().unwrap() >= 3, "{summary}");
    // Frames after the pause were processed too, and metres were read as metres (32FC1).
    let fov = run.msgs("/people_fov");
    let pause_end = run.sent_stamps[8];
    assert!(fov.iter().any(|m| m["header"]["stamp"].as_f64().unwrap() >= pause_end), "nothing after the pause");
    for p in run.last_people("/people_fov") {
        let pos = xyz(&p["position"]);
        assert!(plane.distance_from(surface(pos)).abs() < 0.03, "position {pos:?} is off the plane");
        let torso = quaternion_yaw_deg(&p["body_orientation"]).expect("torso known");
        assert!(faces_like_the_photo(torso, plane.facing_yaw_deg()), "torso {torso:.1}");
    }
    assert!(!run.msgs("/robot/humans/bodies/tracked").is_empty());
    assert!(!run.msgs("/robot/perception/markers").is_empty(), "~markers is under the node's own name");
    assert_eq!(run.exit_code, Some(0), "{err}");
}

/// Unaligned depth (its own camera and the driver's extrinsics), registered per keypoint,
/// places people where aligned depth does and where the plane is.
#[test]
fn unaligned_depth_is_registered_like_aligned_depth() {
    let _one = serial();
    let plane = Plane { yaw_deg: 15.0, distance_m: 2.0 };
    let scene = scene_dir(plane);
    let mut positions: Vec<Vec<[f64; 3]>> = Vec::new();
    for unaligned in [false, true] {
        let mut master = Master::start();
        let mut publisher_args = s(&["--rate", "5", "--count", "15"]);
        let mut node_args = vec![];
        if unaligned {
            publisher_args.push("--unaligned".into());
            node_args = s(&["--depth-mode", "unaligned"]);
        }
        let run =
            Live { master: &mut master, node_args, publisher_args, echo_topics: s(&OUTPUTS[..1]), master_late: None }
                .go(scene.path());
        let mut people = run.last_people("/humans/fov");
        people.sort_by_key(|p| (xyz(&p["position"])[1] * 1000.0) as i64);
        let got: Vec<[f64; 3]> = people.iter().map(|p| xyz(&p["position"])).collect();
        for p in &got {
            assert!(plane.distance_from(surface(*p)).abs() < 0.03, "unaligned={unaligned}: {p:?} off the plane");
        }
        positions.push(got);
    }
    assert_eq!(positions[0].len(), positions[1].len());
    for (a, b) in positions[0].iter().zip(&positions[1]) {
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        assert!(d < 0.02, "aligned {a:?} and unaligned {b:?} differ by {d:.3} m");
    }
}

/// `rostopic`, the real tool, reads our publications.
#[test]
fn rostopic_reads_the_runtime_topics() {
    let _one = serial();
    let scene = scene_dir(Plane { yaw_deg: 0.0, distance_m: 2.5 });
    let master = Master::start();
    let mut node = master.pepper_kit_run(&["-v"]);
    // 30 s of frames: each rostopic below starts a Python process, which takes seconds on a
    // loaded machine, and the last one must still find a person being published.
    let publisher = master.python("pub_frames.py", &[scene.path().to_str().unwrap(), "--rate", "5", "--count", "150"]);
    let rostopic = |args: &[&str]| {
        let out =
            master.env(&mut Command::new("timeout")).args(["20", "/usr/bin/rostopic"]).args(args).output().unwrap();
        (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned())
    };
    // Once people are tracked (three hits), the status says so.
    let until = Instant::now() + Duration::from_secs(60);
    let tracking = |node: &super::rosenv::Proc| {
        let err = node.stderr();
        err.lines().any(|l| l.split_whitespace().rev().nth(1).is_some_and(|n| n.parse::<u32>().is_ok_and(|n| n > 0)))
    };
    while !tracking(&node) {
        assert!(Instant::now() < until && node.child.try_wait().unwrap().is_none(), "the node never tracked anyone");
        std::thread::sleep(Duration::from_millis(200));
    }
    let (ok, fov) = rostopic(&["echo", "-n", "1", "/humans/fov"]);
    assert!(ok && fov.contains("person_ID") && fov.contains("body_orientation"), "{fov}");
    let (ok, kind) = rostopic(&["type", "/humans/fov"]);
    assert!(ok && kind.trim() == "people_det_msgs/HumanDetectionFovArray", "{kind}");
    // A body tracked now (the list also keeps the topics of people tracked a moment).
    let (_, tracked) = rostopic(&["echo", "-n", "1", "/humans/bodies/tracked"]);
    let id = tracked
        .split(['[', ']', ',', '\'', '"', ' ', '\n'])
        .find(|w| w.starts_with('b'))
        .unwrap_or_else(|| panic!("no ids: {tracked}"));
    let (_, list) = rostopic(&["list"]);
    let body = list
        .lines()
        .find(|l| l.ends_with(&format!("/{id}/skeleton2d")))
        .unwrap_or_else(|| panic!("no skeleton2d of {id}: {list}"));
    let (ok, skel) = rostopic(&["echo", "-n", "1", body]);
    assert!(ok && skel.matches("x:").count() == 18, "{skel}");
    let position = body.replace("/skeleton2d", "/position");
    let (ok, pos) = rostopic(&["echo", "-n", "1", &position]);
    assert!(ok && pos.contains("frame_id: \"camera_link\""), "{pos}");
    // A subscriber of the wrong type gets nothing, and the node says why (roslibrust's
    // warning, passed to the log).
    let wrong = master
        .python("echo.py", &["--connect-timeout", "5", "--duration", "3", "/humans/fov:hri_msgs/IdsList"])
        .finish(Duration::from_secs(60));
    let wrong_lines = lines(&wrong.stdout);
    assert!(wrong_lines.iter().all(|l| l["topic"].is_null()), "a wrong type was served: {}", wrong.stdout);
    assert!(wrong_lines.iter().any(|l| l["done"] == true), "echo.py: {}", wrong.stderr);
    let _ = publisher.finish(Duration::from_secs(60));
    node.sigterm();
    let out = node.finish(Duration::from_secs(10));
    assert!(out.exited && out.status.success(), "{}", out.stderr);
    assert!(out.stderr.contains("md5sums do not match"), "the refused subscriber is not said:\n{}", out.stderr);
}

/// The walkthrough of docs/ros.md: the sample frame folder as a bag, played by the real
/// `rosbag play` into `pepper-kit run`, and people on `rostopic echo /humans/fov`, facing the
/// way the sample's plane does (20 degrees off the camera axis).
#[test]
fn the_sample_bag_played_by_rosbag_gives_people() {
    let _one = serial();
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("sample.bag");
    let out = super::common::run(&[
        "bag",
        "from-frames",
        super::common::data("ros-sample").to_str().unwrap(),
        bag.to_str().unwrap(),
        "--repeat",
        "10",
        "--fps",
        "5",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Python's rosbag reads what we wrote, with the types and counts of realsense2_camera.
    let master = Master::start();
    let info = master.env(&mut Command::new("/usr/bin/rosbag")).args(["info", "--yaml"]).arg(&bag).output().unwrap();
    let info = String::from_utf8_lossy(&info.stdout);
    for topic in ["/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw", "/camera/color/camera_info"] {
        assert!(info.contains(topic), "{topic} missing: {info}");
    }
    assert!(info.contains("messages: 40"), "{info}");
    let node = master.pepper_kit_run(&[]);
    let mut rosbag = Command::new("/usr/bin/rosbag");
    master.env(&mut rosbag).args(["play", "-q", "-l"]).arg(&bag);
    let rosbag = super::rosenv::Proc::spawn(rosbag, master.home.path(), "rosbag-play");
    let echo = master
        .env(&mut Command::new("timeout"))
        .args(["40", "/usr/bin/rostopic", "echo", "-n", "8", "/humans/fov"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&echo.stdout).into_owned();
    // The last torso orientation printed: w and z of a rotation about z.
    let last = text.rfind("body_orientation:").unwrap_or_else(|| panic!("no people on /humans/fov:\n{text}"));
    let value = |key: &str| -> f64 {
        text[last..].lines().find_map(|l| l.trim().strip_prefix(key)?.trim().parse().ok()).unwrap_or(f64::NAN)
    };
    let yaw = 2.0 * value("z:").atan2(value("w:")).to_degrees();
    let facing = Plane { yaw_deg: 20.0, distance_m: 2.5 }.facing_yaw_deg();
    assert!(faces_like_the_photo(yaw, facing), "torso yaw {yaw:.1}:\n{text}");
    let _ = rosbag.finish(Duration::ZERO);
    node.sigterm();
    let node = node.finish(Duration::from_secs(10));
    assert!(node.exited && node.status.success(), "{}", node.stderr);
}

/// Bad ROS arguments and a bad master URI are refused before anything starts.
#[test]
fn run_refuses_bad_ros_arguments() {
    for (args, env, needle) in [
        (vec!["run", "camera"], None, "expected KEY:=VALUE"),
        (vec!["run", "__node:=x"], None, "unknown special key"),
        (vec!["run", "a:=1b"], None, "not a legal ROS name"),
        (vec!["run"], Some("localhost:11311"), "is not an http:// URI"),
    ] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_pepper-kit"));
        cmd.args(&args).current_dir(root()).env_remove("PEPPER_KIT_CONFIG");
        match env {
            Some(uri) => cmd.env("ROS_MASTER_URI", uri),
            None => cmd.env_remove("ROS_MASTER_URI"),
        };
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle) && err.contains("hint:"), "{args:?}: {err}");
    }
}

/// `pepper-kit run` listening on a master that has then been stopped, once it has said so.
fn a_node_whose_master_is_gone() -> (Master, super::rosenv::Proc) {
    let mut master = Master::start();
    let mut node = master.pepper_kit_run(&["-v"]);
    node.wait_for_err("listening on", Duration::from_secs(30));
    master.stop();
    node.wait_for_err("does not answer", Duration::from_secs(30));
    (master, node)
}

/// A master that goes away is said once; one that comes back without knowing the node (a
/// restarted roscore) makes the node exit with an error, for systemd to restart it.
#[test]
fn run_exits_for_a_restart_when_the_master_forgets_it() {
    let _one = serial();
    let (mut master, node) = a_node_whose_master_is_gone();
    master.launch();
    let out = node.finish(Duration::from_secs(20));
    assert!(out.exited, "the node did not notice the restarted master:\n{}", out.stderr);
    assert_eq!(out.status.code(), Some(3), "{}", out.stderr);
    assert!(out.stderr.contains("no longer knows /pepper_kit") && out.stderr.contains("hint:"), "{}", out.stderr);
    assert_eq!(out.stderr.matches("does not answer").count(), 1, "said once:\n{}", out.stderr);
}

/// SIGTERM stops the node promptly even when its master is gone (systemd stopping the service
/// after roscore died): it does not wait on the dead master to unregister.
#[test]
fn run_stops_on_sigterm_while_its_master_is_gone() {
    let _one = serial();
    let (_master, node) = a_node_whose_master_is_gone();
    let asked = Instant::now();
    node.sigterm();
    let out = node.finish(Duration::from_secs(15));
    assert!(out.exited, "the node did not stop on SIGTERM without its master:\n{}", out.stderr);
    assert!(out.status.success(), "{}", out.stderr);
    eprintln!("stopped {:.2} s after SIGTERM", asked.elapsed().as_secs_f64());
}

#[test]
fn ros_hz_gives_each_topics_rate_and_exit_3_without_a_master() {
    let _serial = serial();
    let master = Master::start();
    let mut cmd = Command::new("/usr/bin/rostopic");
    master.env(&mut cmd).args(["pub", "-r", "20", "/chatter", "std_msgs/String", "data: hi"]);
    let _pub = super::rosenv::Proc::spawn(cmd, master.home.path(), "rostopic-pub");
    let hz = |uri: &str| {
        Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
            .args(["--json", "ros", "hz", "chatter", "/silent", "--master", uri, "--seconds", "3"])
            .env("ROS_IP", "127.0.0.1")
            .output()
            .unwrap()
    };
    // rostopic pub -r 20 is the truth: 20 Hz within 10 %, however late the first message came.
    let o = hz(&master.uri());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = lines(&String::from_utf8_lossy(&o.stdout));
    assert_eq!(v.len(), 2, "{v:?}");
    assert_eq!(v[0]["topic"], "/chatter");
    let got = v[0]["hz"].as_f64().unwrap();
    assert!((got - 20.0).abs() < 2.0, "{got}");
    assert!(v[0]["messages"].as_u64().unwrap() >= 30, "{}", v[0]);
    assert_eq!((v[1]["messages"].as_u64(), v[1]["hz"].is_null()), (Some(0), true), "{}", v[1]);
    // No master there: exit 3, naming it.
    drop(master);
    let o = hz("http://127.0.0.1:9");
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("the ROS master at http://127.0.0.1:9"));
}
