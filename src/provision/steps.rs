//! The kit's provisioning steps, in order. The wanted state is in `provisioning/` (compiled in).

use super::job::{self, Job};
use super::settings::ProvisionSettings;
use super::sources;
use super::{Action, Ctx, FileDiff, Plan, Step, input};
use crate::error::{Error, Result};

const BASE_PACKAGES: &str = include_str!("../../provisioning/packages/base.txt");
const ROS_PACKAGES: &str = include_str!("../../provisioning/packages/ros-noetic.txt");
const CONTAINER_PACKAGES: &str = include_str!("../../provisioning/packages/container.txt");
const DOCKERFILE: &str = include_str!("../../provisioning/Dockerfile");
const ROS_LIST: &str = include_str!("../../provisioning/ros/ros-noetic.list");
const UDEV_RULES: &str = include_str!("../../provisioning/udev/99-realsense-libusb.rules");
const BUILD_LIBREALSENSE: &str = include_str!("../../provisioning/scripts/build-librealsense.sh");
const BUILD_ROS_WS: &str = include_str!("../../provisioning/scripts/build-ros-workspace.sh");
pub(super) const FETCH_PINNED: &str = include_str!("../../provisioning/scripts/fetch-pinned.sh");
const JETSON_CLOCKS_UNIT: &str = include_str!("../../provisioning/systemd/jetson-clocks.service");
const RUNTIME_UNIT: &str = include_str!("../../provisioning/systemd/pepper-kit.service");
const NAOQI_CONF: &str = include_str!("../../provisioning/naoqi/naoqi.conf");
const NAOQI_CREDENTIALS: &str = include_str!("../../provisioning/naoqi/naoqi-credentials");
const LINK_CONNECTION: &str = include_str!("../../provisioning/network/pepper-link.nmconnection");
const ROS_ENV: &str = include_str!("../../provisioning/ros/ros.env");
const ROS_WRAPPER: &str = include_str!("../../provisioning/ros/pepper-kit-ros");
const CAMERA_LAUNCH: &str = include_str!("../../provisioning/ros/launch/camera.launch");
const NAOQI_LAUNCH: &str = include_str!("../../provisioning/ros/launch/naoqi.launch");
/// The ROS graph's units on JetPack 5: native Noetic.
const GRAPH_NATIVE: [(&str, &str); 3] = [
    ("ros-master.service", include_str!("../../provisioning/systemd/native/ros-master.service")),
    ("realsense-camera.service", include_str!("../../provisioning/systemd/native/realsense-camera.service")),
    ("naoqi-driver.service", include_str!("../../provisioning/systemd/native/naoqi-driver.service")),
];
/// The ROS graph's units on JetPack 6: the same launch files in the focal Noetic container.
const GRAPH_CONTAINER: [(&str, &str); 3] = [
    ("ros-master.service", include_str!("../../provisioning/systemd/container/ros-master.service")),
    ("realsense-camera.service", include_str!("../../provisioning/systemd/container/realsense-camera.service")),
    ("naoqi-driver.service", include_str!("../../provisioning/systemd/container/naoqi-driver.service")),
];

/// Where pepper-kit keeps its scripts, stamps and runtime on the Jetson.
pub const KIT_DIR: &str = "/opt/pepper-kit";
pub const RUNTIME_USER: &str = "pepper-kit";
/// The ROS addresses every unit of the graph (and the runtime) reads.
pub const ROS_ENV_PATH: &str = "/etc/pepper-kit/ros.env";
/// Sources ROS and the kit's workspace, then runs its arguments (host and container alike).
pub const ROS_WRAPPER_PATH: &str = "/usr/local/bin/pepper-kit-ros";
/// The units of the robot's ROS graph, in start order.
pub const GRAPH_UNITS: [&str; 3] = ["ros-master.service", "realsense-camera.service", "naoqi-driver.service"];

/// Every step, in the order they run. `expected_min` is a rough duration on an Orin Nano 8 GB at
/// 15 W on a lab network, when the step has to change something, on JetPack 5 and on JetPack 6:
/// estimates from the work each does (downloads of JetPack's CUDA/TensorRT, compiling
/// librealsense with CUDA on 6 cores, the ROS image), not measurements; provisioning/README.md
/// has the table, and each long build reports how long it really took.
pub fn all() -> &'static [Step] {
    &[
        Step { id: "hostname", title: "hostname", plan: hostname, expected_min: [0, 0] },
        Step { id: "ssh-key", title: "technician's SSH key", plan: ssh_key, expected_min: [0, 0] },
        Step { id: "power-mode", title: "power mode (nvpmodel)", plan: power_mode, expected_min: [0, 0] },
        Step { id: "jetson-clocks", title: "jetson_clocks as a service", plan: jetson_clocks, expected_min: [0, 0] },
        Step { id: "swap", title: "swap", plan: swap, expected_min: [1, 1] },
        Step { id: "root-fs", title: "root file system fills its disk", plan: root_fs, expected_min: [1, 1] },
        Step { id: "packages", title: "base packages", plan: packages, expected_min: [15, 15] },
        Step { id: "ros", title: "ROS Noetic (native or container)", plan: ros, expected_min: [5, 10] },
        Step { id: "realsense-udev", title: "RealSense udev rules", plan: realsense_udev, expected_min: [0, 0] },
        Step { id: "realsense-sdk", title: "librealsense (RSUSB backend)", plan: realsense_sdk, expected_min: [30, 0] },
        Step {
            id: "ros-workspace",
            title: "realsense-ros and NAOqi driver",
            plan: ros_workspace,
            expected_min: [15, 45],
        },
        Step { id: "naoqi", title: "NAOqi driver settings and credentials", plan: naoqi, expected_min: [0, 0] },
        Step { id: "runtime", title: "runtime user, folders and unit", plan: runtime, expected_min: [0, 0] },
        Step {
            id: "onnxruntime",
            title: "ONNX Runtime with TensorRT (/opt/pepper-kit/.venv)",
            plan: super::onnxruntime::plan,
            expected_min: [2, 2],
        },
        Step {
            id: "ros-graph",
            title: "ROS graph at boot (master, camera, NAOqi driver)",
            plan: ros_graph,
            expected_min: [0, 0],
        },
        Step { id: "network", title: "Pepper Ethernet link", plan: network, expected_min: [0, 0] },
        Step { id: "realsense-link", title: "RealSense on a USB 3 link", plan: realsense_link, expected_min: [0, 0] },
    ]
}

/// The names of a package list file (comments and blank lines skipped).
pub fn list(text: &str) -> Vec<&str> {
    text.lines().map(|l| l.split('#').next().unwrap_or("").trim()).filter(|l| !l.is_empty()).collect()
}

fn fill(template: &str, vars: &[(&str, &str)]) -> String {
    let mut s = template.to_string();
    for (k, v) in vars {
        s = s.replace(&format!("{{{{{k}}}}}"), v);
    }
    s
}

