//! A synthetic RGB-D sensor for testing the perception stages without a camera: people posed
//! by a body model, seen by a RealSense-like camera. It produces what the real pipeline gets:
//! 2D keypoints as a pose network reports them (pixel noise, low scores and guesses for hidden
//! joints, hidden face points sometimes scored above 0.5 as in profile, left/right swaps in
//! profile and more often from behind, keypoints outside the image missing, missed detections
//! when a person is barely seen and now and then at random) and an aligned 16-bit depth image
//! with D435-like noise (sigma grows with the square of the distance) and holes, rendered by
//! ray casting the bodies' capsules, a wall and the floor.
//!
//! Its truth is independent of the code under test: the camera model (pinhole, librealsense's
//! pixel-centre convention), the axes, the camera's pitch and the accelerometer reading are
//! written here again from their definitions; nothing of `pepper_kit::perception` but its data
//! types is used.

pub mod body;
pub mod eval;
pub mod recording;
pub mod scenes;

use nalgebra::{Vector2, Vector3};
use pepper_kit::perception::camera::{Distortion, Intrinsics};
use pepper_kit::perception::depth::{DepthData, DepthImage};
use pepper_kit::perception::keypoints::{NUM_KEYPOINTS, Person2D};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

/// The D435's colour camera sits this far to the left (+y) of `camera_link` (the depth origin),
/// per realsense2_description's `_d435.urdf.xacro`: the tests' own statement of it.
pub const COLOR_LEFT_OF_CAMERA_LINK_M: f64 = 0.015;

use body::{Body, CAMERA_HEIGHT, Pose, body, ray_capsule};

/// The wall behind the scene, metres ahead of the camera.
pub const WALL_X: f32 = 9.0;

/// RealSense D435i colour intrinsics at 1280x720 (typical factory values), optionally scaled.
pub fn d435_intrinsics(scale: f32) -> Intrinsics {
    Intrinsics {
        width: (1280.0 * scale) as u32,
        height: (720.0 * scale) as u32,
        fx: 910.0 * scale,
        fy: 910.0 * scale,
        ppx: 640.0 * scale - 0.5,
        ppy: 360.0 * scale - 0.5,
        distortion: Distortion::None,
    }
}

/// An angle in degrees wrapped to [-180, 180).
pub fn wrap(a: f32) -> f32 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

/// Angle in degrees (0..=180) between the horizontal direction `yaw` and the horizontal
/// direction from `from` to `to`.
pub fn angle_to(yaw: f32, from: &Vector3<f32>, to: &Vector3<f32>) -> f32 {
    let bearing = (to.y - from.y).atan2(to.x - from.x).to_degrees();
    wrap(yaw - bearing).abs()
}

/// What is true about one person in a frame, in the level world frame (x ahead of the camera
/// along the floor, z up, the camera at the origin).
#[derive(Clone, Debug)]
pub struct Truth {
    pub pelvis: Vector3<f32>,
    pub head: Vector3<f32>,
    pub torso_yaw: f32,
    pub head_yaw: f32,
    /// At least five of the person's joints are inside the image (whether hidden or not).
    pub in_view: bool,
}

/// One simulated frame.
pub struct SimFrame {
    pub detections: Vec<Person2D>,
    pub depth: DepthImage,
    pub truth: Vec<Truth>,
}

/// Noise settings of the simulated sensor and network.
#[derive(Clone, Debug)]
pub struct SensorNoise {
    pub keypoint_px: f32,
    pub hidden_keypoint_px: f32,
    /// Depth sigma = depth_coeff * z^2 (0.0025: 1 cm at 2 m, like a D435 at 1280x720).
    pub depth_coeff: f32,
    pub hole_rate: f32,
    /// Chance of a left/right swap of the keypoints in a profile view, and from behind.
    pub swap_rate: f32,
    pub back_swap_rate: f32,
    /// Chance that a hidden face keypoint is scored 0.5-0.7 anyway.
    pub confident_hidden_face: f32,
    /// Chance that the network misses a person it sees well.
    pub miss_rate: f32,
}

impl Default for SensorNoise {
    fn default() -> Self {
        SensorNoise {
            keypoint_px: 2.0,
            hidden_keypoint_px: 7.0,
            depth_coeff: 0.0025,
            hole_rate: 0.03,
            swap_rate: 0.03,
            back_swap_rate: 0.3,
            confident_hidden_face: 0.25,
            miss_rate: 0.02,
        }
    }
}

/// The camera: its intrinsics, its pitch (degrees, positive looking up) and its yaw
/// (degrees, positive turning left, about the vertical axis; applied after the pitch), at the
/// world's origin, `height_m` above the floor. The world's axes stay level and fixed: a camera
/// turned on a moving head sees people who stand still in the world.
pub struct Simulator {
    pub intr: Intrinsics,
    pub noise: SensorNoise,
    pub pitch_deg: f32,
    pub yaw_deg: f32,
    pub height_m: f32,
    rng: StdRng,
}

