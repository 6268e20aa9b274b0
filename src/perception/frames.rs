//! Coordinate frames. The colour camera's optical frame (x right, y down, z forward; the depth
//! is aligned to it) becomes `camera_link` (REP-103: x forward along the optical axis, y left,
//! z up), whose origin is the D435's depth origin, 15 mm to the right of the colour camera as
//! the camera sees it ([`D435_COLOR_FROM_CAMERA_LINK_M`]); with an extrinsic
//! calibration (the pose of `camera_link` in `base_link`), points go on to `base_link`.
//! Orientation and field of view are computed in the output frame's horizontal XY plane.
//!
//! Without extrinsics, `camera_link` is only level when the camera is: a head tilted 15
//! degrees skews every yaw. With the camera's accelerometer reading (the D435i's
//! `/camera/accel/sample`, or `frame.accel_optical` in the settings) people are reported in a
//! level frame instead ([`OutputFrame::levelled`]): at `camera_link`, z up against gravity, x the
//! camera's forward direction along the floor.
//!
//! The camera mount sits on Pepper's head, so the calibration may give `camera_link` in `Head`
//! (`parent: Head`, as `calibrate` writes it). People are then reported in `base_link`, and the
//! camera's pose there changes with the head: each frame's pose is
//! `head_in_base(the joints at the image's stamp) * head_mount` ([`OutputFrame::with_head`]).

use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::head::{HeadJoints, head_in_base};
use crate::error::{Error, Result};

/// The frame of Pepper's head in the URDF (and naoqi_driver's TF).
pub const HEAD_FRAME: &str = "Head";
/// The robot's root frame, where people are reported when the camera is on the head.
pub const BASE_FRAME: &str = "base_link";

/// An optical-frame point in `camera_link` axes.
pub fn optical_to_camera_link(p: [f32; 3]) -> Vector3<f32> {
    Vector3::new(p[2], -p[0], -p[1])
}

/// A `camera_link` point in optical axes.
pub fn camera_link_to_optical(p: &Vector3<f32>) -> [f32; 3] {
    [-p.y, -p.z, p.x]
}

/// The D435i's colour camera 15 mm left of `camera_link` (the left imager, the depth origin):
/// realsense2_description's `_d435.urdf.xacro` (`d435_cam_depth_to_color_offset`). The camera
/// publishes its own factory value on TF; this is the nominal.
pub const D435_COLOR_FROM_CAMERA_LINK_M: [f64; 3] = [0.0, 0.015, 0.0];

/// The optical axes (x right, y down, z forward) in `camera_link` axes (REP-103): roll -90
/// degrees then yaw -90 degrees, as the xacro's `*_optical_frame` joints.
fn optical_rotation() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(-std::f64::consts::FRAC_PI_2, 0.0, -std::f64::consts::FRAC_PI_2)
}

/// The colour camera's centre in `camera_link`, metres.
fn color_in_camera_link() -> Vector3<f32> {
    Vector3::from(D435_COLOR_FROM_CAMERA_LINK_M).cast::<f32>()
}

/// The pose of `camera_color_optical_frame` in `camera_link` (nominal).
pub fn color_optical_in_camera_link() -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(D435_COLOR_FROM_CAMERA_LINK_M), optical_rotation())
}

/// The pose of `camera_depth_optical_frame` in `camera_link`: the depth origin is camera_link's.
pub fn depth_optical_in_camera_link() -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::identity(), optical_rotation())
}

/// `[frame]` settings: how to level the camera when no extrinsics are given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrameSettings {
    /// The accelerometer at rest, in the colour optical frame, m/s^2 (the D435i's
    /// `/camera/accel/sample`, averaged): people are reported in a level frame. `pepper-kit
    /// run` reads the topic itself when this is not set.
    pub accel_optical: Option<[f32; 3]>,
    /// The name of that level frame.
    pub level_frame_id: String,
    /// With a calibration in `Head`: an image farther than this from the nearest head joint
    /// sample (`/joint_states`, `joints.csv`) has stale joints and is not placed, seconds.
    pub joints_tolerance_s: f64,
}

impl Default for FrameSettings {
    fn default() -> Self {
        FrameSettings {
            accel_optical: None,
            level_frame_id: "camera_level".into(),
            joints_tolerance_s: super::joints::DEFAULT_TOLERANCE_S,
        }
    }
}

impl FrameSettings {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if let Some(a) = self.accel_optical {
            OutputFrame::levelled(a, &self.level_frame_id).map_err(|e| format!("frame.accel_optical: {e}"))?;
        }
        if self.level_frame_id.is_empty() {
            return Err("frame.level_frame_id must not be empty".into());
        }
        let t = self.joints_tolerance_s;
        if !(t.is_finite() && t > 0.0 && t <= 5.0) {
            return Err(format!("frame.joints_tolerance_s = {t} must be a positive number of seconds, at most 5"));
        }
        Ok(())
    }
}

