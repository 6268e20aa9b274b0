//! `pepper-kit perceive`: the perception runtime offline, on a frame folder, either running
//! the network on the colour frames or replaying recorded detections (`--detections`), or on a
//! ROS1 bag (`--bag`, through the live node's pipeline; `--out-bag` adds the output topics).

use std::ops::ControlFlow;
use std::path::PathBuf;

use clap::{ArgGroup, Args};

use super::images::{read_rgb, write_atomic};
use super::sequence::{AHEAD, Spares, prepare};
use super::{ModelArgs, Output};
use crate::config::Settings;
use crate::error::{Error, Result};
use crate::perception::Person2D;
use crate::perception::ahead::run_ahead;
use crate::perception::annotate::{depth_picture, draw_frame};
use crate::perception::depth::DepthImage;
use crate::perception::frames::OutputFrame;
use crate::perception::head::HeadJoints;
use crate::perception::joints::{HeadSource, JOINTS_FILE, read_joints_csv};
use crate::perception::pipeline::{FrameState, Perceiver};
use crate::recording::{FrameEntry, FrameFolder, read_detections};
use crate::ros::replay::{ReplayOptions, ReplaySummary, replay};
use crate::ros::settings::DepthMode;

#[derive(Debug, Args)]
#[command(group(ArgGroup::new("input").required(true).args(["frames", "bag"])))]
pub struct PerceiveArgs {
    /// Frame folder: camera_info.yaml, depth/NNNNNN.png (or .pfm), color/NNNNNN.jpg (or .png).
    #[arg(long, value_name = "DIR")]
    pub frames: Option<PathBuf>,
    /// A ROS1 bag with the camera topics of the [ros] settings (root namespace), run through the live node's pipeline.
    #[arg(long, value_name = "FILE.bag")]
    pub bag: Option<PathBuf>,
    /// With --bag: write a new bag holding every input message and the output topics (/humans/fov, /tf, ...).
    #[arg(long, value_name = "OUT.bag", requires = "bag")]
    pub out_bag: Option<PathBuf>,
    /// With --bag: depth aligned to colour, or in its own camera [default: ros.depth_mode].
    #[arg(long, value_enum, requires = "bag")]
    pub depth_mode: Option<DepthMode>,
    /// Replay these detections (JSON lines) instead of running the network.
    #[arg(long, value_name = "FILE.jsonl", conflicts_with = "bag")]
    pub detections: Option<PathBuf>,
    /// Camera extrinsics (pose of camera_link in base_link, YAML): report people in base_link [with --bag, default: ros.extrinsics].
    #[arg(long, value_name = "FILE")]
    pub extrinsics: Option<PathBuf>,
    /// With a calibration in Head and no joints (joints.csv, /joint_states in the bag): the head's angles, degrees [default: 0,0].
    #[arg(long, value_name = "YAW,PITCH", value_parser = parse_head_angles, allow_hyphen_values = true)]
    pub head_still: Option<HeadJoints>,
    /// Frame rate used for stamps when the folder has no stamps.txt.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Write each frame with skeletons, torso (green) and gaze (red) arrows and the field of view.
    #[arg(long, value_name = "DIR", conflicts_with = "bag")]
    pub annotate: Option<PathBuf>,
    /// Radius of the depth search around a keypoint, pixels [default: lift.radius_px, 5].
    #[arg(long)]
    pub depth_radius: Option<f32>,
    /// Metres per unit of 16-bit depth [default: lift.depth_scale, 0.001].
    #[arg(long)]
    pub depth_scale: Option<f32>,
    /// Depth beyond this is no depth, metres [default: lift.max_depth_m].
    #[arg(long)]
    pub max_depth: Option<f32>,
    /// Ignore people farther than this, metres [default: track.max_range_m].
    #[arg(long)]
    pub max_range: Option<f32>,
    /// Keep a lost person's ID this long, seconds [default: track.reentry_grace_s].
    #[arg(long)]
    pub reentry_grace: Option<f64>,
    #[command(flatten)]
    pub model: ModelArgs,
}

/// `--head-still YAW,PITCH` (degrees), inside the joints' ranges.
fn parse_head_angles(s: &str) -> std::result::Result<HeadJoints, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [yaw, pitch] = parts[..] else {
        return Err(format!("'{s}' is not YAW,PITCH (two angles in degrees, e.g. 0,-10)"));
    };
    let deg =
        |v: &str| v.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or(format!("'{v}' is not an angle in degrees"));
    let j = HeadJoints { yaw: deg(yaw)?.to_radians(), pitch: deg(pitch)?.to_radians() };
    if !j.within_limits(0.0) {
        return Err(format!("{s} is outside the head's joint ranges (HeadYaw +-119.5, HeadPitch -40.5..36.5 degrees)"));
    }
    Ok(j)
}

/// `--head-still` without a camera on the head.
fn head_still_unused(frame: &OutputFrame) -> Error {
    Error::usage(format!("--head-still needs a calibration in Head, but the camera is placed in {}", frame.name))
        .with_hint("give --extrinsics with `parent: Head` (what calibrate writes), or drop --head-still")
}

