//! Views from a recorded ROS1 bag (`calibrate --bag FILE`): the colour images, the colour
//! camera_info, the aligned depth (optional) and naoqi_driver's `/joint_states`. Colour frames
//! are kept when the head had settled around their stamp ([`super::views::settle`]), at most one
//! per `min_interval_s`; depth is paired by the nearest stamp within 20 ms.

use std::path::Path;

use image::{GrayImage, ImageBuffer, Luma};
use roslibrust::RosMessageType;

use super::views::{JointSample, Settling, settle};
use crate::bag::{Bag, RawMessage};
use crate::error::{Error, Result};
use crate::perception::camera::Intrinsics;
use crate::perception::head::{HEAD_PITCH_JOINT, HEAD_YAW_JOINT, HeadJoints};
use crate::ros::msgs::sensor_msgs;

/// The topics read.
#[derive(Clone, Debug)]
pub struct BagTopics {
    pub color: String,
    pub camera_info: String,
    pub depth: String,
    pub joints: String,
}

/// One kept colour frame.
pub struct BagFrame {
    pub name: String,
    pub stamp: f64,
    pub gray: GrayImage,
    pub depth: Option<ImageBuffer<Luma<u16>, Vec<u16>>>,
}

pub struct BagViews {
    pub intrinsics: Intrinsics,
    pub joints: Vec<JointSample>,
    pub frames: Vec<BagFrame>,
    /// Colour frames skipped because the head was moving (or the joint log did not cover them).
    pub unsettled: usize,
}

fn decode<T: RosMessageType>(path: &Path, m: &RawMessage) -> Result<T> {
    roslibrust_serde_rosmsg::from_slice_known_length::<T>(&m.data, m.data.len() as u32).map_err(|e| {
        Error::input(
            path,
            format!("the message on {} does not decode as {}: {e}", m.topic, T::DESCRIPTION.ros_type_name),
        )
    })
}

fn stamp_of(h: &crate::ros::msgs::std_msgs::Header, m: &RawMessage) -> f64 {
    let s = h.stamp.secs as f64 + h.stamp.nsecs as f64 * 1e-9;
    if s > 0.0 { s } else { m.time.as_f64() }
}

/// Reads the views of a bag.
pub fn read(path: &Path, topics: &BagTopics, settling: Settling, min_interval_s: f64) -> Result<BagViews> {
    let bag = Bag::open(path)?;
    let have: Vec<&str> = bag.connections().iter().map(|c| c.topic.as_str()).collect();
    for (what, t) in [("colour", &topics.color), ("camera_info", &topics.camera_info), ("joint states", &topics.joints)]
    {
        if !have.contains(&t.as_str()) {
            return Err(Error::input(
                path,
                format!("the bag has no {what} topic {t} (its topics: {})", have.join(", ")),
            )
            .with_hint(
                "name the topics with --color-topic, --info-topic, --joints-topic (`pepper-kit bag info` lists them)",
            ));
        }
    }
    // Pass 1: the joint log and the camera_info.
    let mut joints = Vec::new();
    let mut intrinsics = None;
    for m in bag.messages(&[topics.joints.as_str(), topics.camera_info.as_str()]) {
        let m = m?;
        if m.topic == topics.joints {
            let js: sensor_msgs::JointState = decode(path, &m)?;
            let idx = |n: &str| js.name.iter().position(|x| x == n).and_then(|i| js.position.get(i).copied());
            if let (Some(yaw), Some(pitch)) = (idx(HEAD_YAW_JOINT), idx(HEAD_PITCH_JOINT)) {
                joints.push(JointSample { stamp: stamp_of(&js.header, &m), joints: HeadJoints { yaw, pitch } });
            }
        } else if intrinsics.is_none() {
            let info: sensor_msgs::CameraInfo = decode(path, &m)?;
            intrinsics = Some(
                crate::ros::image::to_intrinsics(&info)
                    .map_err(|e| Error::input(path, format!("{}: {e}", topics.camera_info)))?,
            );
        }
    }
    let Some(intrinsics) = intrinsics else {
        return Err(Error::input(path, format!("no message on {}", topics.camera_info)));
    };
    if joints.is_empty() {
        return Err(Error::input(path, format!("no HeadYaw/HeadPitch in the messages on {}", topics.joints))
            .with_hint("record naoqi_driver's /joint_states together with the camera"));
    }
    // Pass 2: settled colour frames, thinned.
    let mut frames: Vec<BagFrame> = Vec::new();
    let mut unsettled = 0;
    for m in bag.messages(&[topics.color.as_str()]) {
        let m = m?;
        let img: sensor_msgs::Image = decode(path, &m)?;
        let stamp = stamp_of(&img.header, &m);
        if settle(&joints, stamp, settling).is_err() {
            unsettled += 1;
            continue;
        }
        if frames.last().is_some_and(|f| stamp - f.stamp < min_interval_s) {
            continue;
        }
        let gray =
            crate::ros::image::to_gray(&img).map_err(|e| Error::input(path, format!("{}: {e}", topics.color)))?;
        frames.push(BagFrame { name: format!("{:06}@{stamp:.3}", frames.len()), stamp, gray, depth: None });
    }
    // Pass 3: the nearest depth image of each kept frame.
    if have.contains(&topics.depth.as_str()) {
        for m in bag.messages(&[topics.depth.as_str()]) {
            let m = m?;
            let img: sensor_msgs::Image = decode(path, &m)?;
            let stamp = stamp_of(&img.header, &m);
            if let Some(f) = frames.iter_mut().find(|f| (f.stamp - stamp).abs() < 0.02 && f.depth.is_none()) {
                f.depth = crate::ros::image::to_depth_u16(&img).ok();
            }
        }
    }
    Ok(BagViews { intrinsics, joints, frames, unsettled })
}
