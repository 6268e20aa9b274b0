//! Live views (`calibrate --ros`): colour images, their camera_info and naoqi_driver's
//! `/joint_states` from a ROS master, a view taken whenever the head has settled.
//!
//! - [`inbox`]: what the subscriber tasks file (the joint log, the newest images) and the
//!   choice of an image whose settling window the joint log covers;
//! - [`drive`]: `--drive`, the head commanded through the plan's poses on naoqi_driver's
//!   `/joint_angles` (`naoqi_bridge_msgs/JointAnglesWithSpeed`), one view per reached pose;
//! - [`manual`]: `--manual`, the technician moves the head; a view whenever it has settled at a
//!   pose far enough from those taken.
//!
//! Each chosen image is measured by the same [`Measurer`] as the offline modes; the caller
//! solves and reports. The session runs on its own tokio runtime: subscriber tasks file
//! messages, the collection loop (on the calling thread) decides, detects and commands.

pub mod drive;
pub mod inbox;
pub mod manual;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use image::GrayImage;
use roslibrust::ros1::NodeHandle;
use serde::Serialize;

use self::inbox::Inbox;
use super::measure::{DepthMm, Measurer, size_mismatch};
use super::solve::Measured;
use super::views::{JointSample, Settling};
use crate::error::{Error, Result};
use crate::perception::camera::Intrinsics;
use crate::perception::head::HeadJoints;
use crate::ros::msgs::sensor_msgs;

/// naoqi_driver's joint-angle command topic (`TeleopSubscriber`, an absolute name).
pub const JOINT_ANGLES_TOPIC: &str = "/joint_angles";
/// A depth image belongs to a colour image stamped this close, seconds.
pub const DEPTH_SLOP_S: f64 = 0.02;

/// The topics of a live session, resolved.
#[derive(Clone, Debug)]
pub struct LiveTopics {
    pub color: String,
    pub camera_info: String,
    /// Depth aligned to colour (optional: without it the depth check is skipped).
    pub depth: String,
    pub joint_states: String,
    pub joint_angles: String,
}

/// How the head gets to its poses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// Commanded on `/joint_angles` at this fraction of the joints' top speed.
    Drive { speed: f64 },
    /// Moved by hand, with the head's stiffness off.
    Manual,
}

#[derive(Clone, Debug)]
pub struct LiveOptions {
    pub master_uri: String,
    pub node_name: String,
    pub topics: LiveTopics,
    pub mode: Mode,
    /// The poses to take views at (`solve::plan`).
    pub plan: Vec<HeadJoints>,
    pub views_needed: usize,
    pub settling: Settling,
    /// How long to wait for each input's first message, for a silent input, and (driving) for
    /// the head to reach and settle at a pose, seconds.
    pub timeout_s: f64,
    /// Driving: how close to the commanded angles the head must come, radians.
    pub reach_rad: f64,
    /// By hand: how far (the head's rotation, degrees) a pose must be from those already tried.
    pub min_step_deg: f64,
    /// By hand: how long the session may take before it stops with the views so far, seconds.
    pub manual_limit_s: f64,
}

/// A view taken live, with what a views folder needs to solve it again.
pub struct LiveView {
    pub name: String,
    pub stamp: f64,
    pub gray: GrayImage,
    pub joints: HeadJoints,
    pub depth: Option<DepthMm>,
    /// The joint samples around the stamp (the settling window and a little more).
    pub samples: Vec<JointSample>,
}

/// What a session collected.
pub struct Collected {
    pub info: sensor_msgs::CameraInfo,
    pub intrinsics: Intrinsics,
    pub used: Vec<Measured>,
    pub views: Vec<LiveView>,
    /// Images measured and not used, and poses skipped, with why.
    pub rejected: Vec<(String, String)>,
    /// Images decoded and measured.
    pub measured: usize,
    /// Stopped by SIGINT/SIGTERM before enough views.
    pub interrupted: bool,
    /// By hand: stopped at the session's time limit before enough views.
    pub timed_out: bool,
}