/// Where a run on a frame folder takes the head's angles from, for a frame on the head.
fn folder_head(
    folder: &FrameFolder,
    frame: &OutputFrame,
    args: &PerceiveArgs,
    settings: &Settings,
) -> Result<Option<HeadSource>> {
    if !frame.is_on_head() {
        if args.head_still.is_some() {
            return Err(head_still_unused(frame));
        }
        if let Some(p) = &folder.joints {
            tracing::info!(
                "{} is not used: the extrinsics place the camera in {}, not in Head",
                p.display(),
                frame.name
            );
        }
        return Ok(None);
    }
    Ok(Some(match &folder.joints {
        Some(path) => {
            if args.head_still.is_some() {
                return Err(Error::usage(format!("--head-still and {} both give the head's angles", path.display()))
                    .with_hint("drop --head-still to follow the recorded joints"));
            }
            let buffer = read_joints_csv(path, settings.frame.joints_tolerance_s)?;
            HeadSource::Joints { name: JOINTS_FILE.to_string(), buffer }
        }
        None => {
            let joints = args.head_still.unwrap_or_default();
            tracing::warn!(
                "{} has no {JOINTS_FILE}: the head is taken as still at yaw {:.1}, pitch {:.1} degrees (people in base_link are wrong wherever it moved)",
                folder.dir.display(),
                joints.yaw.to_degrees(),
                joints.pitch.to_degrees()
            );
            HeadSource::Still { joints, reason: format!("no {JOINTS_FILE}") }
        }
    }))
}

fn summary(state: &FrameState) -> String {
    let mut s = format!("{}  t={:.3}s  {} tracked", state.frame, state.stamp, state.people.len());
    if let Some(h) = &state.head {
        s.push_str(&format!("  head yaw {:.1} pitch {:.1} ({})", h.yaw_deg, h.pitch_deg, h.source));
    }
    for p in &state.people {
        let yaw = |y: Option<f32>| y.map_or("-".to_string(), |y| format!("{y:.0}"));
        let flag = |b: Option<bool>, yes: &str, no: &str| match b {
            Some(true) => yes.to_string(),
            Some(false) => no.to_string(),
            None => "?".to_string(),
        };
        s.push_str(&format!(
            "\n    #{:<3} {:.2} m  torso {:>4}  gaze {:>4}  {}{}{}",
            p.id,
            p.distance_m,
            yaw(p.torso_yaw_deg),
            yaw(p.gaze_yaw_deg),
            flag(p.robot_in_fov, "sees the robot", "does not see the robot"),
            if p.turned_away == Some(true) { ", turned away" } else { "" },
            if p.engaged { ", ENGAGED" } else { "" }
        ));
    }
    s
}

