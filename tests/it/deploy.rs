//! `pepper-kit deploy` over the real loopback sshd in front of the simulated Jetson (JetPack 5,
//! systemd 245), with this build's own binary (debug info stripped by objcopy, as a release
//! build would be) deployed and run for real by the simulated systemctl: the shipped unit runs
//! `pepper-kit run` as the service user against a real ROS master on this machine, fed by
//! `rosbag play` of the sample camera bag, and writes the real status file the health check reads.
//! The simulated Jetson says `uname -m` x86_64 for these (sim switch `arch`), aarch64 otherwise.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use serde_json::Value;
use sha2::{Digest, Sha256};

use super::common::{code, data, json_lines, model, root, stderr, stdout};
use super::rosenv::{Master, Proc, serial};
use super::sshd::{JetPack, Sshd};

/// A simulated robot: the Jetson behind sshd, provisioned by hand as `provision` leaves it for
/// the runtime (unit, user, environment files, state folder, the ONNX Runtime venv), and a
/// camera bag playing into a ROS master.
struct Robot {
    sshd: Sshd,
    known_hosts: PathBuf,
    _master: Master,
    _camera: Proc,
    work: tempfile::TempDir,
}

fn sh(s: &Sshd, argv: &[&str]) -> String {
    let o = s.root_host().run_root(argv).unwrap();
    assert!(o.success(), "{argv:?}: {}", o.tail(5));
    o.stdout_str()
}

impl Robot {
    fn new() -> Robot {
        let s = Sshd::jetpack(JetPack::Five);
        std::fs::write(s.sim_state("arch"), "x86_64\n").unwrap();
        let unit = std::fs::read_to_string(root().join("provisioning/systemd/pepper-kit.service")).unwrap();
        std::fs::create_dir_all(s.path("etc/systemd/system")).unwrap();
        std::fs::write(s.path("etc/systemd/system/pepper-kit.service"), unit).unwrap();
        let master = Master::start();
        sh(&s, &["useradd", "--system", "--no-create-home", "--shell", "/usr/sbin/nologin", "pepper-kit"]);
        sh(&s, &["install", "-d", "-o", "pepper-kit", "-g", "pepper-kit", "-m", "0750", "/opt/pepper-kit/state"]);
        std::fs::create_dir_all(s.path("etc/pepper-kit")).unwrap();
        std::fs::write(
            s.path("etc/pepper-kit/ros.env"),
            format!("ROS_MASTER_URI={}\nROS_IP=127.0.0.1\n", master.uri()),
        )
        .unwrap();
        std::fs::write(s.path("etc/pepper-kit/naoqi.conf"), "# no NAOqi in the test\n").unwrap();
        std::os::unix::fs::symlink(root().join(".venv"), s.path("opt/pepper-kit/.venv")).unwrap();
        let work = tempfile::tempdir().unwrap();
        let camera = play_sample_camera(&master, work.path());
        let known_hosts = s.trusted_known_hosts();
        Robot { sshd: s, known_hosts, _master: master, _camera: camera, work }
    }

    /// `pepper-kit --json deploy ARGS --host root@...` (stdin not a terminal).
    fn deploy(&self, args: &[&str]) -> Output {
        self.deploy_as("root", args)
    }

    /// The same as `user` (`ops`: sudo without a password).
    fn deploy_as(&self, user: &str, args: &[&str]) -> Output {
        let (head, tail) = match args.first() {
            Some(&sub) if ["status", "rollback", "prune"].contains(&sub) => (vec![sub], &args[1..]),
            _ => (vec![], args),
        };
        let mut all: Vec<String> = ["--json", "deploy"].iter().chain(head.iter()).map(|s| s.to_string()).collect();
        all.extend(self.sshd.flags_as(user, &self.known_hosts));
        all.extend(tail.iter().map(|s| s.to_string()));
        super::common::run(&all.iter().map(String::as_str).collect::<Vec<_>>())
    }

    fn current(&self) -> Option<String> {
        std::fs::read_link(self.sshd.path("opt/pepper-kit/current"))
            .ok()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
    }

    fn releases(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(self.sshd.path("opt/pepper-kit/releases"))
            .map(|d| d.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect())
            .unwrap_or_default();
        v.sort();
        v
    }

