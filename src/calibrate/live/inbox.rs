//! What the live calibration has received, filed by the subscriber tasks and read by the
//! collection loop: the joint log (HeadYaw and HeadPitch of `/joint_states`, in stamp order),
//! the newest colour images and aligned depth images (raw messages, decoded only when one is
//! chosen), the first camera_info, and when each stream was last heard from. Pure bookkeeping: no ROS, no clock
//! but the arrival instants it is given.

use std::collections::VecDeque;
use std::time::Instant;

use crate::calibrate::views::{JointSample, Settling, settle};
use crate::perception::head::HeadJoints;
use crate::perception::joints::head_from_joint_state;
use crate::ros::image::stamp_secs;
use crate::ros::msgs::sensor_msgs;

/// Colour images kept (the collection loop takes one a pose; a RealSense sends 30 a second).
pub const IMAGES_KEPT: usize = 12;
/// Joint samples older than this behind the newest are forgotten, seconds.
pub const JOINT_HORIZON_S: f64 = 20.0;

/// The last arrival of each stream.
#[derive(Clone, Copy, Debug, Default)]
pub struct Heard {
    pub image: Option<Instant>,
    pub info: Option<Instant>,
    pub joints: Option<Instant>,
    pub depth: Option<Instant>,
}

#[derive(Default)]
pub struct Inbox {
    joints: Vec<JointSample>,
    images: VecDeque<(f64, sensor_msgs::Image)>,
    depth: VecDeque<(f64, sensor_msgs::Image)>,
    pub info: Option<sensor_msgs::CameraInfo>,
    pub heard: Heard,
    /// JointState messages refused (no head joints, no stamp), and the first reason.
    pub joints_refused: u64,
    pub joints_refused_why: Option<String>,
}

impl Inbox {
    /// Files a JointState's head angles, or says why not.
    pub fn file_joints(&mut self, msg: &sensor_msgs::JointState, at: Instant) -> Result<(), String> {
        self.heard.joints = Some(at);
        let refuse = |s: &mut Self, why: String| {
            s.joints_refused += 1;
            s.joints_refused_why.get_or_insert(why.clone());
            Err(why)
        };
        let joints = match head_from_joint_state(&msg.name, &msg.position) {
            Ok(j) => j,
            Err(e) => return refuse(self, e),
        };
        let stamp = stamp_secs(&msg.header);
        if stamp <= 0.0 {
            return refuse(self, "a JointState stamped 0: the publisher does not stamp its messages".to_string());
        }
        let at = self.joints.partition_point(|j| j.stamp <= stamp);
        self.joints.insert(at, JointSample { stamp, joints });
        let newest = self.joints.last().map_or(stamp, |j| j.stamp);
        let old = self.joints.partition_point(|j| j.stamp < newest - JOINT_HORIZON_S);
        self.joints.drain(..old);
        Ok(())
    }

    /// Files a colour image (the oldest goes when [`IMAGES_KEPT`] are waiting).
    pub fn file_image(&mut self, msg: sensor_msgs::Image, at: Instant) {
        self.heard.image = Some(at);
        let stamp = stamp_secs(&msg.header);
        let i = self.images.partition_point(|(s, _)| *s <= stamp);
        self.images.insert(i, (stamp, msg));
        while self.images.len() > IMAGES_KEPT {
            self.images.pop_front();
        }
    }

    /// Files an aligned depth image (the oldest goes when [`IMAGES_KEPT`] are waiting).
    pub fn file_depth(&mut self, msg: sensor_msgs::Image, at: Instant) {
        self.heard.depth = Some(at);
        self.depth.push_back((stamp_secs(&msg.header), msg));
        while self.depth.len() > IMAGES_KEPT {
            self.depth.pop_front();
        }
    }

    /// The depth image stamped nearest `stamp`, within `slop_s`.
    pub fn depth_near(&self, stamp: f64, slop_s: f64) -> Option<&sensor_msgs::Image> {
        self.depth
            .iter()
            .filter(|(s, _)| (s - stamp).abs() <= slop_s)
            .min_by(|a, b| (a.0 - stamp).abs().total_cmp(&(b.0 - stamp).abs()))
            .map(|(_, m)| m)
    }

    pub fn file_info(&mut self, msg: sensor_msgs::CameraInfo, at: Instant) {
        self.heard.info = Some(at);
        if self.info.is_none() {
            self.info = Some(msg);
        }
    }

    /// The newest joint sample.
    pub fn newest_joints(&self) -> Option<JointSample> {
        self.joints.last().copied()
    }

    /// The head at `stamp` if it was settled around it ([`settle`]).
    pub fn settled_at(&self, stamp: f64, s: Settling) -> Result<HeadJoints, String> {
        settle(&self.joints, stamp, s)
    }

