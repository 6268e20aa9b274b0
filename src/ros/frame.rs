//! One camera frame through the pipeline, from ROS messages to ROS messages: the colour and
//! depth images of a pair with the latest camera_info (and, for unaligned depth, the depth
//! camera_info and the depth-to-colour extrinsics) become a [`FrameState`] and its
//! [`FrameMessages`]. Shared by the live node and the bag replay (`perceive --bag`), so both
//! give the same people for the same messages.
//!
//! With a calibration in `Head` the camera's pose in `base_link` is set for each pair from the
//! head's angles at the colour image's stamp ([`Camera::head`]); a pair whose angles are stale
//! or missing is refused (said once, counted) rather than placed with an old head pose.

use std::time::{Duration, Instant};

use super::image::{stamp_secs, to_depth, to_intrinsics, to_isometry, to_rgb};
use super::msgs::{realsense2_camera, sensor_msgs};
use super::publish::{FrameMessages, MarkerStyle, frame_messages};
use super::publish::{header, transform};
use super::settings::{DepthMode, RosSettings};
use crate::error::Result;
use crate::perception::Person2D;
use crate::perception::frames::OutputFrame;
use crate::perception::joints::{HeadSource, HeadState};
use crate::perception::pipeline::{FrameState, PerceiveParams, Perceiver};
use crate::perception::register::Registered;

/// Runs the pose network on a colour image.
pub trait Detect: Send {
    fn detect(&mut self, image: &image::RgbImage) -> Result<Vec<Person2D>>;
}

impl Detect for crate::perception::model::Detector {
    fn detect(&mut self, image: &image::RgbImage) -> Result<Vec<Person2D>> {
        crate::perception::model::Detector::detect(self, image)
    }
}

/// The latest calibration messages.
#[derive(Clone, Debug, Default)]
pub struct Camera {
    pub colour_info: Option<sensor_msgs::CameraInfo>,
    pub depth_info: Option<sensor_msgs::CameraInfo>,
    pub extrinsics: Option<realsense2_camera::Extrinsics>,
    /// The accelerometer's reading, averaged, in its optical frame (m/s^2).
    pub accel: Option<[f32; 3]>,
    /// The head's angles over time (a camera on the head only).
    pub head: Option<HeadSource>,
}

impl Camera {
    /// Adds an accelerometer sample to the running average (a time constant of some 20
    /// samples: the camera's vibration averages out, a head that tilts is followed).
    pub fn add_accel(&mut self, m: &sensor_msgs::Imu) {
        let a = &m.linear_acceleration;
        let sample = [a.x as f32, a.y as f32, a.z as f32];
        if !sample.iter().all(|v| v.is_finite()) {
            return;
        }
        self.accel = Some(match self.accel {
            None => sample,
            Some(mean) => std::array::from_fn(|i| mean[i] + 0.05 * (sample[i] - mean[i])),
        });
    }
}

/// The resolved input topic names, for messages that name them.
#[derive(Clone, Debug)]
pub struct InputTopics {
    pub colour: String,
    pub colour_info: String,
    pub depth: String,
    pub depth_info: String,
    pub extrinsics: String,
    /// The head's joints (sensor_msgs/JointState), read with a calibration in Head.
    pub joint_states: String,
}

/// Why a frame was not processed; `kind` groups repeats (each kind is said once).
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    pub kind: &'static str,
    pub text: String,
}

/// A processed frame.
pub struct Processed {
    pub state: FrameState,
    pub messages: FrameMessages,
    /// The time the pose network took.
    pub network: Duration,
}

/// The pipeline with its state (the tracker) between frames.
pub struct FrameProcessor {
    params: PerceiveParams,
    frame: OutputFrame,
    depth_mode: DepthMode,
    depth_scale: f32,
    topics: InputTopics,
    detector: Box<dyn Detect>,
    perceiver: Option<Perceiver>,
    style: MarkerStyle,
    /// Level the output frame by the accelerometer, as the frame of this name.
    level_by_accel: Option<String>,
}