/// The plan that makes `path` hold `content` with `mode` and owner.
pub(super) fn file(
    ctx: &mut Ctx,
    path: &str,
    content: &str,
    mode: u32,
    owner: &str,
    group: &str,
    secret: bool,
) -> Result<Plan> {
    // Paths and owners come from this code or from validated input; refuse anything else
    // before it reaches a root command.
    if !path.starts_with('/') || path.split('/').any(|c| c == "..") || path.chars().any(char::is_control) {
        return Err(Error::usage(format!("refusing to write {path:?}: not a plain absolute path")));
    }
    if !input::valid_user(owner) || !input::valid_user(group) {
        return Err(Error::usage(format!("refusing to write {path}: {owner:?}:{group:?} is not a user and group")));
    }
    let mut plan = Plan::unchanged();
    let current = ctx.host.read_root(path)?;
    let write = Action::Write {
        path: path.to_string(),
        content: content.as_bytes().to_vec(),
        mode,
        owner: owner.to_string(),
        group: group.to_string(),
    };
    match &current {
        Some(c) if c == content.as_bytes() => {
            let st = ctx.host.run_root(&["stat", "-c", "%a %U %G", "--", path])?.stdout_str();
            let want = format!("{mode:o} {owner} {group}");
            if st != want {
                plan.add(format!("{path} is {st}, wanted {want}"), [write]);
            }
        }
        _ => {
            let before = current.as_deref().map(String::from_utf8_lossy).unwrap_or_default();
            let diff = if secret {
                format!(
                    "--- {path}\n+++ {path}\n(secret content {}; not shown)\n",
                    if current.is_some() { "changed" } else { "created" }
                )
            } else {
                similar::TextDiff::from_lines(before.as_ref(), content)
                    .unified_diff()
                    .header(&format!("{path} (before)"), &format!("{path} (after)"))
                    .to_string()
            };
            plan.add(if current.is_some() { format!("{path} differs") } else { format!("{path} is missing") }, [write]);
            plan.diffs.push(FileDiff { path: path.to_string(), diff });
        }
    }
    Ok(plan)
}

/// The plan that installs the missing packages of `names`.
pub(super) fn apt(ctx: &mut Ctx, names: &[&str]) -> Result<Plan> {
    let mut argv = vec!["dpkg-query", "-W", "-f", "${Package}\t${db:Status-Abbrev}\n"];
    argv.extend(names);
    let out = ctx.host.run(&argv)?;
    let text = out.stdout_str();
    let installed: Vec<&str> =
        text.lines().filter_map(|l| l.split_once('\t')).filter(|(_, s)| s.starts_with("ii")).map(|(n, _)| n).collect();
    let missing: Vec<&str> = names.iter().copied().filter(|n| !installed.contains(n)).collect();
    let mut plan = Plan::unchanged();
    if !missing.is_empty() {
        let mut install =
            vec!["env", "DEBIAN_FRONTEND=noninteractive", "apt-get", "install", "-y", "--no-install-recommends"];
        install.extend(&missing);
        plan.add(
            format!("not installed: {}", missing.join(" ")),
            [Action::run(&["env", "DEBIAN_FRONTEND=noninteractive", "apt-get", "update"]), Action::run(&install)],
        );
    }
    Ok(plan)
}

fn hostname(ctx: &mut Ctx) -> Result<Plan> {
    let Some(name) = ctx.wanted.hostname.clone() else { return Ok(Plan::skip("no --hostname given")) };
    let mut plan = file(ctx, "/etc/hostname", &format!("{name}\n"), 0o644, "root", "root", false)?;
    // /etc/hosts first: sudo resolves the new name from its 127.0.1.1 line.
    let hosts = String::from_utf8_lossy(&ctx.host.read_root("/etc/hosts")?.unwrap_or_default()).into_owned();
    plan.merge(file(ctx, "/etc/hosts", &hosts_with(&hosts, &name), 0o644, "root", "root", false)?);
    let now = ctx.host.run(&["hostname"])?.stdout_str();
    if now != name {
        plan.add(format!("the running hostname is {now}"), [Action::run(&["hostname", &name])]);
    }
    Ok(plan)
}

/// `/etc/hosts` with Debian's `127.0.1.1` line naming `name` (`127.0.1.1 host.domain host` for
/// a dotted name): the first such line is replaced and later ones dropped; without one, it goes
/// after the `127.0.0.1` line (or first). Every other line is kept as it is.
pub fn hosts_with(hosts: &str, name: &str) -> String {
    let entry = match name.split_once('.') {
        Some((short, _)) => format!("127.0.1.1\t{name} {short}"),
        None => format!("127.0.1.1\t{name}"),
    };
    let first_field = |l: &str| l.split_whitespace().next().unwrap_or("").to_string();
    let mut out: Vec<String> = Vec::new();
    let mut placed = false;
    for l in hosts.lines() {
        if first_field(l) == "127.0.1.1" {
            if !placed {
                out.push(entry.clone());
                placed = true;
            }
            continue;
        }
        out.push(l.to_string());
    }
    if !placed {
        let at = out.iter().position(|l| first_field(l) == "127.0.0.1").map(|i| i + 1).unwrap_or(0);
        out.insert(at, entry);
    }
    out.join("\n") + "\n"
}

fn ssh_key(ctx: &mut Ctx) -> Result<Plan> {
    let keys = ctx.wanted.authorize_keys.clone();
    if keys.is_empty() {
        return Ok(Plan::skip("no --authorize-key given"));
    }
    let (user, home) = (ctx.host.user.clone(), ctx.host.home.clone());
    let group = ctx.host.run(&["id", "-gn"])?.stdout_str();
    let path = format!("{home}/.ssh/authorized_keys");
    let current = String::from_utf8_lossy(&ctx.host.read_root(&path)?.unwrap_or_default()).into_owned();
    // A key is there when a line (maybe with options) holds its base64 body.
    let has = |key: &str| {
        let body = key.split_whitespace().nth(1).unwrap_or_default();
        current.lines().any(|l| l.split_whitespace().any(|f| f == body))
    };
    let missing: Vec<&String> = keys.iter().filter(|k| !has(k)).collect();
    if missing.is_empty() {
        return Ok(Plan::unchanged());
    }
    let mut content = current.clone();
    if !content.is_empty() && !content.ends_with('\n') {
        content.push('\n');
    }
    for k in &missing {
        content += &format!("{k}\n");
    }
    let mut plan = Plan::unchanged();
    plan.add(
        format!("{} of {} key(s) not in {path}", missing.len(), keys.len()),
        [Action::run(&["install", "-d", "-m", "0700", "-o", &user, "-g", &group, "--", &format!("{home}/.ssh")])],
    );
    plan.merge(file(ctx, &path, &content, 0o600, &user, &group, false)?);
    Ok(plan)
}