    /// The joint samples within `half_s` of `stamp` (what a saved views folder needs to
    /// settle the view again).
    pub fn samples_around(&self, stamp: f64, half_s: f64) -> Vec<JointSample> {
        self.joints.iter().filter(|j| (j.stamp - stamp).abs() <= half_s).copied().collect()
    }

    /// The oldest waiting image stamped at or after `from` whose settling window the joint log
    /// already covers (a sample stamped `window_s` after it); it and the older ones are removed.
    pub fn take_image(&mut self, from: f64, window_s: f64) -> Option<(f64, sensor_msgs::Image)> {
        let newest = self.newest_joints()?.stamp;
        let i = self.images.iter().position(|(s, _)| *s >= from && *s + window_s <= newest)?;
        self.images.drain(..i);
        self.images.pop_front()
    }

    /// The newest image stamp, if any.
    pub fn newest_image_stamp(&self) -> Option<f64> {
        self.images.back().map(|(s, _)| *s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::std_msgs;
    use roslibrust::codegen::integral_types::Time;

    fn header(t: f64) -> std_msgs::Header {
        std_msgs::Header {
            seq: 0,
            stamp: Time { secs: t.floor() as _, nsecs: ((t - t.floor()) * 1e9).round() as _ },
            frame_id: String::new(),
        }
    }

    fn js(t: f64, yaw: f64) -> sensor_msgs::JointState {
        sensor_msgs::JointState {
            header: header(t),
            name: vec!["HipRoll".into(), "HeadPitch".into(), "HeadYaw".into()],
            position: vec![0.0, 0.1, yaw],
            velocity: vec![],
            effort: vec![],
        }
    }

    fn img(t: f64) -> sensor_msgs::Image {
        sensor_msgs::Image { header: header(t), ..Default::default() }
    }

    #[test]
    fn images_are_taken_once_their_window_is_covered() {
        let now = Instant::now();
        let mut b = Inbox::default();
        for k in 0..20 {
            b.file_joints(&js(100.0 + k as f64 * 0.02, 0.3), now).unwrap();
        }
        // Joints up to 100.38 s: an image at 100.2 needs samples to 100.45 with a 0.25 s window.
        for t in [100.0, 100.1, 100.2] {
            b.file_image(img(t), now);
        }
        assert!(b.take_image(100.15, 0.25).is_none());
        for k in 20..30 {
            b.file_joints(&js(100.0 + k as f64 * 0.02, 0.3), now).unwrap();
        }
        let (s, _) = b.take_image(100.15, 0.25).unwrap();
        assert!((s - 100.2).abs() < 1e-6, "{s}");
        // Taken with the older ones: nothing is left.
        assert!(b.take_image(0.0, 0.0).is_none() && b.newest_image_stamp().is_none());
        assert!((b.settled_at(100.2, Settling::default()).unwrap().yaw - 0.3).abs() < 1e-12);
        // The depth image nearest a stamp, if near enough.
        for t in [100.19, 100.215, 100.3] {
            b.file_depth(img(t), now);
        }
        assert_eq!(b.depth_near(100.2, 0.02).map(|m| stamp_secs(&m.header)), Some(100.19));
        assert!(b.depth_near(100.25, 0.02).is_none());
        assert_eq!(b.samples_around(100.2, 0.05).len(), 5);
    }

    #[test]
    fn joint_states_without_the_head_or_a_stamp_are_refused() {
        let now = Instant::now();
        let mut b = Inbox::default();
        let mut wheels = js(5.0, 0.0);
        wheels.name = vec!["WheelFL".into(), "WheelFR".into(), "WheelB".into()];
        assert!(b.file_joints(&wheels, now).unwrap_err().contains("without HeadYaw"));
        assert!(b.file_joints(&js(0.0, 0.1), now).unwrap_err().contains("stamped 0"));
        assert_eq!(b.joints_refused, 2);
        assert!(b.newest_joints().is_none() && b.heard.joints.is_some());
        // Out of order samples are filed by stamp; old ones are forgotten.
        b.file_joints(&js(50.0, 0.2), now).unwrap();
        b.file_joints(&js(49.0, 0.1), now).unwrap();
        assert_eq!(b.newest_joints().unwrap().stamp, 50.0);
        b.file_joints(&js(50.0 + JOINT_HORIZON_S + 0.5, 0.1), now).unwrap();
        assert_eq!(b.samples_around(50.0, 5.0).len(), 0);
    }

    #[test]
    fn only_the_newest_images_wait() {
        let now = Instant::now();
        let mut b = Inbox::default();
        for k in 0..IMAGES_KEPT + 5 {
            b.file_image(img(10.0 + k as f64), now);
        }
        b.file_joints(&js(1000.0, 0.0), now).unwrap();
        let (s, _) = b.take_image(0.0, 0.25).unwrap();
        assert_eq!(s, 15.0);
    }
}