fn refuse<T>(kind: &'static str, text: String) -> std::result::Result<T, Refusal> {
    Err(Refusal { kind, text })
}

/// Refuses an image whose size is not its camera_info's.
fn check_size(
    kind: &'static str,
    image: (&str, &sensor_msgs::Image),
    info: (&str, &crate::perception::camera::Intrinsics),
) -> std::result::Result<(), Refusal> {
    let ((topic, m), (info_topic, i)) = (image, info);
    if (m.width, m.height) == (i.width, i.height) {
        return Ok(());
    }
    refuse(kind, format!("{topic} is {}x{} but {info_topic} says {}x{}", m.width, m.height, i.width, i.height))
}

impl FrameProcessor {
    /// The pipeline of the `[ros]` settings `ros` (depth mode, marker style) with these
    /// stages' parameters, output frame and depth scale, reading `topics`.
    pub fn new(
        ros: &RosSettings,
        params: PerceiveParams,
        frame: OutputFrame,
        depth_scale: f32,
        topics: InputTopics,
        detector: Box<dyn Detect>,
    ) -> Self {
        let style = MarkerStyle {
            arrow_length_m: ros.marker_arrow_m,
            fov_radius_m: ros.marker_fov_radius_m,
            fov_deg: params.fov.fov_deg,
        };
        let depth_mode = ros.depth_mode;
        FrameProcessor {
            params,
            frame,
            depth_mode,
            depth_scale,
            topics,
            detector,
            perceiver: None,
            style,
            level_by_accel: None,
        }
    }

    /// Reports people in a level frame named `name`, from the camera's accelerometer
    /// ([`Camera::accel`]), while it reads at rest; in `camera_link` until it has.
    pub fn level_by_accel(mut self, name: &str) -> Self {
        self.level_by_accel = Some(name.to_string());
        self
    }

    /// The output frame for this frame's accelerometer reading; a reading that is not at rest
    /// (the head moving) keeps the frame in use, so the tracks are kept too.
    fn output_frame(&self, camera: &Camera) -> OutputFrame {
        let levelled = match (&self.level_by_accel, camera.accel) {
            (Some(name), Some(a)) => OutputFrame::levelled(a, name).ok(),
            _ => None,
        };
        levelled.or_else(|| self.perceiver.as_ref().map(|p| p.frame.clone())).unwrap_or_else(|| self.frame.clone())
    }

    /// The head's angles at `stamp` for a frame on the head; a refusal when they are stale.
    fn head_at(
        &self,
        frame: &OutputFrame,
        camera: &Camera,
        stamp: f64,
    ) -> std::result::Result<Option<(crate::perception::head::HeadJoints, HeadState)>, Refusal> {
        if !frame.is_on_head() {
            return Ok(None);
        }
        let topic = &self.topics.joint_states;
        let Some(source) = &camera.head else {
            return refuse("no-joints", format!("the calibration is in Head but {topic} is not read"));
        };
        match source.at(stamp) {
            Ok(found) => Ok(Some(found)),
            Err(stale) => refuse(
                "stale-joints",
                format!(
                    "no fresh head angles on {topic} for the image at {stamp:.3}: {stale}; frames are not placed in base_link with an old head pose (is naoqi_driver publishing {topic}?)"
                ),
            ),
        }
    }

    /// The depth camera and extrinsics of unaligned depth, checked against the image.
    fn unaligned(
        &self,
        depth: &sensor_msgs::Image,
        camera: &Camera,
    ) -> std::result::Result<Option<(crate::perception::camera::Intrinsics, nalgebra::Isometry3<f32>)>, Refusal> {
        let t = &self.topics;
        if self.depth_mode == DepthMode::Aligned {
            return Ok(None);
        }
        let (Some(info), Some(ext)) = (&camera.depth_info, &camera.extrinsics) else {
            return refuse(
                "no-extrinsics",
                format!("unaligned depth needs {} and {} (latched by the driver)", t.depth_info, t.extrinsics),
            );
        };
        let di = to_intrinsics(info).or_else(|e| refuse("bad-depth-info", format!("{}: {e}", t.depth_info)))?;
        let iso = to_isometry(ext).or_else(|e| refuse("bad-extrinsics", format!("{}: {e}", t.extrinsics)))?;
        check_size("depth-size", (&t.depth, depth), (&t.depth_info, &di))?;
        Ok(Some((di, iso)))
    }

