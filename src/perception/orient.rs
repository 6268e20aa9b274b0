//! Torso and head orientation of one person in one frame, with their uncertainty, and where
//! their pelvis is.
//!
//! The paper crosses the shoulder vectors (torso) and the eye vectors (gaze). That needs both
//! shoulders and both eyes with good depth, which a social robot rarely gets: in profile the
//! far shoulder is hidden and takes the depth of the body in front of it, close up the hips are
//! out of the picture, and two eyes 6 cm apart are too short a baseline for a D435 at 3 m.
//! Here the yaw is inferred from every cue that survives, by evaluating the likelihood of each
//! candidate yaw on a grid (2.5 degrees):
//!
//! - **across the line of sight** (from the pixels, reliable even for hidden joints): how far
//!   apart the shoulders and the hips are, against an adult's widths; the face keypoints against
//!   a head model, the head's centre held near the torso's midline;
//! - **along the line of sight** (from the depth, only for keypoints seen well): which shoulder
//!   and which hip is nearer, with a robust likelihood so a wrong depth is an outlier, not a pull;
//! - **which keypoints the network sees** (their scores): the near side in profile, the face
//!   from the front, only the back of the head from behind;
//! - **the head turns at most so far from the torso**: a von Mises coupling of the two yaws.
//!
//! The network sometimes swaps left and right (most often from behind, which would report a
//! person facing the robot when they turn their back): the swap is a hypothesis with a prior,
//! weighed with the rest. The result for each yaw is the posterior's mode (refined between grid
//! points) and its spread, the measurement noise the tracker's filters use. Gaze is the head's
//! yaw, and is missing only when the face is not seen.
//!
//! Yaw: the direction a person faces in the output frame's horizontal plane, degrees in
//! (-180, 180], 0 along +x: a person squarely facing a camera at the origin from +x has yaw 180.
//! The quaternion is the rotation about z from `[1, 0, 0]` to that direction: `(w, x, y, z) =
//! (cos(yaw/2), 0, 0, sin(yaw/2))` (the paper's printed quaternion is a half-turn instead).

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::keypoints::{Kp, is_missing};
use super::lift::{Person3D, behind_surface};

/// `[orient]` settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OrientParams {
    /// The face is seen (and a gaze reported) when the nose or an eye is scored at least this.
    pub min_face_score: f32,
    /// Keypoints scored at least this are seen; lower ones are the network's guesses.
    pub seen_score: f32,
    /// Pixel noise of seen and of guessed keypoints.
    pub seen_sigma_px: f32,
    pub guessed_sigma_px: f32,
    /// Shoulder and hip widths, joint to joint, of an adult, metres, and their spread across
    /// people as a fraction.
    pub shoulder_width_m: f32,
    pub hip_width_m: f32,
    pub width_spread: f32,
    /// Neck-to-pelvis height assumed when no hip is seen, metres.
    pub assumed_torso_length_m: f32,
    /// How far people turn the head from the torso: sigma of the coupling, degrees.
    pub head_turn_sigma_deg: f32,
    /// Prior probability that the network swapped left and right.
    pub swap_prior: f32,
    /// A yaw whose posterior spread exceeds this is no measurement, degrees.
    pub max_sigma_deg: f32,
}

impl Default for OrientParams {
    fn default() -> Self {
        OrientParams {
            min_face_score: 0.5,
            seen_score: 0.7,
            seen_sigma_px: 3.0,
            guessed_sigma_px: 10.0,
            shoulder_width_m: 0.36,
            hip_width_m: 0.22,
            width_spread: 0.12,
            assumed_torso_length_m: 0.5,
            head_turn_sigma_deg: 45.0,
            swap_prior: 0.1,
            max_sigma_deg: 60.0,
        }
    }
}

impl OrientParams {
    pub fn validate(&self) -> Result<(), String> {
        let unit = [("orient.min_face_score", self.min_face_score), ("orient.seen_score", self.seen_score)];
        for (key, v) in unit {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{key} = {v} must be in [0, 1]"));
            }
        }
        if !(self.swap_prior >= 0.0 && self.swap_prior < 0.5) {
            return Err(format!("orient.swap_prior = {} must be in [0, 0.5)", self.swap_prior));
        }
        let positive = [
            ("orient.seen_sigma_px", self.seen_sigma_px),
            ("orient.guessed_sigma_px", self.guessed_sigma_px),
            ("orient.shoulder_width_m", self.shoulder_width_m),
            ("orient.hip_width_m", self.hip_width_m),
            ("orient.width_spread", self.width_spread),
            ("orient.assumed_torso_length_m", self.assumed_torso_length_m),
            ("orient.head_turn_sigma_deg", self.head_turn_sigma_deg),
            ("orient.max_sigma_deg", self.max_sigma_deg),
        ];
        for (key, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{key} = {v} must be positive"));
            }
        }
        if self.shoulder_width_m > 1.0 || self.hip_width_m > 1.0 || self.assumed_torso_length_m > 1.5 {
            return Err("orient.shoulder_width_m, hip_width_m (at most 1 m) and assumed_torso_length_m (at most 1.5 m) are body sizes in metres".into());
        }
        Ok(())
    }
}

