//! `pepper-kit doctor` over the real loopback sshd in front of the simulated Jetson, after a real
//! `pepper-kit provision` of it, with what the other parts of the kit leave on a running Jetson
//! put there by hand in the shared formats (an engine set, a deployed release, the runtime's
//! status file rewritten every half second, the calibration), a loopback TCP listener standing
//! in for Pepper's NAOqi port, and a real ROS master with real publishers (`rostopic pub`) for
//! `/joint_states` and the camera topics. A healthy kit passes every check; then each fault is
//! injected alone (one input changed) and must be named by exactly its check, and nothing else.

use std::net::TcpListener;
use std::path::Path;
use std::process::{Command, Output};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use super::common::{code, json_lines, root, stderr, stdout};
use super::provision::provision;
use super::rosenv::{self, Master, Proc};
use super::sshd::{JetPack, OC_EVENTS_DIR, Sshd, set_camera_speed, set_oc_events};

/// The publishers of a test, stopped when it ends (a dropped `Proc` kills its process group).
type Publishers = Vec<Proc>;

/// `rostopic pub -r HZ TOPIC TYPE '{}'` for naoqi_driver's joint states (15 Hz) and
/// realsense2_camera's colour and aligned depth (30 Hz).
fn publish(master: &Master) -> Publishers {
    let mut v = Vec::new();
    for (topic, kind, hz) in [
        ("/joint_states", "sensor_msgs/JointState", "15"),
        ("/camera/color/image_raw", "sensor_msgs/Image", "30"),
        ("/camera/aligned_depth_to_color/image_raw", "sensor_msgs/Image", "30"),
    ] {
        let mut cmd = Command::new("/usr/bin/rostopic");
        master.env(&mut cmd).args(["pub", "-r", hz, topic, kind, "{}"]);
        v.push(Proc::spawn(cmd, master.home.path(), "rostopic-pub"));
    }
    v
}

pub fn now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs_f64()
}

/// The runtime's processed rate in the statuses written here.
pub const PROCESSED_HZ: f64 = 29.6;

/// The runtime's status file as `pepper-kit run` writes it (temp + rename): started at
/// `started_unix`, written at `updated_unix`, having processed [`PROCESSED_HZ`] frames a second since.
pub fn write_status(path: &Path, started_unix: f64, updated_unix: f64) {
    let frames = ((updated_unix - started_unix) * PROCESSED_HZ).round() as u64;
    let text = format!(
        r#"{{"version": "0.1.0", "pid": 4321, "started_unix": {started_unix:.3}, "updated_unix": {updated_unix:.3}, "input_hz": 30.0,
            "processed_hz": {PROCESSED_HZ}, "frames_in": {}, "frames_processed": {frames}, "drops": 0, "people": 1,
            "provider": "TensorRT", "last_error": null}}"#,
        frames + 10
    );
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text).unwrap();
    std::fs::rename(&tmp, path).unwrap();
}

