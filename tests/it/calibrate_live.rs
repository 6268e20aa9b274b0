//! `pepper-kit calibrate --ros` against a real ROS master ([`super::rosenv`]) and the
//! simulated Pepper of [`super::pepper_sim`] (naoqi_driver's /joint_angles and /joint_states,
//! the RealSense's colour images rendered at the head's current pose, smeared while it moves).
//!
//! The truth is the simulator's mount ([`super::calibrate::printed_mount`], 3.5 mm and 0.87
//! degrees off the nominal); what is asserted is what the command measured and did: the
//! recovered mount, the views it kept (never an image taken while the head moved), the commands
//! it sent, the views it saved (solved again offline), and its refusals.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use roslibrust::RosMessageType;
use serde_json::Value;

use super::calibrate::{calibrate_views, err, grid, nominal, pose_of, printed_mount, write_pose};
use super::common;
use super::pepper_sim::{Behaviour, Sim, SimConfig};
use super::rosenv::{Finished, Master, Proc, free_port, lines, require_ros, serial};
use pepper_kit::ros::msgs::naoqi_bridge_msgs::JointAnglesWithSpeed;

/// `pepper-kit calibrate --ros --json` on `master`, the nominal and the outputs in `dir`.
fn calibrate_ros(master: &Master, dir: &Path, extra: &[&str]) -> Proc {
    let nominal_file = dir.join("nominal.yaml");
    write_pose(&nominal_file, "Head", "camera_link", &nominal());
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_pepper-kit"));
    master
        .env(&mut cmd)
        .current_dir(dir)
        .env_remove("PEPPER_KIT_CONFIG")
        .args(["calibrate", "--ros", "--master", &master.uri(), "--tag-size", "0.16", "--json"])
        .arg("--nominal")
        .arg(&nominal_file)
        .arg("--out")
        .arg(dir.join("out"))
        .args(extra);
    Proc::spawn(cmd, master.home.path(), "calibrate")
}

/// The report line and the event lines of a run.
fn report_and_events(f: &Finished) -> (Value, Vec<Value>) {
    let all = lines(&f.stdout);
    let report = all.iter().find(|l| l.get("estimate").is_some()).cloned();
    let report = report.unwrap_or_else(|| panic!("no report:\n{}\n{}", f.stdout, f.stderr));
    (report, all.into_iter().filter(|l| l.get("event").is_some()).collect())
}

/// The image stamps the simulator marked as taken while the head moved.
fn moving_stamps(sim_log: &str) -> Vec<f64> {
    sim_log
        .lines()
        .filter_map(|l| l.strip_prefix("sim: image "))
        .filter(|l| l.ends_with(" moving"))
        .filter_map(|l| l.split(' ').next()?.parse().ok())
        .collect()
}

/// The stamps of a saved views folder.
fn saved_stamps(dir: &Path) -> Vec<f64> {
    std::fs::read_to_string(dir.join("stamps.txt"))
        .unwrap()
        .lines()
        .map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap())
        .collect()
}

fn assert_no_moving_views(saved: &Path, sim_log: &str) {
    let moving = moving_stamps(sim_log);
    assert!(!moving.is_empty(), "the simulator moved its head while imaging");
    for s in saved_stamps(saved) {
        assert!(moving.iter().all(|m| (m - s).abs() > 1e-6), "view stamped {s} is an image taken while the head moved");
        assert!(
            sim_log.contains(&format!("sim: image {s:?} still")),
            "view stamped {s} is not an image the simulator took"
        );
    }
}