fn power_mode(ctx: &mut Ctx) -> Result<Plan> {
    let j = ctx.facts.jetson.as_ref().ok_or_else(|| Error::usage("not a Jetson"))?;
    let want = &ctx.wanted.power_mode;
    let Some(id) = j.mode_id(want) else {
        let names: Vec<&str> = j.power_modes.iter().map(|(_, n)| n.as_str()).collect();
        return Err(Error::usage(format!("power mode {want:?} is not in /etc/nvpmodel.conf ({})", names.join(", ")))
            .with_hint("choose one with --power-mode, or set jetson.configured_mode in the kit description"));
    };
    let q = ctx.host.run(&["nvpmodel", "-q"])?;
    let now = crate::remote::facts::parse_nvpmodel_query(&String::from_utf8_lossy(&q.stdout));
    let mut plan = Plan::unchanged();
    if now.as_ref().map(|m| m.id) != Some(id) {
        let now = now.map(|m| format!("{} ({})", m.name, m.id)).unwrap_or_else(|| "unknown".into());
        plan.add(
            format!("the power mode is {now}, wanted {want} ({id})"),
            [Action::run(&["nvpmodel", "-m", &id.to_string()])],
        );
    }
    Ok(plan)
}

/// The plan that installs the shipped unit `content` as `name` (rewritten for the host's
/// systemd) and enables it.
fn unit(ctx: &mut Ctx, name: &str, content: &str) -> Result<Plan> {
    let installed = super::systemd::installed(&ctx.facts.os_version, name, content);
    installed_unit(ctx, name, &installed)
}

/// [`unit`] of a unit already as installed on this host.
fn installed_unit(ctx: &mut Ctx, name: &str, content: &str) -> Result<Plan> {
    let path = format!("/etc/systemd/system/{name}");
    let mut plan = file(ctx, &path, content, 0o644, "root", "root", false)?;
    if !plan.is_unchanged() {
        plan.actions.push(Action::run(&["systemctl", "daemon-reload"]));
    }
    let enabled = ctx.host.run(&["systemctl", "is-enabled", name])?.stdout_str();
    if enabled != "enabled" {
        let state = if enabled.is_empty() { "not installed".to_string() } else { enabled };
        plan.add(format!("{name} is {state}, wanted enabled"), [Action::run(&["systemctl", "enable", name])]);
    }
    Ok(plan)
}

/// Opt-in (`provision.jetson_clocks`): locked clocks cost battery. Off, a unit an earlier run
/// enabled is disabled.
fn jetson_clocks(ctx: &mut Ctx) -> Result<Plan> {
    let name = "jetson-clocks.service";
    if ctx.wanted.provision.jetson_clocks {
        return unit(ctx, name, JETSON_CLOCKS_UNIT);
    }
    if ctx.host.run(&["systemctl", "is-enabled", name])?.stdout_str() == "enabled" {
        let mut plan = Plan::unchanged();
        plan.add(
            format!("{name} is enabled, but provision.jetson_clocks is off"),
            [Action::run(&["systemctl", "disable", name])],
        );
        return Ok(plan);
    }
    Ok(Plan::skip("off (provision.jetson_clocks = true in the settings locks the clocks, at a cost in battery)"))
}

/// The swap file this step manages.
pub const SWAPFILE: &str = "/swapfile";

/// An active swap area, a line of `swapon --show=TYPE,NAME,SIZE --bytes --noheadings` (which
/// reads /proc/swaps): `partition /dev/zram0 635875328`, `file /swapfile 4294967296`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SwapArea {
    pub kind: String,
    pub name: String,
    pub bytes: u64,
}

impl SwapArea {
    /// JetPack's compressed swap in RAM (nvzramconfig): it does not add memory beyond RAM.
    pub fn is_zram(&self) -> bool {
        self.name.starts_with("/dev/zram")
    }
}

pub fn parse_swapon(text: &str) -> Vec<SwapArea> {
    text.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let [kind, name, size] = f[..] else { return None };
            Some(SwapArea { kind: kind.into(), name: name.into(), bytes: size.parse().ok()? })
        })
        .collect()
}

/// `--swap-mib` of disk-backed swap: zram (JetPack's default, RAM compressed into RAM) is
/// reported but not counted, since a build that runs out of memory needs swap beyond RAM.
/// Another swap file or partition counts. /swapfile is made (or remade bigger) only while it is
/// not active: an active one is turned off first (`swapoff`), never rewritten in use (mkswap
/// and fallocate on an active swap file fail, and would corrupt it where they did not).
fn swap(ctx: &mut Ctx) -> Result<Plan> {
    let want = ctx.wanted.swap_mib;
    let out = ctx.host.run(&["swapon", "--show=TYPE,NAME,SIZE", "--bytes", "--noheadings"])?;
    if !out.success() {
        return Err(Error::runtime("swap", format!("`swapon --show` failed: {}", out.tail(3))));
    }
    let areas = parse_swapon(&String::from_utf8_lossy(&out.stdout));
    let mib = |a: &[&SwapArea]| a.iter().map(|a| a.bytes).sum::<u64>() >> 20;
    let zram: Vec<&SwapArea> = areas.iter().filter(|a| a.is_zram()).collect();
    let disk: Vec<&SwapArea> = areas.iter().filter(|a| !a.is_zram()).collect();
    let ours = areas.iter().find(|a| a.name == SWAPFILE);
    let have = mib(&disk);
    // A little slack for rounding (mkswap keeps a page for its header).
    let enough = |m: u64| m * 100 >= want * 95;
    let mut plan = Plan::unchanged();
    if !enough(have) {
        let others = have - ours.map(|a| a.bytes >> 20).unwrap_or(0);
        let size = format!("{}M", want.saturating_sub(others).max(1));
        let why = format!(
            "{have} MiB of swap on disk, wanted {want} MiB (zram: {} MiB in {} device(s), not counted)",
            mib(&zram),
            zram.len()
        );
        let mut actions = Vec::new();
        if ours.is_some() {
            // Remade bigger: off first; swapoff fails cleanly when RAM cannot take its pages.
            actions.push(Action::run(&["swapoff", SWAPFILE]));
        }
        actions.extend([
            Action::run(&["fallocate", "-l", &size, SWAPFILE]),
            Action::run(&["chmod", "600", SWAPFILE]),
            Action::run(&["mkswap", SWAPFILE]),
            Action::run(&["swapon", SWAPFILE]),
        ]);
        plan.add(why, actions);
    }
    if ours.is_some() || !plan.is_unchanged() {
        let fstab = String::from_utf8_lossy(&ctx.host.read_root("/etc/fstab")?.unwrap_or_default()).into_owned();
        if !fstab.lines().any(|l| l.split_whitespace().next() == Some(SWAPFILE)) {
            let mut content = fstab.clone();
            if !content.is_empty() && !content.ends_with('\n') {
                content.push('\n');
            }
            content += &format!("{SWAPFILE} none swap sw 0 0\n");
            plan.merge(file(ctx, "/etc/fstab", &content, 0o644, "root", "root", false)?);
        }
    }
    Ok(plan)
}

