//! Depth for colour pixels from a depth image that is *not* aligned to the colour camera.
//!
//! Aligning the whole depth image to colour inside the RealSense ROS 1 wrapper costs most of
//! a Jetson's CPU, and the keypoints need depth at 17 pixels per person only. So only those
//! are registered: for a colour pixel, the depth pixels that can see the same surface lie on
//! its epipolar segment in the depth image (the colour ray between the minimum and maximum
//! depth, projected into the depth camera). Each depth pixel near that segment is
//! deprojected with the depth intrinsics, moved into the colour optical frame with the
//! driver's depth-to-colour extrinsics, and projected into the colour image; the nearest of
//! those landing within the search radius of the keypoint gives its depth (the colour optical
//! frame's z), the nearest surface among them as for an aligned image
//! ([`nearest_cluster_median`]).

use nalgebra::{Isometry3, Point3};

use super::camera::Intrinsics;
use super::depth::{DepthImage, nearest_cluster_median};

/// Where to look for the depth of a keypoint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// Radius of the circle around the pixel, colour pixels.
    pub radius: f32,
    /// Valid depths, metres.
    pub min: f32,
    pub max: f32,
    /// The camera's depth noise: sigma = `noise_per_m2` x z^2.
    pub noise_per_m2: f32,
}

impl Window {
    /// A window with the D435's noise at 1280x720 (0.0025 z^2).
    pub fn new(radius: f32, min: f32, max: f32) -> Self {
        Window { radius, min, max, noise_per_m2: 0.0025 }
    }
}

/// The depth of a colour pixel: the nearest surface within `radius` pixels of `(u, v)`
/// (pixel-centre coordinates), in `[min, max]` metres, in the colour camera's optical frame.
pub trait DepthLookup {
    fn depth_near(&self, u: f32, v: f32, w: &Window) -> Option<f32>;
}

/// An aligned depth image: the colour pixel is the depth pixel.
impl DepthLookup for DepthImage {
    fn depth_near(&self, u: f32, v: f32, w: &Window) -> Option<f32> {
        self.near_surface_in_circle(u, v, w.radius, w.min, w.max, w.noise_per_m2)
    }
}

/// A depth image with its own camera, registered to the colour camera on demand.
pub struct Registered<'a> {
    pub depth: &'a DepthImage,
    pub depth_intrinsics: &'a Intrinsics,
    pub colour_intrinsics: &'a Intrinsics,
    /// Points from the depth optical frame to the colour optical frame.
    pub depth_to_colour: &'a Isometry3<f32>,
}

/// Depth samples along the colour ray used to bound the epipolar segment.
const SEGMENT_SAMPLES: usize = 9;
/// The largest search window in the depth image, pixels per side.
const MAX_WINDOW: f32 = 400.0;