/// The frame people are reported in.
#[derive(Clone, Debug, PartialEq)]
pub struct OutputFrame {
    /// Name of the frame (`camera_link` or the extrinsic's parent, `base_link`).
    pub name: String,
    /// Pose of `camera_link` in the output frame (this frame's, when on the head).
    pub camera_pose: Isometry3<f32>,
    /// The pose of `camera_link` in `Head` when the calibration's parent is `Head`: then the
    /// output frame is `base_link` and `camera_pose` follows the head's joints, frame by frame.
    pub head_mount: Option<Isometry3<f64>>,
}

impl Default for OutputFrame {
    fn default() -> Self {
        OutputFrame { name: "camera_link".to_string(), camera_pose: Isometry3::identity(), head_mount: None }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ExtrinsicsFile {
    #[serde(default = "default_parent")]
    parent: String,
    #[serde(default = "default_child")]
    child: String,
    translation: [f32; 3],
    #[serde(default)]
    rotation_rpy_deg: Option<[f32; 3]>,
    #[serde(default)]
    quaternion_wxyz: Option<[f32; 4]>,
}

fn default_parent() -> String {
    "base_link".to_string()
}

fn default_child() -> String {
    "camera_link".to_string()
}

impl OutputFrame {
    /// Reads an extrinsics file (YAML): `translation: [x, y, z]` metres and either
    /// `rotation_rpy_deg: [roll, pitch, yaw]` or `quaternion_wxyz: [w, x, y, z]`, the pose of
    /// `child` (which must be `camera_link`) in `parent`. A `parent: Head` makes a frame on the
    /// head (see [`OutputFrame::with_head`]), at zero joint angles until told otherwise.
    pub fn from_extrinsics_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_extrinsics_text(&text, path)
    }

    /// [`OutputFrame::from_extrinsics_file`] of text already read (from a Jetson, say);
    /// `path` names it in errors.
    pub fn from_extrinsics_text(text: &str, path: &Path) -> Result<Self> {
        let hint = "expected YAML with parent, child: camera_link, translation: [x, y, z] and rotation_rpy_deg or quaternion_wxyz";
        let f: ExtrinsicsFile = serde_yaml_ng::from_str(text)
            .map_err(|e| Error::input(path, format!("malformed extrinsics: {e}")).with_hint(hint))?;
        if f.child != "camera_link" {
            return Err(
                Error::input(path, format!("child frame is '{}', expected camera_link", f.child)).with_hint(hint)
            );
        }
        let rotation = match (f.rotation_rpy_deg, f.quaternion_wxyz) {
            (Some(_), Some(_)) => {
                return Err(Error::input(path, "give rotation_rpy_deg or quaternion_wxyz, not both"));
            }
            (Some([r, p, y]), None) => {
                UnitQuaternion::from_euler_angles(r.to_radians(), p.to_radians(), y.to_radians())
            }
            (None, Some([w, x, y, z])) => {
                let q = nalgebra::Quaternion::new(w, x, y, z);
                if (q.norm() - 1.0).abs() > 1e-3 {
                    return Err(Error::input(path, format!("quaternion_wxyz has norm {:.4}, expected 1", q.norm())));
                }
                UnitQuaternion::from_quaternion(q)
            }
            (None, None) => UnitQuaternion::identity(),
        };
        let [x, y, z] = f.translation;
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            return Err(Error::input(path, "translation must be finite"));
        }
        let pose = Isometry3::from_parts(Translation3::new(x, y, z), rotation);
        if f.parent == HEAD_FRAME {
            return Ok(OutputFrame::on_head(pose.cast::<f64>()));
        }
        if f.parent.is_empty() {
            return Err(Error::input(path, "the parent frame is empty").with_hint(hint));
        }
        Ok(OutputFrame { name: f.parent, camera_pose: pose, head_mount: None })
    }

    /// People in `base_link` from a camera fixed in `Head` at `mount` (the head at zero angles
    /// until [`OutputFrame::with_head`]).
    pub fn on_head(mount: Isometry3<f64>) -> Self {
        let mut f =
            OutputFrame { name: BASE_FRAME.to_string(), camera_pose: Isometry3::identity(), head_mount: Some(mount) };
        f.set_head(HeadJoints::default());
        f
    }

    /// Whether the camera's pose follows the head's joints.
    pub fn is_on_head(&self) -> bool {
        self.head_mount.is_some()
    }