/// A horizontal direction with its yaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heading {
    /// Unit vector in the horizontal plane.
    pub dir: Vector2<f32>,
    /// Degrees in (-180, 180].
    pub yaw_deg: f32,
}

impl Heading {
    pub fn from_yaw_deg(yaw_deg: f32) -> Self {
        let r = yaw_deg.to_radians();
        Heading { dir: Vector2::new(r.cos(), r.sin()), yaw_deg: wrap_deg(yaw_deg) }
    }
}

/// A yaw with its standard deviation, degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub yaw_deg: f32,
    pub sigma_deg: f32,
}

/// One frame's orientation of one person.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Orientation {
    pub torso: Option<Estimate>,
    /// The head's yaw; missing when the face is not seen.
    pub gaze: Option<Estimate>,
    /// The network most probably swapped left and right.
    pub swapped: bool,
}

/// An angle in degrees wrapped to (-180, 180].
pub fn wrap_deg(a: f32) -> f32 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    if w <= -180.0 { w + 360.0 } else { w }
}

/// Rotation about z from `[1, 0, 0]` to the direction of `yaw_deg`, as `[w, x, y, z]`.
pub fn yaw_quaternion(yaw_deg: f32) -> [f32; 4] {
    let half = yaw_deg.to_radians() / 2.0;
    [half.cos(), 0.0, 0.0, half.sin()]
}

const BINS: usize = 144;
const STEP_DEG: f32 = 360.0 / BINS as f32;

/// The head model: (keypoint, forward, left) offsets from the head's vertical axis, metres
/// (adult averages: interpupillary distance 6.4 cm, head breadth 15 cm, the nose tip 9-10 cm
/// in front of the ears).
const FACE: [(Kp, f32, f32); 5] = [
    (Kp::Nose, 0.095, 0.0),
    (Kp::LeftEye, 0.075, 0.032),
    (Kp::RightEye, 0.075, -0.032),
    (Kp::LeftEar, -0.01, 0.072),
    (Kp::RightEar, -0.01, -0.072),
];

/// Where each face keypoint's surface faces, (forward, left), and how far past side-on it
/// stays visible (the cosine with the direction to the camera above which it is seen).
const FACE_VISIBILITY: [(f32, f32, f32); 5] =
    [(1.0, 0.0, -0.25), (0.87, 0.5, -0.2), (0.87, -0.5, -0.2), (-0.2, 0.98, -0.35), (-0.2, -0.98, -0.35)];

/// Left/right pairs of body keypoints whose visibility tells the near side; the first two
/// pairs also give widths.
const BODY_PAIRS: [(Kp, Kp); 4] = [
    (Kp::LeftShoulder, Kp::RightShoulder),
    (Kp::LeftHip, Kp::RightHip),
    (Kp::LeftElbow, Kp::RightElbow),
    (Kp::LeftKnee, Kp::RightKnee),
];

/// A body side stays visible until it turns this far from the camera (cosine).
const BODY_VISIBLE_COS: f32 = -0.75;

/// How gradually a body side goes from seen to hidden around its cosine: the width of a
/// logistic in the cosine (about 7 degrees).
const BODY_VISIBLE_WIDTH: f32 = 0.12;

/// How gradually a face point does: the cut-off varies with the face (how far the nose stands
/// out, how deep the eyes sit, the head's pitch), so the chance it is seen falls as a normal
/// distribution's CDF of the cosine with this spread. A sharp cut-off (the body's) turned a
/// few degrees of difference into a gaze bias of 5-6 degrees just past the far eye's cut-off,
/// where the robot leaves the person's field of view; the normal's light tails still say a
/// face pointing away is hidden.
const FACE_VISIBLE_SD: f32 = 0.5;

/// The other side's keypoint of the same name.
pub fn mirror(k: Kp) -> Kp {
    use Kp::*;
    match k {
        Nose => Nose,
        LeftEye => RightEye,
        RightEye => LeftEye,
        LeftEar => RightEar,
        RightEar => LeftEar,
        LeftShoulder => RightShoulder,
        RightShoulder => LeftShoulder,
        LeftElbow => RightElbow,
        RightElbow => LeftElbow,
        LeftWrist => RightWrist,
        RightWrist => LeftWrist,
        LeftHip => RightHip,
        RightHip => LeftHip,
        LeftKnee => RightKnee,
        RightKnee => LeftKnee,
        LeftAnkle => RightAnkle,
        RightAnkle => LeftAnkle,
    }
}

