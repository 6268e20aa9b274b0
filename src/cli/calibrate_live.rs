//! `pepper-kit calibrate --ros`: the command-line side of a live session
//! ([`crate::calibrate::live`]): the master and topics from the flags and the runtime's
//! settings, SIGINT/SIGTERM, the progress (a bar on a terminal, plain lines on stderr
//! otherwise, JSON event lines on stdout with `--json`; `--manual`'s instructions always on
//! stderr) and `--save-views`. The collected
//! views go back to `calibrate`'s one solve-and-report path.

use std::io::IsTerminal;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use indicatif::{ProgressBar, ProgressStyle};

use super::Output;
use super::calibrate_cmd::{CalibrateArgs, Collected, Topics, settling};
use crate::calibrate::live::{self, Event, JOINT_ANGLES_TOPIC, LiveOptions, LiveTopics, Mode};
use crate::calibrate::measure::Measurer;
use crate::calibrate::{save, solve};
use crate::error::{Error, Result};
use crate::perception::head::HeadJoints;

/// Where progress goes.
enum Progress {
    Bar(ProgressBar),
    Lines,
    Json(Output),
}

impl Progress {
    fn new(out: &Output, needed: usize) -> Self {
        if out.json {
            return Progress::Json(*out);
        }
        if !std::io::stderr().is_terminal() {
            return Progress::Lines;
        }
        let pb = ProgressBar::new(needed as u64);
        pb.set_style(
            ProgressStyle::with_template("{spinner} views [{bar:25}] {pos}/{len} {elapsed_precise} {wide_msg}")
                .expect("template")
                .progress_chars("=> "),
        );
        pb.enable_steady_tick(std::time::Duration::from_millis(200));
        Progress::Bar(pb)
    }

    fn say(&self, line: String) {
        match self {
            Progress::Bar(pb) => pb.println(line),
            Progress::Lines => eprintln!("{line}"),
            Progress::Json(_) => {}
        }
    }

    fn on(&self, e: &Event) {
        if let Progress::Json(out) = self {
            out.record(e);
            // The technician reads the instructions whatever the output mode.
            if let Event::Instructions { text } = e {
                eprintln!("{text}");
            }
            return;
        }
        match e {
            Event::Connected { master } => self.say(format!("connected to the ROS master at {master}")),
            Event::Inputs { color, camera_info, joint_states, depth, width, height } => self.say(format!(
                "receiving {color} ({width}x{height}), {camera_info}, {joint_states}{}",
                match depth {
                    Some(d) => format!(" and {d}"),
                    None => " (no aligned depth: the depth check is skipped)".to_string(),
                }
            )),
            Event::Instructions { text } => self.say(text.clone()),
            Event::Suggest { yaw_deg, pitch_deg } => {
                let m = format!("next: move the head to HeadYaw {yaw_deg:+.0}, HeadPitch {pitch_deg:+.0} deg");
                match self {
                    Progress::Bar(pb) => pb.set_message(m),
                    _ => self.say(m),
                }
            }
            Event::Pose { index, of, yaw_deg, pitch_deg } => {
                let m = format!("pose {index}/{of}: HeadYaw {yaw_deg:+.1}, HeadPitch {pitch_deg:+.1} deg");
                match self {
                    Progress::Bar(pb) => pb.set_message(m),
                    _ => self.say(m),
                }
            }
            Event::PoseSkipped { index, yaw_deg, pitch_deg, reason } => self
                .say(format!("skipped pose {index} (HeadYaw {yaw_deg:+.1}, HeadPitch {pitch_deg:+.1} deg): {reason}")),
            Event::View { name, yaw_deg, pitch_deg, used, reason, good, needed } => {
                if let Progress::Bar(pb) = self {
                    pb.set_position(*good as u64);
                }
                if *used {
                    self.say(format!(
                        "view {name} at HeadYaw {yaw_deg:+.2}, HeadPitch {pitch_deg:+.2} deg: {good} of {needed} good views"
                    ));
                } else {
                    self.say(format!(
                        "not used: {name}: {} ({good} of {needed} good views)",
                        reason.as_deref().unwrap_or("")
                    ));
                }
            }
            Event::Interrupted { good, needed } => self.say(format!("interrupted with {good} of {needed} good views")),
            Event::TimedOut { minutes, good, needed } => {
                self.say(format!("{minutes} min (--max-minutes) are up with {good} of {needed} good views"))
            }
        }
    }

