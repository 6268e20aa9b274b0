//! A real OpenSSH server on 127.0.0.1 for the tests: its own host key, authorized_keys and a
//! free port, from a temporary folder; optionally in its own mount and UTS namespace where a
//! simulated Jetson (tests/jetson-sim) replaces /etc, /opt, /root, /run, /sys/firmware, /sys/bus, /sys/class and
//! /usr/local/sbin, so the code under test reads the real paths and runs the real tool names.

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use super::common::{require_tool, root};

pub struct Sshd {
    pub dir: tempfile::TempDir,
    pub port: u16,
    child: Child,
    /// Processes standing in for services' main processes ([`Sshd::mark_service_active`]).
    stand_ins: std::sync::Mutex<Vec<Child>>,
}

fn sh(cmd: &mut Command) {
    let out = cmd.output().expect("command runs");
    assert!(out.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&out.stderr));
}

fn keygen(path: &Path) {
    sh(Command::new("ssh-keygen").args(["-q", "-t", "ed25519", "-N", "", "-C", "pepper-kit-test", "-f"]).arg(path));
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

impl Sshd {
    /// The technician's session comes over the USB-C device-mode link (l4tbr0, 192.168.55.1),
    /// not eth0 (the simulated session's default): the network step may then configure eth0.
    pub fn over_usb(&self) {
        std::fs::write(self.sim_state("session-dev"), "l4tbr0\n").unwrap();
    }

    /// A plain server (this machine's files and tools).
    pub fn start() -> Sshd {
        Sshd::start_with(None)
    }

    /// A server in front of a simulated Jetson on JetPack 6.
    pub fn jetson() -> Sshd {
        Sshd::jetpack(JetPack::Six)
    }

    /// A server in front of a simulated Jetson on `jetpack`.
    pub fn jetpack(jetpack: JetPack) -> Sshd {
        Sshd::start_with(Some(jetpack))
    }

    fn start_with(jetson: Option<JetPack>) -> Sshd {
        require_tool("ssh-keygen", "openssh-client");
        assert!(Path::new("/usr/sbin/sshd").exists(), "this test needs sshd (apt-get install openssh-server)");
        let dir = tempfile::Builder::new().prefix("pk-sshd").tempdir_in("/var/tmp").unwrap();
        let d = dir.path();
        keygen(&d.join("host_key"));
        keygen(&d.join("client_key"));
        std::fs::copy(d.join("client_key.pub"), d.join("authorized_keys")).unwrap();
        let port = free_port();
        let cfg = format!(
            "Port {port}\nListenAddress 127.0.0.1\nHostKey {d}/host_key\nPidFile {d}/sshd.pid\n\
             AuthorizedKeysFile {d}/authorized_keys\nPasswordAuthentication no\nKbdInteractiveAuthentication no\n\
             UsePAM no\nStrictModes no\nPermitRootLogin prohibit-password\nSubsystem sftp internal-sftp\nLogLevel VERBOSE\n",
            d = d.display()
        );
        std::fs::write(d.join("sshd_config"), cfg).unwrap();
        std::fs::create_dir_all("/run/sshd").unwrap();
        let sshd = format!("exec /usr/sbin/sshd -f {d}/sshd_config -D -E {d}/sshd.log", d = d.display());
        let child = if let Some(jetpack) = jetson {
            require_tool("unshare", "util-linux");
            make_jetson(d, jetpack);
            let mounts = format!(
                "set -e\nD={d}\nmount --bind $D/etc /etc\nmount --bind $D/opt /opt\nmount --bind $D/run /run\nmount --bind $D/roothome /root\n\
                 mount --bind $D/sbin /usr/local/sbin\nmount --bind $D/sbin /usr/local/bin\nmount --bind $D/home /home\nmount --bind $D/firmware /sys/firmware\nmount --bind $D/sysbus /sys/bus\nmount --bind $D/sysclass /sys/class\nmount --bind $D/keyrings /usr/share/keyrings\nmount --bind $D/usrsrc /usr/src\n{sshd}\n",
                d = d.display()
            );
            std::fs::write(d.join("ns.sh"), mounts).unwrap();
            Command::new("unshare")
                .args(["-m", "-u", "--propagation", "private", "sh"])
                .arg(d.join("ns.sh"))
                .spawn()
                .unwrap()
        } else {
            Command::new("sh").args(["-c", &sshd]).spawn().unwrap()
        };
        let s = Sshd { dir, port, child, stand_ins: Default::default() };
        let t0 = Instant::now();
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(t0.elapsed() < Duration::from_secs(15), "sshd did not start: {}", s.log());
            std::thread::sleep(Duration::from_millis(50));
        }
        s
    }

    pub fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(self.path("sshd.log")).unwrap_or_default()
    }

    /// A known_hosts file that trusts this server.
    pub fn trusted_known_hosts(&self) -> PathBuf {
        let key = std::fs::read_to_string(self.path("host_key.pub")).unwrap();
        let mut it = key.split_whitespace();
        let line = format!("[127.0.0.1]:{} {} {}\n", self.port, it.next().unwrap(), it.next().unwrap());
        let p = self.path("known_hosts");
        std::fs::write(&p, line).unwrap();
        p
    }

    /// The connection flags of the pepper-kit command line, as root.
    pub fn flags(&self, known_hosts: &Path) -> Vec<String> {
        self.flags_as("root", known_hosts)
    }

    /// The connection flags of the pepper-kit command line, as `user`.
    pub fn flags_as(&self, user: &str, known_hosts: &Path) -> Vec<String> {
        let host = format!("{user}@127.0.0.1");
        let port = self.port.to_string();
        let key = self.path("client_key");
        let v: [&str; 8] = [
            "--host",
            &host,
            "--port",
            &port,
            "--identity",
            key.to_str().unwrap(),
            "--known-hosts",
            known_hosts.to_str().unwrap(),
        ];
        v.iter().map(|s| s.to_string()).collect()
    }

    /// Records `unit` in the simulated systemd as active with a live main process (a `sleep`
    /// standing in for it, which the simulator's liveness check sees and the drop stops), or as
    /// stopped, without running the unit.
    pub fn mark_service_active(&self, unit: &str, active: bool) {
        std::fs::create_dir_all(self.sim_state("services")).unwrap();
        let state = if active {
            let stand_in = Command::new("sleep").arg("86400").spawn().expect("sleep");
            let state = format!("active {}\n", stand_in.id());
            self.stand_ins.lock().unwrap().push(stand_in);
            state
        } else {
            "inactive\n".to_string()
        };
        std::fs::write(self.sim_state(&format!("services/{unit}")), state).unwrap();
    }

    /// The runtime's status file as the simulated Jetson sees it (`/run/pepper-kit/status.json`).
    pub fn status_file(&self) -> PathBuf {
        self.path("run/pepper-kit/status.json")
    }

    /// Cuts every SSH connection (a dropped network): kills the server's per-connection sshd
    /// processes and their sshd children, found by parent PID; the listener stays.
    pub fn kill_sessions(&self) {
        let listener: i32 = std::fs::read_to_string(self.path("sshd.pid")).unwrap().trim().parse().unwrap();
        let children = |pid: i32| -> Vec<i32> {
            std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
                .unwrap_or_default()
                .split_whitespace()
                .filter_map(|p| p.parse().ok())
                .collect()
        };
        let mut todo = children(listener);
        let mut all = Vec::new();
        while let Some(p) = todo.pop() {
            let comm = std::fs::read_to_string(format!("/proc/{p}/comm")).unwrap_or_default();
            if comm.trim().starts_with("sshd") {
                todo.extend(children(p));
                all.push(p);
            }
        }
        for p in all {
            // SAFETY: kill(2) of this test server's own session processes.
            unsafe {
                libc::kill(p, libc::SIGKILL);
            }
        }
    }

    /// A file of the simulated Jetson's state (`/opt/jetson-sim/NAME` inside).
    pub fn sim_state(&self, name: &str) -> PathBuf {
        self.path("opt/jetson-sim").join(name)
    }

    /// Puts the simulated Jetson in power mode `id` (as `nvpmodel -m id` would).
    pub fn set_power_mode(&self, id: &str) {
        std::fs::write(self.sim_state("nvpmodel"), format!("{id}\n")).unwrap();
    }
}