/// What the session tells the technician as it goes.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    Connected {
        master: String,
    },
    Inputs {
        color: String,
        camera_info: String,
        joint_states: String,
        /// The depth topic, when it was heard.
        depth: Option<String>,
        width: u32,
        height: u32,
    },
    /// Manual mode: what to do.
    Instructions {
        text: String,
    },
    /// Manual mode: the next plan pose not yet covered.
    Suggest {
        yaw_deg: f64,
        pitch_deg: f64,
    },
    /// Drive mode: pose `index` (1-based) of `of` commanded.
    Pose {
        index: usize,
        of: usize,
        yaw_deg: f64,
        pitch_deg: f64,
    },
    PoseSkipped {
        index: usize,
        yaw_deg: f64,
        pitch_deg: f64,
        reason: String,
    },
    View {
        name: String,
        yaw_deg: f64,
        pitch_deg: f64,
        used: bool,
        reason: Option<String>,
        good: usize,
        needed: usize,
    },
    Interrupted {
        good: usize,
        needed: usize,
    },
    /// By hand: the session's time limit came before enough views.
    TimedOut {
        minutes: f64,
        good: usize,
        needed: usize,
    },
}

/// The collection loop's state, shared by both modes.
pub struct Collector<'a> {
    pub opts: &'a LiveOptions,
    inbox: Arc<Mutex<Inbox>>,
    measurer: &'a mut Measurer,
    stop: &'a AtomicBool,
    on_event: &'a mut dyn FnMut(&Event),
    pub out: Collected,
}

impl Collector<'_> {
    pub fn inbox(&self) -> std::sync::MutexGuard<'_, Inbox> {
        self.inbox.lock().expect("no task panics holding the inbox")
    }

    pub fn good(&self) -> usize {
        self.out.used.len()
    }

    pub fn done(&self) -> bool {
        self.good() >= self.opts.views_needed
    }

    /// SIGINT or SIGTERM arrived.
    pub fn stopped(&mut self) -> bool {
        let s = self.stop.load(Ordering::Relaxed);
        if s && !self.out.interrupted {
            self.out.interrupted = true;
            self.event(Event::Interrupted { good: self.good(), needed: self.opts.views_needed });
        }
        s
    }

    pub fn event(&mut self, e: Event) {
        (self.on_event)(&e);
    }

    /// An error when an input has gone silent for the timeout.
    pub fn check_inputs(&self) -> Result<()> {
        let heard = self.inbox().heard;
        let limit = Duration::from_secs_f64(self.opts.timeout_s);
        let t = &self.opts.topics;
        for (what, topic, at) in
            [("colour images", &t.color, heard.image), ("joint states", &t.joint_states, heard.joints)]
        {
            if at.is_some_and(|a| a.elapsed() > limit) {
                return Err(Error::input(
                    topic,
                    format!("the {what} stopped: no message for {:.0} s", self.opts.timeout_s),
                )
                .with_hint(format!("check the publisher (`rostopic hz {topic}`)")));
            }
        }
        Ok(())
    }

    /// Decodes and measures the image `msg` (stamped `stamp`, the head settled at `joints`);
    /// a used view is kept, a rejected one said. `label` names it in the rejection.
    pub fn try_view(&mut self, label: &str, stamp: f64, msg: &sensor_msgs::Image, joints: HeadJoints) -> Result<bool> {
        let topic = self.opts.topics.color.clone();
        let gray = crate::ros::image::to_gray(msg).map_err(|e| Error::input(&topic, e))?;
        if let Some(why) = size_mismatch(&gray, &self.out.intrinsics) {
            return Err(Error::input(&topic, format!("an image of {why}"))
                .with_hint(format!("the camera_info must be the colour stream's ({})", self.opts.topics.camera_info)));
        }
        self.out.measured += 1;
        let name = format!("{:06}", self.out.used.len());
        let intr = self.out.intrinsics;
        let depth = self
            .inbox()
            .depth_near(stamp, DEPTH_SLOP_S)
            .map(crate::ros::image::to_depth_u16)
            .and_then(|d| {
                d.map_err(|e| tracing::warn!("{}: {e} (the depth check skips it)", self.opts.topics.depth)).ok()
            })
            .filter(|d| d.dimensions() == (intr.width, intr.height));
        let result = self.measurer.measure(&name, joints, &gray, depth.as_ref(), &intr);
        let (used, reason) = match result {
            Ok(m) => {
                let samples = self.inbox().samples_around(stamp, self.opts.settling.window_s + 0.05);
                self.out.used.push(m);
                self.out.views.push(LiveView { name: name.clone(), stamp, gray, joints, depth, samples });
                (true, None)
            }
            Err(why) => {
                self.out.rejected.push((label.to_string(), why.clone()));
                (false, Some(why))
            }
        };
        self.event(Event::View {
            name: if used { name } else { label.to_string() },
            yaw_deg: joints.yaw.to_degrees(),
            pitch_deg: joints.pitch.to_degrees(),
            used,
            reason,
            good: self.good(),
            needed: self.opts.views_needed,
        });
        Ok(used)
    }
}

