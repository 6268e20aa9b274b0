//! `pepper-kit provision` against a simulated Jetson Orin Nano on JetPack 5.1.3 (Ubuntu 20.04,
//! systemd 245) and on JetPack 6.2 (Ubuntu 22.04, systemd 249), each behind a real sshd in its own
//! mount namespace: a non-Jetson is refused, `--check` changes nothing, a run converges, a second
//! run changes nothing, a broken step stops the host and a rerun resumes, and a camera on a USB 2
//! link is refused with cable advice. Every test of a Jetson runs on both releases
//! (`NAME::jetpack_5`, `NAME::jetpack_6`).
//!
//! The simulated SSH session arrives on eth0 (the Pepper port): the network step must refuse to
//! cut it; the runs that configure the Pepper link come in over the USB device-mode link
//! ([`Sshd::over_usb`]).

use std::os::unix::fs::MetadataExt;
use std::process::{Command, Output};

use super::common::{code, json_lines, stderr, stdout};
use super::sshd::{JetPack, Sshd, TECH_PASSWORD, set_camera_speed};

const NAOQI_PW: &str = "pepper-s3cret-pw";

/// `name::jetpack_5` and `name::jetpack_6`: the test function `name(JetPack)` on each release.
macro_rules! on_both_jetpacks {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            #[test]
            fn jetpack_5() {
                super::$name(super::JetPack::Five)
            }
            #[test]
            fn jetpack_6() {
                super::$name(super::JetPack::Six)
            }
        }
    )*};
}

on_both_jetpacks!(
    facts_of_the_simulated_jetson,
    provision_converges_then_changes_nothing_and_resumes_after_a_failure,
    sudo_with_a_password_and_without,
    provision_through_sudo_with_a_password_converges_without_showing_it,
    check_with_diff_in_text_mode_shows_the_plan_and_changes_nothing,
    a_power_mode_that_needs_a_reboot_is_rechecked_after_it,
    an_older_naoqi_robot_gets_port_9559_and_an_empty_credential_then_nothing_changes,
    the_simulated_systemctl_refuses_what_systemctl_refuses,
    root_fs_gets_its_disk_or_says_why_not,
);

/// The power mode a simulated Jetson boots in, not the kit's 7W: JetPack 5 boots in 15W (0),
/// JetPack 6.2 in MAXN_SUPER (2).
fn initial_mode(jp: JetPack) -> &'static str {
    match jp {
        JetPack::Five => "0",
        JetPack::Six => "2",
    }
}

pub fn provision(s: &Sshd, extra: &[&str]) -> Output {
    if s.path("opt/jetson-sim").exists() && !s.sim_state("session-dev").exists() {
        s.over_usb();
    }
    let mut args: Vec<String> = vec!["--json".into(), "provision".into()];
    args.extend(s.flags(&s.trusted_known_hosts()));
    args.extend(["--hostname", "pk-jetson", "--authorize-key"].map(String::from));
    args.push(s.path("client_key.pub").to_str().unwrap().into());
    args.extend(extra.iter().map(|a| a.to_string()));
    Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
        .args(&args)
        .env("PEPPER_KIT_NAOQI_PASSWORD", NAOQI_PW)
        .env_remove("PEPPER_KIT_CONFIG")
        .output()
        .unwrap()
}

/// step id -> status of a JSON run.
fn statuses(o: &Output) -> Vec<(String, String)> {
    json_lines(o)
        .iter()
        .filter(|l| l["event"] == "step")
        .map(|l| (l["step"].as_str().unwrap().to_string(), l["status"].as_str().unwrap().to_string()))
        .collect()
}

pub fn status_of(o: &Output, step: &str) -> String {
    statuses(o).into_iter().find(|(s, _)| s == step).map(|(_, st)| st).unwrap_or_else(|| "absent".into())
}

#[test]
fn a_host_that_is_not_a_jetson_is_refused_before_anything_changes() {
    let s = Sshd::start();
    // --check as well: if the refusal ever broke, this machine would still not be changed.
    let o = provision(&s, &["--check"]);
    assert_eq!(code(&o), 1, "{}", stderr(&o));
    assert!(stderr(&o).contains("is not a Jetson") && stderr(&o).contains("nothing was changed"), "{}", stderr(&o));
    assert!(statuses(&o).is_empty());
}

fn facts_of_the_simulated_jetson(jp: JetPack) {
    let s = Sshd::jetpack(jp);
    let mut args = vec!["--json".to_string(), "facts".to_string()];
    args.extend(s.flags(&s.trusted_known_hosts()));
    let o = super::common::run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let f = &json_lines(&o)[0]["facts"];
    let j = &f["jetson"];
    // (l4t, jetpack, model, default power mode, number of modes, Ubuntu, TensorRT)
    let want = match jp {
        JetPack::Five => {
            ("35.5.0", "5.1.3", "NVIDIA Jetson Orin Nano Developer Kit", "15W", 2, "20.04", "8.5.2.2-1+cuda11.4")
        }
        JetPack::Six => (
            "36.4.3",
            "6.2",
            "NVIDIA Jetson Orin Nano Engineering Reference Developer Kit Super",
            "MAXN_SUPER",
            4,
            "22.04",
            "10.3.0.30-1+cuda12.5",
        ),
    };
    assert_eq!(j["l4t"], want.0);
    assert_eq!(j["jetpack"], want.1);
    assert_eq!(j["model"], want.2);
    assert_eq!(j["power_mode"]["name"], want.3);
    assert_eq!(j["power_modes"].as_array().unwrap().len(), want.4);
    assert_eq!(f["os_version"], want.5);
    assert_eq!(f["tensorrt"], want.6);
    assert_eq!(f["realsense"][0]["speed_mbps"], 5000);
    assert_eq!(f["realsense"][0]["serial"], "843112073528");
}