/// A running runtime's status: rewritten every half second until dropped.
pub struct LiveStatus {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl LiveStatus {
    pub fn start(path: &Path) -> LiveStatus {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let (flag, path) = (stop.clone(), path.to_path_buf());
        let started = now() - 300.0;
        let thread = std::thread::spawn(move || {
            while !flag.load(Ordering::Relaxed) {
                write_status(&path, started, now());
                std::thread::sleep(Duration::from_millis(500));
            }
        });
        LiveStatus { stop, thread: Some(thread) }
    }
}

impl Drop for LiveStatus {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// SHA-256 by coreutils' sha256sum (not the code under test).
fn sha256sum(path_or_text: &[u8]) -> String {
    use std::io::Write;
    let mut child = Command::new("sha256sum")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(path_or_text).unwrap();
    let out = child.wait_with_output().unwrap();
    String::from_utf8(out.stdout).unwrap().split_whitespace().next().unwrap().to_string()
}

/// What a Jetson of `jp` has once `deploy` and `model build` ran: a release with the model,
/// `current`, and the engine set built on it, keyed as the shared format says. The key is
/// hashed here by sha256sum over canonical JSON written out by hand (keys sorted, no spaces).
fn deploy_and_build_engine(s: &Sshd, jp: JetPack) {
    let kit = s.path("opt/pepper-kit");
    let share = kit.join("releases/0.1.0-0a1b2c3d/share");
    std::fs::create_dir_all(&share).unwrap();
    let model = std::fs::read(root().join("models/yolo11n-pose-dynamic.onnx")).unwrap();
    std::fs::write(share.join("yolo11n-pose-dynamic.onnx"), &model).unwrap();
    // The deployed binary: this machine's, which the doctor runs on the Jetson for `ros hz`.
    let bin = kit.join("releases/0.1.0-0a1b2c3d/bin");
    std::fs::create_dir_all(&bin).unwrap();
    let exe = std::path::Path::new(env!("CARGO_BIN_EXE_pepper-kit"));
    if std::fs::hard_link(exe, bin.join("pepper-kit")).is_err() {
        std::fs::copy(exe, bin.join("pepper-kit")).unwrap();
    }
    std::os::unix::fs::symlink("releases/0.1.0-0a1b2c3d", kit.join("current")).unwrap();
    let model_sha = sha256sum(&model);
    // The simulated Jetsons' TensorRT packages: 8.5.2.2 (JetPack 5.1.3), 10.3.0.30 (JetPack 6.2).
    let (trt, l4t) = match jp {
        JetPack::Five => ("8.5.2", "35.5.0"),
        JetPack::Six => ("10.3.0", "36.4.3"),
    };
    let canonical = format!(
        r#"{{"gpu":"Orin (nvgpu)","input":[640,384],"l4t":"{l4t}","model_sha256":"{model_sha}","precision":"fp16","tensorrt":"{trt}"}}"#
    );
    let key = sha256sum(canonical.as_bytes());
    let dir = kit.join("engines").join(&key[..16]);
    std::fs::create_dir_all(&dir).unwrap();
    let meta = serde_json::json!({
        "key": key, "model_sha256": model_sha, "tensorrt": trt, "l4t": l4t, "gpu": "Orin (nvgpu)",
        "precision": "fp16", "input": [640, 384], "workspace_mib": 1024, "built_unix": 1.0e9,
        "trtexec": {"throughput_qps": 210.0, "latency_ms": {"min": 4.1, "mean": 4.7, "median": 4.7, "p90": 4.9, "p95": 5.0, "p99": 5.2},
                    "gpu_compute_ms": {"min": 3.9, "mean": 4.5, "median": 4.5, "p90": 4.7, "p95": 4.8, "p99": 5.0}},
        "drift": {}
    });
    std::fs::write(dir.join("engine.json"), meta.to_string()).unwrap();
    std::fs::write(dir.join("TensorrtExecutionProvider_cache_sm87.engine"), b"engine bytes").unwrap();
    std::os::unix::fs::symlink(&key[..16], kit.join("engines/active")).unwrap();
}

/// naoqi.conf pointing at `port` on loopback (Pepper's NAOqi in the tests).
fn point_naoqi_at(s: &Sshd, port: u16) {
    let conf = s.path("etc/pepper-kit/naoqi.conf");
    let text = std::fs::read_to_string(&conf).unwrap();
    let text: String = text
        .lines()
        .map(|l| match l.split_once('=') {
            Some(("NAOQI_IP", _)) => "NAOQI_IP=127.0.0.1".to_string(),
            Some(("NAOQI_PORT", _)) => format!("NAOQI_PORT={port}"),
            _ => l.to_string(),
        })
        .map(|l| l + "\n")
        .collect();
    std::fs::write(conf, text).unwrap();
}

fn doctor(s: &Sshd, master: &Master, known_hosts: &Path) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_pepper-kit"));
    master.env(&mut cmd).env_remove("PEPPER_KIT_CONFIG").args(["--json", "doctor"]).args(s.flags(known_hosts));
    cmd.args(["--ros-master", &master.uri(), "--ros-seconds", "3"]).output().unwrap()
}

/// check name -> the check's JSON line.
fn checks(o: &Output) -> Vec<serde_json::Value> {
    json_lines(o).into_iter().filter(|l| l["event"] == "check").collect()
}

fn failing(o: &Output) -> Vec<String> {
    checks(o).iter().filter(|c| c["outcome"] == "fail").map(|c| c["name"].as_str().unwrap().to_string()).collect()
}

fn check<'a>(all: &'a [serde_json::Value], name: &str) -> &'a serde_json::Value {
    all.iter().find(|c| c["name"] == name).unwrap_or_else(|| panic!("no check {name}"))
}