/// Runs a live session until enough views are collected (or the plan ends, or a signal
/// sets `stop`).
pub fn collect(
    opts: &LiveOptions,
    measurer: &mut Measurer,
    stop: &AtomicBool,
    on_event: &mut dyn FnMut(&Event),
) -> Result<Collected> {
    crate::ros::block_on("the ROS session", session(opts, measurer, stop, on_event))
}

fn no_master(uri: &str, why: impl std::fmt::Display) -> Error {
    Error::usage(format!("the ROS master at {uri} does not answer ({why})")).with_hint(
        "is roscore (or naoqi_driver's launch) running? pass --master http://HOST:11311 or set ROS_MASTER_URI",
    )
}

async fn session(
    opts: &LiveOptions,
    measurer: &mut Measurer,
    stop: &AtomicBool,
    on_event: &mut dyn FnMut(&Event),
) -> Result<Collected> {
    let limit = Duration::from_secs_f64(opts.timeout_s);
    let nh = match tokio::time::timeout(limit, NodeHandle::new(&opts.master_uri, &opts.node_name)).await {
        Ok(Ok(nh)) => nh,
        Ok(Err(e)) => return Err(no_master(&opts.master_uri, e)),
        Err(_) => return Err(no_master(&opts.master_uri, format!("no answer within {:.0} s", opts.timeout_s))),
    };
    on_event(&Event::Connected { master: opts.master_uri.clone() });
    let inbox = Arc::new(Mutex::new(Inbox::default()));
    let t = &opts.topics;
    let tasks = vec![
        file_into(&nh, &t.color, 2, &inbox, |b, m, at| b.file_image(m, at)).await?,
        file_into(&nh, &t.depth, 2, &inbox, |b, m, at| b.file_depth(m, at)).await?,
        file_into(&nh, &t.camera_info, 1, &inbox, |b, m, at| b.file_info(m, at)).await?,
        file_into(&nh, &t.joint_states, 100, &inbox, |b, m: sensor_msgs::JointState, at| {
            let _ = b.file_joints(&m, at);
        })
        .await?,
    ];
    let publisher = match opts.mode {
        Mode::Drive { .. } => Some(drive::advertise(&nh, &t.joint_angles).await?),
        Mode::Manual => None,
    };
    let result = async {
        let (info, intrinsics) = wait_for_inputs(opts, &inbox, stop).await?;
        let depth_heard = inbox.lock().expect("no task panics holding the inbox").heard.depth.is_some();
        on_event(&Event::Inputs {
            color: t.color.clone(),
            camera_info: t.camera_info.clone(),
            joint_states: t.joint_states.clone(),
            depth: depth_heard.then(|| t.depth.clone()),
            width: intrinsics.width,
            height: intrinsics.height,
        });
        let mut c = Collector {
            opts,
            inbox: inbox.clone(),
            measurer,
            stop,
            on_event,
            out: Collected {
                info,
                intrinsics,
                used: Vec::new(),
                views: Vec::new(),
                rejected: Vec::new(),
                measured: 0,
                interrupted: false,
                timed_out: false,
            },
        };
        match (opts.mode, publisher) {
            (Mode::Drive { speed }, Some(p)) => drive::run(&mut c, &p, speed).await?,
            _ => manual::run(&mut c).await?,
        }
        Ok(c.out)
    }
    .await;
    for task in tasks {
        task.abort();
    }
    drop(nh);
    result
}