fn provision_converges_then_changes_nothing_and_resumes_after_a_failure(jp: JetPack) {
    let s = Sshd::jetpack(jp);
    let state = |n: &str| std::fs::read_to_string(s.sim_state(n)).unwrap_or_default();

    // Dry run: a plan, no change.
    let o = provision(&s, &["--check", "--diff"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(status_of(&o, "power-mode"), "would-change");
    let plan = json_lines(&o);
    let pm = plan.iter().find(|l| l["step"] == "power-mode").unwrap();
    assert_eq!(pm["commands"][0], format!("nvpmodel -m {}", jp.kit_mode_id()));
    assert_eq!(state("nvpmodel").trim(), initial_mode(jp));
    assert!(!s.path("etc/udev/rules.d/99-realsense-libusb.rules").exists());

    // Break a step midway: apt cannot find git.
    std::fs::write(s.sim_state("fail-apt"), "git\n").unwrap();
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 3, "{}", stdout(&o));
    assert_eq!(status_of(&o, "power-mode"), "changed");
    assert_eq!(status_of(&o, "packages"), "failed");
    assert_eq!(status_of(&o, "ros"), "absent", "the host stops at the failed step");
    let failed = json_lines(&o).into_iter().find(|l| l["status"] == "failed").unwrap();
    assert!(
        failed["failure"]["command"].as_str().unwrap().contains("apt-get install -y --no-install-recommends"),
        "{failed}"
    );
    assert_eq!(failed["failure"]["exit_status"], 100);
    assert!(failed["failure"]["output_tail"].as_str().unwrap().contains("Unable to locate package git"));
    assert_eq!(state("nvpmodel").trim(), jp.kit_mode_id());

    // Resume: what was done is unchanged, the rest is done.
    std::fs::remove_file(s.sim_state("fail-apt")).unwrap();
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    for done in ["hostname", "ssh-key", "power-mode", "swap"] {
        assert_eq!(status_of(&o, done), "unchanged", "{done}");
    }
    assert_eq!(status_of(&o, "jetson-clocks"), "skipped", "opt-in: provision.jetson_clocks");
    // JetPack 6 builds librealsense into the ROS image (ros-workspace).
    let sdk = if jp == JetPack::Five { "changed" } else { "skipped" };
    assert_eq!(status_of(&o, "realsense-sdk"), sdk);
    for step in ["packages", "ros", "realsense-udev", "ros-workspace", "naoqi", "runtime", "ros-graph", "network"] {
        assert_eq!(status_of(&o, step), "changed", "{step}: {}", stdout(&o));
    }
    assert_eq!(status_of(&o, "realsense-link"), "unchanged");
    // The effects, read from the simulated Jetson's files.
    assert_eq!(std::fs::read_to_string(s.path("etc/hostname")).unwrap(), "pk-jetson\n");
    let hosts = std::fs::read_to_string(s.path("etc/hosts")).unwrap();
    assert!(hosts.lines().any(|l| l == "127.0.1.1\tpk-jetson"), "{hosts}");
    let before = std::fs::read_to_string("/etc/hosts").unwrap();
    assert!(before.lines().all(|l| hosts.lines().any(|h| h == l)), "every other line is kept: {hosts}");
    let key = std::fs::read_to_string(s.path("client_key.pub")).unwrap();
    assert!(std::fs::read_to_string(s.path("roothome/.ssh/authorized_keys")).unwrap().contains(key.trim()));
    assert!(state("packages").contains("libusb-1.0-0-dev "));
    match jp {
        // Native Noetic from packages.ros.org, whose source and key are in place.
        JetPack::Five => {
            assert!(state("packages").contains("ros-noetic-ros-base ") && !state("packages").contains("docker.io "));
            assert!(s.path("etc/apt/sources.list.d/ros-noetic.list").exists());
            assert!(s.path("keyrings/ros-archive-keyring.gpg").exists());
        }
        JetPack::Six => {
            assert!(state("packages").contains("docker.io ") && !state("packages").contains("ros-noetic-"));
            assert!(s.sim_state("images/ros_noetic-ros-base-focal").exists());
        }
    }
    if jp == JetPack::Five {
        // Built on the host; on JetPack 6 inside the ROS image (tests/it/provision_ros.rs).
        assert!(state("calls.log").contains("cmake .. -DFORCE_RSUSB_BACKEND=ON"));
        assert!(
            state("calls.log")
                .contains("catkin_make install -DCMAKE_BUILD_TYPE=Release -DCMAKE_EXE_LINKER_FLAGS=-latomic")
        );
    } else {
        assert!(state("calls.log").lines().any(|l| l.starts_with("docker build ")));
    }
    assert!(s.sim_state("enabled/pepper-kit.service").exists());
    assert!(!s.sim_state("enabled/jetson-clocks.service").exists(), "jetson_clocks is opt-in");
    assert_eq!(state("eth0-addr").trim(), "192.168.100.2/24");
    // The ROS graph: native units on JetPack 5, container units on JetPack 6, enabled, with one ros.env.
    for u in ["ros-master.service", "realsense-camera.service", "naoqi-driver.service"] {
        assert!(s.sim_state(&format!("enabled/{u}")).exists(), "{u} is not enabled");
        let unit = std::fs::read_to_string(s.path(&format!("etc/systemd/system/{u}"))).unwrap();
        let container = unit.contains("docker run --rm --name") && unit.contains(" pepper-kit-ros:");
        assert_eq!(container, jp == JetPack::Six, "{unit}");
    }
    let env = std::fs::read_to_string(s.path("etc/pepper-kit/ros.env")).unwrap();
    assert!(env.contains("ROS_MASTER_URI=http://192.168.100.2:11311\nROS_IP=192.168.100.2\n"), "{env}");
    let wrapper = std::fs::metadata(s.path("sbin/pepper-kit-ros")).unwrap();
    assert_eq!((wrapper.mode() & 0o777, wrapper.uid()), (0o755, 0));
    assert!(s.path("etc/pepper-kit/ros/camera.launch").exists() && s.path("etc/pepper-kit/ros/naoqi.launch").exists());
    assert_eq!(
        state("calls.log").lines().filter(|l| *l == "systemctl daemon-reload").count(),
        2,
        "one per unit step (runtime, ros-graph)"
    );
    assert!(std::fs::read_to_string(s.path("etc/pepper-kit/naoqi.conf")).unwrap().contains("NAOQI_PORT=9503"));
    let cred = s.path("etc/pepper-kit/naoqi-credentials");
    let meta = std::fs::metadata(&cred).unwrap();
    assert_eq!((meta.mode() & 0o777, meta.uid()), (0o600, 0));
    assert!(std::fs::read_to_string(&cred).unwrap().contains(NAOQI_PW));
    assert!(std::fs::read_to_string(s.path("etc/passwd")).unwrap().contains("pepper-kit:"));
    // zram is not counted: a 4 GiB /swapfile beside it.
    let swapfile: u64 = state("swaps")
        .lines()
        .filter(|l| l.starts_with("file /swapfile "))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<u64>().ok())
        .sum();
    assert_eq!(swapfile, (4096 << 20) - 4096, "{}", state("swaps"));
    assert_eq!(state("swaps").lines().filter(|l| l.starts_with("partition /dev/zram")).count(), 6);

    // Second run: nothing changes, and the password never shows.
    let calls_before = state("calls.log").lines().filter(|l| l.starts_with("apt-get")).count();
    let o = provision(&s, &["--diff"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    for (step, st) in statuses(&o) {
        assert!(st == "unchanged" || st == "skipped", "{step} is {st} on the second run: {}", stdout(&o));
    }
    assert_eq!(state("calls.log").lines().filter(|l| l.starts_with("apt-get")).count(), calls_before);
    assert!(!stdout(&o).contains(NAOQI_PW) && !stderr(&o).contains(NAOQI_PW));

    // A camera on a USB 2 link is refused with cable advice.
    set_camera_speed(s.dir.path(), "480");
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 3);
    let failed = json_lines(&o).into_iter().find(|l| l["status"] == "failed").unwrap();
    assert_eq!(failed["step"], "realsense-link");
    assert!(failed["failure"]["message"].as_str().unwrap().contains("USB 2 link (480 Mb/s)"));
    assert!(failed["failure"]["hint"].as_str().unwrap().contains("USB 3 (SuperSpeed"));
}

fn sudo_with_a_password_and_without(jp: JetPack) {
    use pepper_kit::remote::Target;
    use pepper_kit::remote::ssh::{SshOptions, SshTarget};
    use pepper_kit::remote::sudo::{Host, Privilege};
    let s = Sshd::jetpack(jp);
    let kh = s.trusted_known_hosts();
    let connect = |user: &str| {
        let mut o = SshOptions::new("127.0.0.1", s.port, user);
        o.identity = Some(s.path("client_key"));
        o.known_hosts = kh.clone();
        Box::new(SshTarget::connect(o).unwrap()) as Box<dyn Target>
    };
    let mut h = Host::with_sudo_password(connect("tech"), Some(TECH_PASSWORD.into())).unwrap();
    assert!(matches!(h.privilege, Privilege::SudoPassword(_)), "{:?}", h.privilege);
    assert_eq!((h.user.as_str(), h.home.as_str()), ("tech", "/home/tech"));
    assert_eq!(h.run(&["id", "-u"]).unwrap().stdout_str(), "4242");
    assert_eq!(h.run_root(&["id", "-u"]).unwrap().stdout_str(), "0");
    // The password line goes to sudo only: the command's stdin is empty.
    let cat = h.run_root(&["cat"]).unwrap();
    assert!(cat.success() && cat.stdout.is_empty(), "{:?}", cat.stdout_str());
    // A root-only file, written and read back through sudo.
    h.write_root("/etc/pepper-kit/secret", b"k=v\n", 0o600, "root", "root").unwrap();
    let meta = std::fs::metadata(s.path("etc/pepper-kit/secret")).unwrap();
    assert_eq!((meta.mode() & 0o777, meta.uid()), (0o600, 0));
    assert!(h.run(&["cat", "/etc/pepper-kit/secret"]).unwrap().status != 0, "tech itself cannot read it");
    assert_eq!(h.read_root("/etc/pepper-kit/secret").unwrap().unwrap(), b"k=v\n");
    assert!(h.read_root("/etc/pepper-kit/none").unwrap().is_none());

    let Err(e) = Host::with_sudo_password(connect("tech"), Some("wrong".into())) else {
        panic!("wrong password accepted")
    };
    assert!(e.to_string().contains("sudo refused the password of tech"), "{e}");

    let mut ops = Host::with_sudo_password(connect("ops"), None).unwrap();
    assert!(matches!(ops.privilege, Privilege::SudoNoPassword));
    assert_eq!(ops.run_root(&["id", "-u"]).unwrap().stdout_str(), "0");
}

fn provision_through_sudo_with_a_password_converges_without_showing_it(jp: JetPack) {
    let s = Sshd::jetpack(jp);
    s.over_usb();
    let run = || {
        let mut args: Vec<String> = vec!["--json".into(), "provision".into()];
        args.extend(s.flags_as("tech", &s.trusted_known_hosts()));
        args.extend(["--authorize-key".to_string(), s.path("client_key.pub").to_str().unwrap().to_string()]);
        Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
            .args(&args)
            .env("PEPPER_KIT_SUDO_PASSWORD", TECH_PASSWORD)
            .env("PEPPER_KIT_NAOQI_PASSWORD", NAOQI_PW)
            .env_remove("PEPPER_KIT_CONFIG")
            .output()
            .unwrap()
    };
    let o = run();
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    assert_eq!(status_of(&o, "runtime"), "changed");
    assert_eq!(status_of(&o, "hostname"), "skipped");
    let ak = s.path("home/tech/.ssh/authorized_keys");
    let meta = std::fs::metadata(&ak).unwrap();
    assert_eq!((meta.mode() & 0o777, meta.uid()), (0o600, 4242));
    let o = run();
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    for (step, st) in statuses(&o) {
        assert!(st == "unchanged" || st == "skipped", "{step} is {st} on the second run");
    }
    assert!(!stdout(&o).contains(TECH_PASSWORD) && !stderr(&o).contains(TECH_PASSWORD));
}

fn check_with_diff_in_text_mode_shows_the_plan_and_changes_nothing(jp: JetPack) {
    let s = Sshd::jetpack(jp);
    s.over_usb();
    let mut args: Vec<String> = vec!["provision".into(), "--check".into(), "--diff".into()];
    args.extend(s.flags(&s.trusted_known_hosts()));
    let o = Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
        .args(&args)
        .env("PEPPER_KIT_NAOQI_PASSWORD", NAOQI_PW)
        .env_remove("PEPPER_KIT_CONFIG")
        .output()
        .unwrap();
    let text = stdout(&o);
    println!("{text}");
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(text.contains("power-mode       would change"), "{text}");
    assert!(text.contains(&format!("$ nvpmodel -m {}", jp.kit_mode_id())), "{text}");
    assert!(text.contains("+Description="), "a unit's diff: {text}");
    assert!(text.contains("(secret content created; not shown)"));
    assert!(!text.contains(NAOQI_PW));
    assert!(text.contains("0 changed"));
    // The long steps say how long they would take, and the host's total is their sum.
    let (build, minutes) = match jp {
        JetPack::Five => ("realsense-sdk    would change (expected ~30 min)", 30),
        JetPack::Six => ("ros-workspace    would change (expected ~45 min)", 45),
    };
    assert!(text.contains(build), "{text}");
    let each: u32 =
        text.lines().filter_map(|l| l.split_once("(expected ~")?.1.split_once(" min)")?.0.parse::<u32>().ok()).sum();
    assert!(each > minutes, "{text}");
    assert!(text.contains(&format!("the changes would take about {each} min")), "{text}");
    let calls = std::fs::read_to_string(s.sim_state("calls.log")).unwrap_or_default();
    assert!(!calls.lines().any(|l| l.starts_with("apt-get") || l.starts_with("nvpmodel -m")), "{calls}");
    assert!(!calls.lines().any(|l| l.starts_with("systemd-run")), "{calls}");
    assert_eq!(std::fs::read_to_string(s.sim_state("nvpmodel")).unwrap().trim(), initial_mode(jp));
}

#[test]
fn several_hosts_are_provisioned_in_parallel_and_one_failure_stays_on_its_host() {
    // One of each release (b stops at its packages, before any release-specific step).
    let (a, b) = (Sshd::jetpack(JetPack::Six), Sshd::jetpack(JetPack::Five));
    a.over_usb();
    b.over_usb();
    // One known_hosts file trusting both; b cannot install packages.
    let kh = a.path("both_known_hosts");
    let both = std::fs::read_to_string(a.trusted_known_hosts()).unwrap()
        + &std::fs::read_to_string(b.trusted_known_hosts()).unwrap();
    std::fs::write(&kh, both).unwrap();
    std::fs::write(b.sim_state("fail-apt"), "git\n").unwrap();
    std::fs::copy(a.path("client_key.pub"), b.path("authorized_keys")).unwrap();
    let t0 = std::time::Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
        .args([
            "--json",
            "provision",
            "--identity",
            a.path("client_key").to_str().unwrap(),
            "--known-hosts",
            kh.to_str().unwrap(),
        ])
        .args(["--host", &format!("root@127.0.0.1:{}", a.port), "--host", &format!("root@127.0.0.1:{}", b.port)])
        .env("PEPPER_KIT_NAOQI_PASSWORD", NAOQI_PW)
        .output()
        .unwrap();
    println!("took {:?}", t0.elapsed());
    assert_eq!(code(&o), 3, "{}", stderr(&o));
    let lines = json_lines(&o);
    let done = |port: u16| {
        lines
            .iter()
            .find(|l| l["event"] == "host_done" && l["host"] == format!("root@127.0.0.1:{port}"))
            .cloned()
            .unwrap()
    };
    assert_eq!(done(a.port)["failed"], 0, "{}", stdout(&o));
    assert_eq!(done(b.port)["failed"], 1);
    assert!(stderr(&o).contains(&format!("a step failed on root@127.0.0.1:{}", b.port)), "{}", stderr(&o));
    assert!(std::fs::read_to_string(a.sim_state("packages")).unwrap().contains("git "));
    assert!(!std::fs::read_to_string(b.sim_state("packages")).unwrap().contains("git "));
}

fn a_power_mode_that_needs_a_reboot_is_rechecked_after_it(jp: JetPack) {
    let s = Sshd::jetpack(jp);
    std::fs::write(s.sim_state("reboot-modes"), format!("{}\n", jp.kit_mode_id())).unwrap();
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let pm = json_lines(&o).into_iter().find(|l| l["step"] == "power-mode").unwrap();
    assert_eq!(pm["status"], "changed");
    assert!(pm["note"].as_str().unwrap().contains("after a reboot"), "{pm}");
    assert_eq!(std::fs::read_to_string(s.sim_state("nvpmodel")).unwrap().trim(), initial_mode(jp));
    // The (simulated) reboot applies the pending mode; the rerun checks it and changes nothing.
    std::fs::rename(s.sim_state("nvpmodel-pending"), s.sim_state("nvpmodel")).unwrap();
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(status_of(&o, "power-mode"), "unchanged");
}

fn an_older_naoqi_robot_gets_port_9559_and_an_empty_credential_then_nothing_changes(jp: JetPack) {
    let s = Sshd::jetpack(jp);
    s.over_usb();
    let run = || {
        let mut args: Vec<String> = vec!["--json".into(), "provision".into(), "--naoqi-version".into(), "2.5".into()];
        args.extend(s.flags(&s.trusted_known_hosts()));
        Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
            .args(&args)
            .env_remove("PEPPER_KIT_NAOQI_PASSWORD")
            .env_remove("PEPPER_KIT_CONFIG")
            .output()
            .unwrap()
    };
    let o = run();
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    assert_eq!(status_of(&o, "ros-graph"), "changed");
    assert!(std::fs::read_to_string(s.path("etc/pepper-kit/naoqi.conf")).unwrap().contains("NAOQI_PORT=9559"));
    // LoadCredential= needs the file; it holds no user and no password.
    let cred = s.path("etc/pepper-kit/naoqi-credentials");
    let meta = std::fs::metadata(&cred).unwrap();
    assert_eq!((meta.mode() & 0o777, meta.uid()), (0o600, 0));
    let text = std::fs::read_to_string(&cred).unwrap();
    assert!(!text.contains("user=") && !text.contains("password="), "{text}");
    let o = run();
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    for (step, st) in statuses(&o) {
        assert!(st == "unchanged" || st == "skipped", "{step} is {st} on the second run: {}", stdout(&o));
    }
}

fn the_simulated_systemctl_refuses_what_systemctl_refuses(jp: JetPack) {
    use pepper_kit::remote::Target;
    use pepper_kit::remote::ssh::{SshOptions, SshTarget};
    use pepper_kit::remote::sudo::Host;
    let s = Sshd::jetpack(jp);
    let mut o = SshOptions::new("127.0.0.1", s.port, "root");
    o.identity = Some(s.path("client_key"));
    o.known_hosts = s.trusted_known_hosts();
    let mut h = Host::with_sudo_password(Box::new(SshTarget::connect(o).unwrap()) as Box<dyn Target>, None).unwrap();
    // A unit file that does not exist, and a name that is no unit name.
    let r = h.run_root(&["systemctl", "enable", "ros-master.service"]).unwrap();
    assert_ne!(r.status, 0);
    assert!(String::from_utf8_lossy(&r.stderr).contains("does not exist"));
    assert_ne!(h.run_root(&["systemctl", "enable", "ros master"]).unwrap().status, 0);
    assert_ne!(h.run_root(&["systemctl", "is-enabled", "nope.service"]).unwrap().status, 0);
    // A unit without [Install] is not enabled: it stays static, as with the real systemctl.
    h.write_root("/etc/systemd/system/x.service", b"[Service]\nExecStart=/bin/true\n", 0o644, "root", "root").unwrap();
    assert!(h.run_root(&["systemctl", "enable", "x.service"]).unwrap().success());
    assert_eq!(h.run_root(&["systemctl", "is-enabled", "x.service"]).unwrap().stdout_str(), "static");
    assert!(!s.sim_state("enabled/x.service").exists());
    // With one, it is.
    let unit = b"[Service]\nExecStart=/bin/true\n[Install]\nWantedBy=multi-user.target\n";
    h.write_root("/etc/systemd/system/y.service", unit, 0o644, "root", "root").unwrap();
    assert!(h.run_root(&["systemctl", "enable", "y.service"]).unwrap().success());
    assert_eq!(h.run_root(&["systemctl", "is-enabled", "y.service"]).unwrap().stdout_str(), "enabled");
    // The host's systemd: 245 on Ubuntu 20.04 (JetPack 5), 249 on 22.04 (JetPack 6).
    let version = h.run(&["systemctl", "--version"]).unwrap().stdout_str();
    let want = if jp == JetPack::Five { "systemd 245 " } else { "systemd 249 " };
    assert!(version.starts_with(want), "{version}");
    // A directive newer than the host's systemd is refused (the real one ignores the line):
    // LoadCredential= (247) only on JetPack 5, ExitType= (250) on both.
    let unit = |extra: &str| {
        format!("[Service]\nExecStart=/bin/true\n{extra}\n[Install]\nWantedBy=multi-user.target\n").into_bytes()
    };
    h.write_root("/etc/systemd/system/c.service", &unit("LoadCredential=k:/etc/k"), 0o644, "root", "root").unwrap();
    let r = h.run_root(&["systemctl", "enable", "c.service"]).unwrap();
    let err = String::from_utf8_lossy(&r.stderr).to_string();
    if jp == JetPack::Five {
        assert_ne!(r.status, 0);
        assert!(err.contains("Unknown key name 'LoadCredential' in section 'Service'"), "{err}");
        assert!(!s.sim_state("enabled/c.service").exists());
        assert_ne!(h.run_root(&["systemctl", "daemon-reload"]).unwrap().status, 0, "daemon-reload sees it too");
    } else {
        assert!(r.success(), "{err}");
        assert!(h.run_root(&["systemctl", "daemon-reload"]).unwrap().success());
    }
    h.write_root("/etc/systemd/system/c.service", &unit("ExitType=cgroup"), 0o644, "root", "root").unwrap();
    let r = h.run_root(&["systemctl", "enable", "c.service"]).unwrap();
    assert_ne!(r.status, 0);
    assert!(String::from_utf8_lossy(&r.stderr).contains("ExitType= needs systemd 250"));
    assert_ne!(h.run_root(&["systemctl", "daemon-reload"]).unwrap().status, 0);
}

/// `pepper-kit --json provision` against `s` as root with `extra` flags only.
pub fn provision_bare(s: &Sshd, extra: &[&str], env: &[(&str, &str)]) -> Output {
    let mut args: Vec<String> = vec!["--json".into(), "provision".into()];
    args.extend(s.flags(&s.trusted_known_hosts()));
    args.extend(extra.iter().map(|a| a.to_string()));
    let mut c = Command::new(env!("CARGO_BIN_EXE_pepper-kit"));
    c.args(&args).env("PEPPER_KIT_NAOQI_PASSWORD", NAOQI_PW).env_remove("PEPPER_KIT_CONFIG");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

#[test]
fn the_network_step_never_cuts_the_ssh_session_and_leaves_one_autoconnecting_profile() {
    let s = Sshd::jetson();
    let state = |n: &str| std::fs::read_to_string(s.sim_state(n)).unwrap_or_default();
    let keyfile = s.path("etc/NetworkManager/system-connections/pepper-link.nmconnection");
    // NetworkManager's automatic eth0 profile: copied to the state folder once modified.
    let wired_off = || {
        std::fs::read_to_string(s.sim_state("nm/Wired connection 1.nmconnection"))
            .unwrap_or_default()
            .contains("autoconnect=false")
    };
    // The session arrives on eth0, the only Ethernet port: refused, nothing changed on it.
    let o = provision_bare(&s, &[], &[]);
    assert_eq!(code(&o), 3, "{}", stdout(&o));
    let failed = json_lines(&o).into_iter().find(|l| l["status"] == "failed").unwrap();
    assert_eq!(failed["step"], "network", "{failed}");
    let msg = failed["failure"]["message"].as_str().unwrap();
    assert!(msg.contains("eth0 carries this SSH session") && msg.contains("from 127.0.0.1"), "{msg}");
    let hint = failed["failure"]["hint"].as_str().unwrap();
    assert!(hint.contains("192.168.55.1") && hint.contains("--link-interface"), "{hint}");
    assert!(!s.sim_state("session-cut").exists(), "the session was cut");
    assert!(!keyfile.exists() && state("eth0-addr").is_empty());
    assert!(!wired_off());

    // A second adapter for Pepper: configured; eth0's own profile is left alone.
    std::fs::write(s.sim_state("eth1"), "").unwrap();
    let o = provision_bare(&s, &["--link-interface", "eth1"], &[]);
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    assert_eq!(status_of(&o, "network"), "changed");
    assert_eq!(state("eth1-addr").trim(), "192.168.100.2/24");
    assert!(std::fs::read_to_string(&keyfile).unwrap().contains("interface-name=eth1\n"));
    assert!(!wired_off());

    // Over the USB link, eth0 becomes the Pepper link, and NetworkManager's own eth0 profile
    // stops autoconnecting: one profile per interface.
    s.over_usb();
    let o = provision_bare(&s, &[], &[]);
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    let net = json_lines(&o).into_iter().find(|l| l["step"] == "network").unwrap();
    assert_eq!(net["status"], "changed", "{net}");
    assert!(net["commands"].to_string().contains("connection.autoconnect no"), "{net}");
    assert!(wired_off());
    assert_eq!(state("eth0-addr").trim(), "192.168.100.2/24");
    assert!(!s.sim_state("eth1-addr").exists(), "the profile left eth1");
    assert!(!s.sim_state("session-cut").exists());
    let o = provision_bare(&s, &[], &[]);
    assert_eq!(status_of(&o, "network"), "unchanged", "{}", stdout(&o));
}

#[test]
fn the_simulated_nmcli_cuts_a_session_on_its_interface() {
    // The simulator itself: bringing a profile up on the session's interface ends the session.
    use pepper_kit::remote::Target;
    use pepper_kit::remote::ssh::{SshOptions, SshTarget};
    let s = Sshd::jetson();
    let mut o = SshOptions::new("127.0.0.1", s.port, "root");
    o.identity = Some(s.path("client_key"));
    o.known_hosts = s.trusted_known_hosts();
    let mut t = SshTarget::connect(o).unwrap();
    assert_eq!(
        t.run(&["sh", "-c", "printf %s \"$SSH_CONNECTION\" | cut -d' ' -f3"]).unwrap().stdout_str(),
        "127.0.0.1"
    );
    let route = t.run(&["ip", "-o", "route", "get", "127.0.0.1"]).unwrap().stdout_str();
    assert!(route.contains(" dev eth0 "), "{route}");
    let r = t.run(&["nmcli", "connection", "up", "Wired connection 1"]);
    assert!(r.is_err() || r.unwrap().status != 0, "the session survived");
    assert_eq!(std::fs::read_to_string(s.sim_state("session-cut")).unwrap().trim(), "Wired connection 1 on eth0");
}

#[test]
fn strings_that_would_break_a_file_are_refused_before_the_jetson_is_touched() {
    let s = Sshd::jetson();
    s.over_usb();
    let bad: [(&[&str], &str); 6] = [
        (&["--link-interface", "eth0\n[ipv4]\nmethod=auto"], "--link-interface"),
        (&["--hostname", "host;rm"], "--hostname"),
        (&["--link-address", "192.168.1.300/24"], "--link-address"),
        (&["--pepper-ip", "192.168.100.1\nNAOQI_PORT=1"], "--pepper-ip"),
        (&["--naoqi-user", "nao\npassword=x"], "--naoqi-user"),
        (&["--naoqi-version", "2.9\nX=1"], "--naoqi-version"),
    ];
    for (flags, name) in bad {
        let o = provision_bare(&s, flags, &[]);
        assert_eq!(code(&o), 2, "{flags:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(name), "{flags:?}: {}", stderr(&o));
    }
    let o = provision_bare(&s, &[], &[("PEPPER_KIT_NAOQI_PASSWORD", "pw\nuser=root")]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("PEPPER_KIT_NAOQI_PASSWORD") && !stderr(&o).contains("user=root"), "{}", stderr(&o));
    // Nothing ran on the Jetson: no simulator was called, no file written.
    assert!(!s.sim_state("calls.log").exists(), "{}", std::fs::read_to_string(s.sim_state("calls.log")).unwrap());
    assert!(!s.path("etc/NetworkManager/system-connections/pepper-link.nmconnection").exists());
}

#[test]
fn authorize_key_takes_every_public_key_of_a_file_and_refuses_a_private_key() {
    let s = Sshd::jetson();
    s.over_usb();
    // A private key: refused, never shown.
    let private = std::fs::read_to_string(s.path("client_key")).unwrap();
    let o = provision_bare(&s, &["--check", "--authorize-key", s.path("client_key").to_str().unwrap()], &[]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(stderr(&o).contains("private key"), "{}", stderr(&o));
    let body: Vec<&str> = private.lines().filter(|l| !l.starts_with("-----")).collect();
    assert!(body.iter().all(|l| !stderr(&o).contains(l) && !stdout(&o).contains(l)));
    // Several keys, comments and blank lines: every key is authorized, once.
    let k2 = s.path("second_key");
    let out = Command::new("ssh-keygen")
        .args(["-q", "-t", "ecdsa", "-N", "", "-C", "second", "-f"])
        .arg(&k2)
        .output()
        .unwrap();
    assert!(out.status.success());
    let (a, b) = (
        std::fs::read_to_string(s.path("client_key.pub")).unwrap(),
        std::fs::read_to_string(s.path("second_key.pub")).unwrap(),
    );
    let file = s.path("keys.pub");
    std::fs::write(&file, format!("# the lab's keys\n\n{a}\n{b}{a}")).unwrap();
    for _ in 0..2 {
        let o = provision_bare(&s, &["--authorize-key", file.to_str().unwrap()], &[]);
        assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    }
    let ak = std::fs::read_to_string(s.path("roothome/.ssh/authorized_keys")).unwrap();
    for k in [&a, &b] {
        assert_eq!(ak.lines().filter(|l| l.trim() == k.trim()).count(), 1, "{ak}");
    }
    // A key file with one broken line is refused whole, naming the line.
    std::fs::write(&file, format!("{a}ssh-ed25519 AAAAC3NzaC1lZDI1NTE5AAAAIOvx\n")).unwrap();
    let o = provision_bare(&s, &["--check", "--authorize-key", file.to_str().unwrap()], &[]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("line 2"), "{}", stderr(&o));
}

#[test]
fn a_bigger_swap_turns_the_active_swapfile_off_before_remaking_it() {
    let s = Sshd::jetson();
    let state = |n: &str| std::fs::read_to_string(s.sim_state(n)).unwrap_or_default();
    let swapfile =
        || -> Vec<String> { state("swaps").lines().filter(|l| l.contains("/swapfile")).map(String::from).collect() };
    let o = provision(&s, &["--swap-mib", "2048"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(swapfile(), [format!("file /swapfile {}", (2048u64 << 20) - 4096)]);
    let swap = json_lines(&o).into_iter().find(|l| l["step"] == "swap").unwrap();
    assert!(swap["reason"][0].as_str().unwrap().contains("zram: 1899 MiB in 6 device(s), not counted"), "{swap}");
    // Bigger: swapoff first; mkswap and fallocate never see an active swap file.
    let o = provision(&s, &["--swap-mib", "6144"]);
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    assert_eq!(swapfile(), [format!("file /swapfile {}", (6144u64 << 20) - 4096)]);
    let calls: Vec<String> = state("calls.log").lines().map(String::from).collect();
    let at = |c: &str| calls.iter().rposition(|l| l == c).unwrap_or_else(|| panic!("no {c}"));
    assert!(at("swapoff /swapfile") < at("fallocate -l 6144M /swapfile"));
    assert!(at("fallocate -l 6144M /swapfile") < at("mkswap /swapfile"));
    assert_eq!(std::fs::read_to_string(s.path("etc/fstab")).unwrap().matches("/swapfile none swap sw 0 0").count(), 1);
    let o = provision(&s, &["--swap-mib", "6144"]);
    assert_eq!(status_of(&o, "swap"), "unchanged", "{}", stdout(&o));
}

#[test]
fn the_simulated_swap_tools_refuse_an_active_swapfile() {
    use pepper_kit::remote::Target;
    use pepper_kit::remote::ssh::{SshOptions, SshTarget};
    let s = Sshd::jetson();
    let mut o = SshOptions::new("127.0.0.1", s.port, "root");
    o.identity = Some(s.path("client_key"));
    o.known_hosts = s.trusted_known_hosts();
    let mut t = SshTarget::connect(o).unwrap();
    let err = |o: pepper_kit::remote::CommandOutput| (o.status, String::from_utf8_lossy(&o.stderr).trim().to_string());
    assert_eq!(err(t.run(&["swapon", "/swapfile"]).unwrap()).0, 255);
    for c in [&["fallocate", "-l", "64M", "/swapfile"][..], &["chmod", "600", "/swapfile"], &["mkswap", "/swapfile"]] {
        assert!(t.run(c).unwrap().success(), "{c:?}");
    }
    assert!(t.run(&["swapon", "/swapfile"]).unwrap().success());
    // As util-linux 2.38.1 did on a real active swap file.
    assert_eq!(err(t.run(&["mkswap", "/swapfile"]).unwrap()), (1, "mkswap: unable to erase bootbits sectors".into()));
    assert_eq!(
        err(t.run(&["fallocate", "-l", "128M", "/swapfile"]).unwrap()),
        (1, "fallocate: fallocate failed: Text file busy".into())
    );
    assert_eq!(
        err(t.run(&["swapon", "/swapfile"]).unwrap()),
        (255, "swapon: /swapfile: swapon failed: Device or resource busy".into())
    );
    assert!(t.run(&["swapoff", "/swapfile"]).unwrap().success());
    assert_eq!(
        err(t.run(&["swapoff", "/swapfile"]).unwrap()),
        (4, "swapoff: /swapfile: swapoff failed: Invalid argument".into())
    );
}

#[test]
fn provision_leaves_nothing_root_runs_writable_by_the_service_user() {
    use pepper_kit::remote::Target;
    use pepper_kit::remote::ssh::{SshOptions, SshTarget};
    // JetPack 5: root builds librealsense and the ROS workspace natively, from scripts and stamps
    // under /opt/pepper-kit (on JetPack 6 they are built into the ROS image).
    let s = Sshd::jetpack(JetPack::Five);
    // An older pepper-kit gave /opt/pepper-kit to the service user; the rerun repairs it.
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    let passwd = std::fs::read_to_string(s.path("etc/passwd")).unwrap();
    let pk = passwd.lines().find(|l| l.starts_with("pepper-kit:")).unwrap();
    let f: Vec<&str> = pk.split(':').collect();
    let (uid, home) = (f[2].parse::<u32>().unwrap(), f[5]);
    assert_eq!(home, "/opt/pepper-kit/state");
    std::os::unix::fs::chown(s.path("opt/pepper-kit"), Some(uid), Some(uid)).unwrap();
    std::os::unix::fs::chown(s.path("opt/pepper-kit/stamps/librealsense"), Some(uid), Some(uid)).unwrap();
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    assert_eq!(status_of(&o, "runtime"), "changed", "{}", stdout(&o));

    // Owners and modes, read with stat on the Jetson.
    let mut opts = SshOptions::new("127.0.0.1", s.port, "root");
    opts.identity = Some(s.path("client_key"));
    opts.known_hosts = s.trusted_known_hosts();
    let mut t = SshTarget::connect(opts).unwrap();
    let stat = |t: &mut SshTarget, p: &str| t.run(&["stat", "-c", "%U:%G %a", "--", p]).unwrap().stdout_str();
    for p in [
        "/opt/pepper-kit",
        "/opt/pepper-kit/bin",
        "/opt/pepper-kit/models",
        "/opt/pepper-kit/config",
        "/opt/pepper-kit/provisioning",
        "/opt/pepper-kit/provisioning/build-librealsense.sh",
        "/opt/pepper-kit/stamps",
        "/opt/pepper-kit/stamps/librealsense",
        "/etc/pepper-kit",
        "/etc/systemd/system/pepper-kit.service",
        "/usr/local/bin/pepper-kit-ros",
    ] {
        let st = stat(&mut t, p);
        assert!(st.starts_with("root:root "), "{p} is {st}");
        let mode = u32::from_str_radix(st.rsplit(' ').next().unwrap(), 8).unwrap();
        assert_eq!(mode & 0o022, 0, "{p} is {st}");
    }
    assert_eq!(stat(&mut t, "/opt/pepper-kit/state"), "pepper-kit:pepper-kit 750");
    assert_eq!(stat(&mut t, "/opt/pepper-kit/logs"), "pepper-kit:pepper-kit 755");
    // As the service user: nothing root runs or trusts is writable (the kernel's own check).
    let find = t
        .run(&[
            "setpriv",
            "--reuid=pepper-kit",
            "--regid=pepper-kit",
            "--init-groups",
            "find",
            "/opt/pepper-kit",
            "/etc/pepper-kit",
            "/etc/systemd/system",
            "/usr/local/bin",
            "/etc/NetworkManager",
            "/etc/udev/rules.d",
            "(",
            "-path",
            "/opt/pepper-kit/logs",
            "-o",
            "-path",
            "/opt/pepper-kit/state",
            ")",
            "-prune",
            "-o",
            "!",
            "-type",
            "l",
            "-writable",
            "-print",
        ])
        .unwrap();
    assert_eq!(find.stdout_str(), "", "writable by pepper-kit: {}", String::from_utf8_lossy(&find.stderr));
    let w = t.run(&[
        "setpriv",
        "--reuid=pepper-kit",
        "--regid=pepper-kit",
        "--init-groups",
        "touch",
        "/opt/pepper-kit/state/x",
    ]);
    assert!(w.unwrap().success(), "the state folder is the service's");
    let unit = std::fs::read_to_string(s.path("etc/systemd/system/pepper-kit.service")).unwrap();
    assert!(unit.contains("\nWorkingDirectory=/opt/pepper-kit/state\n"), "{unit}");
}

fn root_fs_gets_its_disk_or_says_why_not(jp: JetPack) {
    let s = Sshd::jetpack(jp);
    let rootfs = |t: &str| std::fs::write(s.sim_state("rootfs"), t).unwrap();
    let step = |o: &Output| json_lines(o).into_iter().find(|l| l["step"] == "root-fs").unwrap();
    // A headless first boot that skipped oem-config's resize: a 14 GB ext4 in a 64 GB partition.
    rootfs("/dev/mmcblk0p1 ext4 14000000000 63000000000 mmcblk0 63864569856\n");
    let o = provision(&s, &["--check"]);
    let r = step(&o);
    assert_eq!(r["status"], "would-change", "{r}");
    assert_eq!(r["reason"][0], "the root ext4 on /dev/mmcblk0p1 is 14.0 GB in a 63.0 GB partition", "{r}");
    assert_eq!(r["commands"][0], "resize2fs /dev/mmcblk0p1");
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 0, "{}\n{}", stdout(&o), stderr(&o));
    assert_eq!(step(&o)["status"], "changed");
    let grown = std::fs::read_to_string(s.sim_state("rootfs")).unwrap();
    assert!(grown.starts_with("/dev/mmcblk0p1 ext4 63000000000 63000000000 "), "{grown}");
    assert_eq!(step(&provision(&s, &[]))["status"], "unchanged");
    // The partition itself is the image's size: it cannot grow while it is the root; said so.
    rootfs("/dev/mmcblk0p1 ext4 14000000000 14000000000 mmcblk0 63864569856\n");
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 0, "{}", stdout(&o));
    let r = step(&o);
    assert_eq!(r["status"], "unchanged", "{r}");
    let note = r["note"].as_str().unwrap();
    assert!(
        note.contains("uses 14.0 of the 63.9 GB of /dev/mmcblk0: 49.9 GB unused") && note.contains("flash sd"),
        "{note}"
    );
    // A root that is not ext4 is not resized blindly.
    rootfs("/dev/mmcblk0p1 btrfs 14000000000 63000000000 mmcblk0 63864569856\n");
    let o = provision(&s, &[]);
    assert_eq!(code(&o), 3, "{}", stdout(&o));
    assert!(step(&o)["failure"]["message"].as_str().unwrap().contains("only ext4 is grown here"));
    let calls = std::fs::read_to_string(s.sim_state("calls.log")).unwrap();
    assert_eq!(calls.lines().filter(|l| l.starts_with("resize2fs")).count(), 1, "{calls}");
}