    /// Processes one colour/depth pair.
    pub fn process(
        &mut self,
        colour: &sensor_msgs::Image,
        depth: &sensor_msgs::Image,
        camera: &Camera,
    ) -> std::result::Result<Processed, Refusal> {
        let t = &self.topics;
        let Some(info) = &camera.colour_info else {
            return refuse("no-info", format!("no camera_info on {} yet: frames wait for it", t.colour_info));
        };
        let intrinsics = to_intrinsics(info).or_else(|e| refuse("bad-info", format!("{}: {e}", t.colour_info)))?;
        check_size("colour-size", (&t.colour, colour), (&t.colour_info, &intrinsics))?;
        let rgb = to_rgb(colour).or_else(|e| refuse("colour", format!("{}: {e}", t.colour)))?;
        let depth_image =
            to_depth(depth, self.depth_scale).or_else(|e| refuse("depth", format!("{}: {e}", t.depth)))?;
        if self.depth_mode == DepthMode::Aligned && (depth.width, depth.height) != (colour.width, colour.height) {
            return refuse(
                "depth-size",
                format!(
                    "{} is {}x{} but the colour image is {}x{}: it is not aligned (set ros.depth_mode = \"unaligned\", or launch realsense2_camera with align_depth:=true)",
                    t.depth, depth.width, depth.height, colour.width, colour.height
                ),
            );
        }
        let unaligned = self.unaligned(depth, camera)?;
        let stamp = stamp_secs(&colour.header);
        let mut frame = self.output_frame(camera);
        let head = self.head_at(&frame, camera, stamp)?;
        if let Some((joints, _)) = &head {
            frame.set_head(*joints);
        }
        let started = Instant::now();
        let people =
            self.detector.detect(&rgb).or_else(|e| refuse("detect", format!("the pose network failed: {e}")))?;
        let network = started.elapsed();
        let perceiver = match &mut self.perceiver {
            Some(p) if p.intrinsics == intrinsics && p.frame.name == frame.name => p,
            slot => slot.insert(Perceiver::new(self.params.clone(), intrinsics, frame.clone())),
        };
        // The head tilts or turns: the level frame follows the accelerometer, a frame on the
        // head its joints; the tracks stay.
        perceiver.frame = frame.clone();
        let name = format!("{}.{:09}", colour.header.stamp.secs as u32, colour.header.stamp.nsecs);
        let state = match &unaligned {
            None => perceiver.process_lookup(&name, stamp, &people, &depth_image),
            Some((di, iso)) => {
                let lookup = Registered {
                    depth: &depth_image,
                    depth_intrinsics: di,
                    colour_intrinsics: &intrinsics,
                    depth_to_colour: iso,
                };
                perceiver.process_lookup(&name, stamp, &people, &lookup)
            }
        };
        let mut state = state;
        state.head = head.map(|(_, s)| s);
        let mut messages = frame_messages(&state, &colour.header.stamp, (colour.width, colour.height), &self.style);
        if self.level_by_accel.is_some() && !frame.is_camera_link() {
            // Where the level frame is, for RViz and tf: under camera_link, rotated only.
            let h = header(&colour.header.stamp, "camera_link");
            let rotation = frame.camera_pose.rotation.inverse();
            messages.tf.transforms.push(transform(&h, frame.name.clone(), &nalgebra::Vector3::zeros(), &rotation));
        }
        Ok(Processed { state, messages, network })
    }
}
