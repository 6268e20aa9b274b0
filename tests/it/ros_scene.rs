//! A camera scene for the ROS tests whose truth is known from geometry alone: a real photo
//! (people detected by the real network) in front of a depth image of a plane turned
//! `yaw_deg` about the vertical axis, `distance_m` ahead of the colour camera. Every keypoint
//! then lies on the plane, so a torso or gaze normal is the plane's normal: facing the camera
//! turned by the plane's angle, whatever the code under test computes.
//!
//! Both depth cameras are written: aligned to colour (the colour camera's pixels), and a
//! D435-like depth camera of its own (848x480, 15 mm to the side, turned 1 degree) with its
//! camera_info and depth-to-colour extrinsics, each depth pixel found by intersecting its own
//! ray with the plane. `tests/ros/pub_frames.py` publishes the folder.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Rotation3, Vector3};

pub const COLOUR_K: [f64; 9] = [910.0, 0.0, 640.0, 0.0, 910.0, 360.0, 0.0, 0.0, 1.0];
pub const DEPTH_K: [f64; 9] = [420.0, 0.0, 424.0, 0.0, 420.0, 240.0, 0.0, 0.0, 1.0];
pub const DEPTH_SIZE: (u32, u32) = (848, 480);

/// The plane: points p (colour optical frame) with n . p = d, n = (sin a, 0, cos a).
#[derive(Clone, Copy, Debug)]
pub struct Plane {
    pub yaw_deg: f64,
    pub distance_m: f64,
}

impl Plane {
    fn normal(&self) -> Vector3<f64> {
        let a = self.yaw_deg.to_radians();
        Vector3::new(a.sin(), 0.0, a.cos())
    }

    /// Depth (z) along a colour-optical ray from `origin` in direction `dir` (dir.z = 1).
    fn depth_along(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> f64 {
        let n = self.normal();
        (self.distance_m - n.dot(origin)) / n.dot(dir)
    }

    /// Signed distance of a camera_link point from the plane (camera_link: x forward, y left, z
    /// up, its origin to the right of the colour camera's).
    pub fn distance_from(&self, p_camera_link: [f64; 3]) -> f64 {
        let [x, y, z] = p_camera_link;
        let optical = Vector3::new(-(y - crate::synthetic::COLOR_LEFT_OF_CAMERA_LINK_M), -z, x);
        self.normal().dot(&optical) - self.distance_m
    }

    /// The direction a person standing on the plane faces, as a yaw in camera_link (degrees):
    /// the plane's normal towards the camera.
    pub fn facing_yaw_deg(&self) -> f64 {
        let n = self.normal(); // optical, pointing away from the camera
        // In camera_link n is (n.z, -n.x, -n.y); the person faces the other way, at the camera.
        let towards = Vector3::new(-n.z, n.x, n.y);
        towards.y.atan2(towards.x).to_degrees()
    }
}

/// Depth to colour: a rotation of 1 degree about y and 15 mm along x (like a D435i's).
pub fn depth_to_colour() -> (Matrix3<f64>, Vector3<f64>) {
    let r = Rotation3::from_axis_angle(&Vector3::y_axis(), 1f64.to_radians()).into_inner();
    (r, Vector3::new(0.0148, 0.0010, 0.0005))
}

fn write_f32(path: &Path, values: &[f32]) {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

/// Writes the scene of `photo` into `dir` and returns `dir`.
pub fn write(dir: &Path, photo: &Path, plane: Plane) -> PathBuf {
    let rgb = image::open(photo).unwrap().to_rgb8();
    let (w, h) = rgb.dimensions();
    assert_eq!((w, h), (1280, 720), "the scene's intrinsics are for 1280x720 photos");
    std::fs::write(dir.join("colour.raw"), rgb.as_raw()).unwrap();
    let k = COLOUR_K;
    let aligned: Vec<f32> = (0..h)
        .flat_map(|v| (0..w).map(move |u| (u, v)))
        .map(|(u, v)| {
            let dir = Vector3::new((u as f64 - k[2]) / k[0], (v as f64 - k[5]) / k[4], 1.0);
            plane.depth_along(&Vector3::zeros(), &dir) as f32
        })
        .collect();
    write_f32(&dir.join("aligned.f32"), &aligned);
    let (r, t) = depth_to_colour();
    let dk = DEPTH_K;
    let (dw, dh) = DEPTH_SIZE;
    let own: Vec<f32> = (0..dh)
        .flat_map(|v| (0..dw).map(move |u| (u, v)))
        .map(|(u, v)| {
            let ray = Vector3::new((u as f64 - dk[2]) / dk[0], (v as f64 - dk[5]) / dk[4], 1.0);
            // p_colour = R p_depth + t with p_depth = s ray: the plane in colour coordinates.
            let n = plane.normal();
            ((plane.distance_m - n.dot(&t)) / n.dot(&(r * ray))) as f32
        })
        .collect();
    write_f32(&dir.join("unaligned.f32"), &own);
    let info = |k: [f64; 9], (w, h): (u32, u32)| serde_json::json!({"width": w, "height": h, "K": k, "D": [0.0, 0.0, 0.0, 0.0, 0.0]});
    let meta = serde_json::json!({
        "width": w, "height": h, "colour_file": "colour.raw",
        "colour_info": info(k, (w, h)),
        "aligned": {"file": "aligned.f32", "width": w, "height": h},
        "unaligned": {"file": "unaligned.f32", "width": dw, "height": dh, "info": info(dk, DEPTH_SIZE)},
        // The driver's rotation is column-major.
        "extrinsics": {"rotation": r.as_slice(), "translation": t.as_slice()},
    });
    std::fs::write(dir.join("meta.json"), serde_json::to_string_pretty(&meta).unwrap()).unwrap();
    dir.to_path_buf()
}

/// The scene of zidane.jpg (two people) before `plane`, in a temporary folder.
pub fn scene_dir(plane: Plane) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), &super::common::data("images/zidane.jpg"), plane);
    dir
}

