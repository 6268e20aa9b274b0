//! A frame folder (the offline format of `perceive --frames`, with colour images) as a ROS bag
//! of the topics realsense2_camera publishes with `align_depth:=true`: colour (`rgb8`), aligned
//! depth (`16UC1` millimetres, or `32FC1` metres) and both camera_infos, so a recording can be
//! replayed with `rosbag play` into `pepper-kit run` or any other node.

use std::path::Path;

use roslibrust::RosMessageType;
use roslibrust::codegen::integral_types::Time;

use super::msgs::{sensor_msgs, std_msgs};
use super::replay::encode;
use crate::bag::{self, BagWriter};
use crate::error::{Error, Result};
use crate::perception::camera::{Distortion, Intrinsics};
use crate::perception::depth::{DepthData, DepthImage};
use crate::recording::FrameFolder;

/// How the bag is laid out.
#[derive(Clone, Debug)]
pub struct FromFrames {
    /// The topic prefix (`/camera`).
    pub prefix: String,
    /// Write each frame this many times (a one-frame sample becomes a stream).
    pub repeat: usize,
    pub fps: f64,
    /// The bag's first stamp, seconds.
    pub start: f64,
    /// `32FC1` metres instead of `16UC1` millimetres.
    pub float_depth: bool,
}

fn time(stamp: f64) -> Time {
    Time { secs: stamp.floor() as i32, nsecs: ((stamp - stamp.floor()) * 1e9).round().min(999_999_999.0) as i32 }
}

fn camera_info(i: &Intrinsics, header: &std_msgs::Header) -> sensor_msgs::CameraInfo {
    let (model, d) = match i.distortion {
        Distortion::None => ("plumb_bob", vec![0.0; 5]),
        Distortion::BrownConrady(c) => ("plumb_bob", c.iter().map(|v| *v as f64).collect()),
        Distortion::InverseBrownConrady(c) => ("inverse_brown_conrady", c.iter().map(|v| *v as f64).collect()),
        Distortion::KannalaBrandt4(c) => ("equidistant", c.iter().map(|v| *v as f64).collect()),
        Distortion::FTheta(w) => ("ftheta", vec![w as f64]),
    };
    let (fx, fy, cx, cy) = (i.fx as f64, i.fy as f64, i.ppx as f64, i.ppy as f64);
    sensor_msgs::CameraInfo {
        header: header.clone(),
        height: i.height,
        width: i.width,
        distortion_model: model.into(),
        D: d,
        K: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        ..Default::default()
    }
}

fn depth_message(depth: &DepthImage, float: bool, header: &std_msgs::Header) -> sensor_msgs::Image {
    let metres = |x, y| depth.metres(x, y).unwrap_or(0.0);
    let pixels = (0..depth.height).flat_map(|y| (0..depth.width).map(move |x| (x, y)));
    let (encoding, bpp, data): (&str, u32, Vec<u8>) = match (&depth.data, float) {
        (DepthData::U16 { data, scale }, false) if (*scale - 0.001).abs() < 1e-9 => {
            ("16UC1", 2, data.iter().flat_map(|v| v.to_le_bytes()).collect())
        }
        (_, false) => {
            ("16UC1", 2, pixels.flat_map(|(x, y)| ((metres(x, y) * 1000.0).round() as u16).to_le_bytes()).collect())
        }
        (_, true) => ("32FC1", 4, pixels.flat_map(|(x, y)| metres(x, y).to_le_bytes()).collect()),
    };
    sensor_msgs::Image {
        header: header.clone(),
        height: depth.height,
        width: depth.width,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: depth.width * bpp,
        data,
    }
}

/// Writes the bag; returns the number of frames written.
pub fn write(folder: &FrameFolder, out: &Path, opts: &FromFrames, depth_scale: f32) -> Result<usize> {
    let frames: Vec<_> = folder.frames.iter().filter(|f| f.color.is_some()).collect();
    if frames.is_empty() {
        return Err(Error::input(folder.dir.join("color"), "no colour frames (color/NNNNNN.jpg or .png)")
            .with_hint("a bag for `pepper-kit run` needs colour images; the depth-only recordings replay with `perceive --detections`"));
    }
    let p = opts.prefix.trim_end_matches('/');
    let mut bag = BagWriter::create(out)?;
    let conn = |bag: &mut BagWriter, topic: String, d: &roslibrust::MessageDescriptor| {
        bag.add_connection(&topic, d.ros_type_name, d.md5sum, d.definition)
    };
    let image_d = &sensor_msgs::Image::DESCRIPTION;
    let info_d = &sensor_msgs::CameraInfo::DESCRIPTION;
    let colour = conn(&mut bag, format!("{p}/color/image_raw"), image_d);
    let colour_info = conn(&mut bag, format!("{p}/color/camera_info"), info_d);
    let depth = conn(&mut bag, format!("{p}/aligned_depth_to_color/image_raw"), image_d);
    let depth_info = conn(&mut bag, format!("{p}/aligned_depth_to_color/camera_info"), info_d);
    let mut n = 0;
    for (i, entry) in frames.iter().cycle().take(frames.len() * opts.repeat.max(1)).enumerate() {
        let stamp = opts.start + i as f64 / opts.fps;
        let colour_header =
            std_msgs::Header { seq: i as u32, stamp: time(stamp), frame_id: "camera_color_optical_frame".into() };
        // The bag time is the stamp.
        let t = bag::Time::new(colour_header.stamp.secs as u32, colour_header.stamp.nsecs as u32);
        let rgb = crate::cli::images::read_rgb(entry.color.as_deref().expect("filtered above"))?;
        if (rgb.width(), rgb.height()) != (folder.intrinsics.width, folder.intrinsics.height) {
            return Err(Error::input(
                entry.color.as_deref().expect("filtered above"),
                format!(
                    "the image is {}x{} but camera_info.yaml says {}x{}",
                    rgb.width(),
                    rgb.height(),
                    folder.intrinsics.width,
                    folder.intrinsics.height
                ),
            ));
        }
        let d = DepthImage::load(&entry.depth, depth_scale)?;
        let colour_msg = sensor_msgs::Image {
            header: colour_header.clone(),
            height: rgb.height(),
            width: rgb.width(),
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: rgb.width() * 3,
            data: rgb.into_raw(),
        };
        bag.write(colour, t, &encode(&colour_msg)?)?;
        let info = encode(&camera_info(&folder.intrinsics, &colour_header))?;
        bag.write(colour_info, t, &info)?;
        bag.write(depth, t, &encode(&depth_message(&d, opts.float_depth, &colour_header))?)?;
        bag.write(depth_info, t, &info)?;
        n += 1;
    }
    bag.finish()?;
    Ok(n)
}
