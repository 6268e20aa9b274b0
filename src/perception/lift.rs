//! Lifting 2D keypoints to 3D: the depth of a keypoint is the nearest surface inside a small
//! circle around it ([`DepthLookup`]), deprojected with the camera's intrinsics and moved to
//! the output frame. A keypoint with a low score or no valid depth is missing, never
//! `(0, 0, 0)`.
//!
//! Each keypoint the network places (scored at least `min_ray_score`) also keeps its pixel's
//! ray in the output frame, and the person their depth (the median of the keypoints'): the
//! orientation stage reads where a keypoint lies across the line of sight from its pixel, which
//! is reliable even when its depth is not (a hidden shoulder takes the depth of the body in
//! front of it).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::camera::Intrinsics;
use super::frames::OutputFrame;
use super::keypoints::{Kp, NUM_KEYPOINTS, Person2D};
use super::register::{DepthLookup, Window};

/// `[lift]` settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LiftParams {
    /// Radius of the circle searched for depth around a keypoint, in pixels.
    pub radius_px: f32,
    /// Metres per unit of 16-bit depth images (RealSense: 0.001).
    pub depth_scale: f32,
    /// Depth outside `[min_depth_m, max_depth_m]` is no depth.
    pub min_depth_m: f32,
    pub max_depth_m: f32,
    /// Keypoints scored below this get no depth.
    pub min_keypoint_score: f32,
    /// Keypoints scored below this are not placed at all (not even their pixel's ray).
    pub min_ray_score: f32,
    /// The depth camera's noise: sigma = `depth_noise_per_m2` x z^2 metres (the D435 at
    /// 1280x720: 0.0025, from Intel's formula z^2 x subpixel / (focal x baseline)).
    pub depth_noise_per_m2: f32,
    /// The camera sees the body's surface while the joints lie inside it: a seen joint is
    /// taken this far behind the surface its pixel shows (horizontally, away from the camera).
    pub surface_to_centre_m: f32,
}

impl Default for LiftParams {
    fn default() -> Self {
        LiftParams {
            radius_px: 5.0,
            depth_scale: 0.001,
            min_depth_m: 0.2,
            max_depth_m: 8.0,
            min_keypoint_score: 0.5,
            min_ray_score: 0.2,
            depth_noise_per_m2: 0.0025,
            surface_to_centre_m: 0.1,
        }
    }
}

impl LiftParams {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.radius_px >= 0.0 && self.radius_px <= 50.0) {
            return Err(format!("lift.radius_px = {} must be in [0, 50]", self.radius_px));
        }
        if self.depth_scale.is_nan() || self.depth_scale <= 0.0 {
            return Err(format!("lift.depth_scale = {} must be positive", self.depth_scale));
        }
        if !(self.min_depth_m >= 0.0 && self.max_depth_m > self.min_depth_m) {
            return Err(format!(
                "lift.min_depth_m = {} and lift.max_depth_m = {} must satisfy 0 <= min < max",
                self.min_depth_m, self.max_depth_m
            ));
        }
        if !(0.0..=0.5).contains(&self.surface_to_centre_m) {
            return Err(format!("lift.surface_to_centre_m = {} must be in [0, 0.5]", self.surface_to_centre_m));
        }
        if !(0.0..=1.0).contains(&self.min_keypoint_score) {
            return Err(format!("lift.min_keypoint_score = {} must be in [0, 1]", self.min_keypoint_score));
        }
        if !(0.0..=1.0).contains(&self.min_ray_score) {
            return Err(format!("lift.min_ray_score = {} must be in [0, 1]", self.min_ray_score));
        }
        if !(0.0..=0.1).contains(&self.depth_noise_per_m2) {
            return Err(format!("lift.depth_noise_per_m2 = {} must be in [0, 0.1]", self.depth_noise_per_m2));
        }
        Ok(())
    }
}