#[test]
fn the_joint_angle_command_is_naoqi_bridge_msgs_own() {
    require_ros();
    // genmsg (the MD5 every ROS node checks on connection) on the vendored file, and the sum of
    // the upstream naoqi_bridge_msgs 0.0.9 message.
    let script = "import genmsg, genmsg.msg_loader as ml, genmsg.gentools as gt, sys\n\
        ctx = genmsg.MsgContext.create_default()\n\
        search = {'naoqi_bridge_msgs': [sys.argv[1]], 'std_msgs': ['/usr/share/std_msgs/msg']}\n\
        spec = ml.load_msg_by_type(ctx, 'naoqi_bridge_msgs/JointAnglesWithSpeed', search)\n\
        ml.load_depends(ctx, spec, search)\n\
        print(gt.compute_md5(ctx, spec))\n";
    let dir = common::root().join("src/ros/msg/naoqi_bridge_msgs/msg");
    let o = Command::new("/usr/bin/python3").args(["-c", script]).arg(&dir).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md5 = String::from_utf8_lossy(&o.stdout).trim().to_string();
    assert_eq!(JointAnglesWithSpeed::DESCRIPTION.md5sum, md5);
    assert_eq!(md5, "052ca11f74a00ad6745dfff6ebc2b4d8");
    assert_eq!(JointAnglesWithSpeed::DESCRIPTION.ros_type_name, "naoqi_bridge_msgs/JointAnglesWithSpeed");
}

/// `--drive`: the head commanded through the plan; the mount recovered as offline, only
/// settled images used, and the saved views solve again offline to the same answer.
#[test]
fn live_drive_recovers_the_mount_and_its_saved_views_solve_again_offline() {
    let _g = serial();
    let master = Master::start();
    let truth = printed_mount();
    let sim = Sim::start(&master, &SimConfig::new(Behaviour::Obey, &truth));
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("saved");
    let t0 = std::time::Instant::now();
    let f =
        calibrate_ros(&master, dir.path(), &["--save-views", saved.to_str().unwrap()]).finish(Duration::from_secs(300));
    let secs = t0.elapsed().as_secs_f64();
    let commands = sim.commands();
    let complaints = sim.complaints();
    let log = sim.stop();
    assert!(f.exited && f.status.success(), "{}\n{}", f.stderr, f.stdout);
    let (r, events) = report_and_events(&f);
    let poses: Vec<&Value> = events.iter().filter(|e| e["event"] == "pose").collect();
    let plan = poses[0]["of"].as_u64().unwrap() as usize;
    let views: Vec<&Value> = events.iter().filter(|e| e["event"] == "view").collect();
    let (mm, deg) = err(&pose_of(&r["estimate"]), &truth);
    eprintln!(
        "live --drive: {mm:.3} mm {deg:.4} deg off the truth; {} views used of {} measured, {} poses commanded, {commands} commands; rms {} px; {secs:.0} s",
        r["views_used"],
        views.len(),
        poses.len(),
        r["residuals"]["rms_px"]
    );
    assert!(mm < 1.0 && deg < 0.1, "{mm} mm {deg} deg: {r}");
    // One view per pose of the plan, progress counting up to it.
    assert_eq!(r["views_used"], plan, "{r}");
    assert_eq!(poses.len(), plan);
    assert_eq!(views.last().unwrap()["good"], plan);
    assert!(views.iter().all(|v| v["used"] == true), "{views:?}");
    assert!(events.iter().any(|e| e["event"] == "saved_views" && e["views"] == plan));
    // The commands were executable by NAOqi, and none of the views was taken while moving.
    assert!(complaints.is_empty(), "{complaints:?}");
    assert!(commands >= plan, "{commands} commands for {plan} poses");
    assert_no_moving_views(&saved, &log);
    assert_eq!(r["verdict"]["pass"], true, "{r}");
    // The aligned depth of each view, checked against the tag's distance.
    assert_eq!(r["depth"]["views"], plan, "{r}");
    assert!(r["depth"]["pass"] == true && (r["depth"]["ratio"].as_f64().unwrap() - 1.0).abs() < 0.01, "{r}");
    assert!(std::fs::read_to_string(dir.path().join("out/extrinsics.yaml")).unwrap().contains("parent: Head"));

    // The saved views, solved offline: the same answer.
    let o =
        calibrate_views(dir.path(), &saved, &dir.path().join("nominal.yaml"), &dir.path().join("out2"), &["--json"]);
    assert_eq!(common::code(&o), 0, "{}", common::stderr(&o));
    let r2 = &common::json_lines(&o)[0];
    let (dmm, ddeg) = err(&pose_of(&r2["estimate"]), &pose_of(&r["estimate"]));
    eprintln!("saved views re-solved offline: {dmm:.2e} mm {ddeg:.2e} deg from the live answer");
    assert!(dmm < 1e-6 && ddeg < 1e-6, "{r2}\n{r}");
    assert_eq!(r2["views_used"], r["views_used"]);
    assert_eq!(r2["depth"], r["depth"], "the saved depth images give the same depth check");
}

