//! The doctor's judgements: pure functions from what was read on the device (facts, files,
//! command output, measured rates) to a [`Check`]. No I/O here; [`super::gather`] reads.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::status::{self, MIN_PROCESSED_HZ, RuntimeStatus, SERVICE, STALE_AFTER_S, STATUS_PATH};
use super::{Check, Outcome};
use crate::error::{Error, Result};
use crate::provision::Plan;
use crate::remote::facts::{Facts, QSPI_UPDATE_ADVICE, QspiSupport, qspi_supports};
use crate::ros::rates::TopicRate;

/// Where an SSH connection failed: the host answered and refused us (a changed or unknown host
/// key, a refused login: a check that fails), or it could not be reached at all.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SshFailure {
    Refused,
    Unreachable,
}

/// Sorts an SSH connection error (the messages of [`crate::remote::ssh`]).
pub fn ssh_failure(e: &Error) -> SshFailure {
    let text = e.to_string();
    if ["host key has CHANGED", "unknown host:", "authentication failed", "unreadable known_hosts"]
        .iter()
        .any(|m| text.contains(m))
    {
        SshFailure::Refused
    } else {
        SshFailure::Unreachable
    }
}

/// The `ssh` check of a failed connection.
pub fn ssh_error(e: &Error) -> Check {
    let fix = e.hint().unwrap_or("check the address, the Jetson's power and its network link").to_string();
    Check::new("ssh", Outcome::fail(e.to_string(), fix), "")
}

/// L4T and JetPack of a Jetson, or why it is not one.
pub fn l4t(f: &Facts) -> Check {
    let Some(j) = &f.jetson else {
        return Check::new(
            "l4t",
            Outcome::fail(
                format!("{} is not a Jetson (no /etc/nv_tegra_release; {} {})", f.target, f.os_id, f.os_version),
                "point --host at the kit's Jetson Orin Nano",
            ),
            "",
        );
    };
    let detail = format!(
        "{} on L4T {} (JetPack {}), Ubuntu {}",
        j.model,
        j.l4t,
        j.jetpack.as_deref().unwrap_or("?"),
        f.os_version
    );
    let major = f.l4t_major();
    let outcome = match (major, j.jetpack.as_ref()) {
        (Some(35 | 36), Some(_)) => Outcome::Pass,
        _ => Outcome::fail(
            format!("L4T {:?} is not a JetPack 5 (R35) or JetPack 6 (R36) release the kit knows", j.l4t),
            "flash JetPack 5.1.3 or 6.2 (`pepper-kit flash sd` or `pepper-kit flash l4t`)",
        ),
    };
    Check::new("l4t", outcome, detail)
}

/// The QSPI (UEFI) firmware against the running release: JetPack 6 needs 36.x firmware.
pub fn qspi_firmware(f: &Facts) -> Check {
    let (Some(j), Some(major)) = (&f.jetson, f.l4t_major()) else {
        return Check::new("qspi-firmware", Outcome::skip("not a Jetson on a known L4T release"), "");
    };
    let jetpack = major.saturating_sub(30);
    let fw = j.qspi_firmware.as_ref();
    let detail = fw.map(|q| format!("bios_version {} ({})", q.raw, q.version())).unwrap_or_default();
    let outcome = match qspi_supports(jetpack, fw) {
        QspiSupport::Supported => match fw {
            Some(q) if q.version() != j.l4t => {
                return Check::new(
                    "qspi-firmware",
                    Outcome::Pass,
                    format!("{detail}; L4T is {}: a capsule update may be pending (it applies at a reboot)", j.l4t),
                );
            }
            _ => Outcome::Pass,
        },
        QspiSupport::Newer { have } => {
            return Check::new(
                "qspi-firmware",
                Outcome::Pass,
                format!("{detail}: newer than L4T {} ({have}); it booted, so it is left alone", j.l4t),
            );
        }
        QspiSupport::TooOld { need, have } => Outcome::fail(
            format!("the QSPI firmware {have} is older than JetPack {jetpack} needs ({need})"),
            QSPI_UPDATE_ADVICE,
        ),
        QspiSupport::Unknown => Outcome::fail(
            format!("{} is missing or not a version", crate::remote::facts::BIOS_VERSION_PATH),
            "read the version on the boot screen (\"Jetson UEFI firmware (version ...)\")",
        ),
    };
    Check::new("qspi-firmware", outcome, detail)
}

/// A check made by one of provision's steps, planned and not applied: nothing to change passes;
/// a change it would make fails with the reasons and `fix`; the step's error fails with its hint.
pub fn from_step(name: &'static str, plan: Result<Plan>, fix: &str, pass_detail: &str) -> Check {
    match plan {
        Ok(p) if p.skip.is_some() => Check::new(name, Outcome::skip(p.skip.unwrap_or_default()), ""),
        Ok(p) if p.is_unchanged() => Check::new(name, Outcome::Pass, p.note.unwrap_or_else(|| pass_detail.to_string())),
        Ok(p) => {
            let commands: Vec<String> = p.actions.iter().map(|a| a.describe()).collect();
            Check::new(
                name,
                Outcome::fail(p.reason.join("; "), fix),
                format!("provision would run: {}", commands.join("; ")),
            )
        }
        Err(e) => Check::new(name, Outcome::fail(e.to_string(), e.hint().unwrap_or(fix)), ""),
    }
}