/// The root file system and its partition, from `findmnt` and `lsblk` on the Jetson.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RootFs {
    pub source: String,
    pub fstype: String,
    pub fs_bytes: u64,
    pub part_bytes: u64,
    pub disk: String,
    pub disk_bytes: u64,
}

/// A root ext4 smaller than this fraction of its partition is grown (in percent).
const ROOT_FS_FILLS_PERCENT: u64 = 95;
/// A root partition leaving more than this fraction of its disk unused is reported (in percent).
const ROOT_PART_FILLS_PERCENT: u64 = 90;

fn read_root_fs(ctx: &mut Ctx) -> Result<RootFs> {
    let bad = |what: &str, out: &crate::remote::CommandOutput| {
        Error::runtime("root-fs", format!("`{what}` failed on the Jetson: {}", out.tail(3)))
    };
    let mnt = ctx.host.run(&["findmnt", "-b", "-n", "-o", "SOURCE,FSTYPE,SIZE", "--target", "/"])?;
    let f: Vec<String> = mnt.stdout_str().split_whitespace().map(String::from).collect();
    let [source, fstype, size] = &f[..] else { return Err(bad("findmnt --target /", &mnt)) };
    let blk = ctx.host.run(&["lsblk", "-b", "-n", "-d", "-o", "SIZE,PKNAME", "--", source])?;
    let b: Vec<String> = blk.stdout_str().split_whitespace().map(String::from).collect();
    let [part, disk] = &b[..] else { return Err(bad(&format!("lsblk {source}"), &blk)) };
    let dev = format!("/dev/{disk}");
    let d = ctx.host.run(&["lsblk", "-b", "-n", "-d", "-o", "SIZE", "--", &dev])?;
    let num =
        |v: &str, what: &str, out: &crate::remote::CommandOutput| v.trim().parse::<u64>().map_err(|_| bad(what, out));
    Ok(RootFs {
        source: source.clone(),
        fstype: fstype.clone(),
        fs_bytes: num(size, "findmnt --target /", &mnt)?,
        part_bytes: num(part, "lsblk", &blk)?,
        disk: dev,
        disk_bytes: num(&d.stdout_str(), "lsblk", &d)?,
    })
}

/// JetPack's oem-config grows the root partition and its ext4 to the disk's end at first boot;
/// a first boot that skipped it (`l4t_create_default_user.sh`, or another tool's headless image)
/// may not. An ext4 smaller than its partition is grown online (`resize2fs`, safe on a mounted
/// ext4); a partition that leaves much of its disk unused cannot be grown while it is the
/// running root, so it is reported with the way to do it.
fn root_fs(ctx: &mut Ctx) -> Result<Plan> {
    let r = read_root_fs(ctx)?;
    let gb = |b: u64| b as f64 / 1e9;
    let mut plan = Plan::unchanged();
    if r.fs_bytes * 100 < r.part_bytes * ROOT_FS_FILLS_PERCENT {
        if r.fstype != "ext4" {
            return Err(Error::runtime(
                "root-fs",
                format!(
                    "the root {} file system on {} is {:.1} GB in a {:.1} GB partition, and only ext4 is grown here",
                    r.fstype,
                    r.source,
                    gb(r.fs_bytes),
                    gb(r.part_bytes)
                ),
            ));
        }
        plan.add(
            format!(
                "the root ext4 on {} is {:.1} GB in a {:.1} GB partition",
                r.source,
                gb(r.fs_bytes),
                gb(r.part_bytes)
            ),
            [Action::run(&["resize2fs", &r.source])],
        );
    }
    if r.part_bytes * 100 < r.disk_bytes * ROOT_PART_FILLS_PERCENT {
        plan.note = Some(format!(
            "the root partition {} uses {:.1} of the {:.1} GB of {}: {:.1} GB unused (oem-config's resize did not run); \
             grow it from another machine (sgdisk and resize2fs), or write the card again with `pepper-kit flash sd --hostname ...`, which grows it",
            r.source,
            gb(r.part_bytes),
            gb(r.disk_bytes),
            r.disk,
            gb(r.disk_bytes - r.part_bytes)
        ));
    }
    Ok(plan)
}

fn packages(ctx: &mut Ctx) -> Result<Plan> {
    apt(ctx, &list(BASE_PACKAGES))
}

/// Native Noetic on Ubuntu 20.04 (JetPack 5), a focal container on 22.04 (JetPack 6). Every
/// URL and the image come from the settings (`[provision]`), so a lab can mirror them.
fn ros(ctx: &mut Ctx) -> Result<Plan> {
    let s = ctx.wanted.provision.clone();
    match ctx.facts.os_version.as_str() {
        "20.04" => {
            let mut plan = Plan::unchanged();
            let key = "/usr/share/keyrings/ros-archive-keyring.gpg";
            if !ctx.host.run(&["test", "-s", key])?.success() {
                plan.add(format!("{key} is missing"), [Action::run(&["curl", "-fsSL", "-o", key, &s.ros_key])]);
            }
            let apt_list = fill(ROS_LIST, &[("ros_apt", s.ros_apt.as_str())]);
            plan.merge(file(ctx, "/etc/apt/sources.list.d/ros-noetic.list", &apt_list, 0o644, "root", "root", false)?);
            let binaries = sources::binaries(&s);
            let mut names = list(ROS_PACKAGES);
            names.extend(binaries.iter().map(String::as_str));
            plan.merge(apt(ctx, &names)?);
            Ok(plan)
        }
        "22.04" => {
            let mut plan = apt(ctx, &list(CONTAINER_PACKAGES))?;
            let image = s.container_image.as_str();
            let has = plan.is_unchanged() && ctx.host.run_root(&["docker", "image", "inspect", image])?.success();
            if !has {
                plan.add(format!("the image {image} is not pulled"), [Action::run(&["docker", "pull", image])]);
            }
            Ok(plan)
        }
        v => Err(Error::runtime(
            "ros",
            format!(
                "Ubuntu {v:?} is neither 20.04 (JetPack 5) nor 22.04 (JetPack 6): no way to run ROS Noetic is known"
            ),
        )),
    }
}

fn realsense_udev(ctx: &mut Ctx) -> Result<Plan> {
    let mut plan = file(ctx, "/etc/udev/rules.d/99-realsense-libusb.rules", UDEV_RULES, 0o644, "root", "root", false)?;
    if !plan.is_unchanged() {
        plan.actions.push(Action::run(&["udevadm", "control", "--reload-rules"]));
        plan.actions.push(Action::run(&["udevadm", "trigger"]));
    }
    Ok(plan)
}