impl Drop for Sshd {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        for mut p in self.stand_ins.lock().unwrap().drain(..) {
            let _ = p.kill();
            let _ = p.wait();
        }
        // The simulated services' main processes outlive the sshd (they are detached, as a
        // unit's are): stop them with their Jetson.
        for e in std::fs::read_dir(self.sim_state("services")).into_iter().flatten().flatten() {
            let state = std::fs::read_to_string(e.path()).unwrap_or_default();
            let mut words = state.split_whitespace();
            if let (Some("active" | "stopping"), Some(Ok(pid))) = (words.next(), words.next().map(str::parse::<i32>)) {
                // SAFETY: kill(2) of a process this test's simulated systemctl started.
                unsafe {
                    libc::kill(pid, libc::SIGKILL);
                }
            }
        }
    }
}

/// The two JetPack releases the simulated Jetson can run: what a freshly flashed Orin Nano
/// developer kit reports on each. Sources: hardware-facts.md ("Checked facts, second pass": power
/// modes, QSPI firmware strings); the `nv_tegra_release` lines as real boards print them (R35.5.0:
/// quoted in public issue reports and parser tests, `BOARD: t186ref`; R36.4.3: `BOARD: generic`);
/// Ubuntu's os-release of 20.04.6 and 22.04.5; systemd 245 (focal) and 249 (jammy).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JetPack {
    /// JetPack 5.1.3: L4T 35.5.0, Ubuntu 20.04, systemd 245, QSPI firmware "5.0-35550185".
    Five,
    /// JetPack 6.2: L4T 36.4.3, Ubuntu 22.04, systemd 249, Orin Nano Super modes.
    Six,
}

