//! Lifting 2D keypoints to 3D: the depth of a keypoint is the minimum valid depth inside a
//! small circle around it, deprojected with the camera's intrinsics and moved to the output
//! frame. A keypoint with a low score or no valid depth is missing, never `(0, 0, 0)`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::camera::Intrinsics;
use super::frames::OutputFrame;
use super::keypoints::{Kp, NUM_KEYPOINTS, Person2D};
use super::register::DepthLookup;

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
    /// Keypoints scored below this are missing.
    pub min_keypoint_score: f32,
    /// The camera sees the body's surface while the joints lie inside it: a person's position
    /// is moved this far away from the camera (horizontally) to stand for the body's centre.
    pub surface_to_centre_m: f32,
}

impl Default for LiftParams {
    fn default() -> Self {
        LiftParams {
            radius_px: 5.0,
            depth_scale: 0.001,
            min_depth_m: 0.2,
            max_depth_m: 6.0,
            min_keypoint_score: 0.5,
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
        Ok(())
    }
}

/// A person with 3D keypoints in the output frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Person3D {
    pub detection: Person2D,
    pub keypoints: [Option<Vector3<f32>>; NUM_KEYPOINTS],
}

impl Person3D {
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
    let mut keypoints = [None; NUM_KEYPOINTS];
    for (out, &[x, y, score]) in keypoints.iter_mut().zip(person.keypoints.iter()) {
        if score < params.min_keypoint_score {
            continue;
        }
        let (u, v) = (x - 0.5, y - 0.5);
        *out = depth
            .depth_near(u, v, params.radius_px, params.min_depth_m, params.max_depth_m)
            .map(|d| frame.from_optical(intrinsics.deproject(u, v, d)));
    }
    Person3D { detection: person.clone(), keypoints }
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
        // 2 m everywhere, a 1.5 m patch near (40, 24), a hole around (10, 10).
        let mut data = vec![2000u16; 64 * 48];
        data[24 * 64 + 42] = 1500;
        for y in 5..16 {
            for x in 5..16 {
                data[y * 64 + x] = 0;
            }
        }
        let depth = DepthImage { width: 64, height: 48, data: DepthData::U16 { data, scale: 0.001 } };
        let mut kps = [[0.0, 0.0, 0.0]; NUM_KEYPOINTS];
        kps[0] = [32.5, 24.5, 0.9]; // principal point, 2 m
        kps[1] = [40.5, 24.5, 0.9]; // the 1.5 m pixel is 2 px away
        kps[2] = [10.5, 10.5, 0.9]; // in the hole
        kps[3] = [32.5, 24.5, 0.3]; // low score
        let person = Person2D { bbox: [0.0, 0.0, 64.0, 48.0], score: 0.9, keypoints: kps };
        let p = lift(&person, &depth, &intr, &OutputFrame::default(), &LiftParams::default());
        assert_eq!(p.keypoints[0], Some(Vector3::new(2.0, 0.0, 0.0)));
        let k1 = p.keypoints[1].unwrap();
        assert!((k1.x - 1.5).abs() < 1e-6 && (k1.y + 8.0 / 50.0 * 1.5).abs() < 1e-6, "{k1}");
        assert_eq!(p.keypoints[2], None);
        assert_eq!(p.keypoints[3], None);
        assert_eq!(p.keypoints[4], None);
    }
}
