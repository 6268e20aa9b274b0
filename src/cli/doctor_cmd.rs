//! `pepper-kit doctor [--host H]`: every check of a running kit, one line each (or one JSON
//! line each with `--json`, then a summary). Exit 0 when all pass or are skipped, 1 when one
//! fails, 3 when the Jetson cannot be reached at all.

use std::time::Duration;

use clap::Args;

use super::Output;
use super::connect::ConnectArgs;
use super::kit_cmd::KitArgs;
use crate::config::Settings;
use crate::doctor::{self, gather};
use crate::error::{Error, Result};
use crate::ros::rates;

#[derive(Debug, Args)]
pub struct DoctorArgs {
    #[command(flatten)]
    pub connect: ConnectArgs,
    #[command(flatten)]
    pub kit: KitArgs,
    /// The robot's ROS master as this machine reaches it [default: http://HOST:11311].
    #[arg(long, value_name = "URL")]
    pub ros_master: Option<String>,
    /// Seconds each ROS topic is listened to for its rate.
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS")]
    pub ros_seconds: f64,
}

pub fn run(args: DoctorArgs, settings: &Settings, out: &Output) -> Result<()> {
    if args.connect.hosts.len() > 1 {
        return Err(Error::usage("doctor checks one kit").with_hint("give one --host (or none on the Jetson itself)"));
    }
    if !(0.5..=60.0).contains(&args.ros_seconds) {
        return Err(Error::usage("--ros-seconds must be 0.5 to 60"));
    }
    let (kit, _) = args.kit.load()?;
    let remote = !args.connect.hosts.is_empty();
    let (name, connect) = args.connect.targets(settings)?.remove(0);
    let ros_master = args.ros_master.clone().unwrap_or_else(|| {
        let host = match args.connect.hosts.first() {
            Some(h) => args.connect.ssh_options(h, None, settings).host,
            None => "127.0.0.1".to_string(),
        };
        let host = if host.contains(':') { format!("[{host}]") } else { host };
        format!("http://{host}:11311")
    });
    let opts = gather::Options {
        power_mode: kit.jetson.configured_mode.clone(),
        provision: settings.provision.clone(),
        ros_master,
        ros_window: Duration::from_secs_f64(args.ros_seconds),
        camera_topics: [&settings.ros.color_topic, &settings.ros.aligned_depth_topic]
            .iter()
            .map(|t| rates::global(t))
            .collect(),
        remote,
        nominal: crate::doctor::judge::Nominal::of_kit(&kit),
    };
    if !out.json {
        eprintln!("checking {name} ...");
    }
    let report = gather::doctor(connect, &opts);
    for c in &report.checks {
        // The fixes say `--host HOST`: this host, as it was given.
        let mut c = c.clone();
        if let doctor::Outcome::Fail { fix, .. } = &mut c.outcome {
            *fix = fix.replace("HOST", &name);
        }
        let mut line = serde_json::to_value(&c).expect("checks serialise");
        line["event"] = "check".into();
        line["host"] = name.clone().into();
        out.record(&line);
        out.text(c.to_text());
    }
    let sum = doctor::summarise(&report.checks);
    out.record(&serde_json::json!({"event": "doctor", "host": name, "passed": sum.passed, "failed": sum.failed, "skipped": sum.skipped}));
    out.text(format!("{name}: {} passed, {} failed, {} skipped", sum.passed, sum.failed, sum.skipped));
    if let Some(e) = report.unreachable {
        // Exit 3 whatever the kind: the kit could not be checked.
        let hint = e.hint().unwrap_or("check the link to the Jetson and rerun").to_string();
        return Err(match e {
            Error::Runtime { .. } => e,
            e => Error::runtime(format!("doctor on {name}"), e.to_string()).with_hint(hint),
        });
    }
    if sum.failed > 0 {
        let names: Vec<&str> = report.checks.iter().filter(|c| c.outcome.is_fail()).map(|c| c.name).collect();
        return Err(Error::CheckFailed(format!("{} check(s) failed on {name}: {}", sum.failed, names.join(", "))));
    }
    Ok(())
}