/// What one frame says about a person, in the horizontal basis of their line of sight.
struct Cues<'a> {
    p: &'a Person3D,
    params: &'a OrientParams,
    /// Horizontal unit vector from the camera to the person, and the one to its left.
    along: Vector2<f32>,
    across: Vector2<f32>,
    /// Per keypoint: the position across the line of sight (metres) and its sigma.
    lateral: [Option<(f32, f32)>; 17],
    /// Per keypoint seen well with depth: the position along the line of sight.
    depth: [Option<f32>; 17],
    /// Depth noise at the person, metres.
    depth_sigma: f32,
    /// Per keypoint: the densities of its score if visible and if hidden (both 1 when the
    /// keypoint is missing).
    densities: [(f32, f32); 17],
    /// The torso's midline across the line of sight (mean of the shoulders and hips placed).
    midline: Option<(f32, f32)>,
}

fn gauss_ll(residual: f32, var: f32) -> f32 {
    -0.5 * (residual * residual / var + var.ln())
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The densities of a keypoint's score if it is visible and if it is hidden: visible
/// keypoints' scores follow a density rising as `exp(4 s)` on [0, 1]; hidden ones' its mirror
/// image three times in four, and anything otherwise (networks score hidden face points
/// 0.5-0.7 in profile), so a middling score is weak evidence either way.
fn score_densities(score: f32) -> (f32, f32) {
    const SHARPNESS: f32 = 4.0;
    const CONFIDENT_HIDDEN: f32 = 0.25;
    let s = score.clamp(0.0, 1.0);
    let norm = SHARPNESS / (SHARPNESS.exp() - 1.0);
    let visible = norm * (SHARPNESS * s).exp();
    let hidden = (1.0 - CONFIDENT_HIDDEN) * norm * (SHARPNESS * (1.0 - s)).exp() + CONFIDENT_HIDDEN;
    (visible, hidden)
}

/// Log-likelihood of a keypoint's score (its [`score_densities`]) given the chance that it
/// is seen.
fn visibility_ll((visible, hidden): (f32, f32), p_seen: f32) -> f32 {
    (p_seen * visible + (1.0 - p_seen) * hidden).ln()
}

/// The chance that a body keypoint is seen, from how squarely its side faces the camera (the
/// cosine with the direction to it).
fn chance_body_seen(facing_cos: f32) -> f32 {
    sigmoid((facing_cos - BODY_VISIBLE_COS) / BODY_VISIBLE_WIDTH)
}

/// The chance that a face keypoint is seen, from the cosine of its surface with the
/// direction to the camera and the cosine above which such a point is seen.
fn chance_face_point_seen(facing_cos: f32, visible_above: f32) -> f32 {
    0.5 * (1.0 + libm::erff((facing_cos - visible_above) / (FACE_VISIBLE_SD * std::f32::consts::SQRT_2)))
}

fn unit(deg: f32) -> Vector2<f32> {
    let r = deg.to_radians();
    Vector2::new(r.cos(), r.sin())
}

fn left_of(f: Vector2<f32>) -> Vector2<f32> {
    Vector2::new(-f.y, f.x)
}

impl<'a> Cues<'a> {
    fn new(p: &'a Person3D, params: &'a OrientParams, depth_noise_per_m2: f32) -> Option<Self> {
        let z = p.depth_m?;
        let m_per_px = p.metres_per_px()?;
        let torso = [Kp::LeftShoulder, Kp::RightShoulder, Kp::LeftHip, Kp::RightHip];
        let placed: Vec<Vector3<f32>> = torso.iter().filter_map(|&k| p.at_person_depth(k)).collect();
        let placed =
            if placed.is_empty() { (0..17).filter_map(|i| Some(p.camera + p.rays[i]? * z)).collect() } else { placed };
        if placed.is_empty() {
            return None;
        }
        let centre = placed.iter().sum::<Vector3<f32>>() / placed.len() as f32;
        let to = (centre - p.camera).xy();
        if to.norm() < 1e-3 {
            return None;
        }
        let along = to / to.norm();
        let across = left_of(along);
        let mut lateral = [None; 17];
        let mut depth = [None; 17];
        for i in 0..17 {
            let score = p.detection.keypoints[i][2];
            let Some(ray) = p.rays[i] else { continue };
            let sigma_px = if score >= params.seen_score { params.seen_sigma_px } else { params.guessed_sigma_px };
            lateral[i] = Some(((ray * z).xy().dot(&across), sigma_px * m_per_px));
            if score >= params.seen_score {
                depth[i] = p.keypoints[i].map(|q| (q - p.camera).xy().dot(&along));
            }
        }
        let mid: Vec<(f32, f32)> = torso.iter().filter_map(|&k| lateral[k as usize]).collect();
        let midline = (!mid.is_empty()).then(|| {
            let n = mid.len() as f32;
            (mid.iter().map(|m| m.0).sum::<f32>() / n, mid.iter().map(|m| m.1).sum::<f32>() / n)
        });
        Some(Cues {
            p,
            params,
            along,
            across,
            lateral,
            depth,
            depth_sigma: depth_noise_per_m2 * z * z + 0.005,
            densities: std::array::from_fn(|i| {
                // A keypoint the network did not place (outside the image) is neither seen
                // nor hidden: no evidence either way.
                if is_missing(&p.detection.keypoints[i]) {
                    (1.0, 1.0)
                } else {
                    score_densities(p.detection.keypoints[i][2])
                }
            }),
            midline,
        })
    }

    fn score(&self, k: Kp) -> f32 {
        self.p.score(k)
    }

    /// Log-likelihood of the torso facing `yaw`, with left and right as labelled or swapped.
    fn torso_ll(&self, yaw: f32, swapped: bool) -> f32 {
        let q = self.params;
        let l = left_of(unit(yaw));
        let (l_across, l_along) = (l.dot(&self.across), l.dot(&self.along));
        let mut ll = 0.0;
        for (i, &(left, right)) in BODY_PAIRS.iter().enumerate() {
            let (a, b) = if swapped { (right, left) } else { (left, right) };
            if i < 2 {
                let width = if i == 0 { q.shoulder_width_m } else { q.hip_width_m };
                let spread = q.width_spread * width;
                if let (Some((xa, sa)), Some((xb, sb))) = (self.lateral[a as usize], self.lateral[b as usize]) {
                    let var = sa * sa + sb * sb + (spread * l_across).powi(2) + 1e-4;
                    ll += gauss_ll(xa - xb - width * l_across, var);
                }
                if let (Some(ya), Some(yb)) = (self.depth[a as usize], self.depth[b as usize]) {
                    let var = 2.0 * self.depth_sigma.powi(2) + 0.03f32.powi(2) + (spread * l_along).powi(2);
                    let r = ya - yb - width * l_along;
                    let inlier = (-0.5 * r * r / var).exp() / (2.0 * std::f32::consts::PI * var).sqrt();
                    ll += (0.8 * inlier + 0.2 * 0.5).ln();
                }
            }
            // The left side faces the camera when l points back along the line of sight.
            ll += visibility_ll(self.densities[a as usize], chance_body_seen(-l_along));
            ll += visibility_ll(self.densities[b as usize], chance_body_seen(l_along));
        }
        ll
    }

    /// Log-likelihood of the head facing `yaw`, with left and right as labelled or swapped.
    fn head_ll(&self, yaw: f32, swapped: bool) -> f32 {
        let f = unit(yaw);
        let l = left_of(f);
        let model_sigma2 = 0.012f32.powi(2);
        let (mut sw, mut swr, mut swr2) = (0.0, 0.0, 0.0);
        let mut ll = 0.0;
        for (&(k, fwd, side), &(vf, vs, above)) in FACE.iter().zip(&FACE_VISIBILITY) {
            let label = if swapped { mirror(k) } else { k };
            if let Some((x, s)) = self.lateral[label as usize] {
                let r = x - (f * fwd + l * side).dot(&self.across);
                let w = 1.0 / (s * s + model_sigma2);
                sw += w;
                swr += w * r;
                swr2 += w * r * r;
            }
            let facing = (f * vf + l * vs).dot(&-self.along);
            ll += visibility_ll(self.densities[label as usize], chance_face_point_seen(facing, above));
        }
        // The head's centre across the line of sight: fitted, held near the torso's midline.
        if let Some((m, s)) = self.midline {
            let w0 = 1.0 / (s * s + 0.04f32.powi(2));
            (sw, swr, swr2) = (sw + w0, swr + w0 * m, swr2 + w0 * m * m);
        }
        if sw > 0.0 {
            ll += -0.5 * (swr2 - swr * swr / sw);
        }
        ll
    }

    fn face_seen(&self) -> bool {
        [Kp::Nose, Kp::LeftEye, Kp::RightEye].iter().any(|&k| self.score(k) >= self.params.min_face_score)
    }
}

/// Exponentiates log-likelihoods after subtracting their common maximum.
fn normalise(lls: &mut [[f32; BINS]; 2], shift: f32) {
    for row in lls.iter_mut() {
        for v in row.iter_mut() {
            *v = (*v - shift).exp();
        }
    }
}

fn max_of(a: &[[f32; BINS]; 2]) -> f32 {
    a.iter().flatten().copied().fold(f32::NEG_INFINITY, f32::max)
}

/// The mode of a posterior on the grid, refined by a parabola through the log of the three
/// bins around it, and the posterior's spread about it.
fn estimate(post: &[f32; BINS]) -> Estimate {
    let total: f32 = post.iter().sum();
    let (i, _) = post.iter().enumerate().fold((0, f32::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
    let at = |j: isize| post[j.rem_euclid(BINS as isize) as usize].max(1e-30).ln();
    let (a, b, c) = (at(i as isize - 1), at(i as isize), at(i as isize + 1));
    let denom = a - 2.0 * b + c;
    let offset = if denom < -1e-9 { (0.5 * (a - c) / denom).clamp(-0.5, 0.5) } else { 0.0 };
    let mode = wrap_deg((i as f32 + offset) * STEP_DEG);
    let var: f32 =
        post.iter().enumerate().map(|(j, &p)| p * wrap_deg(j as f32 * STEP_DEG - mode).powi(2)).sum::<f32>() / total;
    Estimate { yaw_deg: mode, sigma_deg: (var + STEP_DEG * STEP_DEG / 12.0).sqrt() }
}

/// Torso and head yaw of one person (either may be missing).
pub fn orient(p: &Person3D, params: &OrientParams, depth_noise_per_m2: f32) -> Orientation {
    let Some(cues) = Cues::new(p, params, depth_noise_per_m2) else { return Orientation::default() };
    let mut torso = [[0.0f32; BINS]; 2];
    let mut head = [[0.0f32; BINS]; 2];
    let prior = [(1.0 - params.swap_prior).ln(), params.swap_prior.max(1e-6).ln()];
    for s in 0..2 {
        for i in 0..BINS {
            let yaw = i as f32 * STEP_DEG;
            torso[s][i] = cues.torso_ll(yaw, s == 1) + prior[s];
            head[s][i] = cues.head_ll(yaw, s == 1);
        }
    }
    let (tmax, hmax) = (max_of(&torso), max_of(&head));
    normalise(&mut torso, tmax);
    normalise(&mut head, hmax);
    let kappa = 1.0 / params.head_turn_sigma_deg.to_radians().powi(2);
    let coupling: Vec<f32> =
        (0..BINS).map(|k| (kappa * ((k as f32 * STEP_DEG).to_radians().cos() - 1.0)).exp()).collect();
    let mut torso_post = [0.0f32; BINS];
    let mut head_post = [0.0f32; BINS];
    let mut swap_mass = [0.0f32; 2];
    for s in 0..2 {
        for i in 0..BINS {
            let (mut h_given_t, mut t_given_h) = (0.0, 0.0);
            for j in 0..BINS {
                let c = coupling[(j + BINS - i) % BINS];
                h_given_t += head[s][j] * c;
                t_given_h += torso[s][j] * c;
            }
            let t = torso[s][i] * h_given_t;
            torso_post[i] += t;
            head_post[i] += head[s][i] * t_given_h;
            swap_mass[s] += t;
        }
    }
    let torso = Some(estimate(&torso_post)).filter(|e| e.sigma_deg <= params.max_sigma_deg);
    let gaze = Some(estimate(&head_post)).filter(|e| cues.face_seen() && e.sigma_deg <= params.max_sigma_deg);
    Orientation { torso, gaze, swapped: swap_mass[1] > swap_mass[0] }
}

/// Where the person's pelvis is: the midpoint of the hip joints, each a seen hip's surface
/// point moved `surface_to_centre_m` (`lift.surface_to_centre_m`) away from the camera. With one hip seen, the other side is
/// half a hip width across the torso (whose yaw the frame gives), so the position does not
/// jump when a hip is hidden; with none, the neck found the same way, `assumed_torso_length_m`
/// higher. Without any of those, the mean of the keypoints placed.
pub fn pelvis(p: &Person3D, o: &Orientation, params: &OrientParams, surface_to_centre_m: f32) -> Option<Vector3<f32>> {
    let left = o.torso.map(|e| {
        let l = left_of(unit(e.yaw_deg));
        Vector3::new(l.x, l.y, 0.0)
    });
    let centre = |pair: (Kp, Kp), width: f32| -> Option<Vector3<f32>> {
        let (a, b) = if o.swapped { (pair.1, pair.0) } else { pair };
        let joint = |k: Kp| {
            p.kp(k)
                .filter(|_| p.score(k) >= params.seen_score)
                .map(|q| (behind_surface(q, &p.camera, surface_to_centre_m), p.score(k)))
        };
        match (joint(a), joint(b), left) {
            (Some((ja, sa)), Some((jb, sb)), Some(l)) => {
                // A hidden joint that kept a good score takes the depth of the body in front
                // of it: two joints much closer along the line of sight than the torso's yaw
                // puts them leave the better one.
                let along = (ja - p.camera).xy().normalize();
                let predicted = width * Vector2::new(l.x, l.y).dot(&along);
                if (ja - jb).xy().dot(&along).abs() < predicted.abs() - 0.12 {
                    Some(if sa >= sb { ja - l * (width / 2.0) } else { jb + l * (width / 2.0) })
                } else {
                    Some((ja + jb) / 2.0)
                }
            }
            (Some((ja, _)), Some((jb, _)), None) => Some((ja + jb) / 2.0),
            (Some((ja, _)), None, l) => Some(ja - l.unwrap_or_default() * (width / 2.0)),
            (None, Some((jb, _)), l) => Some(jb + l.unwrap_or_default() * (width / 2.0)),
            (None, None, _) => None,
        }
    };
    centre((Kp::LeftHip, Kp::RightHip), params.hip_width_m)
        .or_else(|| {
            centre((Kp::LeftShoulder, Kp::RightShoulder), params.shoulder_width_m)
                .map(|neck| neck - Vector3::z() * params.assumed_torso_length_m)
        })
        .or_else(|| p.position().map(|q| behind_surface(q, &p.camera, surface_to_centre_m)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::keypoints::{NUM_KEYPOINTS, Person2D};
    use nalgebra::{UnitQuaternion, Vector3};

    const FOCAL: f32 = 900.0;

    /// A person at ground position `at` (camera at the origin, 1.25 m up) with torso yaw `yaw`
    /// and head yaw `head`, seen by a pinhole camera along +x: each joint's pixel ray and depth
    /// computed here from the definitions; joints on the far side (facing away from the
    /// camera) scored 0.3 with their depth replaced by the near side's, as a network and a
    /// stereo camera give them.
    fn person(at: Vector2<f32>, yaw: f32, head: f32) -> Person3D {
        let f = Vector3::new(yaw.to_radians().cos(), yaw.to_radians().sin(), 0.0);
        let l = Vector3::z().cross(&f);
        let hf = Vector3::new(head.to_radians().cos(), head.to_radians().sin(), 0.0);
        let hl = Vector3::z().cross(&hf);
        let base = Vector3::new(at.x, at.y, -1.25);
        let to_cam = -Vector3::new(at.x, at.y, 0.0).normalize();
        let mut joints = [(Vector3::zeros(), 0.9f32); NUM_KEYPOINTS];
        let body = |side: f32, up: f32| base + l * side + Vector3::z() * up;
        let face = |fwd: f32, side: f32| base + Vector3::z() * 1.62 + hf * fwd + hl * side;
        let vis = |out: Vector3<f32>, above: f32| if out.dot(&to_cam) > above { 0.92 } else { 0.3 };
        joints[Kp::Nose as usize] = (face(0.1, 0.0), vis(hf, -0.2));
        joints[Kp::LeftEye as usize] = (face(0.08, 0.03), vis(hf * 0.8 + hl * 0.6, 0.0));
        joints[Kp::RightEye as usize] = (face(0.08, -0.03), vis(hf * 0.8 - hl * 0.6, 0.0));
        joints[Kp::LeftEar as usize] = (face(0.0, 0.075), vis(hl, -0.4));
        joints[Kp::RightEar as usize] = (face(0.0, -0.075), vis(-hl, -0.4));
        for (k, side, up) in [
            (Kp::LeftShoulder, 0.19, 1.44),
            (Kp::RightShoulder, -0.19, 1.44),
            (Kp::LeftElbow, 0.21, 1.17),
            (Kp::RightElbow, -0.21, 1.17),
            (Kp::LeftHip, 0.11, 0.95),
            (Kp::RightHip, -0.11, 0.95),
            (Kp::LeftKnee, 0.11, 0.5),
            (Kp::RightKnee, -0.11, 0.5),
        ] {
            joints[k as usize] = (body(side, up), vis(l * side.signum(), -0.7));
        }
        let mut det = Person2D { bbox: [0.0; 4], score: 0.9, keypoints: [[0.0; 3]; NUM_KEYPOINTS] };
        let mut p = Person3D::unplaced(det.clone());
        p.focal_px = FOCAL;
        let centre_depth = at.x;
        p.depth_m = Some(centre_depth);
        for (i, &(j, score)) in joints.iter().enumerate() {
            det.keypoints[i] = [0.0, 0.0, score];
            p.rays[i] = Some(j / j.x); // unit depth along the optical axis (camera_link x)
            let mut q = j;
            if score < 0.5 {
                q = j * ((j.x - 0.2) / j.x); // the body in front of it
            }
            p.keypoints[i] = Some(q);
        }
        p.detection = det;
        p
    }

    fn err(a: f32, b: f32) -> f32 {
        wrap_deg(a - b).abs()
    }

    #[test]
    fn every_yaw_is_recovered_with_the_head_turned_too() {
        let params = OrientParams::default();
        for yaw in (-180..180).step_by(15) {
            for turn in [-40.0, 0.0, 30.0] {
                let (yaw, head) = (yaw as f32, wrap_deg(yaw as f32 + turn));
                let p = person(Vector2::new(3.0, 0.4), yaw, head);
                let o = orient(&p, &params, 0.0025);
                let t = o.torso.unwrap_or_else(|| panic!("torso at {yaw}"));
                assert!(err(t.yaw_deg, yaw) < 12.0, "torso {yaw} turn {turn}: {t:?}");
                if let Some(g) = o.gaze {
                    assert!(err(g.yaw_deg, head) < 15.0, "gaze {head}: {g:?}");
                }
            }
        }
    }

    #[test]
    fn a_person_facing_the_camera_is_yaw_180_and_sure_of_it() {
        let p = person(Vector2::new(2.0, 0.0), 180.0, 180.0);
        let o = orient(&p, &OrientParams::default(), 0.0025);
        let (t, g) = (o.torso.unwrap(), o.gaze.unwrap());
        assert!(err(t.yaw_deg, 180.0) < 3.0 && t.sigma_deg < 10.0, "{t:?}");
        assert!(err(g.yaw_deg, 180.0) < 5.0, "{g:?}");
        assert!(!o.swapped);
    }

    #[test]
    fn a_profile_is_told_from_the_opposite_profile() {
        // Side-on, the far shoulder hidden and its depth wrong: the near side and the nose
        // say which way the person faces.
        for yaw in [90.0f32, -90.0] {
            let p = person(Vector2::new(3.0, 0.0), yaw, yaw);
            let t = orient(&p, &OrientParams::default(), 0.0025).torso.unwrap();
            assert!(err(t.yaw_deg, yaw) < 10.0, "{yaw}: {t:?}");
        }
    }

    #[test]
    fn a_back_view_with_left_and_right_swapped_is_a_back_view() {
        // From behind, the network labels the keypoints as if the person faced the camera.
        let mut p = person(Vector2::new(2.5, 0.0), 0.0, 0.0);
        for (a, b) in [(1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14), (15, 16)] {
            p.detection.keypoints.swap(a, b);
            p.keypoints.swap(a, b);
            p.rays.swap(a, b);
        }
        let o = orient(&p, &OrientParams::default(), 0.0025);
        assert!(o.torso.is_some_and(|t| err(t.yaw_deg, 0.0) < 10.0), "{o:?}");
        assert!(o.swapped);
        assert!(o.gaze.is_none(), "no face seen from behind: {o:?}");
    }

    #[test]
    fn head_and_shoulders_only_still_give_torso_and_gaze() {
        let mut p = person(Vector2::new(1.0, 0.1), 150.0, 170.0);
        for k in [Kp::LeftHip, Kp::RightHip, Kp::LeftKnee, Kp::RightKnee, Kp::LeftElbow, Kp::RightElbow] {
            p.detection.keypoints[k as usize][2] = 0.0;
            p.keypoints[k as usize] = None;
            p.rays[k as usize] = None;
        }
        let o = orient(&p, &OrientParams::default(), 0.0025);
        assert!(err(o.torso.unwrap().yaw_deg, 150.0) < 12.0, "{o:?}");
        assert!(err(o.gaze.unwrap().yaw_deg, 170.0) < 12.0, "{o:?}");
    }

    #[test]
    fn keypoints_outside_the_image_are_no_evidence_of_a_hidden_side() {
        // Close up, the hips, knees and elbows fall below the image: the network places
        // none of them (score 0), which says nothing about which side faces the camera.
        let params = OrientParams::default();
        let mut worst: f32 = 0.0;
        for yaw in (130..=230).step_by(10) {
            let yaw = wrap_deg(yaw as f32);
            let mut p = person(Vector2::new(1.0, 0.1), yaw, yaw);
            for k in [Kp::LeftHip, Kp::RightHip, Kp::LeftKnee, Kp::RightKnee, Kp::LeftElbow, Kp::RightElbow] {
                p.detection.keypoints[k as usize] = crate::perception::keypoints::MISSING;
                p.keypoints[k as usize] = None;
                p.rays[k as usize] = None;
            }
            let t = orient(&p, &params, 0.0025).torso.unwrap_or_else(|| panic!("torso at {yaw}"));
            worst = worst.max(err(t.yaw_deg, yaw));
        }
        assert!(worst < 4.0, "worst torso error {worst} deg");
    }

    #[test]
    fn a_face_point_seen_a_little_past_its_expected_cut_off_does_not_pull_the_gaze() {
        // The helper's far eye is hidden from 53 degrees off the line to the camera, the
        // head model's from 71: between the two the far eye is scored as hidden while the
        // model expects to see it. The geometry must still win: the helper's face differs
        // from the model's by a few millimetres, worth up to 3.5 degrees here; a sharp
        // cut-off in the model gave 7.4 just past 53.
        let params = OrientParams::default();
        let at = Vector2::new(3.0, 0.0);
        let mut worst: f32 = 0.0;
        for off in (40..=85).step_by(3) {
            for side in [-1.0f32, 1.0] {
                let head = wrap_deg(180.0 + side * off as f32);
                let g = orient(&person(at, 180.0 + side * 20.0, head), &params, 0.0025).gaze.expect("a gaze");
                worst = worst.max(err(g.yaw_deg, head));
            }
        }
        assert!(worst < 4.5, "worst gaze error {worst} deg");
    }

    #[test]
    fn nothing_placed_is_no_orientation() {
        let p = Person3D::unplaced(Person2D { bbox: [0.0; 4], score: 0.9, keypoints: [[0.0; 3]; NUM_KEYPOINTS] });
        assert_eq!(orient(&p, &OrientParams::default(), 0.0025), Orientation::default());
    }

    #[test]
    fn the_pelvis_does_not_jump_when_a_hip_is_hidden() {
        let params = OrientParams::default();
        let p = person(Vector2::new(3.0, 0.5), 130.0, 130.0);
        let o = orient(&p, &params, 0.0025);
        let both = pelvis(&p, &o, &params, 0.1).unwrap();
        let mut one = p.clone();
        one.detection.keypoints[Kp::RightHip as usize][2] = 0.1;
        one.keypoints[Kp::RightHip as usize] = None;
        let single = pelvis(&one, &o, &params, 0.1).unwrap();
        assert!((both - single).norm() < 0.04, "{both} vs {single}");
        // No hips at all: the neck, one torso length down, not the neck itself.
        for k in [Kp::LeftHip, Kp::RightHip] {
            one.detection.keypoints[k as usize][2] = 0.1;
            one.keypoints[k as usize] = None;
        }
        let neck_based = pelvis(&one, &o, &params, 0.1).unwrap();
        assert!((neck_based.z - both.z).abs() < 0.05, "{neck_based} vs {both}");
    }

    #[test]
    fn wrapping_stays_in_the_half_open_range() {
        assert_eq!(wrap_deg(-180.0), 180.0);
        assert_eq!(wrap_deg(180.0), 180.0);
        assert_eq!(wrap_deg(540.0), 180.0);
        assert!((wrap_deg(-190.0) - 170.0).abs() < 1e-4);
    }

    #[test]
    fn bad_settings_are_refused() {
        assert!(OrientParams::default().validate().is_ok());
        let bad = [
            OrientParams { swap_prior: 0.7, ..Default::default() },
            OrientParams { seen_score: 1.5, ..Default::default() },
            OrientParams { shoulder_width_m: -0.3, ..Default::default() },
            OrientParams { head_turn_sigma_deg: f32::NAN, ..Default::default() },
            OrientParams { shoulder_width_m: 36.0, ..Default::default() },
        ];
        for b in bad {
            assert!(b.validate().is_err(), "{b:?}");
        }
    }

    #[test]
    fn the_quaternion_rotates_forward_onto_the_direction() {
        for yaw in [0.0f32, 45.0, 135.0, 180.0, -100.0] {
            let [w, x, y, z] = yaw_quaternion(yaw);
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
            let d = q * Vector3::x();
            let want = Heading::from_yaw_deg(yaw).dir;
            assert!((d.x - want.x).abs() < 1e-5 && (d.y - want.y).abs() < 1e-5 && d.z.abs() < 1e-6, "{yaw}");
            // The paper's form, direction components on the axis, is a half-turn about d:
            // it maps [1, 0, 0] to 2 (d.x) d - x, which is d only when d = [1, 0, 0].
            let paper = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.0, want.x, want.y, 0.0));
            let pd = paper * Vector3::x();
            if yaw != 0.0 {
                assert!((pd.xy() - want).norm() > 1e-3, "{yaw}");
            }
        }
    }
}