/// The camera link of a running kit: provision skips a Jetson without a camera (it may be
/// plugged in later), but a kit without one is broken.
pub fn camera_link(f: &Facts, step: Check) -> Check {
    if f.realsense.is_empty() {
        return Check::new(
            "camera-link",
            Outcome::fail(
                "no RealSense camera on USB",
                "plug the D435i into one of the Jetson's USB 3 ports with a USB 3 cable (`lsusb` lists 8086:0b3a)",
            ),
            "",
        );
    }
    step
}

/// Two step checks as one (librealsense and realsense-ros, the pinned pair): the first failure
/// wins, else both pass (or are skipped) together.
pub fn both(name: &'static str, a: Check, b: Check, pass_detail: &str) -> Check {
    match (&a.outcome, &b.outcome) {
        (Outcome::Fail { .. }, _) => Check { name, ..a },
        (_, Outcome::Fail { .. }) => Check { name, ..b },
        (Outcome::Skip { why: x }, Outcome::Skip { why: y }) => {
            Check::new(name, Outcome::skip(format!("{x}; {y}")), "")
        }
        _ => Check::new(name, Outcome::Pass, pass_detail),
    }
}

/// The engine set's metadata (`engines/<key16>/engine.json`, the shared format), the fields the
/// doctor compares.
#[derive(Clone, Debug, Deserialize)]
pub struct EngineMeta {
    pub key: String,
    pub model_sha256: String,
    pub tensorrt: String,
    pub l4t: String,
    pub gpu: String,
    pub precision: String,
    pub input: [u32; 2],
}

