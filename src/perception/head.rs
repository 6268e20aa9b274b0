//! Pepper's head kinematics, from pepper_description's URDF (Apache-2.0; the frames only):
//! `base_link` is the `torso` link (the fixed joint `base_link_fixedjoint` has an identity
//! origin); `HeadYaw` turns `Neck` about z at (-0.038, 0, 0.1699) m from it; `HeadPitch` turns
//! `Head` about the Neck's y axis at the same point (positive pitch looks down).
//!
//! The camera mount sits on the head, so `camera_link` is fixed in `Head`:
//! `base_link <- Head (the joints) <- camera_link (the calibration or the CAD nominal)`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// `HeadYaw`'s origin in `torso` (= `base_link`), metres.
pub const HEAD_YAW_ORIGIN_M: [f64; 3] = [-0.038, 0.0, 0.1699];
/// `HeadYaw`'s range, radians (symmetric).
pub const HEAD_YAW_LIMIT_RAD: f64 = 2.08567;
/// `HeadPitch`'s range, radians (down is positive).
pub const HEAD_PITCH_LIMITS_RAD: (f64, f64) = (-0.706858, 0.637045);
/// The names of the two joints in `/joint_states`.
pub const HEAD_YAW_JOINT: &str = "HeadYaw";
pub const HEAD_PITCH_JOINT: &str = "HeadPitch";

/// The head's two joint angles, radians.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeadJoints {
    pub yaw: f64,
    pub pitch: f64,
}

impl HeadJoints {
    /// Whether both angles are finite and inside the joints' ranges (with `slack_rad` to spare
    /// for encoder noise at the stops).
    pub fn within_limits(&self, slack_rad: f64) -> bool {
        let (lo, hi) = HEAD_PITCH_LIMITS_RAD;
        self.yaw.is_finite()
            && self.pitch.is_finite()
            && self.yaw.abs() <= HEAD_YAW_LIMIT_RAD + slack_rad
            && (lo - slack_rad..=hi + slack_rad).contains(&self.pitch)
    }
}

/// The pose of `Head` in `base_link` at these joint angles.
pub fn head_in_base(j: HeadJoints) -> Isometry3<f64> {
    let [x, y, z] = HEAD_YAW_ORIGIN_M;
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), j.yaw);
    let pitch = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), j.pitch);
    Isometry3::from_parts(Translation3::new(x, y, z), yaw * pitch)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn at_zero_the_head_is_the_neck_origin_unrotated() {
        let p = head_in_base(HeadJoints::default()) * Point3::origin();
        assert!((p.coords - Vector3::new(-0.038, 0.0, 0.1699)).norm() < 1e-12);
    }

    #[test]
    fn a_point_ahead_of_the_head_follows_yaw_then_pitch() {
        // 1 m ahead of the head, yaw 90 deg left: it is 1 m to the robot's left (+y).
        let ahead = Point3::new(1.0, 0.0, 0.0);
        let left = head_in_base(HeadJoints { yaw: std::f64::consts::FRAC_PI_2, pitch: 0.0 }) * ahead;
        assert!((left.coords - Vector3::new(-0.038, 1.0, 0.1699)).norm() < 1e-9, "{left}");
        // Pitch +30 deg (down): the point drops by sin 30 = 0.5 m.
        let down = head_in_base(HeadJoints { yaw: 0.0, pitch: 30f64.to_radians() }) * ahead;
        assert!((down.z - (0.1699 - 0.5)).abs() < 1e-9 && (down.x - (-0.038 + 0.75f64.sqrt())).abs() < 1e-9);
    }

    #[test]
    fn limits_are_the_urdf_ranges() {
        assert!(HeadJoints { yaw: 2.0, pitch: 0.6 }.within_limits(0.0));
        assert!(!HeadJoints { yaw: 2.1, pitch: 0.0 }.within_limits(0.0));
        assert!(!HeadJoints { yaw: 0.0, pitch: -0.8 }.within_limits(0.01));
        assert!(!HeadJoints { yaw: f64::NAN, pitch: 0.0 }.within_limits(0.0));
    }
}