impl JetPack {
    /// The nvpmodel id of the kit's power mode, 7W (`jetson.configured_mode`), in the release's
    /// /etc/nvpmodel.conf (hardware-facts.md): neither release boots in it.
    pub fn kit_mode_id(self) -> &'static str {
        match self {
            JetPack::Five => "1",
            JetPack::Six => "3",
        }
    }
}

/// What distinguishes one JetPack's simulated Jetson from the other's.
struct Release {
    os_release: &'static str,
    nv_tegra_release: &'static str,
    nvpmodel_conf: &'static str,
    default_mode: &'static str,
    model: &'static str,
    bios_version: &'static str,
    packages: &'static str,
    /// `systemctl --version`, first line.
    systemd: &'static str,
    /// The simulated apt's package-name lists (tests/jetson-sim/packages) of the release.
    apt_lists: &'static str,
    /// The Ubuntu codename, for the ROS apt source (only focal has ROS Noetic).
    codename: &'static str,
}

impl JetPack {
    fn release(self) -> Release {
        match self {
            JetPack::Five => Release {
                os_release: "PRETTY_NAME=\"Ubuntu 20.04.6 LTS\"\nNAME=\"Ubuntu\"\nVERSION_ID=\"20.04\"\nVERSION=\"20.04.6 LTS (Focal Fossa)\"\nVERSION_CODENAME=focal\nID=ubuntu\nID_LIKE=debian\nUBUNTU_CODENAME=focal\n",
                nv_tegra_release: "# R35 (release), REVISION: 5.0, GCID: 35550185, BOARD: t186ref, EABI: aarch64, DATE: Tue Feb 20 04:46:31 UTC 2024\n# KERNEL_VARIANT: oot\nTARGET_USERSPACE_LIB_DIR=nvidia\nTARGET_USERSPACE_LIB_DIR_PATH=usr/lib/aarch64-linux-gnu/nvidia\n",
                nvpmodel_conf: "< PARAM TYPE=FILE NAME=CPU_ONLINE >\nCORE_0 /sys/devices/system/cpu/cpu0/online\n\
                    < POWER_MODEL ID=0 NAME=15W >\nCPU_ONLINE CORE_0 1\n< POWER_MODEL ID=1 NAME=7W >\nCPU_ONLINE CORE_0 1\n\
                    < PM_CONFIG DEFAULT=0 >\n",
                default_mode: "0",
                model: "NVIDIA Jetson Orin Nano Developer Kit",
                bios_version: "5.0-35550185",
                packages: "nvidia-l4t-core 35.5.0-20240219203809\ntensorrt 8.5.2.2-1+cuda11.4\ncurl 7.68.0-1ubuntu2.22\n",
                systemd: "systemd 245 (245.4-4ubuntu3.23)",
                apt_lists: "ubuntu-focal.txt l4t-r35.txt",
                codename: "focal",
            },
            JetPack::Six => Release {
                os_release: "PRETTY_NAME=\"Ubuntu 22.04.5 LTS\"\nNAME=\"Ubuntu\"\nVERSION_ID=\"22.04\"\nVERSION=\"22.04.5 LTS (Jammy Jellyfish)\"\nVERSION_CODENAME=jammy\nID=ubuntu\nID_LIKE=debian\nUBUNTU_CODENAME=jammy\n",
                nv_tegra_release: "# R36 (release), REVISION: 4.3, GCID: 38968081, BOARD: generic, EABI: aarch64, DATE: Wed Jan  8 01:49:37 UTC 2025\n# KERNEL_VARIANT: oot\nTARGET_USERSPACE_LIB_DIR=nvidia\nTARGET_USERSPACE_LIB_DIR_PATH=usr/lib/aarch64-linux-gnu/nvidia\n",
                nvpmodel_conf: "< PARAM TYPE=FILE NAME=CPU_ONLINE >\nCORE_0 /sys/devices/system/cpu/cpu0/online\n\
                    < POWER_MODEL ID=0 NAME=15W >\nCPU_ONLINE CORE_0 1\n< POWER_MODEL ID=1 NAME=25W >\nCPU_ONLINE CORE_0 1\n\
                    < POWER_MODEL ID=2 NAME=MAXN_SUPER >\nCPU_ONLINE CORE_0 1\n< POWER_MODEL ID=3 NAME=7W >\nCPU_ONLINE CORE_0 1\n\
                    < PM_CONFIG DEFAULT=2 >\n",
                default_mode: "2",
                model: "NVIDIA Jetson Orin Nano Engineering Reference Developer Kit Super",
                bios_version: "36.4.3-gcid-38968081",
                packages: "nvidia-l4t-core 36.4.3-20250107174145\ntensorrt 10.3.0.30-1+cuda12.5\ncurl 7.81.0-1ubuntu1.20\n",
                systemd: "systemd 249 (249.11-0ubuntu3.12)",
                apt_lists: "ubuntu-jammy.txt l4t-r36.txt",
                codename: "jammy",
            },
        }
    }
}