pub fn run(args: PerceiveArgs, settings: &mut Settings, out: &Output) -> Result<()> {
    if let Some(r) = args.depth_radius {
        settings.lift.radius_px = r;
    }
    if let Some(s) = args.depth_scale {
        settings.lift.depth_scale = s;
    }
    if let Some(m) = args.max_depth {
        settings.lift.max_depth_m = m;
    }
    if let Some(m) = args.max_range {
        settings.track.max_range_m = m;
    }
    if let Some(g) = args.reentry_grace {
        settings.track.reentry_grace_s = g;
    }
    if args.fps.is_nan() || args.fps <= 0.0 {
        return Err(Error::usage(format!("--fps {} must be positive", args.fps)));
    }
    if let Some(m) = args.depth_mode {
        settings.ros.depth_mode = m;
    }
    settings.validate().map_err(Error::usage)?;
    if let Some(bag) = &args.bag {
        return run_bag(bag, &args, settings, out);
    }
    let dir = args.frames.as_ref().ok_or_else(|| Error::usage("give --frames DIR or --bag FILE.bag"))?;
    let folder = FrameFolder::open(dir, args.fps)?;
    let frame = OutputFrame::for_run(args.extrinsics.as_deref(), &settings.frame)?;
    let head = folder_head(&folder, &frame, &args, settings)?;
    let params = settings.perceive_params();
    let intrinsics = folder.intrinsics;
    let mut perceiver = Perceiver::new(params, intrinsics, frame);
    let scale = settings.lift.depth_scale;

    // The work list: (frame entry, detections or None to run the network).
    let plan: Vec<_> = match &args.detections {
        Some(path) => read_detections(path)?
            .into_iter()
            .map(|r| {
                let name = r.frame.clone().expect("checked by read_detections");
                folder.check_detections_size(path, &r)?;
                let entry = folder.get(&name).cloned().ok_or_else(|| {
                    Error::input(
                        path,
                        format!("frame '{name}' has no depth image in {}", folder.dir.join("depth").display()),
                    )
                })?;
                Ok((entry.clone(), Some(r.people), r.stamp.unwrap_or(entry.stamp)))
            })
            .collect::<Result<_>>()?,
        None => folder.frames.iter().map(|f| (f.clone(), None, f.stamp)).collect(),
    };
    let mut detector = match &args.detections {
        Some(_) => None,
        None => Some(args.model.detector(settings)?),
    };
    // Depth and colour are read, and the colour preprocessed, a frame or two ahead on a
    // second thread (results in order; a bad file fails at its own frame, as before).
    let mut pre = detector.as_ref().map(|d| d.preprocessor());
    let (back, spare) = Spares::default().split();
    let want_color = detector.is_some() || args.annotate.is_some();
    let load = move |(entry, detections, stamp): (FrameEntry, Option<Vec<Person2D>>, f64)| -> Result<_> {
        let depth = DepthImage::load(&entry.depth, scale)?;
        let color = match (&entry.color, want_color) {
            (Some(path), true) => Some(read_rgb(path)?),
            _ => None,
        };
        let prepared = match (&detections, pre.as_mut(), &color) {
            (None, Some(pre), Some(image)) => Some(prepare(pre, &spare, image)),
            _ => None,
        };
        Ok((entry, detections, stamp, depth, color, prepared))
    };
    let mut frame_done = |loaded: Result<_>| -> Result<()> {
        let (entry, detections, stamp, depth, color, prepared): (
            FrameEntry,
            _,
            _,
            _,
            Option<image::RgbImage>,
            Option<_>,
        ) = loaded?;
        if let Some(image) = &color {
            folder.check_colour_size(&entry, image.dimensions())?;
        }
        let people = match (detections, detector.as_mut()) {
            (Some(people), _) => people,
            (None, Some(det)) => {
                let prepared = prepared.ok_or_else(|| {
                    Error::input(
                        folder.dir.join("color"),
                        format!("frame {} has no colour image to run the network on", entry.name),
                    )
                    .with_hint("add color/NNNNNN.jpg, or pass --detections with recorded detections")
                })?;
                let people = det.detect_prepared(&prepared);
                let _ = back.send(prepared);
                people?
            }
            (None, None) => unreachable!("a detector exists when no detections are given"),
        };
        let head_state = match &head {
            Some(source) => {
                let (joints, state) = source.at(stamp).map_err(|stale| {
                    Error::input(
                        folder.joints.as_deref().unwrap_or(&folder.dir),
                        format!("frame {} at {stamp:.3} s: {stale}", entry.name),
                    )
                    .with_hint(format!(
                        "the joints must cover every frame (within frame.joints_tolerance_s = {} s), on the clock of stamps.txt",
                        settings.frame.joints_tolerance_s
                    ))
                })?;
                perceiver.place_head(joints);
                Some(state)
            }
            None => None,
        };
        let mut state = perceiver.process(&entry.name, stamp, &people, &depth)?;
        state.head = head_state;
        if let Some(dir) = &args.annotate {
            let mut canvas = color.unwrap_or_else(|| depth_picture(&depth, settings.lift.max_depth_m));
            draw_frame(&mut canvas, &state, &intrinsics, &perceiver.frame, settings.fov.fov_deg);
            write_atomic(&canvas, &dir.join(format!("{}.png", entry.name)))?;
        }
        out.record(&state);
        out.text(summary(&state));
        Ok(())
    };
    match run_ahead(plan, AHEAD, load, |loaded| match frame_done(loaded) {
        Ok(()) => ControlFlow::Continue(()),
        Err(e) => ControlFlow::Break(e),
    }) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

fn bag_summary(s: &ReplaySummary) -> String {
    let mut text = format!(
        "{} pairs processed ({} colour, {} depth images), {} frames dropped, {} messages refused",
        s.pairs_processed, s.colour_messages, s.depth_messages, s.frames_dropped, s.messages_refused
    );
    for r in &s.refusals {
        text.push_str(&format!("\n    refused {}x: {}", r.count, r.text));
    }
    if let Some(j) = &s.joint_states {
        text.push_str(&format!("\nhead joints: {} ({} samples, {} skipped)", j.source, j.samples, j.skipped));
    }
    if let Some(p) = &s.out_bag {
        text.push_str(&format!("\nwrote {} ({} messages)", p.display(), s.messages_written));
    }
    text
}

/// `perceive --bag`: the live node's pipeline on a recorded bag.
fn run_bag(bag: &std::path::Path, args: &PerceiveArgs, settings: &mut Settings, out: &Output) -> Result<()> {
    let frame = OutputFrame::for_run(
        args.extrinsics.as_ref().or(settings.ros.extrinsics.as_ref()).map(|p| p.as_path()),
        &settings.frame,
    )?;
    if args.head_still.is_some() && !frame.is_on_head() {
        return Err(head_still_unused(&frame));
    }
    let opts = ReplayOptions {
        ros: settings.ros.clone(),
        params: settings.perceive_params(),
        frame,
        level_frame_id: settings.frame.level_frame_id.clone(),
        depth_scale: settings.lift.depth_scale,
        out_bag: args.out_bag.clone(),
        head_still: args.head_still,
        joints_tolerance_s: settings.frame.joints_tolerance_s,
    };
    let detector = args.model.detector(settings)?;
    let summary = replay(bag, &opts, Box::new(detector), &mut |p| {
        out.record(&p.state);
        out.text(summary(&p.state));
    })?;
    out.record(&serde_json::json!({ "summary": summary }));
    out.text(bag_summary(&summary));
    Ok(())
}