/// `--manual`: the robot moves its own head (the simulator's script of the test's grid, not
/// the plan), nothing is commanded, and the views taken whenever the head settles at a new
/// pose recover the mount.
#[test]
fn live_manual_collects_a_view_at_each_pose_the_head_is_held_at() {
    let _g = serial();
    let master = Master::start();
    let truth = printed_mount();
    // A zigzag through the grid, so that each move is short.
    let mut poses: Vec<(f64, f64)> = Vec::new();
    for (k, row) in grid().chunks(5).enumerate() {
        let mut row: Vec<(f64, f64)> = row.iter().map(|p| (p.yaw, p.pitch)).collect();
        if k % 2 == 1 {
            row.reverse();
        }
        poses.extend(row);
    }
    let n = poses.len();
    let mut cfg = SimConfig::new(Behaviour::Script { poses, dwell_s: 1.5, speed: 0.5 }, &truth);
    cfg.encoding = "bgr8".into();
    cfg.depth = false;
    let sim = Sim::start(&master, &cfg);
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("saved");
    let f = calibrate_ros(&master, dir.path(), &["--manual", "--save-views", saved.to_str().unwrap()])
        .finish(Duration::from_secs(300));
    let commands = sim.commands();
    let log = sim.stop();
    assert!(f.exited && f.status.success(), "{}\n{}", f.stderr, f.stdout);
    let (r, events) = report_and_events(&f);
    let (mm, deg) = err(&pose_of(&r["estimate"]), &truth);
    let measured = events.iter().filter(|e| e["event"] == "view").count();
    eprintln!(
        "live --manual: {mm:.3} mm {deg:.4} deg off the truth; {} views used, {measured} measured",
        r["views_used"]
    );
    assert!(mm < 1.0 && deg < 0.1, "{mm} mm {deg} deg: {r}");
    assert_eq!(r["views_used"], n, "{r}");
    assert_eq!(commands, 0, "--manual must not command the head");
    assert!(events.iter().any(|e| e["event"] == "instructions"));
    assert!(r["depth"].is_null(), "no depth topic, no depth check: {r}");
    assert_no_moving_views(&saved, &log);
}

/// A robot that takes the commands but never moves its head (asleep) is refused, saying so,
/// within the per-pose timeout.
#[test]
fn a_head_that_never_moves_is_refused_not_waited_for() {
    let _g = serial();
    let master = Master::start();
    let sim = Sim::start(&master, &SimConfig::new(Behaviour::Ignore, &printed_mount()));
    let dir = tempfile::tempdir().unwrap();
    let f = calibrate_ros(&master, dir.path(), &["--timeout", "4"]).finish(Duration::from_secs(120));
    let commands = sim.commands();
    drop(sim);
    assert!(f.exited, "it hung: {}", f.stderr);
    assert_eq!(f.status.code(), Some(3), "{}\n{}", f.stderr, f.stdout);
    assert!(f.stderr.contains("the head did not move") && f.stderr.contains("/joint_angles"), "{}", f.stderr);
    assert!(f.stderr.contains("hint:") && !f.stderr.contains("panicked"), "{}", f.stderr);
    assert!(commands > 0, "the commands reached the robot");
    assert!(!dir.path().join("out/extrinsics.yaml").exists());
}

