//! Reading the kit for the doctor: connect (the host key checked as every command does), the
//! facts, provision's own read-only step checks (power mode, camera link, udev rules, the
//! pinned librealsense / realsense-ros pair), the device's files and commands (NAOqi, engine,
//! service, status file, calibration), and the ROS rates measured from this machine. Each
//! reading is handed to its pure judgement in [`super::judge`].

use std::time::Duration;

use super::judge::{self, EngineContext, SshFailure};
use super::status::{SERVICE, STATUS_PATH};
use super::{CHECKS, Check, Outcome};
use crate::error::{Error, Result};
use crate::provision::settings::ProvisionSettings;
use crate::provision::{Ctx, Plan, Wanted, steps};
use crate::remote::Target;
use crate::remote::facts::Facts;
use crate::remote::sudo::Host;
use crate::ros::rates::{self, TopicRate};

/// What the doctor checks against.
#[derive(Clone, Debug)]
pub struct Options {
    /// The kit's power mode by name (`jetson.configured_mode`).
    pub power_mode: String,
    /// `[provision]` of the settings (mirrors and choices provision's checks plan with).
    pub provision: ProvisionSettings,
    /// The robot's ROS master, as this machine reaches it.
    pub ros_master: String,
    /// How long each ROS topic is listened to.
    pub ros_window: Duration,
    /// The camera topics the runtime subscribes to (global names).
    pub camera_topics: Vec<String>,
    /// Over SSH (else this machine is the Jetson).
    pub remote: bool,
    /// The CAD nominal of the camera in `Head` and the kit's tolerances.
    pub nominal: judge::Nominal,
}

/// The report, and the error that made the host unreachable (exit 3), if it was.
pub struct Outcomes {
    pub checks: Vec<Check>,
    pub unreachable: Option<Error>,
}

/// Every check not run yet, skipped with `why`.
fn skip_rest(checks: &mut Vec<Check>, why: &str) {
    for name in CHECKS {
        if !checks.iter().any(|c| c.name == name) {
            checks.push(Check::new(name, Outcome::skip(why), ""));
        }
    }
}

/// Runs every check on the target `connect` opens.
pub fn doctor(connect: impl FnOnce() -> Result<Box<dyn Target>>, opts: &Options) -> Outcomes {
    let mut checks = Vec::new();
    let target = match connect() {
        Ok(t) => t,
        Err(e) => {
            checks.push(judge::ssh_error(&e));
            let unreachable = judge::ssh_failure(&e) == SshFailure::Unreachable;
            skip_rest(&mut checks, if unreachable { "the Jetson cannot be reached" } else { "SSH refused (see ssh)" });
            return Outcomes { checks, unreachable: unreachable.then_some(e) };
        }
    };
    let who = target.name();
    let mut host = match Host::new(target) {
        Ok(h) => h,
        Err(e) => {
            let fix = e.hint().unwrap_or("log in as a user that may use sudo").to_string();
            checks.push(Check::new("ssh", Outcome::fail(format!("logged in, but cannot become root: {e}"), fix), ""));
            skip_rest(&mut checks, "no root on the Jetson (see ssh)");
            return Outcomes { checks, unreachable: None };
        }
    };
    checks.push(if opts.remote {
        Check::new("ssh", Outcome::Pass, format!("{who}: the host key matches known_hosts; logged in as {}", host.user))
    } else {
        Check::new("ssh", Outcome::skip("run on the Jetson itself (no --host)"), "")
    });
    let facts = match Facts::gather(host.target.as_mut()) {
        Ok(f) => f,
        Err(e) => {
            checks.push(Check::new(
                "l4t",
                Outcome::fail(format!("reading the facts failed: {e}"), "rerun; check the link"),
                "",
            ));
            skip_rest(&mut checks, "the facts could not be read");
            return Outcomes { checks, unreachable: None };
        }
    };
    checks.push(judge::l4t(&facts));
    checks.push(judge::qspi_firmware(&facts));
    if !facts.is_jetson() {
        skip_rest(&mut checks, "not a Jetson");
        return Outcomes { checks, unreachable: None };
    }
    let device = device_checks(&mut host, &facts, opts);
    checks.extend(ros_checks(&mut host, opts));
    let unreachable = match device {
        Ok(more) => {
            checks.extend(more);
            None
        }
        // The connection was lost (or a command could not run): what is left is unknown.
        Err(e) => {
            skip_rest(&mut checks, &format!("reading the Jetson failed: {e}"));
            Some(e)
        }
    };
    checks.sort_by_key(|c| CHECKS.iter().position(|n| *n == c.name));
    Outcomes { checks, unreachable }
}