impl EngineMeta {
    /// SHA-256 (hex) over the canonical JSON of the keyed fields: keys sorted, no spaces.
    pub fn computed_key(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut m: BTreeMap<&str, serde_json::Value> = BTreeMap::new();
        m.insert("model_sha256", self.model_sha256.clone().into());
        m.insert("tensorrt", self.tensorrt.clone().into());
        m.insert("l4t", self.l4t.clone().into());
        m.insert("gpu", self.gpu.clone().into());
        m.insert("precision", self.precision.clone().into());
        m.insert("input", serde_json::json!(self.input));
        let text = serde_json::to_string(&m).expect("plain values serialise");
        Sha256::digest(text.as_bytes()).iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// The TensorRT release of a Debian package version: `10.3.0.30-1+cuda12.5` is `10.3.0`.
pub fn tensorrt_release(package_version: &str) -> String {
    let upstream = package_version.split(['-', '+', '~']).next().unwrap_or("");
    upstream.split('.').take(3).collect::<Vec<_>>().join(".")
}

/// The GPU family of a Jetson's device-tree model (`NVIDIA Jetson Orin Nano ...` is `Orin`).
pub fn gpu_family(model: &str) -> Option<&'static str> {
    ["Orin", "Xavier"].into_iter().find(|f| model.contains(f))
}

/// What the engine is compared with: the device and the deployed model.
#[derive(Clone, Debug, Default)]
pub struct EngineContext {
    /// `engine.json` of `engines/active`, when it exists.
    pub json: Option<String>,
    /// The folder `engines/active` points to.
    pub folder: Option<String>,
    /// The device's TensorRT package version.
    pub tensorrt_package: Option<String>,
    pub l4t: String,
    pub model: String,
    /// SHA-256 of the deployed release's models (`current/share/*.onnx`); empty without one.
    pub deployed_model_sha256: Vec<String>,
}

const ENGINE_FIX: &str = "run `pepper-kit model build --host HOST` to build the engine on this Jetson";

/// The active engine set matches the device (TensorRT, L4T, GPU) and the deployed model, and
/// its folder is named by its key.
pub fn engine(c: &EngineContext) -> Check {
    let name = "engine";
    let Some(text) = &c.json else {
        return Check::new(
            name,
            Outcome::fail("no engine: /opt/pepper-kit/engines/active/engine.json is missing", ENGINE_FIX),
            "",
        );
    };
    let e: EngineMeta = match serde_json::from_str(text) {
        Ok(e) => e,
        Err(err) => {
            return Check::new(
                name,
                Outcome::fail(format!("engine.json is not an engine set's metadata: {err}"), ENGINE_FIX),
                "",
            );
        }
    };
    let mut wrong = Vec::new();
    let trt = c.tensorrt_package.as_deref().map(tensorrt_release);
    match &trt {
        Some(t) if *t == e.tensorrt => {}
        Some(t) => wrong.push(format!("built with TensorRT {}, the device has {t}", e.tensorrt)),
        None => wrong.push("the device has no TensorRT package (tensorrt)".to_string()),
    }
    if e.l4t != c.l4t {
        wrong.push(format!("built on L4T {}, the device runs {}", e.l4t, c.l4t));
    }
    let family = gpu_family(&c.model);
    if family.is_none_or(|f| e.gpu.split_whitespace().next() != Some(f)) {
        wrong.push(format!("built for GPU {:?}, the device is a {}", e.gpu, c.model));
    }
    if !c.deployed_model_sha256.is_empty() && !c.deployed_model_sha256.contains(&e.model_sha256) {
        let have: Vec<&str> = c.deployed_model_sha256.iter().map(|s| short(s)).collect();
        wrong.push(format!("built from model {}, the deployed model is {}", short(&e.model_sha256), have.join(", ")));
    }
    let key = e.computed_key();
    if key != e.key {
        wrong.push(format!("its key {} is not the hash of its fields ({})", short(&e.key), short(&key)));
    }
    if let Some(folder) = &c.folder {
        let base = folder.rsplit('/').next().unwrap_or(folder);
        if !e.key.starts_with(base) || base.len() != 16 {
            wrong.push(format!(
                "engines/active points to {base}, not to its key's folder {}",
                &e.key[..16.min(e.key.len())]
            ));
        }
    }
    let model = if c.deployed_model_sha256.is_empty() {
        "no deployed release: the model is not compared"
    } else {
        "the deployed model"
    };
    let detail = format!(
        "{} {} {}x{} for TensorRT {} on L4T {} ({}; {model}; GPU compared by family from the device-tree model)",
        &e.key[..16.min(e.key.len())],
        e.precision,
        e.input[0],
        e.input[1],
        e.tensorrt,
        e.l4t,
        e.gpu
    );
    if wrong.is_empty() {
        Check::new(name, Outcome::Pass, detail)
    } else {
        Check::new(name, Outcome::fail(format!("the engine does not match: {}", wrong.join("; ")), ENGINE_FIX), detail)
    }
}

fn short(hex: &str) -> &str {
    &hex[..12.min(hex.len())]
}

/// `systemctl is-active pepper-kit.service` printed `state`.
/// The module's over-current throttling events since boot (`None`: the kernel does not count
/// them).
pub fn throttling(counts: Option<[u64; 3]>) -> Check {
    const NAME: &str = "throttling";
    match counts {
        None => Check::new(
            NAME,
            Outcome::skip(format!(
                "this kernel has no `{}` hwmon (NVIDIA's over-current event driver) to count them",
                crate::battery::sampler::OC_HWMON
            )),
            "",
        ),
        Some([0, 0, 0]) => Check::new(NAME, Outcome::Pass, "no over-current throttling since boot (OC1-OC3: 0)"),
        Some([oc1, oc2, oc3]) => Check::new(
            NAME,
            Outcome::fail(
                format!(
                    "the module throttled for lack of power since boot (over-current events OC1 {oc1}, OC2 {oc2}, OC3 {oc3}): it ran slower than its power mode"
                ),
                "run `pepper-kit battery measure --host HOST --under-load` to see when and at what voltage; a sagging \
                 VDD_IN is the converter or a thin or long DC cable, a steady one a power mode above the load's budget",
            ),
            "",
        ),
    }
}

pub fn service(state: &str) -> Check {
    let state = if state.is_empty() { "unknown" } else { state };
    if state == "active" {
        return Check::new("runtime-service", Outcome::Pass, format!("{SERVICE} is active"));
    }
    Check::new(
        "runtime-service",
        Outcome::fail(
            format!("{SERVICE} is {state}: the perception runtime is not running"),
            format!("sudo systemctl start {SERVICE}; if it stops again, read `journalctl -u {SERVICE} -n 50`"),
        ),
        "",
    )
}

/// The status file, by the device's clock `now_unix`; judged only when the service runs.
pub fn status_file(text: Option<&str>, now_unix: f64, service_active: bool) -> Check {
    let name = "status-file";
    if !service_active {
        return Check::new(name, Outcome::skip(format!("{SERVICE} is not running (see runtime-service)")), "");
    }
    let logs = format!("read `journalctl -u {SERVICE} -n 50`, then `sudo systemctl restart {SERVICE}`");
    let Some(text) = text else {
        return Check::new(
            name,
            Outcome::fail(format!("{STATUS_PATH} is missing: the runtime writes no status"), logs),
            "",
        );
    };
    let s: RuntimeStatus = match status::parse(text) {
        Ok(s) => s,
        Err(e) => return Check::new(name, Outcome::fail(format!("{STATUS_PATH}: {e}"), logs), ""),
    };
    let age = status::age_s(&s, now_unix);
    let detail = format!(
        "pid {}, {:.1} Hz in, {:.1} Hz processed, {} drops, {} people, provider {}, updated {age:.1} s ago, last error: {}",
        s.pid,
        s.input_hz,
        s.processed_hz,
        s.drops,
        s.people,
        s.provider,
        s.last_error.as_deref().unwrap_or("none")
    );
    let outcome = if age > STALE_AFTER_S {
        Outcome::fail(
            format!("the status was last written {age:.0} s ago (it is rewritten every second): the runtime is hung"),
            logs,
        )
    } else if s.processed_hz < MIN_PROCESSED_HZ {
        let fix = if s.input_hz < MIN_PROCESSED_HZ {
            "the camera itself is slow: see camera-topics and camera-link".to_string()
        } else if s.provider != "TensorRT" {
            format!(
                "the runtime runs on {}, not TensorRT: check the engine (`pepper-kit model build`) and onnxruntime.provider",
                s.provider
            )
        } else {
            "check the power mode (power-mode) and the board's temperature (tegrastats)".to_string()
        };
        Outcome::fail(
            format!(
                "processing {:.1} Hz, below {MIN_PROCESSED_HZ} Hz (the camera gives {:.1} Hz)",
                s.processed_hz, s.input_hz
            ),
            fix,
        )
    } else {
        Outcome::Pass
    };
    Check::new(name, outcome, detail)
}

/// `/etc/pepper-kit/naoqi.conf` (as provision writes it) as KEY=VALUE.
pub fn parse_env(text: &str) -> BTreeMap<String, String> {
    text.lines()
        .map(str::trim)
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().trim_matches('"').to_string()))
        .collect()
}