/// A simulated Jetson Orin Nano developer kit on `jetpack`, camera on USB 3.
fn make_jetson(d: &Path, jetpack: JetPack) {
    let rel = jetpack.release();
    sh(Command::new("cp").arg("-a").arg("/etc").arg(d.join("etc")));
    // apt keys land here (the ROS source's on JetPack 5): never in this machine's own folder.
    sh(Command::new("cp").arg("-a").arg("/usr/share/keyrings").arg(d.join("keyrings")));
    let etc = d.join("etc");
    let _ = std::fs::remove_file(etc.join("os-release"));
    std::fs::write(etc.join("os-release"), rel.os_release).unwrap();
    std::fs::write(etc.join("nv_tegra_release"), rel.nv_tegra_release).unwrap();
    std::fs::write(etc.join("nvpmodel.conf"), rel.nvpmodel_conf).unwrap();
    // This machine's apt sources mean nothing on the Jetson: it starts with none of its own.
    let _ = std::fs::remove_dir_all(etc.join("apt/sources.list.d"));
    std::fs::create_dir_all(etc.join("apt/sources.list.d")).unwrap();
    let model = d.join("firmware/devicetree/base");
    std::fs::create_dir_all(&model).unwrap();
    std::fs::write(model.join("model"), format!("{}\0", rel.model)).unwrap();
    set_camera_speed(d, "5000");
    set_qspi_firmware(d, rel.bios_version);
    set_vdd_in(d, 19008, 420, false, false);
    std::fs::create_dir_all(d.join("roothome")).unwrap();
    // The Jetson's own /run (the runtime's status file goes there), with what sshd and sudo need.
    for dir in ["run/sshd", "run/lock", "run/sudo"] {
        std::fs::create_dir_all(d.join(dir)).unwrap();
    }
    add_users(d);
    let state = d.join("opt/jetson-sim");
    std::fs::create_dir_all(&state).unwrap();
    std::fs::write(state.join("nvpmodel"), format!("{}\n", rel.default_mode)).unwrap();
    std::fs::write(state.join("packages"), rel.packages).unwrap();
    std::fs::write(state.join("systemd-version"), format!("{}\n", rel.systemd)).unwrap();
    std::fs::write(state.join("apt-lists"), format!("{}\n", rel.apt_lists)).unwrap();
    std::fs::write(state.join("codename"), format!("{}\n", rel.codename)).unwrap();
    let data = state.join("data");
    std::fs::create_dir_all(&data).unwrap();
    for f in ["packages", "systemd-directives.txt", "curl-urls.txt"] {
        sh(Command::new("cp").arg("-a").arg(root().join("tests/jetson-sim").join(f)).arg(&data));
    }
    // The root file system as a flashed NVMe has it: APP fills the 256 GB drive but for the
    // boot partitions, the ext4 fills APP (`findmnt`, `lsblk`, `resize2fs` read and change this).
    std::fs::write(state.join("rootfs"), "/dev/nvme0n1p1 ext4 254950948864 254950948864 nvme0n1 256060514304\n")
        .unwrap();
    // JetPack's zram (nvzramconfig: one device per CPU core), as `swapon --show=TYPE,NAME,SIZE --bytes` lists it.
    std::fs::write(
        state.join("swaps"),
        (0..6).map(|i| format!("partition /dev/zram{i} 331915264\n")).collect::<String>(),
    )
    .unwrap();
    let sbin = d.join("sbin");
    std::fs::create_dir_all(&sbin).unwrap();
    for e in std::fs::read_dir(root().join("tests/jetson-sim/bin")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), sbin.join(e.file_name())).unwrap();
    }
    // JetPack's trtexec, off the PATH where JetPack puts it (/usr/src is the sim's own folder).
    let trt = d.join("usrsrc/tensorrt/bin");
    std::fs::create_dir_all(&trt).unwrap();
    std::fs::copy(root().join("tests/jetson-sim/tensorrt/trtexec"), trt.join("trtexec")).unwrap();
    // What the simulated git, rosdep and catkin_make know (vendored from upstream).
    sh(Command::new("cp").arg("-a").arg(root().join("tests/jetson-sim/data/.")).arg(&data));
    // ONNX Runtime's source and PyPI's cmake, kept by hand (tests/jetson-sim/onnxruntime/README.md).
    sh(Command::new("cp")
        .arg("-a")
        .arg(root().join("tests/jetson-sim/onnxruntime/git"))
        .arg(data.join("git/onnxruntime")));
    sh(Command::new("cp").arg("-a").arg(root().join("tests/jetson-sim/onnxruntime/pypi.txt")).arg(&data));
}