    /// Places the camera for these head angles (`base_link <- Head <- camera_link`); a frame
    /// not on the head is unchanged.
    pub fn set_head(&mut self, joints: HeadJoints) {
        if let Some(mount) = &self.head_mount {
            self.camera_pose = (head_in_base(joints) * mount).cast::<f32>();
        }
    }

    /// [`OutputFrame::set_head`] on a copy.
    pub fn with_head(&self, joints: HeadJoints) -> Self {
        let mut f = self.clone();
        f.set_head(joints);
        f
    }

    /// The output frame of a run: `base_link` from an extrinsics file, else the level frame of
    /// the settings' accelerometer reading, else `camera_link`.
    pub fn for_run(extrinsics: Option<&Path>, settings: &FrameSettings) -> Result<Self> {
        match (extrinsics, settings.accel_optical) {
            (Some(path), _) => Self::from_extrinsics_file(path),
            (None, Some(a)) => Self::levelled(a, &settings.level_frame_id).map_err(|e| {
                Error::input("frame.accel_optical", e)
                    .with_hint("give the D435i's accelerometer reading at rest, in m/s^2")
            }),
            (None, None) => Ok(OutputFrame::default()),
        }
    }

    /// Whether this is `camera_link` itself (no extrinsics, not levelled).
    pub fn is_camera_link(&self) -> bool {
        self.name == "camera_link" && self.camera_pose == Isometry3::identity() && self.head_mount.is_none()
    }