/// The scripts of a build in place; `check` (run when they are) says what is not as pinned.
/// Any difference runs `run`.
pub(super) fn build(ctx: &mut Ctx, files: &[(&str, &str, u32)], check: Vec<String>, run: Job) -> Result<Plan> {
    let mut plan = Plan::unchanged();
    for (name, content, mode) in files {
        plan.merge(file(ctx, &format!("{KIT_DIR}/provisioning/{name}"), content, *mode, "root", "root", false)?);
    }
    let why = if let Some(why) = job::still_running(ctx.host, &run)? {
        Some(why)
    } else if plan.is_unchanged() {
        let argv: Vec<&str> = check.iter().map(String::as_str).collect();
        let out = ctx.host.run_root(&argv)?;
        let text = format!("{}\n{}", out.stdout_str(), String::from_utf8_lossy(&out.stderr));
        let text: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
        (!out.success()).then(|| format!("not as pinned: {}", text.join("; ")))
    } else {
        Some("its scripts or pins changed".to_string())
    };
    if let Some(why) = why {
        plan.add(why, [Action::Job(run)]);
    }
    Ok(plan)
}

pub(super) fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// librealsense at its pinned commit; checked by its stamp and `pkg-config --modversion`.
fn realsense_sdk(ctx: &mut Ctx) -> Result<Plan> {
    if ctx.facts.os_version == "22.04" {
        return Ok(Plan::skip("JetPack 6: librealsense is built into the ROS image (step ros-workspace)"));
    }
    let src = sources::get("librealsense");
    let version = src.version.clone().expect("librealsense has a version in provisioning/sources.toml");
    let url = sources::url(&src, &ctx.wanted.provision).to_string();
    let stamp = format!("librealsense={version} commit={} backend=rsusb cuda=ON", src.commit);
    let script = format!("{KIT_DIR}/provisioning/build-librealsense.sh");
    // Read-only: the stamp matches and the installed library is the pinned version.
    let check = strings(&[
        "sh",
        "-c",
        "[ \"$(cat /opt/pepper-kit/stamps/librealsense 2>/dev/null)\" = \"$1\" ] || { echo \"the last build was not $1\"; exit 1; }; \
         v=$(pkg-config --modversion realsense2) && [ \"$v\" = \"$2\" ] || { echo \"pkg-config realsense2 is ${v:-missing}, pinned $2\"; exit 1; }",
        "check-librealsense",
        &stamp,
        &version,
    ]);
    build(
        ctx,
        &[("fetch-pinned.sh", FETCH_PINNED, 0o755), ("build-librealsense.sh", BUILD_LIBREALSENSE, 0o755)],
        check,
        Job::new("librealsense", strings(&["bash", &script, &url, &src.git_ref, &src.commit, &version, "ON"])),
    )
}