/// Plans one of provision's steps (read-only: nothing is applied).
fn plan_step(host: &mut Host, facts: &Facts, wanted: &Wanted, id: &str) -> Result<Plan> {
    let step = steps::all().iter().find(|s| s.id == id).expect("a provision step of that id");
    (step.plan)(&mut Ctx { host, facts, wanted })
}

const PROVISION: &str = "run `pepper-kit provision --host HOST`";

fn device_checks(host: &mut Host, facts: &Facts, opts: &Options) -> Result<Vec<Check>> {
    let wanted = Wanted::defaults(&opts.power_mode, opts.provision.clone());
    let mut checks = Vec::new();

    let power = plan_step(host, facts, &wanted, "power-mode");
    let fix = match &power {
        Ok(p) if !p.is_unchanged() => {
            let cmds: Vec<String> = p.actions.iter().map(|a| format!("sudo {}", a.describe())).collect();
            format!(
                "{} (or {PROVISION} --power-mode {}); a mode that changes the online CPU cores takes a reboot",
                cmds.join("; "),
                opts.power_mode
            )
        }
        _ => PROVISION.to_string(),
    };
    checks.push(judge::from_step("power-mode", power, &fix, &format!("{} as the kit wants", opts.power_mode)));
    checks.push(judge::throttling(crate::battery::sampler::oc_counters(host.target.as_mut())?));

    let cams: Vec<String> =
        facts.realsense.iter().map(|c| format!("{} serial {} at {} Mb/s", c.product, c.serial, c.speed_mbps)).collect();
    checks.push(judge::camera_link(
        facts,
        judge::from_step(
            "camera-link",
            plan_step(host, facts, &wanted, "realsense-link"),
            "plug the camera into a USB 3 port with a USB 3 cable",
            &cams.join(", "),
        ),
    ));
    checks.push(judge::from_step(
        "udev-rules",
        plan_step(host, facts, &wanted, "realsense-udev"),
        &format!("{PROVISION} (step realsense-udev), then replug the camera"),
        "/etc/udev/rules.d/99-realsense-libusb.rules is librealsense's, byte for byte at the pinned commit",
    ));
    let sdk = judge::from_step(
        "realsense-versions",
        plan_step(host, facts, &wanted, "realsense-sdk"),
        &format!("{PROVISION} (step realsense-sdk)"),
        "",
    );
    let ros = judge::from_step(
        "realsense-versions",
        plan_step(host, facts, &wanted, "ros-workspace"),
        &format!("{PROVISION} (step ros-workspace)"),
        "",
    );
    let pair = pinned_pair();
    checks.push(judge::both("realsense-versions", sdk, ros, &format!("{pair}, as pinned (provision's checks)")));

    checks.push(naoqi(host)?);
    checks.push(engine(host, facts)?);
    let state = host.run(&["systemctl", "is-active", SERVICE])?.stdout_str();
    let service = judge::service(&state);
    let active = service.outcome.is_pass();
    checks.push(service);
    let status = host.target.read_text(STATUS_PATH)?;
    let now = host.run(&["date", "+%s.%N"])?.stdout_str().parse::<f64>().unwrap_or(f64::NAN);
    checks.push(judge::status_file(status.as_deref(), now, active));
    checks.push(judge::calibration(host.target.read_text(judge::EXTRINSICS_PATH)?.as_deref(), &opts.nominal));
    Ok(checks)
}

/// "librealsense 2.50.0 with realsense-ros 2.3.2" from provisioning/sources.toml.
fn pinned_pair() -> String {
    use crate::provision::sources;
    let rs = sources::get("librealsense");
    let ros = sources::get("realsense-ros");
    format!("librealsense {} with realsense-ros {}", rs.version.as_deref().unwrap_or(&rs.git_ref), ros.git_ref)
}

fn naoqi(host: &mut Host) -> Result<Check> {
    let conf = host.target.read_text("/etc/pepper-kit/naoqi.conf")?;
    let credentials = host.run_root(&["test", "-s", "/etc/pepper-kit/naoqi-credentials"])?.success();
    let tcp = match conf.as_deref().map(judge::naoqi_address) {
        Some(Ok((ip, port))) => {
            // The address and port are validated above; they are arguments, not script text.
            let (ip, port) = (ip.to_string(), port.to_string());
            let o = host.run(&["timeout", "5", "bash", "-c", "exec 3<>\"/dev/tcp/$0/$1\"", &ip, &port])?;
            Some(if o.success() {
                Ok(())
            } else if o.status == 124 {
                Err("no answer within 5 s".to_string())
            } else {
                let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
                Err(err.rsplit(": ").next().unwrap_or(&err).to_string())
            })
        }
        _ => None,
    };
    Ok(judge::naoqi(conf.as_deref(), credentials, tcp))
}