    /// The camera's own frame turned level, named `name`: z along `accel_optical` (what an
    /// accelerometer at rest reads, in the optical frame: the reaction to gravity, pointing
    /// up), x the optical axis projected on the horizontal, origin at the camera.
    pub fn levelled(accel_optical: [f32; 3], name: &str) -> std::result::Result<Self, String> {
        let a = Vector3::from(accel_optical);
        let g = a.norm();
        if !(5.0..=15.0).contains(&g) {
            return Err(format!(
                "the accelerometer reads {g:.2} m/s^2, not about 9.81: the camera is moving or the reading is not in m/s^2"
            ));
        }
        let up = optical_to_camera_link(accel_optical) / g;
        let forward = Vector3::x() - up * up.x;
        if forward.norm() < 0.2 {
            return Err("the camera looks straight up or down: no forward direction along the floor".into());
        }
        let x = forward.normalize();
        let y = up.cross(&x);
        let m = nalgebra::Matrix3::from_rows(&[x.transpose(), y.transpose(), up.transpose()]);
        let rotation = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m));
        Ok(OutputFrame {
            name: name.to_string(),
            camera_pose: Isometry3::from_parts(Translation3::identity(), rotation),
            head_mount: None,
        })
    }

    /// A point in the colour optical frame (where the depth aligned to colour is measured
    /// from) in the output frame.
    pub fn from_optical(&self, p: [f32; 3]) -> Vector3<f32> {
        (self.camera_pose * Point3::from(optical_to_camera_link(p) + color_in_camera_link())).coords
    }

    /// An output-frame point in the colour optical frame (for drawing).
    pub fn to_optical(&self, p: &Vector3<f32>) -> [f32; 3] {
        camera_link_to_optical(&((self.camera_pose.inverse() * Point3::from(*p)).coords - color_in_camera_link()))
    }

    /// Where the colour camera (the robot's eye, every ray's origin) is, in the output frame.
    pub fn camera_position(&self) -> Vector3<f32> {
        (self.camera_pose * Point3::from(color_in_camera_link())).coords
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_optical_rotation_is_the_axis_swap_of_optical_to_camera_link() {
        // Two definitions of one convention: the xacro's rpy and the axis table above.
        let q = super::color_optical_in_camera_link().rotation;
        for p in [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] {
            let by_rpy = q * nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let by_table = super::optical_to_camera_link(p).cast::<f64>();
            assert!((by_rpy - by_table).norm() < 1e-12, "{p:?}: {by_rpy} vs {by_table}");
        }
    }

    use super::*;

    #[test]
    fn optical_axes_become_rep103_axes() {
        // 2 m ahead, 0.5 m to the right, 0.3 m below the optical centre.
        let p = optical_to_camera_link([0.5, 0.3, 2.0]);
        assert_eq!(p, Vector3::new(2.0, -0.5, -0.3));
        assert_eq!(camera_link_to_optical(&p), [0.5, 0.3, 2.0]);
    }

    #[test]
    fn a_tilted_camera_is_levelled_by_its_accelerometer() {
        // Looking up 20 degrees: gravity's reaction (up) points to the image top (-y optical)
        // and, as the optical axis now rises, along it (+z optical).
        let t = 20f32.to_radians();
        let f = OutputFrame::levelled([0.0, -9.81 * t.cos(), 9.81 * t.sin()], "camera_level").unwrap();
        // A point 2 m along the optical axis is 2 m away, up at 20 degrees.
        // The colour camera is 15 mm to the left (+y) of camera_link, a tilt about y keeps it there.
        let eye = Vector3::new(0.0, 0.015, 0.0);
        assert!((f.camera_position() - eye).norm() < 1e-6, "{}", f.camera_position());
        let p = f.from_optical([0.0, 0.0, 2.0]);
        assert!((p - eye - Vector3::new(2.0 * t.cos(), 0.0, 2.0 * t.sin())).norm() < 1e-5, "{p}");
        // The image's right stays the level frame's -y.
        let r = f.from_optical([1.0, 0.0, 0.0]);
        assert!((r - eye - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-5, "{r}");
        // Level camera: the axis swap and the colour camera's offset.
        let level = OutputFrame::levelled([0.0, -9.8, 0.0], "x").unwrap();
        assert!((level.from_optical([0.3, 0.2, 1.0]) - Vector3::new(1.0, -0.3 + 0.015, -0.2)).norm() < 1e-5);
        assert!((level.to_optical(&Vector3::new(1.0, -0.285, -0.2))[0] - 0.3).abs() < 1e-5);
        assert!(OutputFrame::levelled([0.0, 0.0, 0.0], "x").unwrap_err().contains("0.00 m/s^2"));
        assert!(OutputFrame::levelled([0.0, 0.0, 9.8], "x").unwrap_err().contains("straight up"));
    }

    #[test]
    fn extrinsics_move_points_to_base_link() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("extrinsics.yaml");
        // Camera 1.2 m up, pitched down 90 degrees (looking at the floor).
        std::fs::write(
            &path,
            "parent: base_link\nchild: camera_link\ntranslation: [0.1, 0, 1.2]\nrotation_rpy_deg: [0, 90, 0]\n",
        )
        .unwrap();
        let f = OutputFrame::from_extrinsics_file(&path).unwrap();
        assert_eq!(f.name, "base_link");
        let p = f.from_optical([0.0, 0.0, 1.0]); // 1 m along the optical axis
        // The colour camera 15 mm to camera_link's left, which pitching keeps along base_link's y.
        assert!((p - Vector3::new(0.1, 0.015, 0.2)).norm() < 1e-5, "{p}");
        let back = f.to_optical(&p);
        assert!((back[2] - 1.0).abs() < 1e-5);
        std::fs::write(&path, "child: head\ntranslation: [0, 0, 0]\n").unwrap();
        assert!(OutputFrame::from_extrinsics_file(&path).unwrap_err().to_string().contains("camera_link"));
        std::fs::write(&path, "translation: [0, 0]\n").unwrap();
        assert!(OutputFrame::from_extrinsics_file(&path).unwrap_err().to_string().contains("extrinsics.yaml"));
    }

    #[test]
    fn a_calibration_in_head_follows_the_joints_into_base_link() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("extrinsics.yaml");
        // 10 cm ahead of and 20 cm above the head's pivot, looking 10 degrees down.
        std::fs::write(
            &path,
            "parent: Head\nchild: camera_link\ntranslation: [0.1, 0, 0.2]\nrotation_rpy_deg: [0, 10, 0]\n",
        )
        .unwrap();
        let f = OutputFrame::from_extrinsics_file(&path).unwrap();
        assert_eq!(f.name, "base_link");
        assert!(f.is_on_head() && !f.is_camera_link());
        // At zero joints: the pivot is (-0.038, 0, 0.1699) in base_link, the colour camera
        // 15 mm to camera_link's left.
        let c = f.camera_position();
        assert!((c - Vector3::new(0.062, 0.015, 0.3699)).norm() < 1e-5, "{c}");
        // Head turned 90 degrees left: the camera is 10 cm to the left of the pivot and looks
        // along +y, so its left is -x.
        let left = f.with_head(HeadJoints { yaw: std::f64::consts::FRAC_PI_2, pitch: 0.0 });
        let c = left.camera_position();
        assert!((c - Vector3::new(-0.038 - 0.015, 0.1, 0.3699)).norm() < 1e-5, "{c}");
        let ahead = left.from_optical([0.0, 0.0, 1.0]) - c;
        let down = 10f32.to_radians();
        assert!((ahead - Vector3::new(0.0, down.cos(), -down.sin())).norm() < 1e-5, "{ahead}");
        // A frame in base_link ignores the joints.
        std::fs::write(&path, "parent: base_link\nchild: camera_link\ntranslation: [0.1, 0, 1.2]\n").unwrap();
        let fixed = OutputFrame::from_extrinsics_file(&path).unwrap();
        assert_eq!(fixed.with_head(HeadJoints { yaw: 1.0, pitch: 0.3 }), fixed);
        assert!(!fixed.is_on_head());
    }
}