/// The files of the workspace build (and, on JetPack 6, of the ROS image) under
/// `/opt/pepper-kit/provisioning`, and the `--build-arg`s of the image.
fn workspace_inputs(s: &ProvisionSettings) -> (Vec<(&'static str, String, u32)>, Vec<String>) {
    let lines = sources::lines(&sources::workspace(s), s);
    let files = vec![
        ("fetch-pinned.sh", FETCH_PINNED.to_string(), 0o755),
        ("build-librealsense.sh", BUILD_LIBREALSENSE.to_string(), 0o755),
        ("build-ros-workspace.sh", BUILD_ROS_WS.to_string(), 0o755),
        ("ros-sources", lines, 0o644),
        ("rosdep.list", s.rosdep_list(), 0o644),
        ("Dockerfile", DOCKERFILE.to_string(), 0o644),
        ("pepper-kit-ros", ROS_WRAPPER.to_string(), 0o755),
    ];
    let rs = sources::get("librealsense");
    let rs_pin =
        format!("{} {} {} {}", sources::url(&rs, s), rs.git_ref, rs.commit, rs.version.as_deref().unwrap_or_default());
    let args = vec![
        format!("BASE={}", s.container_image),
        format!("BINARIES={}", sources::binaries(s).join(" ")),
        format!("LIBREALSENSE={rs_pin}"),
        format!("ROSDISTRO_INDEX={}", s.rosdistro_index()),
    ];
    (files, args)
}

/// JetPack 6's ROS image, tagged by a hash of everything it is built from: a changed pin,
/// script or setting is a new tag, so a new build, and the units follow it.
pub fn ros_image(s: &ProvisionSettings) -> String {
    use sha2::{Digest, Sha256};
    let (files, args) = workspace_inputs(s);
    let mut h = Sha256::new();
    for part in files.iter().map(|(n, c, _)| format!("{n}\0{c}")).chain(args) {
        h.update(part.as_bytes());
        h.update([0u8]);
    }
    let hex: String = h.finalize().iter().take(6).map(|b| format!("{b:02x}")).collect();
    format!("pepper-kit-ros:{hex}")
}

/// The catkin workspace of the pinned sources, resolved by rosdep. JetPack 5: built on the
/// host, checked by the commits of the checkouts, the stamp and `rospack find` of each package.
/// JetPack 6: the ROS image built from provisioning/Dockerfile, checked by its tag.
fn ros_workspace(ctx: &mut Ctx) -> Result<Plan> {
    let s = ctx.wanted.provision.clone();
    let (files, args) = workspace_inputs(&s);
    let dir = format!("{KIT_DIR}/provisioning");
    if ctx.facts.os_version == "22.04" {
        let mut plan = Plan::unchanged();
        for (name, content, mode) in &files {
            plan.merge(file(ctx, &format!("{dir}/{name}"), content, *mode, "root", "root", false)?);
        }
        let tag = ros_image(&s);
        let mut argv = strings(&["docker", "build"]);
        for a in &args {
            argv.extend([String::from("--build-arg"), a.clone()]);
        }
        argv.extend([String::from("-t"), tag.clone(), dir]);
        let job = Job::new("ros-image", argv);
        if let Some(why) = job::still_running(ctx.host, &job)? {
            plan.add(why, [Action::Job(job)]);
        } else if !ctx.host.run_root(&["docker", "image", "inspect", &tag])?.success() {
            plan.add(format!("the ROS image {tag} (of these pins and settings) is not built"), [Action::Job(job)]);
        }
        return Ok(plan);
    }
    let (script, list) = (format!("{dir}/build-ros-workspace.sh"), format!("{dir}/ros-sources"));
    let files: Vec<(&str, &str, u32)> = files
        .iter()
        .filter(|(n, ..)| !matches!(*n, "Dockerfile" | "pepper-kit-ros"))
        .map(|(n, c, m)| (*n, c.as_str(), *m))
        .collect();
    build(
        ctx,
        &files,
        strings(&["bash", &script, "--check", &list]),
        Job::new("ros-workspace", strings(&["bash", &script, &list, &s.rosdistro_index()])),
    )
}

/// NAOqi 2.9 listens on 9503 and needs credentials; older robots on 9559.
pub fn naoqi_port(version: &str) -> u16 {
    let mut it = version.split('.').map(|p| p.parse::<u32>().unwrap_or(0));
    let (major, minor) = (it.next().unwrap_or(0), it.next().unwrap_or(0));
    if (major, minor) >= (2, 9) { 9503 } else { 9559 }
}

fn naoqi(ctx: &mut Ctx) -> Result<Plan> {
    let w = ctx.wanted.clone();
    let port = naoqi_port(&w.naoqi_version).to_string();
    let conf = fill(
        NAOQI_CONF,
        &[("pepper_ip", w.pepper_ip.as_str()), ("port", port.as_str()), ("interface", w.link_interface.as_str())],
    );
    let mut plan = file(ctx, "/etc/pepper-kit/naoqi.conf", &conf, 0o644, "root", "root", false)?;
    let cred_path = "/etc/pepper-kit/naoqi-credentials";
    match &w.naoqi_password {
        Some(pw) => {
            let cred = fill(NAOQI_CREDENTIALS, &[("user", w.naoqi_user.as_str()), ("password", pw.expose())]);
            plan.merge(file(ctx, cred_path, &cred, 0o600, "root", "root", true)?);
        }
        None if port == "9503" && ctx.host.read_root(cred_path)?.is_none() => {
            return Err(Error::usage(format!(
                "NAOqi {} needs credentials and {cred_path} is missing",
                w.naoqi_version
            ))
            .with_hint("set PEPPER_KIT_NAOQI_PASSWORD (the robot's password; it is never put on a command line)"));
        }
        None => {}
    }
    Ok(plan)
}

/// The service user's own folder (its home and working directory): the only place, with
/// [`LOG_DIR`], it may write.
pub const STATE_DIR: &str = "/opt/pepper-kit/state";
/// The service's logs (the native ROS units' `ROS_HOME`): the service user's, and nothing in it
/// is run or trusted by root.
pub const LOG_DIR: &str = "/opt/pepper-kit/logs";
/// The folders of [`KIT_DIR`] root runs or trusts (the binary, models, config, the build
/// scripts, their stamps): root's, 0755.
pub const ROOT_DIRS: [&str; 6] = ["", "/bin", "/models", "/config", "/provisioning", "/stamps"];

/// The service user, its groups, folders and unit. Everything under [`KIT_DIR`] but the state and logs is
/// root's and not writable by anyone else (the scripts root runs, the stamps it trusts, the
/// binary, models and config the service runs with); the user owns [`STATE_DIR`] and
/// [`LOG_DIR`] only. A Jetson provisioned when the user owned `/opt/pepper-kit` is repaired:
/// whatever else under it is not root's, or is writable by group or others, is given back.
fn runtime(ctx: &mut Ctx) -> Result<Plan> {
    let mut plan = Plan::unchanged();
    let passwd = ctx.host.run(&["getent", "passwd", RUNTIME_USER])?;
    if !passwd.success() {
        plan.add(
            format!("no user {RUNTIME_USER}"),
            [Action::run(&[
                "useradd",
                "--system",
                "--user-group",
                "--home-dir",
                STATE_DIR,
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                RUNTIME_USER,
            ])],
        );
    } else if passwd.stdout_str().split(':').nth(5) != Some(STATE_DIR) {
        plan.add(
            format!("the home of {RUNTIME_USER} is not {STATE_DIR}"),
            [Action::run(&["usermod", "--home", STATE_DIR, RUNTIME_USER])],
        );
    }
    let groups = ctx.host.run(&["id", "-nG", RUNTIME_USER])?.stdout_str();
    let missing: Vec<&str> =
        ["video", "plugdev"].into_iter().filter(|g| !groups.split_whitespace().any(|h| h == *g)).collect();
    if !missing.is_empty() {
        plan.add(
            format!("{RUNTIME_USER} is not in {}", missing.join(", ")),
            [Action::run(&["usermod", "-aG", &missing.join(","), RUNTIME_USER])],
        );
    }
    let dirs = ROOT_DIRS
        .iter()
        .map(|d| (format!("{KIT_DIR}{d}"), "0755", "root"))
        .chain([(STATE_DIR.to_string(), "0750", RUNTIME_USER), (LOG_DIR.to_string(), "0755", RUNTIME_USER)]);
    for (path, mode, owner) in dirs {
        let st = ctx.host.run_root(&["stat", "-c", "%a %U %G %F", "--", &path])?;
        let want = format!("{} {owner} {owner} directory", mode.trim_start_matches('0'));
        if st.stdout_str() != want {
            plan.add(
                format!("{path} is {}, wanted {want}", if st.success() { st.stdout_str() } else { "missing".into() }),
                [Action::run(&["install", "-d", "-m", mode, "-o", owner, "-g", owner, "--", &path])],
            );
        }
    }
    // Anything else under the kit folder (not the service's) that root does not own, or that group
    // or others may write: found with find, given back to root the same way.
    let foreign = |extra: &[&str]| -> Vec<String> {
        let mut argv =
            vec!["find", KIT_DIR, "-xdev", "(", "-path", LOG_DIR, "-o", "-path", STATE_DIR, ")", "-prune", "-o"];
        argv.extend(extra);
        argv.extend(["-print"]);
        argv.iter().map(|s| s.to_string()).collect()
    };
    let not_root = foreign(&["(", "!", "-user", "root", "-o", "!", "-group", "root", ")"]);
    let writable = foreign(&["!", "-type", "l", "-perm", "/022"]);
    for (argv, what, fix) in [
        (not_root, "owned by another user than root", vec!["-exec", "chown", "-h", "root:root", "{}", "+"]),
        (writable, "writable by group or others", vec!["-exec", "chmod", "go-w", "{}", "+"]),
    ] {
        let out = ctx.host.exec_root(&argv, crate::remote::RunOptions::timeout(crate::remote::DEFAULT_TIMEOUT))?;
        let found: Vec<String> = out.stdout_str().lines().map(str::to_string).collect();
        if !found.is_empty() {
            let mut run = argv[..argv.len() - 1].to_vec();
            run.extend(fix.iter().map(|s| s.to_string()));
            plan.reason.push(format!(
                "{} path(s) under {KIT_DIR} {what} (root runs and trusts what is there): {}",
                found.len(),
                found.iter().take(5).cloned().collect::<Vec<_>>().join(", ")
            ));
            plan.actions.push(Action::Run { argv: run });
        }
    }
    plan.merge(unit(ctx, "pepper-kit.service", RUNTIME_UNIT)?);
    Ok(plan)
}

/// A file the `ros-graph` step installs (root-owned).
#[derive(Clone, Debug)]
pub struct Installed {
    pub path: String,
    pub content: String,
    pub mode: u32,
}

/// The ROS graph's files for a Jetson on Ubuntu `os_version` whose address on the Pepper link is
/// `link_address` (`192.168.100.2/24`): the env file, the wrapper, the launch files, then the
/// units (under `/etc/systemd/system/`), native on 20.04 (JetPack 5), containers on 22.04.
pub fn ros_graph_files(os_version: &str, link_address: &str) -> Result<Vec<Installed>> {
    ros_graph_files_with(os_version, link_address, &ros_image(&ProvisionSettings::default()))
}

/// [`ros_graph_files`] with the container image `image` ([`ros_image`] of the settings).
pub fn ros_graph_files_with(os_version: &str, link_address: &str, image: &str) -> Result<Vec<Installed>> {
    let units = match os_version {
        "20.04" => GRAPH_NATIVE,
        "22.04" => GRAPH_CONTAINER,
        v => {
            return Err(Error::runtime(
                "ros-graph",
                format!(
                    "Ubuntu {v:?} is neither 20.04 (JetPack 5) nor 22.04 (JetPack 6): no way to run ROS Noetic is known"
                ),
            ));
        }
    };
    let ip = link_address.split('/').next().unwrap_or("");
    if ip.parse::<std::net::Ipv4Addr>().is_err() {
        return Err(Error::usage(format!("the Pepper link address {link_address:?} is not an IPv4 address"))
            .with_hint("give --link-address as ADDRESS/PREFIX, e.g. 192.168.100.2/24"));
    }
    let f = |path: &str, content: String, mode: u32| Installed { path: path.to_string(), content, mode };
    let mut files = vec![
        f(ROS_ENV_PATH, fill(ROS_ENV, &[("ros_ip", ip)]), 0o644),
        f(ROS_WRAPPER_PATH, ROS_WRAPPER.to_string(), 0o755),
        f("/etc/pepper-kit/ros/camera.launch", CAMERA_LAUNCH.to_string(), 0o644),
        f("/etc/pepper-kit/ros/naoqi.launch", NAOQI_LAUNCH.to_string(), 0o644),
    ];
    for (name, content) in units {
        let unit = super::systemd::installed(os_version, name, &fill(content, &[("image", image)]));
        files.push(f(&format!("/etc/systemd/system/{name}"), unit, 0o644));
    }
    Ok(files)
}

/// roscore, realsense2_camera and naoqi_driver as enabled units, with one ROS env file.
fn ros_graph(ctx: &mut Ctx) -> Result<Plan> {
    let w = ctx.wanted.clone();
    let mut plan = Plan::unchanged();
    for i in ros_graph_files_with(&ctx.facts.os_version, &w.link_address, &ros_image(&w.provision))? {
        match i.path.strip_prefix("/etc/systemd/system/") {
            Some(name) => plan.merge(installed_unit(ctx, name, &i.content)?),
            None => plan.merge(file(ctx, &i.path, &i.content, i.mode, "root", "root", false)?),
        }
    }
    // LoadCredential= fails a unit whose file is missing: robots before NAOqi 2.9 get an empty one.
    let cred = "/etc/pepper-kit/naoqi-credentials";
    if naoqi_port(&w.naoqi_version) != 9503 && ctx.host.read_root(cred)?.is_none() {
        let none = "# NAOqi before 2.9 takes no credentials; the units load this file as the credential `naoqi`.\n";
        plan.merge(file(ctx, cred, none, 0o600, "root", "root", false)?);
    }
    // One daemon-reload, after every unit is written.
    let reload = Action::run(&["systemctl", "daemon-reload"]);
    let is_reload = |a: &Action| matches!(a, Action::Run { argv } if argv == &["systemctl", "daemon-reload"]);
    if plan.actions.iter().any(is_reload) {
        plan.actions.retain(|a| !is_reload(a));
        plan.actions.push(reload);
    }
    Ok(plan)
}

/// The NetworkManager profile of the Pepper link (`id=` of its keyfile).
pub const LINK_PROFILE: &str = "pepper-link";
/// The Jetson's address on the USB device-mode link (L4T's `l4tbr0` bridge over the USB-C port).
pub const USB_LINK_ADDRESS: &str = "192.168.55.1";

/// The interfaces carrying this SSH session: `$SSH_CONNECTION` gives the client's and the
/// Jetson's addresses; the session is on the interface `ip route get CLIENT` leaves by and on
/// the one holding the Jetson's address (`ip -o addr show`). Empty when not over SSH.
fn session_interfaces(ctx: &mut Ctx) -> Result<(Vec<String>, String)> {
    let conn = ctx.host.run(&["sh", "-c", "printf %s \"$SSH_CONNECTION\""])?.stdout_str();
    let f: Vec<&str> = conn.split_whitespace().collect();
    let [client, _, server, _] = f[..] else { return Ok((vec![], String::new())) };
    let mut devs: Vec<String> = Vec::new();
    let route = ctx.host.run(&["ip", "-o", "route", "get", client])?.stdout_str();
    let words: Vec<&str> = route.split_whitespace().collect();
    if let Some(i) = words.iter().position(|w| *w == "dev") {
        devs.extend(words.get(i + 1).map(|d| d.to_string()));
    }
    let addrs = ctx.host.run(&["ip", "-o", "addr", "show"])?.stdout_str();
    for l in addrs.lines() {
        let w: Vec<&str> = l.split_whitespace().collect();
        if w.len() >= 4 && w[3].split('/').next() == Some(server) {
            let dev = w[1].trim_end_matches(':').to_string();
            if !devs.contains(&dev) {
                devs.push(dev);
            }
        }
    }
    Ok((devs, format!("from {client} to {server}")))
}

/// A NetworkManager profile, a line of `nmcli -t -f NAME,UUID,TYPE,AUTOCONNECT,DEVICE connection
/// show` (terse: `:` separates fields, `\:` and `\\` escape them in values).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NmProfile {
    pub name: String,
    pub uuid: String,
    pub kind: String,
    pub autoconnect: bool,
    /// The device it is active on, or empty.
    pub device: String,
}

