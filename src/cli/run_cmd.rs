//! `pepper-kit run`: the perception runtime live, as a ROS 1 node (what the systemd unit
//! starts on the robot). ROS arguments follow the flags, as for any ROS node:
//! `pepper-kit run __ns:=/pepper camera/color/image_raw:=/cam/rgb`. With `--status-file` (or
//! `ros.status_file`) the status file `deploy` health-checks is written once the model is loaded,
//! every second from the node's loop, and a last time on exit with the error that stopped it.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::Args;

use super::{ModelArgs, Output};
use crate::config::Settings;
use crate::error::{Error, Result};
use crate::perception::frames::OutputFrame;
use crate::ros::names::RosNames;
use crate::ros::node::{self, NodeOptions, Reports, Status, Totals};
use crate::ros::settings::DepthMode;
use crate::ros::status_file::StatusWriter;

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Depth aligned to colour, or in its own camera registered per keypoint [default: ros.depth_mode].
    #[arg(long, value_enum)]
    pub depth_mode: Option<DepthMode>,
    /// Camera extrinsics (pose of camera_link in base_link, YAML): publish people in base_link [default: ros.extrinsics].
    #[arg(long, value_name = "FILE")]
    pub extrinsics: Option<PathBuf>,
    /// Rewrite this status file about once a second, and a last time on exit (JSON: rates,
    /// totals, provider, last error; read by `deploy`) [default: ros.status_file, none].
    #[arg(long, value_name = "FILE")]
    pub status_file: Option<PathBuf>,
    /// Metres per unit of 16UC1 depth [default: lift.depth_scale, 0.001].
    #[arg(long)]
    pub depth_scale: Option<f32>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// ROS arguments: `from:=to` remappings, `__name:=`, `__ns:=`, `__master:=`, `__ip:=`, `__hostname:=`.
    #[arg(value_name = "ROS_ARGS", trailing_var_arg = true)]
    pub ros_args: Vec<String>,
}

fn summary(s: &Status) -> String {
    format!(
        "pepper-kit run: {} frames processed ({:.1} Hz), {} dropped, {} refused, mean latency {} ms",
        s.frames_processed,
        s.processed_hz,
        s.frames_dropped,
        s.messages_refused,
        s.latency_ms_mean.map_or("-".to_string(), |v| format!("{v:.1}"))
    )
}

pub fn run(args: RunArgs, settings: &mut Settings, out: &Output) -> Result<()> {
    if let Some(f) = &args.status_file {
        settings.ros.status_file = Some(f.clone());
    }
    let mut writer =
        settings.ros.status_file.clone().map(|p| StatusWriter::new(&p, settings.onnxruntime.provider.to_string()));
    let result = run_node(args, settings, out, &mut writer);
    // A last time on exit, with what stopped the runtime.
    if let Some(w) = writer.as_mut()
        && let Err(e) = w.write_final(result.as_ref().err().map(|e| e.to_string()))
    {
        tracing::warn!("the status file: {e}");
    }
    let last = result?;
    out.record(&serde_json::json!({ "summary": last }));
    out.text(summary(&last));
    Ok(())
}

fn run_node(args: RunArgs, settings: &mut Settings, out: &Output, writer: &mut Option<StatusWriter>) -> Result<Status> {
    if let Some(m) = args.depth_mode {
        settings.ros.depth_mode = m;
    }
    if let Some(e) = &args.extrinsics {
        settings.ros.extrinsics = Some(e.clone());
    }
    if let Some(s) = args.depth_scale {
        settings.lift.depth_scale = s;
    }
    settings.validate().map_err(Error::usage)?;
    let names =
        RosNames::from_args(&args.ros_args, std::env::var("ROS_NAMESPACE").ok().as_deref(), &settings.ros.node_name)?;
    // `__ip:=` and `__hostname:=` win over the environment, as in rospy and roscpp. Set
    // before any thread starts (ONNX Runtime's included).
    // SAFETY: the process is still single-threaded here.
    unsafe {
        if let Some(ip) = &names.ip {
            std::env::set_var("ROS_IP", ip);
        }
        if let Some(h) = &names.hostname {
            std::env::set_var("ROS_HOSTNAME", h);
        }
    }
    let master_uri = crate::ros::names::master_uri(names.master_uri.as_deref())?;
    let frame = OutputFrame::for_run(settings.ros.extrinsics.as_deref(), &settings.frame)?;
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(signal, stop.clone())
            .map_err(|e| Error::runtime("installing the signal handlers", e.to_string()))?;
    }
    let detector = args.model.detector(settings)?;
    if let Some(w) = writer.as_mut() {
        w.provider = detector.model.info.provider.to_string();
        w.write(Totals::default(), None)?;
    }
    let opts = NodeOptions {
        ros: settings.ros.clone(),
        names,
        master_uri,
        params: settings.perceive_params(),
        frame,
        level_frame_id: settings.frame.level_frame_id.clone(),
        depth_scale: settings.lift.depth_scale,
        joints_tolerance_s: settings.frame.joints_tolerance_s,
    };
    let mut on_tick = |t: &Totals| {
        if let Some(w) = writer.as_mut()
            && let Err(e) = w.write(*t, None)
        {
            tracing::warn!("the status file: {e}");
        }
    };
    let reports =
        Reports { on_status: &mut |s| out.record(&serde_json::json!({ "status": s })), on_tick: &mut on_tick };
    node::run(opts, Box::new(detector), stop, reports)
}