/// The active engine set, the device's TensorRT and the deployed model's SHA-256.
fn engine(host: &mut Host, facts: &Facts) -> Result<Check> {
    let json = host.target.read_text("/opt/pepper-kit/engines/active/engine.json")?;
    let folder = host.run(&["readlink", "-f", "/opt/pepper-kit/engines/active"])?;
    let models = host.run(&["sh", "-c", "sha256sum /opt/pepper-kit/current/share/*.onnx 2>/dev/null"])?.stdout_str();
    let deployed: Vec<String> =
        models.lines().filter_map(|l| l.split_whitespace().next()).map(str::to_string).collect();
    let ctx = EngineContext {
        json,
        folder: folder.success().then(|| folder.stdout_str()),
        tensorrt_package: facts.tensorrt.clone(),
        l4t: facts.jetson.as_ref().map(|j| j.l4t.clone()).unwrap_or_default(),
        model: facts.jetson.as_ref().map(|j| j.model.clone()).unwrap_or_default(),
        deployed_model_sha256: deployed,
    };
    Ok(judge::engine(&ctx))
}

/// The ROS master and the rates of `/joint_states` and the camera topics, received on the
/// Jetson by its deployed pepper-kit (`ros hz`, next to the master and the camera: no image
/// crosses the network); from this machine when no deployed binary has the command.
fn ros_checks(host: &mut Host, opts: &Options) -> Vec<Check> {
    let joint = rates::global("joint_states");
    let mut topics = vec![joint.clone()];
    topics.extend(opts.camera_topics.iter().cloned());
    let window = opts.ros_window.as_secs_f64();
    let (uri, vantage, measured) = match measure_on_device(host, opts, &topics) {
        Some((uri, result)) => (uri, "on the Jetson".to_string(), result),
        None => (
            opts.ros_master.clone(),
            "from this machine (no deployed pepper-kit with `ros hz` on the Jetson)".to_string(),
            rates::measure(&opts.ros_master, &topics, opts.ros_window),
        ),
    };
    let uri = format!("{uri} ({vantage})");
    match measured {
        Err(e) => {
            let mut checks = vec![judge::ros_master(&uri, &Err(e))];
            for name in ["joint-states", "camera-topics"] {
                checks.push(Check::new(name, Outcome::skip("the ROS master does not answer (see ros-master)"), ""));
            }
            checks
        }
        Ok(measured) => {
            let (joint_rates, camera): (Vec<_>, Vec<_>) = measured.into_iter().partition(|r| r.topic == joint);
            vec![
                judge::ros_master(&uri, &Ok(())),
                judge::topic_rates(
                    "joint-states",
                    &joint_rates,
                    judge::MIN_JOINT_STATES_HZ,
                    "naoqi-driver.service",
                    window,
                    &vantage,
                ),
                judge::topic_rates(
                    "camera-topics",
                    &camera,
                    judge::MIN_CAMERA_TOPIC_HZ,
                    "realsense-camera.service",
                    window,
                    &vantage,
                ),
            ]
        }
    }
}

/// The master's port in `uri` (`http://host:PORT`), 11311 when none is given.
fn master_port(uri: &str) -> u16 {
    let authority = uri.split("://").nth(1).unwrap_or(uri).split('/').next().unwrap_or("");
    authority.rsplit_once(':').and_then(|(_, p)| p.parse().ok()).unwrap_or(11311)
}

/// `ros hz` run on the Jetson by its deployed pepper-kit against the master on its own loopback
/// (the master's port from `--ros-master`): the master's URI there and the rates, or why the
/// master did not answer; `None` when there is no deployed binary with the command (or the
/// session failed), so this machine measures instead.
fn measure_on_device(
    host: &mut Host,
    opts: &Options,
    topics: &[String],
) -> Option<(String, std::result::Result<Vec<TopicRate>, String>)> {
    let uri = format!("http://127.0.0.1:{}", master_port(&opts.ros_master));
    let seconds = format!("{}", opts.ros_window.as_secs_f64());
    // The deployed runtime, which has `ros hz`.
    let deployed = format!("{}/bin/pepper-kit", crate::deploy::layout::CURRENT);
    let mut argv = vec!["env", "ROS_IP=127.0.0.1", &deployed, "--json", "ros", "hz", "--master", &uri];
    argv.extend(["--seconds", &seconds]);
    argv.extend(topics.iter().map(String::as_str));
    let out = host.run(&argv).ok()?;
    let stdout = out.stdout_str();
    if out.success() {
        let rates: Vec<TopicRate> = stdout.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
        return (rates.len() == topics.len()).then_some((uri, Ok(rates)));
    }
    // The command ran and the master did not answer: its JSON error (exit 3) names the master.
    let why = stdout
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find_map(|v| v["error"].as_str().filter(|e| e.starts_with("the ROS master at")).map(str::to_string))?;
    (out.status == 3).then_some((uri, Err(why)))
}
