//! Extrinsic calibration of the head camera (`pepper-kit calibrate`): the pose of
//! `camera_link` in Pepper's `Head` frame, measured from a static AprilTag seen while the head
//! moves, and judged against the mount's CAD nominal.
//!
//! The chain, with `H_i` the head pose of view `i` ([`crate::perception::head::head_in_base`]),
//! `X` the unknown `camera_link` in `Head`, `C` the colour optical frame in `camera_link`
//! ([`optical_in_camera_link`]), `T_i` the tag in the optical frame and `B` the tag in
//! `base_link` (static): `B = H_i X C T_i` for every view.
//!
//! Stages, each a small module of pure functions (I/O stays in [`views`], [`bag_views`],
//! [`live`], [`save`], [`output`] and the command):
//! - [`detect`]: AprilTag 3 corners, moved from the C library's pixel convention (pixel centres
//!   at +0.5) to the ROS/OpenCV one (centres at integers);
//! - [`measure`]: one view's image to a measured view, the same for every source;
//! - [`tag_pose`]: the tag in the camera from its 4 corners (homography, Gauss-Newton), the
//!   flip check;
//! - [`handeye`]: two closed forms for `AX = XB` (Park-Martin, Tsai-Lenz);
//! - [`refine`]: the joint refinement of `X` and `B` on all corners (Levenberg-Marquardt), its
//!   covariance;
//! - [`observability`]: refusing degenerate view sets, before and after solving;
//! - [`verdict`]: the errors against the nominal and pass/fail;
//! - [`depth_check`]: the tag's distance from the pose against the depth image's plane;
//! - [`solve`]: the whole pipeline on a set of views.
//!
//! The views come from a folder ([`views`]), a bag ([`bag_views`]) or a ROS master ([`live`],
//! the head driven through the plan or moved by hand); a live session can be saved as a views
//! folder ([`save`]).

pub mod bag_views;
pub mod depth_check;
pub mod detect;
pub mod handeye;
pub mod live;
pub mod measure;
pub mod observability;
pub mod output;
pub mod refine;
pub mod save;
pub mod solve;
pub mod tag_pose;
pub mod verdict;
pub mod views;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// The colour optical frame (x right, y down, z forward) in `camera_link` (x forward, y left,
/// z up): the runtime's axes ([`crate::perception::frames::optical_to_camera_link`]) and the
/// D435's colour camera 15 mm left of `camera_link`, so that the calibration is of
/// `camera_link` itself, as the CAD nominal is.
pub fn optical_in_camera_link() -> Isometry3<f64> {
    crate::perception::frames::color_optical_in_camera_link()
}

/// The tag's 4 corners in the tag frame, in the order AprilTag 3 reports them: the tag frame
/// has x to the right of the upright tag, y down, z into the tag, origin at its centre (as the
/// C library's `apriltag_pose.c`); `size` is the black square's edge, metres.
pub fn tag_corners(size: f64) -> [Point3<f64>; 4] {
    let s = size / 2.0;
    [Point3::new(-s, s, 0.0), Point3::new(s, s, 0.0), Point3::new(s, -s, 0.0), Point3::new(-s, -s, 0.0)]
}

/// The rotation vector (axis times angle, radians) of `r`.
pub fn rotvec(r: &UnitQuaternion<f64>) -> Vector3<f64> {
    r.scaled_axis()
}

/// The angle between two rotations, degrees.
pub fn angle_between_deg(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b).to_degrees()
}

/// `iso` perturbed on the left: rotation `exp(w)` about the parent's axes, then `dt` added.
pub fn perturb(iso: &Isometry3<f64>, w: &Vector3<f64>, dt: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(iso.translation.vector + dt),
        UnitQuaternion::from_scaled_axis(*w) * iso.rotation,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optical_axes_match_the_runtime_convention() {
        let c = optical_in_camera_link();
        let p = c.rotation * Vector3::new(0.5, 0.3, 2.0);
        let q = crate::perception::frames::optical_to_camera_link([0.5, 0.3, 2.0]);
        assert!((p - q.cast::<f64>()).norm() < 1e-6, "{p} {q}");
        // The colour camera's origin, 15 mm left (+y) of camera_link.
        assert!((c * Point3::origin() - Point3::new(0.0, 0.015, 0.0)).norm() < 1e-12);
    }
}