pub fn parse_nmcli_profiles(text: &str) -> Vec<NmProfile> {
    text.lines()
        .filter_map(|l| {
            let mut fields = vec![String::new()];
            let mut chars = l.chars();
            while let Some(c) = chars.next() {
                match c {
                    '\\' => fields.last_mut()?.extend(chars.next()),
                    ':' => fields.push(String::new()),
                    c => fields.last_mut()?.push(c),
                }
            }
            let [name, uuid, kind, auto, device] = <[String; 5]>::try_from(fields).ok()?;
            Some(NmProfile { name, uuid, kind, autoconnect: auto == "yes", device })
        })
        .collect()
}

/// The Pepper link: a NetworkManager keyfile with a static address on `--link-interface`.
/// Never on the interface that carries this SSH session (bringing the profile up would cut
/// it): that is refused, with the ways round it. Other profiles that would autoconnect on the
/// interface get their autoconnect turned off, so one profile owns it at every boot.
fn network(ctx: &mut Ctx) -> Result<Plan> {
    let w = ctx.wanted.clone();
    let iface = w.link_interface.as_str();
    if !ctx.host.run(&["ip", "-o", "link", "show", "dev", iface])?.success() {
        return Err(Error::runtime("network", format!("the Jetson has no interface {iface}"))
            .with_hint("name the Ethernet port that goes to Pepper with --link-interface (see `ip link`)"));
    }
    let conf = fill(LINK_CONNECTION, &[("interface", iface), ("address", w.link_address.as_str())]);
    let mut plan = file(
        ctx,
        "/etc/NetworkManager/system-connections/pepper-link.nmconnection",
        &conf,
        0o600,
        "root",
        "root",
        false,
    )?;
    // Profiles competing for the interface.
    let list = ctx.host.run(&["nmcli", "-t", "-f", "NAME,UUID,TYPE,AUTOCONNECT,DEVICE", "connection", "show"])?;
    if !list.success() {
        return Err(Error::runtime("network", format!("`nmcli connection show` failed: {}", list.tail(3))).with_hint(
            "the Pepper link is set up with NetworkManager: check that it runs (`systemctl status NetworkManager`)",
        ));
    }
    for p in parse_nmcli_profiles(&String::from_utf8_lossy(&list.stdout)) {
        if p.name == LINK_PROFILE || !p.autoconnect || !["802-3-ethernet", "ethernet"].contains(&p.kind.as_str()) {
            continue;
        }
        let bound = ctx.host.run(&["nmcli", "-g", "connection.interface-name", "connection", "show", &p.uuid])?;
        let bound = bound.stdout_str();
        if bound.is_empty() && !p.device.is_empty() && p.device != iface {
            return Err(Error::runtime(
                "network",
                format!(
                    "the profile {:?} autoconnects on any Ethernet port and is active on {}: it would compete with {LINK_PROFILE} for {iface}",
                    p.name, p.device
                ),
            )
            .with_hint(format!(
                "bind it to its port first: `sudo nmcli connection modify {} connection.interface-name {}`, then rerun",
                p.uuid, p.device
            )));
        }
        if bound == iface || p.device == iface || bound.is_empty() {
            plan.add(
                format!("the profile {:?} also autoconnects on {iface}: its autoconnect is turned off", p.name),
                [Action::run(&["nmcli", "connection", "modify", &p.uuid, "connection.autoconnect", "no"])],
            );
        }
    }
    let ip = w.link_address.split('/').next().unwrap_or("").to_string();
    let addrs = ctx.host.run(&["ip", "-o", "-4", "addr", "show", "dev", iface])?.stdout_str();
    let ours = addrs.split_whitespace().any(|a| a == w.link_address || a.split('/').next() == Some(ip.as_str()));
    if !ours || !plan.is_unchanged() {
        if !ours && ctx.host.run(&["ping", "-c", "1", "-W", "1", &ip])?.success() {
            // Probe before use: nobody else on the link may answer for the address.
            return Err(Error::runtime(
                "network",
                format!("{ip} already answers on the Pepper link: another device uses it"),
            )
            .with_hint("choose a free address with --link-address"));
        }
        if !ours {
            plan.reason.push(format!("{iface} does not have {}", w.link_address));
        }
        plan.actions.push(Action::run(&["nmcli", "connection", "reload"]));
        plan.actions.push(Action::run(&["nmcli", "connection", "up", LINK_PROFILE]));
    }
    if !plan.is_unchanged() {
        let (session, how) = session_interfaces(ctx)?;
        if session.iter().any(|d| d == iface) {
            return Err(Error::runtime(
                "network",
                format!(
                    "{iface} carries this SSH session ({how}): making it the Pepper link would cut the session, so it was not changed"
                ),
            )
            .with_hint(format!(
                "connect over another link and rerun: the USB-C cable in device mode (`ssh USER@{USB_LINK_ADDRESS}`, the Jetson's l4tbr0), \
                 Wi-Fi, or a second Ethernet adapter; or plug a second (USB) Ethernet adapter for Pepper and name it with --link-interface (`ip -br link`)"
            )));
        }
    }
    Ok(plan)
}