/// Face keypoints are hidden by less than body keypoints (they sit on the head's surface).
fn hidden_margin(k: usize) -> f32 {
    if k <= 4 { 0.04 } else { 0.16 }
}

const LEFT_RIGHT: [(usize, usize); 8] = [(1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14), (15, 16)];

impl Simulator {
    pub fn new(intr: Intrinsics, noise: SensorNoise, seed: u64) -> Self {
        Simulator {
            intr,
            noise,
            pitch_deg: 0.0,
            yaw_deg: 0.0,
            height_m: CAMERA_HEIGHT,
            rng: StdRng::seed_from_u64(seed),
        }
    }

    /// The camera's forward (optical axis), left and up directions in the world.
    fn axes(&self) -> (Vector3<f32>, Vector3<f32>, Vector3<f32>) {
        let (p, y) = (self.pitch_deg.to_radians(), self.yaw_deg.to_radians());
        let turn = |v: Vector3<f32>| Vector3::new(v.x * y.cos() - v.y * y.sin(), v.x * y.sin() + v.y * y.cos(), v.z);
        (turn(Vector3::new(p.cos(), 0.0, p.sin())), turn(Vector3::y()), turn(Vector3::new(-p.sin(), 0.0, p.cos())))
    }

    /// What the accelerometer reads at rest, in the optical frame (x right, y down, z
    /// forward): the reaction to gravity, pointing up, 9.81 m/s^2.
    pub fn accel_optical(&self) -> [f32; 3] {
        let (f, l, u) = self.axes();
        let up = Vector3::z() * 9.81;
        [-up.dot(&l), -up.dot(&u), up.dot(&f)]
    }

    /// Nearest surface along a world ray direction (unit) from the camera, over all bodies,
    /// the wall and the floor.
    fn cast(bodies: &[Body], ray: &Vector3<f32>, height_m: f32) -> f32 {
        let mut t = if ray.x > 1e-6 { WALL_X / ray.x } else { f32::INFINITY };
        if ray.z < -1e-6 {
            t = t.min(-height_m / ray.z);
        }
        for b in bodies {
            let to_centre = b.head_centre - Vector3::z() * 0.8;
            let along = to_centre.dot(ray);
            if (to_centre - ray * along).norm() > 1.1 {
                continue;
            }
            for c in &b.capsules {
                if let Some(h) = ray_capsule(ray, c) {
                    t = t.min(h);
                }
            }
        }
        t
    }

    /// Pixel (librealsense convention: the top-left pixel's centre is (0, 0)) of a world
    /// point, and its optical depth, if in front of the camera.
    fn project(&self, p: &Vector3<f32>) -> Option<([f32; 2], f32)> {
        let (f, l, u) = self.axes();
        let (x, y, z) = (-p.dot(&l), -p.dot(&u), p.dot(&f));
        (z > 0.1).then(|| ([self.intr.fx * x / z + self.intr.ppx, self.intr.fy * y / z + self.intr.ppy], z))
    }

    /// The world direction (unit) of a pixel's ray.
    fn ray(&self, u: f32, v: f32) -> Vector3<f32> {
        let (f, l, up) = self.axes();
        let (x, y) = ((u - self.intr.ppx) / self.intr.fx, (v - self.intr.ppy) / self.intr.fy);
        (f - l * x - up * y).normalize()
    }

    fn depth_at(&mut self, bodies: &[Body], x: u32, y: u32) -> u16 {
        if self.rng.random::<f32>() < self.noise.hole_rate {
            return 0;
        }
        let ray = self.ray(x as f32, y as f32);
        let t = Self::cast(bodies, &ray, self.height_m);
        let z = t * ray.dot(&self.axes().0); // optical depth
        if !z.is_finite() || z > 12.0 {
            return 0;
        }
        let sigma = self.noise.depth_coeff * z * z;
        let noisy = z + Normal::new(0.0, sigma).unwrap().sample(&mut self.rng);
        (noisy * 1000.0).round().clamp(0.0, 65535.0) as u16
    }

    /// A score and a pixel noise for a keypoint the network sees, guesses (hidden) or does
    /// not place (outside the image).
    fn score(&mut self, k: usize, inside: bool, hidden: bool, depth: f32) -> (f32, f32) {
        let n = &self.noise;
        if !inside {
            (0.0, n.hidden_keypoint_px)
        } else if hidden && k <= 4 {
            let s = if self.rng.random::<f32>() < n.confident_hidden_face {
                self.rng.random_range(0.5..0.7)
            } else {
                self.rng.random_range(0.05..0.45)
            };
            (s, n.hidden_keypoint_px)
        } else if hidden {
            (self.rng.random_range(0.3..0.8), n.hidden_keypoint_px)
        } else {
            // Small, far faces are scored a little lower.
            let top = if k <= 4 && depth > 5.0 { 0.9 } else { 0.99 };
            (self.rng.random_range(0.75..top), n.keypoint_px)
        }
    }