/// The RealSense D435i's USB link speed in Mb/s (sysfs `speed`).
pub fn set_camera_speed(d: &Path, speed: &str) {
    let cam = d.join("sysbus/usb/devices/2-1");
    std::fs::create_dir_all(&cam).unwrap();
    for (f, v) in [
        ("idVendor", "8086"),
        ("idProduct", "0b3a"),
        ("serial", "843112073528"),
        ("product", "Intel(R) RealSense(TM) Depth Camera 435i"),
        ("speed", speed),
    ] {
        std::fs::write(cam.join(f), format!("{v}\n")).unwrap();
    }
}

/// The folder of the simulated INA3221 (hwmon number 3 here: pepper-kit must find it by label).
pub const INA3221_DIR: &str = "sysbus/i2c/drivers/ina3221/1-0040/hwmon/hwmon3";

/// The simulated INA3221's VDD_IN channel (1) reads `mv` and `ma`, with its current alerts.
pub fn set_vdd_in(d: &Path, mv: u32, ma: u32, crit: bool, warn: bool) {
    let dir = d.join(INA3221_DIR);
    std::fs::create_dir_all(&dir).unwrap();
    // The other rails first in the listing's order would not matter: only the label counts.
    for (ch, label) in [(1, "VDD_IN"), (2, "VDD_CPU_GPU_CV"), (3, "VDD_SOC")] {
        std::fs::write(dir.join(format!("in{ch}_label")), format!("{label}\n")).unwrap();
    }
    for (f, v) in [
        ("in1_input", mv),
        ("curr1_input", ma),
        ("curr1_crit_alarm", u32::from(crit)),
        ("curr1_max_alarm", u32::from(warn)),
        ("in2_input", 19000),
        ("curr2_input", 100),
    ] {
        // Written whole and renamed, as sysfs reads are atomic.
        let tmp = dir.join(format!(".{f}"));
        std::fs::write(&tmp, format!("{v}\n")).unwrap();
        std::fs::rename(&tmp, dir.join(f)).unwrap();
    }
}