/// The sixteen checks, by name, as the doctor must report them.
const ALL: [&str; 16] = [
    "ssh",
    "l4t",
    "qspi-firmware",
    "power-mode",
    "throttling",
    "camera-link",
    "udev-rules",
    "realsense-versions",
    "naoqi",
    "engine",
    "runtime-service",
    "status-file",
    "calibration",
    "ros-master",
    "joint-states",
    "camera-topics",
];

/// Runs the doctor with one fault in place and asserts exactly `name` fails, with `fix_says` in its fix.
fn only_fails(o: &Output, name: &str, fix_says: &str) -> serde_json::Value {
    assert_eq!(code(o), 1, "{name}: {}\n{}", stdout(o), stderr(o));
    assert_eq!(failing(o), [name], "{}", stdout(o));
    let all = checks(o);
    let c = check(&all, name).clone();
    assert!(c["fix"].as_str().unwrap().contains(fix_says), "{name}: {c}");
    c
}

fn a_provisioned_kit_passes_and_each_fault_is_named_by_its_check(jp: JetPack) {
    let _serial = rosenv::serial();
    let s = Sshd::jetpack(jp);
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 0, "provision: {}\n{}", stdout(&o), stderr(&o));
    deploy_and_build_engine(&s, jp);
    std::fs::create_dir_all(s.path("opt/pepper-kit/calibration")).unwrap();
    std::fs::copy(
        root().join("calibration/example-extrinsics.yaml"),
        s.path("opt/pepper-kit/calibration/extrinsics.yaml"),
    )
    .unwrap();
    s.mark_service_active("pepper-kit.service", true);
    let naoqi = TcpListener::bind("127.0.0.1:0").unwrap();
    point_naoqi_at(&s, naoqi.local_addr().unwrap().port());
    let mut status = LiveStatus::start(&s.status_file());
    let master = Master::start();
    let _pubs = publish(&master);
    let kh = s.trusted_known_hosts();
    set_oc_events(s.dir.path(), [0, 0, 0]);

    // Healthy: every check runs and passes.
    let o = doctor(&s, &master, &kh);
    let all = checks(&o);
    let names: Vec<&str> = all.iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, ALL);
    for c in &all {
        assert_eq!(c["outcome"], "pass", "{c}\n{}", stderr(&o));
    }
    assert_eq!(code(&o), 0);
    let summary = json_lines(&o).into_iter().find(|l| l["event"] == "doctor").unwrap();
    assert_eq!((summary["passed"].as_u64(), summary["failed"].as_u64()), (Some(16), Some(0)));
    // rostopic pub -r 15: measured from the host within 2 Hz of it.
    let rates = check(&all, "joint-states")["detail"].as_str().unwrap().to_string();
    // Received on the Jetson, by its deployed pepper-kit, from the master on its loopback.
    assert!(rates.starts_with("on the Jetson, over 3 s"), "{rates}");
    let m = check(&all, "ros-master")["detail"].as_str().unwrap().to_string();
    assert_eq!(m, format!("http://127.0.0.1:{} (on the Jetson) answers", master.port));
    let hz: f64 = rates.split("/joint_states ").nth(1).and_then(|r| r.split(' ').next()).unwrap().parse().unwrap();
    assert!((hz - 15.0).abs() < 2.0, "{rates}");
    assert!(check(&all, "naoqi")["detail"].as_str().unwrap().contains("login itself (qi protocol) is not tried"));

    // USB 2 camera.
    set_camera_speed(s.dir.path(), "480");
    let c = only_fails(&doctor(&s, &master, &kh), "camera-link", "USB 3");
    assert!(c["why"].as_str().unwrap().contains("USB 2 link (480 Mb/s)"), "{c}");
    // No camera at all: provision would skip, the doctor fails.
    std::fs::remove_dir_all(s.path("sysbus/usb/devices/2-1")).unwrap();
    let c = only_fails(&doctor(&s, &master, &kh), "camera-link", "USB 3 ports");
    assert_eq!(c["why"], "no RealSense camera on USB", "{c}");
    set_camera_speed(s.dir.path(), "5000");

    // Wrong power mode: 15W (mode 0 on both releases; the kit wants 7W).
    s.set_power_mode("0");
    let c = only_fails(&doctor(&s, &master, &kh), "power-mode", &format!("sudo nvpmodel -m {}", jp.kit_mode_id()));
    assert!(c["why"].as_str().unwrap().contains("15W (0)"), "{c}");
    s.set_power_mode(jp.kit_mode_id());

    // The module throttled since boot (a sagging supply, say); a kernel without the counters
    // is skipped, said why.
    set_oc_events(s.dir.path(), [3, 0, 1]);
    let c = only_fails(&doctor(&s, &master, &kh), "throttling", "--under-load` to see when");
    assert!(c["why"].as_str().unwrap().contains("OC1 3, OC2 0, OC3 1"), "{c}");
    std::fs::remove_dir_all(s.path(OC_EVENTS_DIR)).unwrap();
    let o = doctor(&s, &master, &kh);
    let c = check(&checks(&o), "throttling").clone();
    assert!(c["outcome"] == "skip" && c["why"].as_str().unwrap().contains("soctherm_oc"), "{c}");
    set_oc_events(s.dir.path(), [0, 0, 0]);

    // Missing engine.
    let active = s.path("opt/pepper-kit/engines/active");
    let target = std::fs::read_link(&active).unwrap();
    std::fs::remove_file(&active).unwrap();
    only_fails(&doctor(&s, &master, &kh), "engine", "pepper-kit model build");
    std::os::unix::fs::symlink(&target, &active).unwrap();

    // Stopped service: named once; its status file is then not judged.
    s.mark_service_active("pepper-kit.service", false);
    let o = doctor(&s, &master, &kh);
    only_fails(&o, "runtime-service", "sudo systemctl start pepper-kit.service");
    assert_eq!(check(&checks(&o), "status-file")["outcome"], "skip");
    s.mark_service_active("pepper-kit.service", true);

    // Stale status file: the runtime stopped writing a minute ago.
    drop(status);
    write_status(&s.status_file(), now() - 400.0, now() - 60.0);
    let c = only_fails(&doctor(&s, &master, &kh), "status-file", "journalctl -u pepper-kit.service");
    // Written 60 s before the doctor started; it reads the device's clock a few seconds later.
    let ago: f64 =
        c["why"].as_str().unwrap().split("last written ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!((60.0..75.0).contains(&ago), "{c}");
    status = LiveStatus::start(&s.status_file());

    // NAOqi's port closed: refused, with the 2.8+ port advice.
    let closed = TcpListener::bind("127.0.0.1:0").unwrap();
    let closed_port = closed.local_addr().unwrap().port();
    drop(closed);
    point_naoqi_at(&s, closed_port);
    only_fails(&doctor(&s, &master, &kh), "naoqi", "nao_port:=9503");
    point_naoqi_at(&s, naoqi.local_addr().unwrap().port());

    // The camera driver stops publishing colour: camera-topics names its service.
    drop(_pubs);
    let mut cmd = Command::new("/usr/bin/rostopic");
    master.env(&mut cmd).args(["pub", "-r", "15", "/joint_states", "sensor_msgs/JointState", "{}"]);
    let _joint_only = Proc::spawn(cmd, master.home.path(), "rostopic-pub");
    let c = only_fails(&doctor(&s, &master, &kh), "camera-topics", "realsense-camera.service");
    assert!(c["why"].as_str().unwrap().contains("nothing on /camera/color/image_raw"), "{c}");
    // No deployed binary: this machine listens instead, and says so.
    let deployed = s.path("opt/pepper-kit/releases/0.1.0-0a1b2c3d/bin/pepper-kit");
    std::fs::rename(&deployed, s.path("pepper-kit.away")).unwrap();
    let o = doctor(&s, &master, &kh);
    let j = check(&checks(&o), "joint-states").clone();
    assert_eq!(j["outcome"], "pass", "{j}");
    assert!(j["detail"].as_str().unwrap().starts_with("from this machine (no deployed pepper-kit"), "{j}");
    std::fs::rename(s.path("pepper-kit.away"), &deployed).unwrap();
    // No master at that port: the Jetson's `ros hz` says so, and the rates are skipped.
    let nowhere = Master::planned();
    let o = doctor(&s, &nowhere, &kh);
    let c = only_fails(&o, "ros-master", "ros-master.service");
    let why = c["why"].as_str().unwrap();
    assert!(why.contains(&format!("http://127.0.0.1:{} (on the Jetson) does not answer", nowhere.port)), "{c}");
    assert_eq!(check(&checks(&o), "camera-topics")["outcome"], "skip");

    // A changed host key: the ssh check fails (exit 1, not 3), everything else is skipped.
    let other = s.path("other_key");
    let keygen =
        Command::new("ssh-keygen").args(["-q", "-t", "ed25519", "-N", ""]).arg("-f").arg(&other).output().unwrap();
    assert!(keygen.status.success());
    let key = std::fs::read_to_string(s.path("other_key.pub")).unwrap();
    let mut it = key.split_whitespace();
    let changed = s.path("changed_known_hosts");
    std::fs::write(&changed, format!("[127.0.0.1]:{} {} {}\n", s.port, it.next().unwrap(), it.next().unwrap()))
        .unwrap();
    let o = doctor(&s, &master, &changed);
    let c = only_fails(&o, "ssh", "ssh-keygen");
    assert!(c["why"].as_str().unwrap().contains("CHANGED"), "{c}");
    assert!(checks(&o).iter().filter(|c| c["name"] != "ssh").all(|c| c["outcome"] == "skip"), "{}", stdout(&o));
    drop(status);
}