    /// Simulates one frame. With `full`, every depth pixel is rendered; otherwise only those
    /// within `patch_radius` of the reported keypoints (all the lifting stage reads).
    pub fn frame(&mut self, poses: &[Pose], full: bool, patch_radius: f32) -> SimFrame {
        // The body model stands on a floor CAMERA_HEIGHT below the camera: move it to this one.
        let dz = Vector3::z() * (CAMERA_HEIGHT - self.height_m);
        let bodies: Vec<Body> = poses
            .iter()
            .map(|p| {
                let mut b = body(p);
                b.joints.iter_mut().for_each(|j| *j += dz);
                b.capsules.iter_mut().for_each(|c| (c.a, c.b) = (c.a + dz, c.b + dz));
                b.head_centre += dz;
                b
            })
            .collect();
        let (w, h) = (self.intr.width as f32, self.intr.height as f32);
        let mut truth = Vec::new();
        let mut detections = Vec::new();
        for (b, pose) in bodies.iter().zip(poses) {
            let mut kps = [[0.0f32; 3]; NUM_KEYPOINTS];
            let mut visible = 0;
            let mut in_image = 0;
            let mut truth_px = Vec::new();
            for (k, j) in b.joints.iter().enumerate() {
                let Some((px, z)) = self.project(j) else { continue };
                let inside = px[0] >= -0.5 && px[0] < w - 0.5 && px[1] >= -0.5 && px[1] < h - 0.5;
                let hit = Self::cast(&bodies, &j.normalize(), self.height_m);
                let hidden = hit < j.norm() - hidden_margin(k);
                let (score, sigma) = self.score(k, inside, hidden, z);
                if inside {
                    in_image += 1;
                    truth_px.push(px);
                    if !hidden {
                        visible += 1;
                    }
                }
                let n = Normal::new(0.0, sigma).unwrap();
                // The network's convention: the top-left pixel's centre is (0.5, 0.5).
                kps[k] = [px[0] + 0.5 + n.sample(&mut self.rng), px[1] + 0.5 + n.sample(&mut self.rng), score];
            }
            let pelvis = (b.joints[11] + b.joints[12]) / 2.0;
            truth.push(Truth {
                pelvis,
                head: (b.joints[1] + b.joints[2]) / 2.0,
                torso_yaw: pose.torso_yaw,
                head_yaw: pose.head_yaw,
                in_view: in_image >= 5,
            });
            if visible < 3 || self.rng.random::<f32>() < self.noise.miss_rate {
                continue; // the network misses a person it barely sees, and now and then any
            }
            let view = angle_to(pose.torso_yaw, &pelvis, &Vector3::zeros());
            let swap = if view > 150.0 {
                self.noise.back_swap_rate
            } else if (70.0..=110.0).contains(&view) {
                self.noise.swap_rate
            } else {
                0.0
            };
            if self.rng.random::<f32>() < swap {
                for (l, r) in LEFT_RIGHT {
                    kps.swap(l, r);
                }
            }
            let (mut x1, mut y1, mut x2, mut y2) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
            for p in &truth_px {
                x1 = x1.min(p[0]);
                y1 = y1.min(p[1]);
                x2 = x2.max(p[0]);
                y2 = y2.max(p[1]);
            }
            let margin = 0.08 * (y2 - y1);
            detections.push(Person2D {
                bbox: [
                    (x1 - margin).clamp(0.0, w),
                    (y1 - margin).clamp(0.0, h),
                    (x2 + margin).clamp(0.0, w),
                    (y2 + margin).clamp(0.0, h),
                ],
                score: self.rng.random_range(0.75..0.95),
                keypoints: kps,
            });
        }

        let (iw, ih) = (self.intr.width, self.intr.height);
        let mut data = vec![0u16; (iw * ih) as usize];
        if full {
            for y in 0..ih {
                for x in 0..iw {
                    data[(y * iw + x) as usize] = self.depth_at(&bodies, x, y);
                }
            }
        } else {
            let r = patch_radius.ceil() as i64 + 1;
            let mut done = vec![false; data.len()];
            for d in &detections {
                for k in &d.keypoints {
                    if !(k[0].is_finite() && k[1].is_finite()) {
                        continue;
                    }
                    let (cx, cy) = ((k[0] - 0.5).round() as i64, (k[1] - 0.5).round() as i64);
                    for y in (cy - r).max(0)..(cy + r + 1).min(ih as i64) {
                        for x in (cx - r).max(0)..(cx + r + 1).min(iw as i64) {
                            let i = (y as u32 * iw + x as u32) as usize;
                            if !done[i] {
                                done[i] = true;
                                data[i] = self.depth_at(&bodies, x as u32, y as u32);
                            }
                        }
                    }
                }
            }
        }
        SimFrame {
            detections,
            depth: DepthImage { width: iw, height: ih, data: DepthData::U16 { data, scale: 0.001 } },
            truth,
        }
    }
}

/// Ground position helper.
pub fn at(x: f32, y: f32) -> Vector2<f32> {
    Vector2::new(x, y)
}
