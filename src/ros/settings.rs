//! `[ros]` settings of `pepper-kit run` (and of `perceive --bag`, which reads the same
//! topics): the input topics as `realsense2_camera` publishes them, how colour and depth are
//! paired, and the node's behaviour. Names are ROS names: relative ones follow the node's
//! namespace (`__ns:=`), private ones (`~x`) its name, and all can be remapped (`from:=to`).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Whether depth arrives aligned to colour or in its own camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DepthMode {
    /// `aligned_depth_to_color` (realsense2_camera `align_depth:=true`): one camera_info.
    Aligned,
    /// `depth/image_rect_raw` with its camera_info and the depth-to-colour extrinsics; only the
    /// keypoints are registered (cheap on a Jetson, where the driver's alignment is not).
    Unaligned,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RosSettings {
    /// The node's name (`__name:=` overrides it).
    pub node_name: String,
    pub color_topic: String,
    pub color_info_topic: String,
    pub depth_mode: DepthMode,
    /// Depth aligned to colour (depth_mode = "aligned").
    pub aligned_depth_topic: String,
    /// Depth in its own camera (depth_mode = "unaligned"), its camera_info and the extrinsics.
    pub depth_topic: String,
    pub depth_info_topic: String,
    pub extrinsics_topic: String,
    /// The D435i's accelerometer (sensor_msgs/Imu; realsense2_camera with enable_accel:=true).
    /// Without extrinsics and without `frame.accel_optical`, its reading levels the output
    /// frame (`frame.level_frame_id`, published on /tf under camera_link). Empty: not read.
    pub accel_topic: String,
    /// The robot's joints (sensor_msgs/JointState, naoqi_driver's ~15 Hz): with a calibration in
    /// Head (`extrinsics` with `parent: Head`), HeadYaw and HeadPitch at each image's stamp place
    /// the camera in base_link.
    pub joint_states_topic: String,
    /// Colour and depth stamps this close (seconds) belong to one frame.
    pub sync_slop_s: f64,
    /// Pose of camera_link in base_link, or in Head (YAML, as `perceive --extrinsics`): report people in base_link.
    pub extrinsics: Option<PathBuf>,
    /// Seconds between status lines (`-v`, and `--json` status records).
    pub status_period_s: f64,
    /// The status file `run` rewrites about once a second (the systemd unit passes
    /// `--status-file /run/pepper-kit/status.json`). Unset: none is written.
    pub status_file: Option<PathBuf>,
    /// Say once that the camera stopped after this many seconds without a frame.
    pub camera_timeout_s: f64,
    /// Seconds between attempts to reach the ROS master.
    pub master_retry_s: f64,
    /// Length of the torso and gaze arrows and radius of the field-of-view sector in RViz, metres.
    pub marker_arrow_m: f32,
    pub marker_fov_radius_m: f32,
}

impl Default for RosSettings {
    fn default() -> Self {
        RosSettings {
            node_name: "pepper_kit".into(),
            color_topic: "camera/color/image_raw".into(),
            color_info_topic: "camera/color/camera_info".into(),
            depth_mode: DepthMode::Aligned,
            aligned_depth_topic: "camera/aligned_depth_to_color/image_raw".into(),
            depth_topic: "camera/depth/image_rect_raw".into(),
            depth_info_topic: "camera/depth/camera_info".into(),
            extrinsics_topic: "camera/extrinsics/depth_to_color".into(),
            accel_topic: "camera/accel/sample".into(),
            joint_states_topic: "/joint_states".into(),
            sync_slop_s: 0.02,
            extrinsics: None,
            status_period_s: 5.0,
            status_file: None,
            camera_timeout_s: 2.0,
            master_retry_s: 1.0,
            marker_arrow_m: 0.5,
            marker_fov_radius_m: 1.0,
        }
    }
}

impl RosSettings {
    pub fn validate(&self) -> Result<(), String> {
        for (key, v) in [
            ("ros.sync_slop_s", self.sync_slop_s),
            ("ros.status_period_s", self.status_period_s),
            ("ros.camera_timeout_s", self.camera_timeout_s),
            ("ros.master_retry_s", self.master_retry_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{key} = {v} must be a positive number of seconds"));
            }
        }
        for (key, name) in [
            ("ros.color_topic", &self.color_topic),
            ("ros.color_info_topic", &self.color_info_topic),
            ("ros.aligned_depth_topic", &self.aligned_depth_topic),
            ("ros.depth_topic", &self.depth_topic),
            ("ros.depth_info_topic", &self.depth_info_topic),
            ("ros.extrinsics_topic", &self.extrinsics_topic),
            ("ros.joint_states_topic", &self.joint_states_topic),
        ]
        .into_iter()
        .chain((!self.accel_topic.is_empty()).then_some(("ros.accel_topic", &self.accel_topic)))
        {
            if !super::names::is_legal(name) {
                return Err(format!("{key} = {name:?} is not a legal ROS name"));
            }
        }
        Ok(())
    }

    /// The depth topic of the chosen mode.
    pub fn depth_image_topic(&self) -> &str {
        match self.depth_mode {
            DepthMode::Aligned => &self.aligned_depth_topic,
            DepthMode::Unaligned => &self.depth_topic,
        }
    }
}