/// People in the photo, as `detect --json` finds them.
pub fn detected() -> Vec<serde_json::Value> {
    let photo = super::common::data("images/zidane.jpg");
    let out = super::common::run(&["detect", "--json", photo.to_str().unwrap()]);
    assert!(out.status.success(), "{}", super::common::stderr(&out));
    super::common::json_lines(&out)[0]["people"].as_array().unwrap().clone()
}

/// A point given as `{"x", "y", "z"}` (a ROS message's) or as `[x, y, z]` (a FrameState's).
pub fn xyz(v: &serde_json::Value) -> [f64; 3] {
    match v.as_array() {
        Some(a) => [a[0].as_f64().unwrap(), a[1].as_f64().unwrap(), a[2].as_f64().unwrap()],
        None => [v["x"].as_f64().unwrap(), v["y"].as_f64().unwrap(), v["z"].as_f64().unwrap()],
    }
}

/// The surface point a published position stands for: `lift.surface_to_centre_m` (0.1 m)
/// nearer the camera, horizontally.
pub fn surface(p: [f64; 3]) -> [f64; 3] {
    let n = (p[0] * p[0] + p[1] * p[1]).sqrt();
    [p[0] - 0.1 * p[0] / n, p[1] - 0.1 * p[1] / n, p[2]]
}

/// Whether a torso yaw (degrees, camera_link) is what the sample photo shows. Its people face
/// the camera (yaw 180); the depth plane turns them, but only
/// in depth, not in the image (their shoulders keep their full width, their noses sit between
/// their eyes), and the orientation stage weighs the image and the depth together, so the
/// plane's turn alone is no truth for it. The synthetic scenes test the yaw where image and
/// depth agree.
pub fn faces_like_the_photo(yaw_deg: f64, plane_facing_deg: f64) -> bool {
    angle_diff_deg(yaw_deg, 180.0) < 25.0 || angle_diff_deg(yaw_deg, plane_facing_deg) < 10.0
}

/// Whether a gaze yaw looks towards the camera's side (within 90 degrees of facing it): the
/// sample photo's left man turns his head to the other, so only the side is known.
pub fn looks_towards_the_camera(yaw_deg: f64) -> bool {
    angle_diff_deg(yaw_deg, 180.0) < 90.0
}

/// The yaw (degrees) of a `geometry_msgs/Quaternion` JSON object about z.
pub fn quaternion_yaw_deg(q: &serde_json::Value) -> Option<f64> {
    let (w, z) = (q["w"].as_f64()?, q["z"].as_f64()?);
    let (x, y) = (q["x"].as_f64()?, q["y"].as_f64()?);
    if w == 0.0 && x == 0.0 && y == 0.0 && z == 0.0 {
        return None;
    }
    Some((2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)).to_degrees())
}

/// The smallest difference between two angles, degrees.
pub fn angle_diff_deg(a: f64, b: f64) -> f64 {
    ((a - b + 540.0) % 360.0 - 180.0).abs()
}

#[test]
fn the_scene_truth_is_consistent() {
    // Facing the camera squarely: yaw 180 in camera_link (towards -x).
    assert!((Plane { yaw_deg: 0.0, distance_m: 2.0 }.facing_yaw_deg().abs() - 180.0).abs() < 1e-9);
    // The plane turned 30 degrees: a person on it faces 30 degrees away from straight at us.
    let p = Plane { yaw_deg: 30.0, distance_m: 2.5 };
    assert!(angle_diff_deg(p.facing_yaw_deg(), 180.0) > 29.99 && angle_diff_deg(p.facing_yaw_deg(), 180.0) < 30.01);
    // The point 2.5 m straight ahead of the colour camera is on the plane.
    let ahead = [2.5 / 30f64.to_radians().cos(), crate::synthetic::COLOR_LEFT_OF_CAMERA_LINK_M, 0.0];
    assert!(p.distance_from(ahead).abs() < 1e-12);
}
