//! A body model: 3D COCO joints of a person from their ground position, torso yaw, head yaw
//! and an arm pose, and the capsules that make up their surface for depth rendering.
//! Frame: camera_link (x forward, y left, z up) with the camera at the origin, 1.25 m above
//! the floor (the height of the camera in the paper's dataset).

use nalgebra::{Vector2, Vector3};

/// Height of the camera above the floor.
pub const CAMERA_HEIGHT: f32 = 1.25;

/// How the arms are held.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Arms {
    /// Swinging with the walk at this phase (radians).
    Swing(f32),
    Crossed,
}

/// A person's pose at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Ground position (x, y) in camera_link.
    pub at: Vector2<f32>,
    /// Direction the torso faces, degrees (180 = facing the camera from in front of it).
    pub torso_yaw: f32,
    /// Direction the head faces, degrees.
    pub head_yaw: f32,
    pub arms: Arms,
    /// Walking phase for the legs (radians); 0 standing.
    pub stride: f32,
    /// The person's build: height as a fraction of 1.75 m, shoulder half-width (joint to
    /// body centre), metres. People differ; the estimators assume an average adult.
    pub build: Build,
}

/// A person's dimensions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Build {
    pub height: f32,
    pub shoulder: f32,
}

impl Build {
    pub const AVERAGE: Build = Build { height: 1.0, shoulder: 0.19 };
}

impl Pose {
    /// A person standing at `at` with torso and head yaws, arms down, average build.
    #[allow(dead_code)] // the benchmarks' crowd
    pub fn standing(at: Vector2<f32>, torso_yaw: f32, head_yaw: f32) -> Pose {
        Pose { at, torso_yaw, head_yaw, arms: Arms::Swing(0.0), stride: 0.0, build: Build::AVERAGE }
    }
}

/// A capsule: a segment with a radius.
#[derive(Clone, Copy, Debug)]
pub struct Capsule {
    pub a: Vector3<f32>,
    pub b: Vector3<f32>,
    pub r: f32,
}

/// The 17 joints and the surface of a posed person.
#[derive(Clone, Debug)]
pub struct Body {
    pub joints: [Vector3<f32>; 17],
    pub capsules: Vec<Capsule>,
    pub head_centre: Vector3<f32>,
}

fn dir(yaw_deg: f32) -> Vector3<f32> {
    let r = yaw_deg.to_radians();
    Vector3::new(r.cos(), r.sin(), 0.0)
}

/// Poses a body.
pub fn body(p: &Pose) -> Body {
    let floor = -CAMERA_HEIGHT;
    let base = Vector3::new(p.at.x, p.at.y, floor);
    let f = dir(p.torso_yaw);
    let l = Vector3::z().cross(&f);
    let (h, w) = (p.build.height, p.build.shoulder / 0.19);
    // Heights scale with the person, widths with their shoulders.
    let at = |side: f32, fwd: f32, up: f32| base + l * (side * w) + f * fwd + Vector3::z() * (up * h);
    let hf = dir(p.head_yaw);
    let hl = Vector3::z().cross(&hf);
    let head_centre = at(0.0, 0.0, 1.62);
    let hs = 0.9 + 0.1 * h; // heads vary less than bodies
    let head = |side: f32, fwd: f32, up: f32| head_centre + (hl * side + hf * fwd + Vector3::z() * up) * hs;

    let swing = |phase: f32| 0.22 * phase.sin();
    let (lk, rk, la, ra) = (swing(p.stride) * 0.5, -swing(p.stride) * 0.5, swing(p.stride), -swing(p.stride));
    let (l_elbow, r_elbow, l_wrist, r_wrist) = match p.arms {
        Arms::Swing(ph) => {
            let s = 0.15 * ph.sin();
            (at(0.21, -s * 0.5, 1.17), at(-0.21, s * 0.5, 1.17), at(0.22, -s, 0.90), at(-0.22, s, 0.90))
        }
        Arms::Crossed => (at(0.2, 0.14, 1.2), at(-0.2, 0.14, 1.2), at(-0.1, 0.24, 1.27), at(0.1, 0.26, 1.25)),
    };
    let joints = [
        head(0.0, 0.105, 0.0),     // nose
        head(0.032, 0.085, 0.035), // left eye
        head(-0.032, 0.085, 0.035),
        head(0.075, 0.0, 0.02), // left ear
        head(-0.075, 0.0, 0.02),
        at(0.19, 0.0, 1.44), // left shoulder
        at(-0.19, 0.0, 1.44),
        l_elbow,
        r_elbow,
        l_wrist,
        r_wrist,
        at(0.11, 0.0, 0.95), // left hip
        at(-0.11, 0.0, 0.95),
        at(0.11, lk, 0.5), // left knee
        at(-0.11, rk, 0.5),
        at(0.11, la, 0.08), // left ankle
        at(-0.11, ra, 0.08),
    ];
    let j = |i: usize| joints[i];
    let cap = |a: Vector3<f32>, b: Vector3<f32>, r: f32| Capsule { a, b, r };
    let capsules = vec![
        cap(at(0.0, 0.0, 1.0), at(0.0, 0.0, 1.35), 0.14),           // trunk
        cap(at(0.12, 0.0, 1.38), at(-0.12, 0.0, 1.38), 0.08),       // shoulder girdle
        cap(at(0.07, 0.0, 0.97), at(-0.07, 0.0, 0.97), 0.11),       // pelvis
        cap(at(0.0, 0.0, 1.42), head_centre, 0.05),                 // neck
        cap(head_centre, head_centre + Vector3::z() * 0.02, 0.095), // head
        cap(head(0.0, 0.07, 0.02), head(0.0, 0.1, 0.0), 0.02),      // the nose, which hides the far eye
        cap(j(5), j(7), 0.045),
        cap(j(6), j(8), 0.045),
        cap(j(7), j(9), 0.04),
        cap(j(8), j(10), 0.04),
        cap(j(11), j(13), 0.075),
        cap(j(12), j(14), 0.075),
        cap(j(13), j(15), 0.055),
        cap(j(14), j(16), 0.055),
    ];
    Body { joints, capsules, head_centre }
}

/// Distance along a unit ray from the origin to a capsule's surface: the nearest hit of its
/// cylinder (between the end caps) and of its two end spheres.
pub fn ray_capsule(ray: &Vector3<f32>, c: &Capsule) -> Option<f32> {
    let mut best: Option<f32> = None;
    let mut keep = |t: f32| {
        if t > 0.0 && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    let ba = c.b - c.a;
    let oa = -c.a;
    let baba = ba.dot(&ba);
    let bard = ba.dot(ray);
    let baoa = ba.dot(&oa);
    let a = baba - bard * bard;
    let b = baba * ray.dot(&oa) - baoa * bard;
    let cc = baba * oa.dot(&oa) - baoa * baoa - c.r * c.r * baba;
    let h = b * b - a * cc;
    if h >= 0.0 && a.abs() > 1e-12 {
        let t = (-b - h.sqrt()) / a;
        let y = baoa + t * bard;
        if y > 0.0 && y < baba {
            keep(t);
        }
    }
    for centre in [c.a, c.b] {
        let oc = -centre;
        let b2 = ray.dot(&oc);
        let h2 = b2 * b2 - (oc.dot(&oc) - c.r * c.r);
        if h2 > 0.0 {
            keep(-b2 - h2.sqrt());
        }
    }
    best
}