/// NAOqi's address from naoqi.conf, validated: an IP address and a port.
pub fn naoqi_address(conf: &str) -> std::result::Result<(std::net::IpAddr, u16), String> {
    let kv = parse_env(conf);
    let ip = kv.get("NAOQI_IP").ok_or("NAOQI_IP is not set")?;
    let port = kv.get("NAOQI_PORT").ok_or("NAOQI_PORT is not set")?;
    let ip: std::net::IpAddr = ip.parse().map_err(|_| format!("NAOQI_IP {ip:?} is not an IP address"))?;
    let port: u16 = port.parse().map_err(|_| format!("NAOQI_PORT {port:?} is not a port"))?;
    Ok((ip, port))
}

/// NAOqi 2.5's plain port; 2.8 and later listen on 9503 (TLS, and 2.9 wants a login).
pub const NAOQI_PLAIN_PORT: u16 = 9559;

/// The NAOqi check: naoqi.conf, the credentials 2.9 needs, and `tcp` (the result of a TCP
/// connection from the Jetson to the robot's port; `Err` with the error text).
pub fn naoqi(conf: Option<&str>, credentials: bool, tcp: Option<std::result::Result<(), String>>) -> Check {
    let name = "naoqi";
    let provision = "run `pepper-kit provision --host HOST --pepper-ip IP --naoqi-version V` (step naoqi)";
    let Some(conf) = conf else {
        return Check::new(name, Outcome::fail("/etc/pepper-kit/naoqi.conf is missing", provision), "");
    };
    let (ip, port) = match naoqi_address(conf) {
        Ok(a) => a,
        Err(e) => return Check::new(name, Outcome::fail(format!("/etc/pepper-kit/naoqi.conf: {e}"), provision), ""),
    };
    let needs_login = port != NAOQI_PLAIN_PORT;
    let verified = "TCP reachability from the Jetson and that credentials are configured; the login itself \
                    (qi protocol) is not tried";
    let detail =
        format!("{ip}:{port}, credentials {}; verified: {verified}", if credentials { "configured" } else { "absent" });
    let outcome = match tcp {
        None => Outcome::skip("the port was not tried"),
        Some(Err(e)) => {
            let advice = if e.contains("refused") {
                "connection refused: on NAOqi 2.8 and later the port is 9503, not 9559 (naoqi_driver `nao_port:=9503`; \
                 `pepper-kit provision --naoqi-version 2.9`); NAOqi 2.5 listens on 9559. Check too that the robot is awake"
            } else {
                "check the Ethernet link to Pepper (`ping` the robot from the Jetson), its address and that it is on"
            };
            Outcome::fail(format!("NAOqi at {ip}:{port} is not reachable from the Jetson: {e}"), advice)
        }
        Some(Ok(())) if needs_login && !credentials => Outcome::fail(
            format!(
                "NAOqi on port {port} (2.8+) needs a login and /etc/pepper-kit/naoqi-credentials is missing or empty"
            ),
            "set PEPPER_KIT_NAOQI_PASSWORD and run `pepper-kit provision --host HOST` (step naoqi)",
        ),
        Some(Ok(())) => Outcome::Pass,
    };
    Check::new(name, outcome, detail)
}

/// Where the calibration's extrinsics live on the Jetson (survives deploys).
pub const EXTRINSICS_PATH: &str = "/opt/pepper-kit/calibration/extrinsics.yaml";

use crate::calibrate::verdict::{self, Tolerances};
use crate::perception::head;

/// The camera's roll in `base_link` may differ from the mount's level by this much: Pepper's head
/// has no roll joint (HeadYaw, HeadPitch) and the mount holds the camera level.
pub const ROLL_TOLERANCE_DEG: f64 = 3.0;

/// The CAD nominal a `Head` calibration is held against, and how far it may be.
#[derive(Clone, Copy, Debug)]
pub struct Nominal {
    /// `camera_link` in `Head` (`cad pose --frame Head`).
    pub camera_in_head: nalgebra::Isometry3<f64>,
    pub tolerances: Tolerances,
}

impl Nominal {
    pub fn of_kit(kit: &crate::kit::Kit) -> Self {
        Nominal {
            camera_in_head: crate::cad::camera_in_head(kit),
            tolerances: Tolerances { mm: kit.calibration.tolerance_mm, deg: kit.calibration.tolerance_deg },
        }
    }
}