/// A person with 3D keypoints in the output frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Person3D {
    pub detection: Person2D,
    pub keypoints: [Option<Vector3<f32>>; NUM_KEYPOINTS],
    /// The ray of each placed keypoint's pixel in the output frame, scaled to unit optical
    /// depth: the point at optical depth `z` is `camera + ray * z`.
    pub rays: [Option<Vector3<f32>>; NUM_KEYPOINTS],
    /// The camera's position in the output frame.
    pub camera: Vector3<f32>,
    /// Optical depth of the person: the median of the keypoints' with depth, metres.
    pub depth_m: Option<f32>,
    /// The colour camera's focal length, pixels (a pixel at depth z spans z / focal metres).
    pub focal_px: f32,
}

impl Person3D {
    /// A person with no 3D information (for tests and drawing).
    pub fn unplaced(detection: Person2D) -> Self {
        Person3D {
            detection,
            keypoints: [None; NUM_KEYPOINTS],
            rays: [None; NUM_KEYPOINTS],
            camera: Vector3::zeros(),
            depth_m: None,
            focal_px: 1.0,
        }
    }

    /// The score of keypoint `k`.
    pub fn score(&self, k: Kp) -> f32 {
        self.detection.kp(k)[2]
    }

    /// Where keypoint `k`'s pixel lies at the person's depth (across the line of sight).
    pub fn at_person_depth(&self, k: Kp) -> Option<Vector3<f32>> {
        Some(self.camera + self.rays[k as usize]? * self.depth_m?)
    }

    /// Metres per pixel at the person's depth.
    pub fn metres_per_px(&self) -> Option<f32> {
        Some(self.depth_m? / self.focal_px)
    }

    pub fn kp(&self, k: Kp) -> Option<Vector3<f32>> {
        self.keypoints[k as usize]
    }

    /// Midpoint of two keypoints, when both are present.
    pub fn midpoint(&self, a: Kp, b: Kp) -> Option<Vector3<f32>> {
        Some((self.kp(a)? + self.kp(b)?) / 2.0)
    }

    /// Where the person is: the pelvis (hip midpoint), else the neck (shoulder midpoint),
    /// else the mean of the torso keypoints present, else of any keypoints.
    pub fn position(&self) -> Option<Vector3<f32>> {
        self.midpoint(Kp::LeftHip, Kp::RightHip)
            .or_else(|| self.midpoint(Kp::LeftShoulder, Kp::RightShoulder))
            .or_else(|| {
                mean(
                    [Kp::LeftShoulder, Kp::RightShoulder, Kp::LeftHip, Kp::RightHip].iter().filter_map(|k| self.kp(*k)),
                )
            })
            .or_else(|| mean(self.keypoints.iter().flatten().copied()))
    }

    /// The head: the eye midpoint, else the nose, else an ear, else the neck.
    pub fn head(&self) -> Option<Vector3<f32>> {
        self.midpoint(Kp::LeftEye, Kp::RightEye)
            .or_else(|| self.kp(Kp::Nose))
            .or_else(|| self.kp(Kp::LeftEar))
            .or_else(|| self.kp(Kp::RightEar))
            .or_else(|| self.midpoint(Kp::LeftShoulder, Kp::RightShoulder))
    }
}

/// Moves a surface point `offset` metres further from `camera` horizontally.
pub fn behind_surface(p: Vector3<f32>, camera: &Vector3<f32>, offset: f32) -> Vector3<f32> {
    let ray = Vector3::new(p.x - camera.x, p.y - camera.y, 0.0);
    let n = ray.norm();
    if n < 1e-6 { p } else { p + ray * (offset / n) }
}

fn mean(points: impl Iterator<Item = Vector3<f32>>) -> Option<Vector3<f32>> {
    let (sum, n) = points.fold((Vector3::zeros(), 0), |(s, n), p| (s + p, n + 1));
    (n > 0).then(|| sum / n as f32)
}