#[test]
fn a_provisioned_kit_passes_and_each_fault_is_named_by_its_check_jetpack_5() {
    a_provisioned_kit_passes_and_each_fault_is_named_by_its_check(JetPack::Five)
}

#[test]
fn a_provisioned_kit_passes_and_each_fault_is_named_by_its_check_jetpack_6() {
    a_provisioned_kit_passes_and_each_fault_is_named_by_its_check(JetPack::Six)
}

#[test]
fn an_unreachable_host_is_exit_3_with_every_check_skipped() {
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let kh = tempfile::NamedTempFile::new().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
        .env_remove("PEPPER_KIT_CONFIG")
        .args(["--json", "doctor", "--host", "root@127.0.0.1", "--port", &port.to_string(), "--known-hosts"])
        .arg(kh.path())
        .args(["--connect-timeout", "3"])
        .output()
        .unwrap();
    assert_eq!(code(&o), 3, "{}\n{}", stdout(&o), stderr(&o));
    let all = checks(&o);
    assert_eq!(all.len(), 16);
    assert_eq!(check(&all, "ssh")["outcome"], "fail");
    assert!(check(&all, "ssh")["why"].as_str().unwrap().contains("cannot connect"), "{}", stdout(&o));
    assert!(all.iter().skip(1).all(|c| c["outcome"] == "skip" && c["why"] == "the Jetson cannot be reached"));
}