/// The calibration's extrinsics: present, parseable, and within what the CAD mount allows. A
/// `Head` calibration (`pepper-kit calibrate`) is compared with the CAD nominal; an older
/// fixed `base_link` pose only with what the mount and the head's joints allow.
pub fn calibration(text: Option<&str>, nominal: &Nominal) -> Check {
    let name = "calibration";
    let calibrate = "run `pepper-kit calibrate` and deploy its calibration/extrinsics.yaml to \
                     /opt/pepper-kit/calibration/extrinsics.yaml";
    let Some(text) = text else {
        return Check::new(name, Outcome::fail(format!("{EXTRINSICS_PATH} is missing"), calibrate), "");
    };
    let frame = match crate::perception::frames::OutputFrame::from_extrinsics_text(text, EXTRINSICS_PATH.as_ref()) {
        Ok(f) => f,
        Err(e) => return Check::new(name, Outcome::fail(e.to_string(), e.hint().unwrap_or(calibrate)), ""),
    };
    let (parent, pose) = match frame.head_mount {
        Some(mount) => (crate::perception::frames::HEAD_FRAME, mount),
        None => (frame.name.as_str(), frame.camera_pose.cast::<f64>()),
    };
    let (r, p, y) = pose.rotation.euler_angles();
    let (r, p, y) = (r.to_degrees(), p.to_degrees(), y.to_degrees());
    let t = pose.translation.vector;
    let at = format!(
        "camera_link in {parent} at [{:.3}, {:.3}, {:.3}] m, roll {r:.1} pitch {p:.1} yaw {y:.1} deg",
        t.x, t.y, t.z
    );
    let mut wrong = Vec::new();
    let detail = match parent {
        "Head" => {
            // The same judgement as `calibrate --check`'s.
            let v = verdict::judge(&pose, &nominal.camera_in_head, nominal.tolerances);
            wrong.extend(v.findings);
            format!(
                "{at}; {:.1} mm and {:.2} deg from the CAD nominal (`cad pose --frame Head`)",
                v.translation_error_norm_mm, v.rotation_error_angle_deg
            )
        }
        "base_link" => {
            let tol = ROLL_TOLERANCE_DEG;
            let (lo, hi) = head::HEAD_PITCH_LIMITS_RAD;
            let pitch = [lo.to_degrees() - tol, hi.to_degrees() + tol];
            let yaw = head::HEAD_YAW_LIMIT_RAD.to_degrees() + tol;
            if r.abs() > tol {
                wrong.push(format!("roll {r:.1} deg: the mount holds the camera level (within {tol} deg)"));
            }
            if !(pitch[0]..=pitch[1]).contains(&p) {
                wrong.push(format!(
                    "pitch {p:.1} deg is outside what HeadPitch reaches ({:.1} to {:.1} deg)",
                    pitch[0], pitch[1]
                ));
            }
            if y.abs() > yaw {
                wrong.push(format!("yaw {y:.1} deg is beyond HeadYaw's +-{yaw:.1} deg"));
            }
            format!(
                "{at}; a fixed base_link pose: compared with the level mount (roll +-{tol} deg) and the head's joint \
                 ranges only, and wrong as soon as the head moves: calibrate in the Head frame"
            )
        }
        other => {
            wrong.push(format!("its parent frame is {other}, not Head (or base_link)"));
            at
        }
    };
    if wrong.is_empty() {
        Check::new(name, Outcome::Pass, detail)
    } else {
        Check::new(
            name,
            Outcome::fail(
                format!("the extrinsics are not what the mount allows: {}", wrong.join("; ")),
                format!("check the mount sits on the crown and the camera on its mount, then {calibrate}"),
            ),
            detail,
        )
    }
}

/// naoqi_driver publishes `/joint_states` at about 15 Hz (hardware-facts.md): below 10 Hz the
/// robot's pose in TF lags the camera.
pub const MIN_JOINT_STATES_HZ: f64 = 10.0;
/// realsense2_camera gives 30 Hz: the camera topics must keep [`MIN_PROCESSED_HZ`].
pub const MIN_CAMERA_TOPIC_HZ: f64 = MIN_PROCESSED_HZ;

/// The ROS master's answer: `Err` with why it did not.
pub fn ros_master(uri: &str, result: &std::result::Result<(), String>) -> Check {
    match result {
        Ok(()) => Check::new("ros-master", Outcome::Pass, format!("{uri} answers")),
        Err(e) => Check::new(
            "ros-master",
            Outcome::fail(
                format!("the ROS master at {uri} does not answer: {e}"),
                "on the Jetson: `systemctl status ros-master.service` (`sudo systemctl restart ros-master.service`); \
                 from this machine the Jetson must reach back: set ROS_IP to this machine's address on the kit's network, \
                 or give --ros-master",
            ),
            "",
        ),
    }
}