/// Lifts one detection. Keypoint pixels are in the model's convention (pixel centres at
/// `i + 0.5`) and are shifted to librealsense's (centres at `i`) before deprojection.
pub fn lift(
    person: &Person2D,
    depth: &(impl DepthLookup + ?Sized),
    intrinsics: &Intrinsics,
    frame: &OutputFrame,
    params: &LiftParams,
) -> Person3D {
    let window = Window {
        radius: params.radius_px,
        min: params.min_depth_m,
        max: params.max_depth_m,
        noise_per_m2: params.depth_noise_per_m2,
    };
    let camera = frame.camera_position();
    let mut keypoints = [None; NUM_KEYPOINTS];
    let mut rays = [None; NUM_KEYPOINTS];
    let mut depths = Vec::with_capacity(NUM_KEYPOINTS);
    for ((out, ray), &[x, y, score]) in keypoints.iter_mut().zip(rays.iter_mut()).zip(person.keypoints.iter()) {
        // A score of 0 is a keypoint the network did not place (outside the image).
        if !(score > 0.0 && score >= params.min_ray_score && x.is_finite() && y.is_finite()) {
            continue;
        }
        let (u, v) = (x - 0.5, y - 0.5);
        *ray = Some(frame.from_optical(intrinsics.deproject(u, v, 1.0)) - camera);
        if score < params.min_keypoint_score {
            continue;
        }
        if let Some(d) = depth.depth_near(u, v, &window) {
            *out = Some(frame.from_optical(intrinsics.deproject(u, v, d)));
            depths.push(d);
        }
    }
    depths.sort_unstable_by(f32::total_cmp);
    let depth_m = (!depths.is_empty()).then(|| depths[depths.len() / 2]);
    Person3D { detection: person.clone(), keypoints, rays, camera, depth_m, focal_px: intrinsics.fx }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::camera::Distortion;
    use crate::perception::depth::{DepthData, DepthImage};

    #[test]
    fn keypoints_get_the_nearest_depth_and_missing_ones_stay_missing() {
        let intr = Intrinsics {
            width: 64,
            height: 48,
            fx: 50.0,
            fy: 50.0,
            ppx: 32.0,
            ppy: 24.0,
            distortion: Distortion::None,
        };
        // 2 m everywhere, a 1.5 m surface right of x = 39 (the person in front of the wall),
        // a hole around (10, 10).
        let mut data = vec![2000u16; 64 * 48];
        for y in 18..31 {
            for x in 39..64 {
                data[y * 64 + x] = 1500;
            }
        }
        for y in 5..16 {
            for x in 5..16 {
                data[y * 64 + x] = 0;
            }
        }
        let depth = DepthImage { width: 64, height: 48, data: DepthData::U16 { data, scale: 0.001 } };
        let mut kps = [[0.0, 0.0, 0.0]; NUM_KEYPOINTS];
        kps[0] = [32.5, 24.5, 0.9]; // principal point, 2 m
        kps[1] = [40.5, 24.5, 0.9]; // at the surface's edge: the surface, not the wall
        kps[2] = [10.5, 10.5, 0.9]; // in the hole
        kps[3] = [32.5, 24.5, 0.3]; // low score
        let person = Person2D { bbox: [0.0, 0.0, 64.0, 48.0], score: 0.9, keypoints: kps };
        let p = lift(&person, &depth, &intr, &OutputFrame::default(), &LiftParams::default());
        // In camera_link, whose origin is 15 mm to the colour camera's right.
        let k0 = p.keypoints[0].unwrap();
        assert!((k0 - Vector3::new(2.0, 0.015, 0.0)).norm() < 1e-6, "{k0}");
        let k1 = p.keypoints[1].unwrap();
        assert!((k1.x - 1.5).abs() < 1e-6 && (k1.y - 0.015 + 8.0 / 50.0 * 1.5).abs() < 1e-6, "{k1}");
        assert_eq!(p.keypoints[2], None);
        assert_eq!(p.keypoints[3], None);
        assert_eq!(p.keypoints[4], None);
    }
}