    fn finish(&self) {
        if let Progress::Bar(pb) = self {
            pb.finish_and_clear();
        }
    }
}

/// The stop flag: set by the first SIGINT or SIGTERM; a second one exits at once (130).
fn stop_flag() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 130, flag.clone())
            .and_then(|_| signal_hook::flag::register(sig, flag.clone()))
            .map_err(|e| Error::runtime("installing the signal handlers", e.to_string()))?;
    }
    Ok(flag)
}

pub(super) fn collect(
    args: &CalibrateArgs,
    topics: &Topics,
    measurer: &mut Measurer,
    out: &Output,
) -> Result<Collected> {
    if let Some(dir) = &args.save_views {
        save::check_target(dir)?;
    }
    for (flag, v) in [
        ("--timeout", args.timeout),
        ("--reach-deg", args.reach_deg),
        ("--min-step-deg", args.min_step_deg),
        ("--max-minutes", args.max_minutes),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::usage(format!("{flag} {v} must be a positive number")));
        }
    }
    if !(args.speed > 0.0 && args.speed <= 1.0) {
        return Err(Error::usage(format!("--speed {} is not a fraction of the top speed (0 < F <= 1)", args.speed)));
    }
    let plan: Vec<HeadJoints> =
        solve::plan().iter().map(|(y, p)| HeadJoints { yaw: y.to_radians(), pitch: p.to_radians() }).collect();
    let needed = args.views_needed.unwrap_or(plan.len());
    if needed == 0 {
        return Err(Error::usage("--views-needed must be at least 1"));
    }
    let master = crate::ros::names::master_uri(args.master.as_deref())?;
    let opts = LiveOptions {
        master_uri: master.clone(),
        node_name: topics.names.node.clone(),
        topics: LiveTopics {
            color: topics.color.clone(),
            camera_info: topics.camera_info.clone(),
            depth: topics.depth.clone(),
            joint_states: topics.joints.clone(),
            joint_angles: topics.names.resolve(JOINT_ANGLES_TOPIC),
        },
        mode: if args.manual { Mode::Manual } else { Mode::Drive { speed: args.speed } },
        plan,
        views_needed: needed,
        settling: settling(args),
        timeout_s: args.timeout,
        reach_rad: args.reach_deg.to_radians(),
        min_step_deg: args.min_step_deg,
        manual_limit_s: args.max_minutes * 60.0,
    };
    let stop = stop_flag()?;
    let progress = Progress::new(out, needed);
    let result = live::collect(&opts, measurer, &stop, &mut |e| progress.on(e));
    progress.finish();
    let c = result?;
    if let Some(dir) = &args.save_views {
        save::write_views(dir, &c.info, &c.views)?;
        progress.say(format!("saved {} views to {} (solve them again with --views)", c.views.len(), dir.display()));
        out.record(&serde_json::json!({"event": "saved_views", "dir": dir, "views": c.views.len()}));
    }
    if c.interrupted || c.timed_out {
        let why = if c.interrupted { "interrupted".to_string() } else { format!("{} min are up", args.max_minutes) };
        return Err(Error::runtime("calibrate --ros", format!("{why} with {} of {needed} good views", c.used.len()))
            .with_hint(match &args.save_views {
                Some(d) => {
                    format!("the views so far are in {}: `calibrate --views {}` solves them", d.display(), d.display())
                }
                None => "run again (with --save-views DIR to keep the views of an interrupted session)".to_string(),
            }));
    }
    if c.used.len() < needed {
        progress.say(format!("collected {} of the {needed} views wanted; solving with those", c.used.len()));
    }
    Ok(Collected {
        label: master.into(),
        intr: c.intrinsics,
        views: c.used.len() + c.rejected.len(),
        images: c.measured,
        used: c.used,
        rejected: c.rejected,
    })
}