/// The folder of the simulated over-current event counters: a hwmon named `soctherm_oc`, as
/// NVIDIA's Tegra234 over-current event driver registers (`oc{1,2,3}_event_cnt`, `_throt_en`).
pub const OC_EVENTS_DIR: &str = "sysclass/hwmon/hwmon5";

/// The simulated module's over-current throttling event counters OC1-OC3 read `counts`.
pub fn set_oc_events(d: &Path, counts: [u64; 3]) {
    let dir = d.join(OC_EVENTS_DIR);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("name"), "soctherm_oc\n").unwrap();
    for (i, n) in counts.iter().enumerate() {
        std::fs::write(dir.join(format!("oc{}_throt_en", i + 1)), "1\n").unwrap();
        let tmp = dir.join(format!(".oc{}_event_cnt", i + 1));
        std::fs::write(&tmp, format!("{n}\n")).unwrap();
        std::fs::rename(&tmp, dir.join(format!("oc{}_event_cnt", i + 1))).unwrap();
    }
}

/// The QSPI (UEFI) firmware version the simulated Jetson reports in /sys/class/dmi/id/bios_version.
pub fn set_qspi_firmware(d: &Path, version: &str) {
    let dmi = d.join("sysclass/dmi/id");
    std::fs::create_dir_all(&dmi).unwrap();
    std::fs::write(dmi.join("bios_version"), format!("{version}\n")).unwrap();
}

/// The sudo password of the simulated Jetson's technician account `tech`.
pub const TECH_PASSWORD: &str = "tech-pa55 word'\"";

/// Two login users on the simulated Jetson: `tech` (sudo with a password, checked by the real
/// sudo and PAM against the simulated /etc/shadow) and `ops` (sudo without a password).
fn add_users(d: &Path) {
    let hash = Command::new("openssl").args(["passwd", "-6", "-salt", "pepperkit", TECH_PASSWORD]).output().unwrap();
    assert!(hash.status.success(), "openssl passwd failed");
    let hash = String::from_utf8(hash.stdout).unwrap();
    let etc = d.join("etc");
    let append = |f: &str, text: String| {
        use std::io::Write;
        let mut file = std::fs::OpenOptions::new().append(true).open(etc.join(f)).unwrap();
        file.write_all(text.as_bytes()).unwrap();
    };
    append(
        "passwd",
        "tech:x:4242:4242:Technician:/home/tech:/bin/bash\nops:x:4243:4243:Ops:/home/ops:/bin/bash\n".into(),
    );
    append("group", "tech:x:4242:\nops:x:4243:\n".into());
    append("shadow", format!("tech:{}:20000:0:99999:7:::\nops:*:20000:0:99999:7:::\n", hash.trim()));
    std::fs::create_dir_all(etc.join("sudoers.d")).unwrap();
    std::fs::write(etc.join("sudoers.d/pepper-kit-test"), "tech ALL=(ALL:ALL) ALL\nops ALL=(ALL:ALL) NOPASSWD: ALL\n")
        .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(etc.join("sudoers.d/pepper-kit-test"), std::fs::Permissions::from_mode(0o440)).unwrap();
    for (u, id) in [("tech", 4242), ("ops", 4243)] {
        let h = d.join("home").join(u);
        std::fs::create_dir_all(&h).unwrap();
        std::os::unix::fs::chown(&h, Some(id), Some(id)).unwrap();
    }
}

impl Sshd {
    /// A pepper-kit `Host` logged in as root on this server (for the simulators' own tests).
    pub fn root_host(&self) -> pepper_kit::remote::sudo::Host {
        use pepper_kit::remote::Target;
        use pepper_kit::remote::ssh::{SshOptions, SshTarget};
        let mut o = SshOptions::new("127.0.0.1", self.port, "root");
        o.identity = Some(self.path("client_key"));
        o.known_hosts = self.trusted_known_hosts();
        pepper_kit::remote::sudo::Host::with_sudo_password(
            Box::new(SshTarget::connect(o).unwrap()) as Box<dyn Target>,
            None,
        )
        .unwrap()
    }
}