impl DepthLookup for Registered<'_> {
    fn depth_near(&self, u: f32, v: f32, w: &Window) -> Option<f32> {
        let Window { radius, min, max, noise_per_m2 } = *w;
        if !(u.is_finite() && v.is_finite()) || min <= 0.0 {
            return None;
        }
        let (ci, di) = (self.colour_intrinsics, self.depth_intrinsics);
        let colour_to_depth = self.depth_to_colour.inverse();
        // The bounding box of the epipolar segment, sampled evenly in inverse depth.
        let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
        for i in 0..SEGMENT_SAMPLES {
            let s = i as f32 / (SEGMENT_SAMPLES - 1) as f32;
            let z = 1.0 / (1.0 / min + s * (1.0 / max - 1.0 / min));
            let p = colour_to_depth * Point3::from(ci.deproject(u, v, z));
            if p.z <= 0.0 {
                continue;
            }
            let [px, py] = di.project([p.x, p.y, p.z]);
            (x0, y0, x1, y1) = (x0.min(px), y0.min(py), x1.max(px), y1.max(py));
        }
        if x0 > x1 {
            return None;
        }
        // The circle in colour pixels covers this many depth pixels, plus a pixel of slack.
        let margin = radius * (di.fx / ci.fx).max(di.fy / ci.fy) + 1.5;
        let clamp_w = |x: f32| x.clamp(0.0, self.depth.width as f32 - 1.0);
        let clamp_h = |y: f32| y.clamp(0.0, self.depth.height as f32 - 1.0);
        let (x0, x1) = (clamp_w((x0 - margin).floor()), clamp_w((x1 + margin).ceil()));
        let (y0, y1) = (clamp_h((y0 - margin).floor()), clamp_h((y1 + margin).ceil()));
        if x1 - x0 > MAX_WINDOW || y1 - y0 > MAX_WINDOW {
            return None;
        }
        let r2 = radius * radius;
        let mut samples = Vec::with_capacity(96);
        for y in y0 as u32..=y1 as u32 {
            for x in x0 as u32..=x1 as u32 {
                let Some(d) = self.depth.metres(x, y) else { continue };
                let q = self.depth_to_colour * Point3::from(di.deproject(x as f32, y as f32, d));
                if !(min..=max).contains(&q.z) {
                    continue;
                }
                let [qu, qv] = ci.project([q.x, q.y, q.z]);
                if (qu - u).powi(2) + (qv - v).powi(2) <= r2 {
                    samples.push(q.z);
                }
            }
        }
        nearest_cluster_median(&mut samples, noise_per_m2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::camera::Distortion;
    use crate::perception::depth::DepthData;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn cam(w: u32, h: u32, f: f32) -> Intrinsics {
        Intrinsics {
            width: w,
            height: h,
            fx: f,
            fy: f,
            ppx: w as f32 / 2.0,
            ppy: h as f32 / 2.0,
            distortion: Distortion::None,
        }
    }

    /// A depth image of a plane at `z` metres (depth frame) with a box at `near` metres.
    fn scene(di: &Intrinsics, z: f32, near: f32, bx: std::ops::Range<u32>, by: std::ops::Range<u32>) -> DepthImage {
        let mut data = vec![0u16; (di.width * di.height) as usize];
        for y in 0..di.height {
            for x in 0..di.width {
                let d = if bx.contains(&x) && by.contains(&y) { near } else { z };
                data[(y * di.width + x) as usize] = (d * 1000.0) as u16;
            }
        }
        DepthImage { width: di.width, height: di.height, data: DepthData::U16 { data, scale: 0.001 } }
    }

    #[test]
    fn identity_registration_is_the_aligned_lookup() {
        let c = cam(64, 48, 60.0);
        let depth = scene(&c, 2.0, 1.2, 40..44, 20..24);
        let iso = Isometry3::identity();
        let reg = Registered { depth: &depth, depth_intrinsics: &c, colour_intrinsics: &c, depth_to_colour: &iso };
        for (u, v) in [(10.0, 10.0), (41.0, 21.0), (37.5, 22.0), (2.0, 46.0)] {
            let a = depth.depth_near(u, v, &Window::new(3.0, 0.2, 6.0));
            let r = reg.depth_near(u, v, &Window::new(3.0, 0.2, 6.0));
            assert_eq!(a.map(|d| (d * 1000.0).round()), r.map(|d| (d * 1000.0).round()), "({u}, {v})");
        }
    }

    #[test]
    fn a_shifted_depth_camera_finds_the_surface_by_its_geometry() {
        // Colour 1280x720 f=910; depth 848x480 f=420, 15 mm to the colour camera's left
        // (the depth origin is at x = -0.015 in the colour optical frame), rotated 1 degree.
        let ci = cam(1280, 720, 910.0);
        let di = cam(848, 480, 420.0);
        let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1f32.to_radians());
        let depth_to_colour = Isometry3::from_parts(Translation3::new(-0.015, 0.0, 0.0), rot);
        // A fronto-parallel plane 3 m away and a 0.1 m patch at 0.8 m, in the depth camera.
        let depth = scene(&di, 3.0, 0.8, 420..440, 230..250);
        let reg = Registered {
            depth: &depth,
            depth_intrinsics: &di,
            colour_intrinsics: &ci,
            depth_to_colour: &depth_to_colour,
        };
        // Where the patch's centre shows in colour, computed independently by hand:
        // depth pixel (430, 240) at 0.8 m -> depth-frame point, then into colour.
        let p = depth_to_colour * Point3::from(di.deproject(430.0, 240.0, 0.8));
        let [u, v] = ci.project([p.x, p.y, p.z]);
        let d = reg.depth_near(u, v, &Window::new(5.0, 0.2, 6.0)).unwrap();
        assert!((d - p.z).abs() < 0.01, "patch depth {d} vs {}", p.z);
        // Far from the patch the plane is found, at its colour-frame depth.
        let q = depth_to_colour * Point3::from(di.deproject(100.0, 100.0, 3.0));
        let [u, v] = ci.project([q.x, q.y, q.z]);
        let d = reg.depth_near(u, v, &Window::new(5.0, 0.2, 6.0)).unwrap();
        assert!((d - q.z).abs() < 0.02, "plane depth {d} vs {}", q.z);
        // A keypoint with no position has no depth.
        assert_eq!(reg.depth_near(f32::NAN, 1.0, &Window::new(5.0, 0.2, 6.0)), None);
    }
}