/// Subscribes to `topic`; a task files each message into the inbox with `file`.
async fn file_into<T: roslibrust::RosMessageType>(
    nh: &NodeHandle,
    topic: &str,
    queue: usize,
    inbox: &Arc<Mutex<Inbox>>,
    file: fn(&mut Inbox, T, Instant),
) -> Result<tokio::task::JoinHandle<()>> {
    let mut sub = nh.subscribe::<T>(topic, queue).await.map_err(|e| {
        Error::runtime(format!("subscribing to {topic}"), e.to_string())
            .with_hint("check the ROS master and the topic names (`rostopic list`)")
    })?;
    let inbox = inbox.clone();
    Ok(tokio::spawn(async move {
        while let Some(m) = sub.next().await {
            if let Ok(m) = m {
                file(&mut inbox.lock().expect("no task panics holding the inbox"), m, Instant::now());
            }
        }
    }))
}

/// Waits for a message on each input; an error names the silent topics. A SIGINT while
/// waiting is an error too (nothing was collected).
async fn wait_for_inputs(
    opts: &LiveOptions,
    inbox: &Mutex<Inbox>,
    stop: &AtomicBool,
) -> Result<(sensor_msgs::CameraInfo, Intrinsics)> {
    let start = Instant::now();
    let t = &opts.topics;
    loop {
        let (info, heard, refused, why, have_joints) = {
            let b = inbox.lock().expect("no task panics holding the inbox");
            (b.info.clone(), b.heard, b.joints_refused, b.joints_refused_why.clone(), b.newest_joints().is_some())
        };
        if let (Some(info), Some(_), true) = (&info, heard.image, have_joints) {
            let intr = crate::ros::image::to_intrinsics(info).map_err(|e| {
                Error::input(&t.camera_info, e).with_hint("the colour camera_info must carry the calibrated K")
            })?;
            return Ok((info.clone(), intr));
        }
        if stop.load(Ordering::Relaxed) {
            return Err(Error::runtime("calibrate --ros", "interrupted while waiting for the inputs"));
        }
        if start.elapsed().as_secs_f64() > opts.timeout_s {
            let mut silent = Vec::new();
            if heard.image.is_none() {
                silent.push(format!("{} (the colour images: is realsense2_camera running?)", t.color));
            }
            if info.is_none() {
                silent.push(format!("{} (the colour camera_info)", t.camera_info));
            }
            if heard.joints.is_none() {
                silent.push(format!("{} (the head joints: is naoqi_driver running?)", t.joint_states));
            } else if !have_joints {
                silent.push(format!(
                    "{} ({refused} messages, none usable: {})",
                    t.joint_states,
                    why.unwrap_or_default()
                ));
            }
            return Err(Error::input(
                &opts.master_uri,
                format!("no message within {:.0} s on {}", opts.timeout_s, silent.join(", ")),
            )
            .with_hint("check the topics with `rostopic list` and `rostopic hz TOPIC`; the camera topics follow [ros] in the settings and ROS_NAMESPACE"));
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Whether two head poses differ by less than `tol_rad` in each joint.
pub fn near(a: HeadJoints, b: HeadJoints, tol_rad: f64) -> bool {
    (a.yaw - b.yaw).abs() <= tol_rad && (a.pitch - b.pitch).abs() <= tol_rad
}

/// `"HeadYaw +12.0, HeadPitch -7.0 deg"`.
pub fn pose_text(j: HeadJoints) -> String {
    format!("HeadYaw {:+.1}, HeadPitch {:+.1} deg", j.yaw.to_degrees(), j.pitch.to_degrees())
}