/// Every topic of `rates` at `min_hz` or more; a silent or slow one fails naming `unit`, the
/// service that publishes it. `vantage` says where they were received (`on the Jetson`).
pub fn topic_rates(
    name: &'static str,
    rates: &[TopicRate],
    min_hz: f64,
    unit: &str,
    window_s: f64,
    vantage: &str,
) -> Check {
    let seen: Vec<String> = rates
        .iter()
        .map(|r| match r.hz {
            Some(hz) => format!("{} {hz:.1} Hz ({} messages)", r.topic, r.messages),
            None => format!("{} {} messages", r.topic, r.messages),
        })
        .collect();
    let detail = format!("{vantage}, over {window_s:.0} s, at least {min_hz} Hz wanted: {}", seen.join(", "));
    let bad: Vec<String> = rates
        .iter()
        .filter_map(|r| match r.hz {
            Some(hz) if hz >= min_hz => None,
            Some(hz) => Some(format!("{} is at {hz:.1} Hz, below {min_hz} Hz", r.topic)),
            None if r.messages == 0 => Some(format!("nothing on {} in {window_s:.0} s", r.topic)),
            None => Some(format!("only {} message on {} in {window_s:.0} s", r.messages, r.topic)),
        })
        .collect();
    if bad.is_empty() {
        return Check::new(name, Outcome::Pass, detail);
    }
    Check::new(
        name,
        Outcome::fail(
            bad.join("; "),
            format!(
                "on the Jetson: `systemctl status {unit}` and `journalctl -u {unit} -n 50`; `sudo systemctl restart {unit}`"
            ),
        ),
        detail,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn why(c: &Check) -> String {
        match &c.outcome {
            Outcome::Fail { why, .. } => why.clone(),
            Outcome::Skip { why } => format!("skip: {why}"),
            Outcome::Pass => "pass".into(),
        }
    }

    fn engine_ctx(key: &str) -> EngineContext {
        EngineContext {
            json: Some(format!(
                r#"{{"key":"{key}","model_sha256":"ab","tensorrt":"10.3.0","l4t":"36.4.3","gpu":"Orin (nvgpu)","precision":"fp16","input":[640,384],"workspace_mib":1024}}"#
            )),
            folder: Some(format!("/opt/pepper-kit/engines/{}", &key[..16])),
            tensorrt_package: Some("10.3.0.30-1+cuda12.5".into()),
            l4t: "36.4.3".into(),
            model: "NVIDIA Jetson Orin Nano Engineering Reference Developer Kit Super".into(),
            deployed_model_sha256: vec!["ab".into()],
        }
    }

    fn hand_key() -> String {
        // The canonical text, hashed by coreutils (not by the code under test).
        let canonical = r#"{"gpu":"Orin (nvgpu)","input":[640,384],"l4t":"36.4.3","model_sha256":"ab","precision":"fp16","tensorrt":"10.3.0"}"#;
        let out = std::process::Command::new("sh")
            .args(["-c", "printf '%s' \"$1\" | sha256sum", "sh", canonical])
            .output()
            .expect("sha256sum runs");
        String::from_utf8(out.stdout).unwrap().split_whitespace().next().unwrap().to_string()
    }

    #[test]
    fn an_engine_matching_the_device_passes_and_each_mismatch_is_named() {
        let key = hand_key();
        let ok = engine(&engine_ctx(&key));
        assert!(ok.outcome.is_pass(), "{ok:?}");
        type Spoil = fn(&mut EngineContext);
        let cases: [(&str, Spoil); 7] = [
            ("TensorRT 10.3.0, the device has 8.5.2", |c| c.tensorrt_package = Some("8.5.2.2-1+cuda11.4".into())),
            ("no TensorRT package", |c| c.tensorrt_package = None),
            ("the device runs 36.4.4", |c| c.l4t = "36.4.4".into()),
            ("the device is a NVIDIA Jetson Xavier", |c| c.model = "NVIDIA Jetson Xavier NX".into()),
            ("the deployed model is cd", |c| c.deployed_model_sha256 = vec!["cd".into()]),
            ("engines/active points to 0000000000000000", |c| {
                c.folder = Some("/opt/pepper-kit/engines/0000000000000000".into())
            }),
            ("not the hash of its fields", |c| c.json = Some(c.json.as_ref().unwrap().replace("\"fp16\"", "\"int8\""))),
        ];
        for (says, spoil) in cases {
            let mut c = engine_ctx(&key);
            spoil(&mut c);
            let got = engine(&c);
            assert!(got.outcome.is_fail() && why(&got).contains(says), "{says}: {got:?}");
            if let Outcome::Fail { fix, .. } = &got.outcome {
                assert!(fix.contains("pepper-kit model build"));
            }
        }
        let mut missing = engine_ctx(&key);
        missing.json = None;
        assert!(why(&engine(&missing)).contains("engine.json is missing"));
        missing.json = Some("{\"key\": 1}".into());
        assert!(why(&engine(&missing)).contains("not an engine set's metadata"));
        // Without a deployed release the model is not compared, and the detail says so.
        let mut none = engine_ctx(&key);
        none.deployed_model_sha256.clear();
        let c = engine(&none);
        assert!(c.outcome.is_pass() && c.detail.contains("the model is not compared"), "{c:?}");
    }

    #[test]
    fn tensorrt_releases_come_from_package_versions() {
        assert_eq!(tensorrt_release("10.3.0.30-1+cuda12.5"), "10.3.0");
        assert_eq!(tensorrt_release("8.5.2.2-1+cuda11.4"), "8.5.2");
        assert_eq!(tensorrt_release("8.6.2"), "8.6.2");
        assert_eq!(gpu_family("NVIDIA Jetson Orin Nano Developer Kit"), Some("Orin"));
        assert_eq!(gpu_family("Raspberry Pi 5"), None);
    }

    const STATUS: &str = r#"{"version": "0.1.0", "pid": 7, "started_unix": 900.0, "updated_unix": 1000.0,
        "input_hz": 30.0, "processed_hz": 29.0, "frames_in": 10, "frames_processed": 9, "drops": 1,
        "people": 0, "provider": "TensorRT", "last_error": "camera_info late"}"#;

    #[test]
    fn the_status_file_must_be_fresh_and_keep_up_with_the_camera() {
        let ok = status_file(Some(STATUS), 1002.0, true);
        assert!(ok.outcome.is_pass(), "{ok:?}");
        assert!(ok.detail.contains("last error: camera_info late") && ok.detail.contains("updated 2.0 s ago"));
        // 5 s is the limit (written every second); 6 s is stale.
        assert!(status_file(Some(STATUS), 1005.0, true).outcome.is_pass());
        assert!(why(&status_file(Some(STATUS), 1006.0, true)).contains("last written 6 s ago"));
        let slow = STATUS.replace("\"processed_hz\": 29.0", "\"processed_hz\": 24.9");
        assert!(why(&status_file(Some(&slow), 1001.0, true)).contains("processing 24.9 Hz, below 25 Hz"));
        let cpu = slow.replace("TensorRT", "CPU");
        match status_file(Some(&cpu), 1001.0, true).outcome {
            Outcome::Fail { fix, .. } => assert!(fix.contains("runs on CPU, not TensorRT"), "{fix}"),
            o => panic!("{o:?}"),
        }
        assert!(status_file(Some(&STATUS.replace("29.0", "25.0")), 1001.0, true).outcome.is_pass());
        assert!(why(&status_file(None, 1001.0, true)).contains("status.json is missing"));
        assert!(why(&status_file(Some("{"), 1001.0, true)).contains("not the runtime's status JSON"));
        assert!(why(&status_file(None, 1001.0, false)).starts_with("skip: pepper-kit.service is not running"));
        assert!(service("active").outcome.is_pass());
        assert!(why(&service("inactive")).contains("pepper-kit.service is inactive"));
        assert!(why(&service("")).contains("is unknown"));
    }

    #[test]
    fn naoqi_needs_its_port_and_a_login_on_2_8_and_later() {
        let conf =
            |port: u16| format!("# comment\nNAOQI_IP=192.168.100.1\nNAOQI_PORT={port}\nNETWORK_INTERFACE=eth0\n");
        assert!(naoqi(Some(&conf(9503)), true, Some(Ok(()))).outcome.is_pass());
        assert!(naoqi(Some(&conf(9559)), false, Some(Ok(()))).outcome.is_pass(), "2.5 needs no login");
        assert!(why(&naoqi(Some(&conf(9503)), false, Some(Ok(())))).contains("needs a login"));
        let refused = naoqi(Some(&conf(9559)), false, Some(Err("Connection refused".into())));
        match &refused.outcome {
            Outcome::Fail { why, fix } => {
                assert!(why.contains("192.168.100.1:9559 is not reachable"), "{why}");
                assert!(fix.contains("nao_port:=9503"), "{fix}");
            }
            o => panic!("{o:?}"),
        }
        let timeout = naoqi(Some(&conf(9503)), true, Some(Err("no answer within 5 s".into())));
        match timeout.outcome {
            Outcome::Fail { fix, .. } => assert!(fix.contains("Ethernet link"), "{fix}"),
            o => panic!("{o:?}"),
        }
        assert!(why(&naoqi(None, true, None)).contains("naoqi.conf is missing"));
        assert!(
            why(&naoqi(Some("NAOQI_IP=pepper.local\nNAOQI_PORT=9503\n"), true, None)).contains("not an IP address")
        );
        assert!(why(&naoqi(Some("NAOQI_IP=10.0.0.2\nNAOQI_PORT=99999\n"), true, None)).contains("not a port"));
    }

    #[test]
    fn extrinsics_within_what_the_mount_and_the_head_allow() {
        let kit = crate::kit::Kit::builtin();
        let nominal = Nominal::of_kit(&kit);
        let cal = |t: &str| calibration(Some(t), &nominal);
        let yaml = |rpy: &str| {
            format!(
                "parent: base_link\nchild: camera_link\ntranslation: [0.05, 0.0, 1.25]\nrotation_rpy_deg: [{rpy}]\n"
            )
        };
        let ok = cal(&yaml("0.0, 10.0, 0.0"));
        assert!(ok.outcome.is_pass(), "{ok:?}");
        assert!(ok.detail.contains("pitch 10.0") && ok.detail.contains("calibrate in the Head frame"), "{}", ok.detail);
        assert!(cal(&yaml("2.9, 0.0, 0.0")).outcome.is_pass());
        assert!(why(&cal(&yaml("3.2, 0.0, 0.0"))).contains("roll 3.2 deg"));
        // HeadPitch reaches 36.5 deg down (0.637045 rad) and 40.5 up: 3 deg beyond either is refused.
        assert!(cal(&yaml("0.0, 39.0, 0.0")).outcome.is_pass());
        assert!(why(&cal(&yaml("0.0, 40.0, 0.0"))).contains("pitch 40.0 deg"));
        assert!(why(&cal(&yaml("0.0, -44.0, 0.0"))).contains("pitch -44.0 deg"));
        assert!(why(&cal(&yaml("0.0, 0.0, 125.0"))).contains("yaw 125.0 deg"));
        assert!(why(&cal(&yaml("0.0, 0.0, 0.0").replace("base_link", "odom"))).contains("parent frame is odom"));
        assert!(why(&cal("translation: [1, 2]")).contains("malformed extrinsics"));
        assert!(why(&calibration(None, &nominal)).contains("extrinsics.yaml is missing"));

        // A Head calibration against the nominal (8 deg tilt, about [0.022, 0.018, 0.236] m):
        // written here by hand from `cad pose --frame Head`'s figures, moved by a few mm.
        let head = |xyz: &str, pitch: f64| {
            format!("parent: Head\nchild: camera_link\ntranslation: [{xyz}]\nrotation_rpy_deg: [0.0, {pitch}, 0.0]\n")
        };
        let n = nominal.camera_in_head.translation.vector;
        assert!((n.z - 0.2357).abs() < 2e-4 && (n.y - 0.0175).abs() < 1e-9, "{n}");
        let near = cal(&head(&format!("{}, {}, {}", n.x + 0.003, n.y, n.z), 8.5));
        assert!(near.outcome.is_pass(), "{near:?}");
        assert!(near.detail.contains("3.0 mm and 0.50 deg"), "{}", near.detail);
        let low = why(&cal(&head(&format!("{}, {}, {}", n.x, n.y, n.z - 0.006), 8.0)));
        assert!(low.contains("position off by 6.0 mm") && low.contains("Head z (up): -6.0 mm"), "{low}");
        let tilted = why(&cal(&head(&format!("{}, {}, {}", n.x, n.y, n.z), 9.5)));
        assert!(tilted.contains("rotation off by 1.50 deg") && tilted.contains("pitch"), "{tilted}");
    }

    #[test]
    fn topic_rates_fail_naming_the_publishing_service() {
        let r = |topic: &str, messages: u64, hz: Option<f64>| TopicRate { topic: topic.into(), messages, hz };
        assert!(
            topic_rates(
                "joint-states",
                &[r("/joint_states", 45, Some(15.0))],
                10.0,
                "naoqi-driver.service",
                3.0,
                "here"
            )
            .outcome
            .is_pass()
        );
        let slow = topic_rates(
            "joint-states",
            &[r("/joint_states", 20, Some(6.5))],
            10.0,
            "naoqi-driver.service",
            3.0,
            "here",
        );
        match slow.outcome {
            Outcome::Fail { why, fix } => {
                assert!(why.contains("/joint_states is at 6.5 Hz, below 10 Hz"), "{why}");
                assert!(fix.contains("systemctl status naoqi-driver.service"), "{fix}");
            }
            o => panic!("{o:?}"),
        }
        let cams = [r("/a", 90, Some(30.0)), r("/b", 0, None)];
        assert_eq!(
            why(&topic_rates("camera-topics", &cams, 25.0, "realsense-camera.service", 3.0, "here")),
            "nothing on /b in 3 s"
        );
        assert!(why(&topic_rates("t", &[r("/c", 1, None)], 25.0, "x", 3.0, "here")).contains("only 1 message"));
        assert!(ros_master("http://j:11311", &Ok(())).outcome.is_pass());
        assert!(why(&ros_master("http://j:11311", &Err("refused".into()))).contains("http://j:11311 does not answer"));
    }

    #[test]
    fn a_kit_without_its_camera_fails_where_provision_would_skip() {
        let skipped = Check::new("camera-link", Outcome::skip("no RealSense on USB"), "");
        assert!(why(&camera_link(&Facts::default(), skipped)).contains("no RealSense camera on USB"));
        let cam = crate::remote::facts::parse_usb("8086\t0b3a\t5000\t1\tD435i\n");
        let f = Facts { realsense: cam, ..Default::default() };
        let pass = Check::new("camera-link", Outcome::Pass, "D435i");
        assert_eq!(camera_link(&f, pass.clone()), pass);
    }

    #[test]
    fn ssh_errors_are_refusals_or_an_unreachable_host() {
        let refused = Error::runtime("root@j:22", "WARNING: the host key has CHANGED (ssh-ed25519 SHA256:x ...)");
        assert_eq!(ssh_failure(&refused), SshFailure::Refused);
        assert_eq!(ssh_failure(&Error::runtime("j", "authentication failed (tried key k)")), SshFailure::Refused);
        assert_eq!(ssh_failure(&Error::runtime("j", "cannot connect: Connection refused")), SshFailure::Unreachable);
        assert_eq!(ssh_failure(&Error::runtime("j", "cannot resolve nohost: failed")), SshFailure::Unreachable);
        let c = ssh_error(&refused.with_hint("ssh-keygen -R"));
        assert_eq!(
            c.outcome,
            Outcome::fail("root@j:22: WARNING: the host key has CHANGED (ssh-ed25519 SHA256:x ...)", "ssh-keygen -R")
        );
    }

    #[test]
    fn qspi_firmware_older_than_the_release_fails_with_nvidias_route() {
        use crate::remote::facts::{JetsonFacts, parse_qspi_firmware};
        let facts = |l4t: &str, fw: &str| Facts {
            jetson: Some(JetsonFacts {
                l4t: l4t.into(),
                jetpack: crate::remote::facts::jetpack_of(l4t),
                qspi_firmware: parse_qspi_firmware(fw),
                ..Default::default()
            }),
            ..Default::default()
        };
        assert!(qspi_firmware(&facts("36.4.3", "36.4.3-gcid-38968081")).outcome.is_pass());
        assert!(qspi_firmware(&facts("35.5.0", "5.0-35550185")).outcome.is_pass());
        match qspi_firmware(&facts("36.4.3", "5.0-35550185")).outcome {
            Outcome::Fail { why, fix } => {
                assert!(why.contains("5.0-35550185 is older than JetPack 6 needs"), "{why}");
                assert_eq!(fix, QSPI_UPDATE_ADVICE);
            }
            o => panic!("{o:?}"),
        }
        let pending = qspi_firmware(&facts("36.4.3", "36.3.0-gcid-1"));
        assert!(pending.outcome.is_pass() && pending.detail.contains("capsule update may be pending"));
        assert!(why(&qspi_firmware(&facts("36.4.3", "Not Specified"))).contains("bios_version is missing"));
        assert!(l4t(&facts("36.4.3", "")).outcome.is_pass());
        assert!(why(&l4t(&facts("32.7.4", ""))).contains("not a JetPack 5 (R35) or JetPack 6 (R36)"));
        assert!(why(&l4t(&Facts { target: "pc".into(), ..Default::default() })).contains("pc is not a Jetson"));
    }
}