fn realsense_link(ctx: &mut Ctx) -> Result<Plan> {
    let cams = &ctx.facts.realsense;
    if cams.is_empty() {
        return Ok(Plan::skip("no RealSense on USB: plug the D435i into a USB 3 port and rerun to check its link"));
    }
    if let Some(c) = cams.iter().find(|c| !c.usb3()) {
        return Err(Error::runtime(
            "realsense-link",
            format!(
                "the {} (serial {}) is on a USB 2 link ({} Mb/s): depth and colour at 1280x720 need USB 3",
                c.product, c.serial, c.speed_mbps
            ),
        )
        .with_hint("use a USB 3 (SuperSpeed, 5 Gb/s) USB-C cable, as short as possible, in one of the Jetson's USB 3 ports; plug the USB-C end in firmly, then rerun"));
    }
    Ok(Plan::unchanged())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn naoqi_port_follows_the_version() {
        assert_eq!(naoqi_port("2.9"), 9503);
        assert_eq!(naoqi_port("2.9.5"), 9503);
        assert_eq!(naoqi_port("2.5.10"), 9559);
        assert_eq!(list("# c\na\n b # x\n\n"), ["a", "b"]);
    }

    #[test]
    fn hosts_gets_debians_127_0_1_1_line() {
        // Ubuntu's /etc/hosts as installed: the line is replaced, everything else kept.
        let ubuntu = "127.0.0.1\tlocalhost\n127.0.1.1\tubuntu\n\n# The following lines are desirable for IPv6 capable hosts\n::1     ip6-localhost ip6-loopback\n";
        assert_eq!(
            hosts_with(ubuntu, "pk-jetson"),
            "127.0.0.1\tlocalhost\n127.0.1.1\tpk-jetson\n\n# The following lines are desirable for IPv6 capable hosts\n::1     ip6-localhost ip6-loopback\n"
        );
        // None yet: after 127.0.0.1; a dotted name also gets its short name; duplicates go.
        assert_eq!(
            hosts_with("127.0.0.1 localhost\n::1 lo6", "a.lab"),
            "127.0.0.1 localhost\n127.0.1.1\ta.lab a\n::1 lo6\n"
        );
        assert_eq!(hosts_with("127.0.1.1 x\n127.0.1.1 y\n", "z"), "127.0.1.1\tz\n");
        assert_eq!(hosts_with("", "z"), "127.0.1.1\tz\n");
    }

    #[test]
    fn swap_areas_and_network_profiles_are_parsed() {
        // `swapon --show=TYPE,NAME,SIZE --bytes --noheadings`, as util-linux 2.38.1 printed it.
        let a = parse_swapon("file /var/tmp/pk-swaptest 41938944\npartition /dev/zram0 331915264\nbad line\n");
        assert_eq!(a.len(), 2);
        assert_eq!(
            (a[0].kind.as_str(), a[0].name.as_str(), a[0].bytes, a[0].is_zram()),
            ("file", "/var/tmp/pk-swaptest", 41938944, false)
        );
        assert!(a[1].is_zram());
        // nmcli terse output escapes ':' and '\\' in values.
        let p = parse_nmcli_profiles(
            "Wired connection 1:5e0c3f3a-8d7a-3c55-9f0e-6a1d2b9c7e01:802-3-ethernet:yes:eth0\nlab\\:net:1b2c:802-11-wireless:no:\n",
        );
        assert_eq!(p.len(), 2);
        assert_eq!((p[0].name.as_str(), p[0].autoconnect, p[0].device.as_str()), ("Wired connection 1", true, "eth0"));
        assert_eq!((p[1].name.as_str(), p[1].autoconnect, p[1].device.as_str()), ("lab:net", false, ""));
    }
}