    /// The simulated unit's main process: its executable, as the kernel resolves it.
    fn service_exe(&self) -> Option<PathBuf> {
        let state = std::fs::read_to_string(self.sshd.sim_state("services/pepper-kit.service")).ok()?;
        let mut w = state.split_whitespace();
        (w.next() == Some("active")).then_some(())?;
        std::fs::read_link(format!("/proc/{}/exe", w.next()?)).ok()
    }

    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.work.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

/// The sample camera (tests/data/ros-sample) as a bag of realsense2_camera's topics at 5 frames
/// per second, played in a loop by `rosbag play` into `master`.
fn play_sample_camera(master: &Master, dir: &Path) -> Proc {
    let bag = dir.join("sample.bag");
    let (frames, bag_s) = (data("ros-sample"), bag.to_str().unwrap());
    let o =
        super::common::run(&["bag", "from-frames", frames.to_str().unwrap(), bag_s, "--repeat", "10", "--fps", "5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut rosbag = Command::new("/usr/bin/rosbag");
    master.env(&mut rosbag).args(["play", "-q", "-l"]).arg(&bag);
    Proc::spawn(rosbag, master.home.path(), "rosbag-play")
}

/// This build's binary without its debug info (what `cargo build --release` ships is that size).
fn stripped_binary(dir: &Path) -> PathBuf {
    let out = dir.join("pepper-kit");
    let o = Command::new("objcopy")
        .args(["--strip-debug", env!("CARGO_BIN_EXE_pepper-kit")])
        .arg(&out)
        .output()
        .expect("objcopy (binutils) runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn sha256_hex(path: &Path) -> String {
    Sha256::digest(std::fs::read(path).unwrap()).iter().map(|b| format!("{b:02x}")).collect()
}

fn done(o: &Output) -> Value {
    json_lines(o).into_iter().find(|l| l["event"] == "done").unwrap_or_else(|| panic!("{}\n{}", stdout(o), stderr(o)))
}

fn error_of(o: &Output) -> String {
    json_lines(o).into_iter().find_map(|l| l["error"].as_str().map(String::from)).unwrap_or_default()
}

const HEALTH: [&str; 6] = ["--yes", "--timeout", "120", "--min-rate", "0.5", "--keep"];

#[test]
fn deploy_checks_health_rolls_back_survives_a_cut_upload_and_prunes() {
    let _one = serial();
    let r = Robot::new();
    let bin = stripped_binary(r.work.path());
    let bin_s = bin.to_str().unwrap();
    let model_s = model();
    let model_s = model_s.to_str().unwrap();
    let args_with = |model: &str, extra: &[&str], keep: &str| -> Vec<String> {
        let mut v: Vec<String> = ["--binary", bin_s, "--model", model].iter().map(|s| s.to_string()).collect();
        v.extend(HEALTH.iter().map(|s| s.to_string()));
        v.push(keep.to_string());
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let args = |extra: &[&str], keep: &str| args_with(model_s, extra, keep);
    let call = |v: Vec<String>| r.deploy(&v.iter().map(String::as_str).collect::<Vec<_>>());

    // No terminal and no --yes: refused before connecting, nothing written.
    let o = r.deploy(&["--binary", bin_s, "--model", model_s]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(error_of(&o).contains("refusing without --yes"), "{}", stdout(&o));
    assert!(!r.sshd.path("opt/pepper-kit/releases").exists());

    // 1. A healthy release.
    let o = call(args(&[], "3"));
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    let d = done(&o);
    assert_eq!(d["outcome"]["result"], "deployed", "{d}");
    let first = d["outcome"]["release"].as_str().unwrap().to_string();
    assert_eq!(r.current().as_deref(), Some(first.as_str()));
    let rel = r.sshd.path(&format!("opt/pepper-kit/releases/{first}"));
    let info: Value = serde_json::from_slice(&std::fs::read(rel.join("release.json")).unwrap()).unwrap();
    // The binary's SHA-256, computed here from the local file (not by pepper-kit).
    assert_eq!(info["sha256_binary"], sha256_hex(&bin));
    assert_eq!(sha256_hex(&rel.join("bin/pepper-kit")), sha256_hex(&bin));
    assert_eq!(info["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(first, format!("{}-{}", env!("CARGO_PKG_VERSION"), &info["hash"].as_str().unwrap()[..8]));
    assert!(info["deployed_unix"].as_f64().unwrap() >= info["built_unix"].as_f64().unwrap());
    // The hash is the SHA-256 of the sha256sum listing the release carries.
    let sums = std::fs::read(rel.join("SHA256SUMS")).unwrap();
    let listing: String = Sha256::digest(&sums).iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(info["hash"], listing);
    assert!(String::from_utf8_lossy(&sums).contains(&format!("{}  bin/pepper-kit\n", sha256_hex(&bin))));
    // The service runs that release's binary, and its status file says it processes frames.
    assert_eq!(r.service_exe(), Some(PathBuf::from("/opt/pepper-kit/releases").join(&first).join("bin/pepper-kit")));
    let status: Value =
        serde_json::from_slice(&std::fs::read(r.sshd.path("run/pepper-kit/status.json")).unwrap()).unwrap();
    assert!(status["processed_hz"].as_f64().unwrap() >= 0.5, "{status}");
    assert!(status["frames_processed"].as_u64().unwrap() > 0, "{status}");
    assert!(status["last_error"].is_null(), "{status}");
    assert_eq!(status["provider"], "CPU");
    assert_eq!(d["outcome"]["health"]["pid"], status["pid"]);

    // 2. The same release again: unchanged, not restarted.
    let pid = status["pid"].clone();
    let o = call(args(&[], "3"));
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(done(&o)["outcome"]["result"], "unchanged");
    let again: Value =
        serde_json::from_slice(&std::fs::read(r.sshd.path("run/pepper-kit/status.json")).unwrap()).unwrap();
    assert_eq!(again["pid"], pid, "not restarted");

    // 3. A broken release (a corrupt model): the runtime fails, deploy rolls back and says why.
    let broken = r.file("broken.onnx", "this is not an ONNX model\n");
    let o = call(args_with(broken.to_str().unwrap(), &[], "3"));
    assert_eq!(code(&o), 1, "{}\n{}", stdout(&o), stderr(&o));
    let e = error_of(&o);
    assert!(e.contains("is unhealthy: the service failed; the runtime's last error:"), "{e}");
    assert!(e.contains("broken.onnx"), "the runtime's own error names the model: {e}");
    assert!(e.contains(&format!("rolled back to {first} (the service is active)")), "{e}");
    assert_eq!(r.current().as_deref(), Some(first.as_str()));
    assert_eq!(r.service_exe(), Some(PathBuf::from("/opt/pepper-kit/releases").join(&first).join("bin/pepper-kit")));
    let broken_release: Vec<String> = r.releases().into_iter().filter(|n| *n != first).collect();
    assert_eq!(broken_release.len(), 1, "the failed release stays, not current: {:?}", r.releases());

    // 4. An upload cut by killing the SSH connection: the big unstripped binary, cut mid-way.
    let big = env!("CARGO_BIN_EXE_pepper-kit");
    let mut cut_args: Vec<String> = args(&[], "3");
    cut_args[1] = big.to_string();
    let mut all: Vec<String> = ["--json", "deploy"].iter().map(|s| s.to_string()).collect();
    all.extend(r.sshd.flags(&r.known_hosts));
    all.extend(cut_args);
    let staged = r.sshd.path("opt/pepper-kit/releases");
    // Starts the big deploy and returns once more than 8 MiB of its binary are on the Jetson
    // (written since it started: not an earlier cut upload's).
    // The child goes to the caller, which waits for it.
    #[allow(clippy::zombie_processes)]
    let upload_under_way = || {
        let spawned = std::time::SystemTime::now();
        let mut child = Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
            .args(&all)
            .current_dir(root())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        loop {
            let incoming = std::fs::read_dir(&staged)
                .into_iter()
                .flatten()
                .flatten()
                .find(|e| e.file_name().to_string_lossy().starts_with(".incoming-"))
                .map(|e| e.path().join("bin/pepper-kit"));
            if let Some(m) = incoming.as_ref().and_then(|p| std::fs::metadata(p).ok())
                && m.len() > 8 << 20
                && m.modified().is_ok_and(|t| t > spawned)
            {
                return (child, m.len());
            }
            if t0.elapsed() > Duration::from_secs(120) {
                let _ = child.kill();
                let _ = child.wait();
                panic!("the upload never started");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let (child, partial) = upload_under_way();
    r.sshd.kill_sessions();
    let o = child.wait_with_output().unwrap();
    assert_eq!(code(&o), 3, "{}\n{}", stdout(&o), stderr(&o));
    assert!(partial < std::fs::metadata(big).unwrap().len());
    assert!(error_of(&o).contains("lost"), "{}", stdout(&o));
    assert_eq!(r.current().as_deref(), Some(first.as_str()), "current untouched");
    let s = r.deploy(&["status"]);
    let st = json_lines(&s).into_iter().find(|l| l["event"] == "status").unwrap();
    let listed: Vec<&str> =
        st["status"]["releases"].as_array().unwrap().iter().map(|x| x["name"].as_str().unwrap()).collect();
    assert_eq!(listed.len(), 2, "the cut upload is no release: {listed:?}");
    assert_eq!(st["status"]["current"], first.as_str());
    assert_eq!(st["status"]["service"], "active");

    // Ctrl-C mid-upload (a new upload: the cut one's folder is removed first): stops at once,
    // the current release untouched.
    let (child, _) = upload_under_way();
    // SAFETY: kill(2) of the deploy this test started.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let o = child.wait_with_output().unwrap();
    assert_eq!(code(&o), 3, "{}\n{}", stdout(&o), stderr(&o));
    assert!(error_of(&o).contains("interrupted during the upload; the current release is untouched"), "{}", stdout(&o));
    assert_eq!(r.current().as_deref(), Some(first.as_str()));
    assert_eq!(r.releases().iter().filter(|n| !n.starts_with('.')).count(), 2);

    // 5. The next deploys succeed (and remove the cut upload); pruning keeps the newest one
    //    plus current and previous.
    let conf = |c: &str| r.file(&format!("conf-{c}.toml"), &format!("[detect]\nconf = {c}\n"));
    let (c2, c3) = (conf("0.3"), conf("0.35"));
    // This one as `ops`, through sudo: the upload goes into a staging folder handed to ops,
    // sealed root's before the rename.
    let v = args(&["--settings", c2.to_str().unwrap()], "3");
    let o = r.deploy_as("ops", &v.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    let second = done(&o)["outcome"]["release"].as_str().unwrap().to_string();
    let owner = std::fs::metadata(r.sshd.path(&format!("opt/pepper-kit/releases/{second}/bin/pepper-kit"))).unwrap();
    assert_eq!(std::os::unix::fs::MetadataExt::uid(&owner), 0, "the release is root's");
    assert!(r.releases().iter().all(|n| !n.starts_with(".incoming-")), "{:?}", r.releases());
    let o = call(args(&["--settings", c3.to_str().unwrap()], "1"));
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    let third = done(&o)["outcome"]["release"].as_str().unwrap().to_string();
    // Four releases (first, broken, second, third) by age; keep 1 = third (current), plus second
    // (previous): first and the broken one go.
    let pruned: Vec<String> =
        done(&o)["outcome"]["pruned"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect();
    let mut want = vec![first.clone(), broken_release[0].clone()];
    want.sort();
    let mut got = pruned.clone();
    got.sort();
    assert_eq!(got, want);
    let mut left = vec![second.clone(), third.clone()];
    left.sort();
    assert_eq!(r.releases(), left);
    let s = r.deploy(&["status"]);
    let st = json_lines(&s).into_iter().find(|l| l["event"] == "status").unwrap();
    assert_eq!((st["status"]["current"].as_str(), st["status"]["previous"].as_str()), (Some(&*third), Some(&*second)));
    assert_eq!(st["status"]["releases"][0]["name"], third.as_str(), "newest first");

    // 6. Rollback: back to the second release, health-checked; needs consent too.
    let o = r.deploy(&["rollback"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    let o = r.deploy(&["rollback", "--yes", "--min-rate", "0.5", "--timeout", "120"]);
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    assert_eq!(r.current().as_deref(), Some(second.as_str()));
    assert_eq!(r.service_exe(), Some(PathBuf::from("/opt/pepper-kit/releases").join(&second).join("bin/pepper-kit")));

    // 7. Pruning by hand: consent needed; never the current or previous one, even with --keep 0.
    assert_eq!(code(&r.deploy(&["prune", "--keep", "0"])), 2);
    let o = r.deploy(&["prune", "--keep", "0", "--yes"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let p = json_lines(&o).into_iter().find(|l| l["event"] == "pruned").unwrap();
    assert_eq!(p["pruned"], serde_json::json!([]));
    assert_eq!(r.releases(), left);
}

/// The real `run` with `--status-file`, fed by the sample bag at 5 frames per second: the file
/// is rewritten about every second by this process, its input rate is the bag's, and the last
/// write on SIGTERM says nothing runs any more.
#[test]
fn run_writes_the_status_file_every_second_and_a_last_time_on_exit() {
    let _one = serial();
    let master = Master::start();
    let work = tempfile::tempdir().unwrap();
    let file = work.path().join("status.json");
    let node = master.pepper_kit_run(&["--status-file", file.to_str().unwrap()]);
    let _camera = play_sample_camera(&master, work.path());
    let read = || -> Option<Value> { serde_json::from_slice(&std::fs::read(&file).ok()?).ok() };
    let t0 = Instant::now();
    let mut seen: Vec<Value> = Vec::new();
    while t0.elapsed() < Duration::from_secs(60) {
        if let Some(v) = read()
            && seen.last().is_none_or(|l| l["updated_unix"] != v["updated_unix"])
        {
            seen.push(v);
        }
        if seen.iter().filter(|v| v["frames_processed"].as_u64() > Some(0)).count() >= 6 {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let last = seen.last().cloned().unwrap_or_else(|| panic!("no status file: {}", node.stderr()));
    assert_eq!(last["pid"], node.child.id(), "{last}");
    let busy: Vec<&Value> = seen.iter().filter(|v| v["frames_processed"].as_u64() > Some(0)).collect();
    assert!(busy.len() >= 6, "{seen:?}");
    // About once a second: consecutive writes 0.5 to 2 s apart.
    for w in busy.windows(2) {
        let dt = w[1]["updated_unix"].as_f64().unwrap() - w[0]["updated_unix"].as_f64().unwrap();
        assert!((0.5..2.0).contains(&dt), "{dt} s between writes");
        assert!(w[1]["frames_in"].as_u64() >= w[0]["frames_in"].as_u64());
    }
    // The bag plays colour at 5 Hz: over 3 s that is 5 Hz, give or take a frame.
    let input = last["input_hz"].as_f64().unwrap();
    assert!((3.5..6.5).contains(&input), "input {input} Hz: {last}");
    // Both rates are over the same window, so the frames processed in it may include two that
    // arrived before it began: the one in the network then and the pair waiting for it (the
    // node keeps no more). Measured once: 5.87 processed against 5.55 Hz in.
    let processed = last["processed_hz"].as_f64().unwrap();
    let two_frames_hz = 2.0 / pepper_kit::ros::status_file::RATE_WINDOW_S;
    assert!(processed > 0.0 && processed <= input + two_frames_hz, "{last}");
    // Each processed frame is one colour frame (drops count both streams' unpaired messages).
    assert!(last["frames_processed"].as_u64() <= last["frames_in"].as_u64(), "{last}");
    assert!(last["drops"].is_u64() && last["people"].is_u64(), "{last}");
    node.sigterm();
    let fin = node.finish(Duration::from_secs(15));
    assert!(fin.exited && fin.status.success(), "{}", fin.stderr);
    let end = read().unwrap();
    assert_eq!((end["processed_hz"].as_f64(), end["input_hz"].as_f64()), (Some(0.0), Some(0.0)), "{end}");
    assert!(end["last_error"].is_null() && end["frames_processed"].as_u64() >= last["frames_processed"].as_u64());
    assert!(
        std::fs::read_dir(work.path()).unwrap().flatten().all(|e| !e.file_name().to_string_lossy().ends_with(".tmp"))
    );
}

#[test]
fn an_x86_64_binary_is_refused_by_an_aarch64_jetson_before_anything_is_written() {
    let s = Sshd::jetpack(JetPack::Six);
    let kh = s.trusted_known_hosts();
    let deploy = |s: &Sshd| {
        let mut a: Vec<String> = ["--json", "deploy", "--yes", "--model"].iter().map(|x| x.to_string()).collect();
        a.push(model().to_str().unwrap().to_string());
        a.extend(s.flags(&kh));
        super::common::run(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let o = deploy(&s);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    let e = error_of(&o);
    assert!(e.ends_with(&format!("built for {}, but the device is aarch64", std::env::consts::ARCH)), "{e}");
    assert!(!s.path("opt/pepper-kit/releases").exists(), "nothing written");
    // The same Jetson saying x86_64 passes that check and stops at the next: a full disk
    // (1 MB free), then, with room, no runtime unit.
    std::fs::write(s.sim_state("arch"), "x86_64\n").unwrap();
    std::fs::write(s.sim_state("df-avail"), "1000000\n").unwrap();
    let o = deploy(&s);
    assert_eq!(code(&o), 3, "{}", stderr(&o));
    let e = error_of(&o);
    assert!(e.starts_with("/opt on ") && e.contains(": 1 MB free, the release needs "), "{e}");
    assert!(!s.path("opt/pepper-kit/releases").exists(), "nothing written");
    std::fs::remove_file(s.sim_state("df-avail")).unwrap();
    let o = deploy(&s);
    assert_eq!(code(&o), 3, "{}", stderr(&o));
    assert!(error_of(&o).contains("pepper-kit.service on"), "{}", stdout(&o));
    assert!(!s.path("opt/pepper-kit/releases").exists(), "nothing written");
}

/// A binary linked against a newer glibc than the device's is refused before anything is written:
/// Debian 12's cross gcc gives GLIBC_2.34, which JetPack 5 (glibc 2.31, the simulated getconf)
/// lacks and JetPack 6 (2.35) has.
#[test]
fn a_binary_needing_a_newer_glibc_than_the_jetsons_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let exe = super::aarch64::gcc_linked_program(dir.path());
    for (jp, refused) in [(JetPack::Five, true), (JetPack::Six, false)] {
        let s = Sshd::jetpack(jp);
        let kh = s.trusted_known_hosts();
        let mut a: Vec<String> = ["--json", "deploy", "--yes", "--binary", exe.to_str().unwrap(), "--model"]
            .iter()
            .map(|x| x.to_string())
            .collect();
        a.push(model().to_str().unwrap().to_string());
        a.extend(s.flags(&kh));
        let o = super::common::run(&a.iter().map(String::as_str).collect::<Vec<_>>());
        let e = error_of(&o);
        assert_ne!(code(&o), 0, "{jp:?}: {}", stderr(&o));
        if refused {
            assert_eq!(code(&o), 2, "{}", stderr(&o));
            assert!(e.contains("GLIBC_2.34") || e.contains("glibc 2.34"), "{e}");
            assert!(e.contains("glibc 2.31"), "{e}");
        } else {
            assert!(!e.contains("glibc"), "JetPack 6 has glibc 2.35: {e}");
        }
        assert!(!s.path("opt/pepper-kit/releases").exists(), "nothing written");
    }
}

/// The simulated systemctl runs a unit for real and fails it as systemd does; journalctl and
/// uname refuse what theirs refuse.
#[test]
fn the_simulated_systemd_runs_units_and_fails_them_like_systemd() {
    let s = Sshd::jetpack(JetPack::Five);
    let mut h = s.root_host();
    let mut run = |argv: &[&str]| {
        let o = h.run_root(argv).unwrap();
        (o.status, o.stdout_str(), String::from_utf8_lossy(&o.stderr).trim().to_string())
    };
    let unit = |name: &str, body: &str| {
        std::fs::write(s.path(&format!("etc/systemd/system/{name}")), format!("[Service]\n{body}\n")).unwrap()
    };
    assert_eq!(run(&["uname", "-m"]).1, "aarch64");
    let (st, _, err) = run(&["systemctl", "start", "nope.service"]);
    assert_eq!((st, err.as_str()), (5, "Failed to start nope.service: Unit nope.service not found."));
    unit("sleeper.service", "ExecStart=/bin/sleep 60\nRuntimeDirectory=sleeper");
    assert_eq!(run(&["systemctl", "start", "sleeper.service"]).0, 0);
    assert_eq!(run(&["systemctl", "is-active", "sleeper.service"]), (0, "active".into(), String::new()));
    assert!(s.path("run/sleeper").is_dir(), "RuntimeDirectory= made");
    assert_eq!(run(&["systemctl", "stop", "sleeper.service"]).0, 0);
    assert_eq!(run(&["systemctl", "is-active", "sleeper.service"]).1, "inactive");
    assert!(!s.path("run/sleeper").exists(), "and removed at stop");
    // A main process that exits non-zero fails the unit; the journal has its output.
    unit("crash.service", "ExecStart=/bin/sh -c 'echo dying; exit 3'");
    assert_eq!(run(&["systemctl", "restart", "crash.service"]).0, 0, "a start does not wait for the exit");
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(run(&["systemctl", "is-active", "crash.service"]), (3, "failed".into(), String::new()));
    let journal = run(&["journalctl", "-u", "crash.service", "-n", "5", "--no-pager"]).1;
    assert!(journal.contains("status=3"), "{journal}");
    assert_eq!(run(&["journalctl", "--bogus"]).0, 1);
    // A user that does not exist: 217/USER, nothing runs.
    unit("who.service", "User=nobody-here\nExecStart=/bin/sleep 60");
    run(&["systemctl", "start", "who.service"]);
    assert_eq!(run(&["systemctl", "is-active", "who.service"]).1, "failed");
    assert!(run(&["journalctl", "-u", "who.service"]).1.contains("status=217"));
    // A false ConditionPathExists= skips the start.
    unit("cond.service", "ConditionPathExists=/opt/none\nExecStart=/bin/sleep 60");
    assert_eq!(run(&["systemctl", "start", "cond.service"]).0, 0);
    assert_eq!(run(&["systemctl", "is-active", "cond.service"]).1, "inactive");
    // A missing EnvironmentFile= (without `-`) fails it; with `-` it is optional.
    unit("env.service", "EnvironmentFile=/etc/none.env\nExecStart=/bin/sleep 60");
    run(&["systemctl", "start", "env.service"]);
    assert_eq!(run(&["systemctl", "is-active", "env.service"]).1, "failed");
    unit("env2.service", "EnvironmentFile=-/etc/none.env\nExecStart=/bin/sleep 60");
    run(&["systemctl", "start", "env2.service"]);
    assert_eq!(run(&["systemctl", "is-active", "env2.service"]).1, "active");
}

/// One deploy at a time: while another process holds the device's deploy lock, `deploy prune`
/// is refused naming the holder and changes nothing; once the holder is gone it runs. (The
/// big deploy test cuts a connection mid-upload and deploys again: the watcher on the device
/// frees a dead connection's lock.)
#[test]
fn a_second_deploy_is_refused_while_the_lock_is_held_and_runs_once_it_is_free() {
    let s = Sshd::jetpack(JetPack::Six);
    let kh = s.trusted_known_hosts();
    let lock = s.path("opt/pepper-kit/.deploy.lock");
    std::fs::create_dir_all(lock.parent().unwrap()).unwrap();
    std::fs::write(s.path("opt/pepper-kit/.deploy.lock.owner"), "pepper-kit deploy by ci@laptop, pid 4242\n").unwrap();
    // The same file through the bind mount: an flock here (std's File::lock is flock(2)) is
    // the device's.
    let holder = std::fs::OpenOptions::new().create(true).append(true).open(&lock).unwrap();
    holder.try_lock().unwrap();
    let prune = || {
        let mut a: Vec<String> =
            ["--json", "deploy", "prune", "--yes", "--keep", "1"].iter().map(|x| x.to_string()).collect();
        a.extend(s.flags(&kh));
        super::common::run(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let o = prune();
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    let e = error_of(&o);
    assert!(e.contains("another deploy is running on") && e.contains("ci@laptop, pid 4242"), "{e}");
    drop(holder);
    let o = prune();
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    // And the lock it took is given back at once: a second prune right after runs too.
    let o = prune();
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(!s.path("opt/pepper-kit/.deploy.lock.owner").exists(), "the owner note is removed with the lock");
}