/// No master, and a master whose robot lacks the images, the camera_info or the joint states:
/// each said, naming the URI or the topic, exit 2.
#[test]
fn a_missing_master_or_topic_is_named() {
    let _g = serial();
    require_ros();
    let dir = tempfile::tempdir().unwrap();
    let nobody = format!("http://127.0.0.1:{}", free_port());
    let o = common::run_in(
        dir.path(),
        &["calibrate", "--ros", "--master", &nobody, "--tag-size", "0.16", "--timeout", "3"],
    );
    let e = common::stderr(&o);
    assert_eq!(common::code(&o), 2, "{e}");
    assert!(e.contains(&nobody) && e.contains("does not answer") && e.contains("hint:"), "{e}");

    let master = Master::start();
    type Off = fn(&mut SimConfig);
    let cases: [(&str, Off); 3] = [
        ("/camera/color/image_raw", |c| c.images = false),
        ("/camera/color/camera_info", |c| c.camera_info = false),
        ("/joint_states", |c| c.joint_states = false),
    ];
    for (topic, off) in cases {
        let mut cfg = SimConfig::new(Behaviour::Obey, &printed_mount());
        off(&mut cfg);
        let sim = Sim::start(&master, &cfg);
        let d = tempfile::tempdir().unwrap();
        let f = calibrate_ros(&master, d.path(), &["--timeout", "3"]).finish(Duration::from_secs(60));
        drop(sim);
        assert!(f.exited, "{topic}: it hung");
        assert_eq!(f.status.code(), Some(2), "{topic}: {}", f.stderr);
        let said = f.stderr.lines().find(|l| l.starts_with("error:")).unwrap_or_default().to_string();
        assert!(said.contains("no message within 3 s") && said.contains(topic), "{topic}: {}", f.stderr);
        for other in ["/camera/color/image_raw ", "/camera/color/camera_info ", "/joint_states "] {
            if other.trim() != topic {
                assert!(!said.contains(other), "{topic}: {other} is not silent: {said}");
            }
        }
    }
}

/// SIGINT stops a session cleanly: it says so, exits, and keeps the views so far.
#[test]
fn sigint_stops_a_live_session_keeping_its_views() {
    let _g = serial();
    let master = Master::start();
    let poses = vec![(-20.0, -10.0), (0.0, 10.0), (20.0, -5.0), (10.0, 12.0)];
    let sim =
        Sim::start(&master, &SimConfig::new(Behaviour::Script { poses, dwell_s: 1.5, speed: 0.5 }, &printed_mount()));
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("saved");
    let mut p = calibrate_ros(&master, dir.path(), &["--manual", "--save-views", saved.to_str().unwrap()]);
    p.wait_for("\"used\":true", Duration::from_secs(120));
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(p.child.id() as i32, libc::SIGINT);
    }
    let f = p.finish(Duration::from_secs(30));
    drop(sim);
    assert!(f.exited, "SIGINT did not stop it: {}", f.stderr);
    assert_eq!(f.status.code(), Some(3), "{}", f.stderr);
    assert!(f.stderr.contains("interrupted with") && !f.stderr.contains("panicked"), "{}", f.stderr);
    let events = lines(&f.stdout);
    let good = events.iter().filter(|e| e["event"] == "view" && e["used"] == true).count();
    assert!(good >= 1);
    assert_eq!(saved_stamps(&saved).len(), good, "the views so far are saved");
}

/// `--manual` has an overall limit: a head left still after a few poses stops the session at
/// `--max-minutes`, saying how far it got, keeping the views so far.
#[test]
fn a_manual_session_stops_at_its_time_limit_keeping_its_views() {
    let _g = serial();
    let master = Master::start();
    let poses = vec![(-20.0, -10.0), (0.0, 10.0), (20.0, -5.0)];
    let sim =
        Sim::start(&master, &SimConfig::new(Behaviour::Script { poses, dwell_s: 1.5, speed: 0.5 }, &printed_mount()));
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("saved");
    let t0 = std::time::Instant::now();
    let f = calibrate_ros(
        &master,
        dir.path(),
        &["--manual", "--max-minutes", "0.4", "--save-views", saved.to_str().unwrap()],
    )
    .finish(Duration::from_secs(120));
    let secs = t0.elapsed().as_secs_f64();
    drop(sim);
    assert!(f.exited, "{}", f.stderr);
    assert_eq!(f.status.code(), Some(3), "{}", f.stderr);
    assert!(f.stderr.contains("0.4 min are up with") && !f.stderr.contains("panicked"), "{}", f.stderr);
    assert!((24.0..60.0).contains(&secs), "stopped after {secs:.0} s for a 24 s limit");
    let events = lines(&f.stdout);
    let timed_out = events.iter().find(|e| e["event"] == "timed_out").expect("a timed_out event");
    let good = events.iter().filter(|e| e["event"] == "view" && e["used"] == true).count();
    assert!(good >= 1 && timed_out["good"] == good, "{timed_out}");
    assert_eq!(saved_stamps(&saved).len(), good, "the views so far are saved");
}
