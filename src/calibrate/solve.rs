//! The pipeline on a set of views: each view's corners to a tag pose (rejecting flip-prone
//! ones), the pose checks, the two closed forms, the joint refinement from the best start, the
//! observability check on its information matrix, the residual spread, the verdict against the
//! nominal and the depth check.

use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use serde::Serialize;

use super::depth_check::{self, DepthSummary};
use super::detect::TagDetection;
use super::handeye;
use super::observability::{self, Degenerate, Predicted};
use super::refine::{Observation, Problem};
use super::tag_pose::{self, TagPose};
use super::verdict::{self, Tolerances, Verdict};
use super::{optical_in_camera_link, tag_corners};
use crate::perception::camera::Intrinsics;
use crate::perception::head::{HeadJoints, head_in_base};

/// The closed forms disagree when they differ by more than this much (mm, degrees).
pub const DISAGREE_MM: f64 = 10.0;
pub const DISAGREE_DEG: f64 = 2.0;
/// A view's tag pose is ambiguous when the mirrored pose fits within this many pixels RMS.
pub const AMBIGUOUS_ALT_PX: f64 = 1.0;
/// ... or within this factor of the best pose's RMS.
pub const AMBIGUOUS_ALT_RATIO: f64 = 4.0;

/// What the solve needs besides the views.
#[derive(Clone, Debug)]
pub struct Options {
    pub tag_size_m: f64,
    pub tolerances: Tolerances,
    /// Views with the tag closer to face-on than this (degrees) are rejected.
    pub min_tilt_deg: f64,
    /// The tag's pose in `base_link`, when known (single-view mode).
    pub fixed_tag: Option<Isometry3<f64>>,
    /// The nominal `camera_link` in `Head`.
    pub nominal: Isometry3<f64>,
}

/// One usable view.
#[derive(Clone, Debug)]
pub struct Measured {
    pub name: String,
    pub joints: HeadJoints,
    pub corners_px: [[f64; 2]; 4],
    pub corners_n: [Vector2<f64>; 4],
    pub tag: TagPose,
    /// Depth points on the tag (optical frame), when the view has a depth image.
    pub depth_points: Option<Vec<Vector3<f64>>>,
}

/// A view's detection turned into a tag pose, or the reason it is not used.
pub fn measure_view(
    name: &str,
    joints: HeadJoints,
    det: &TagDetection,
    intr: &Intrinsics,
    opts: &Options,
) -> Result<Measured, String> {
    let corners_n = det.corners.map(|[u, v]| {
        let p = intr.deproject(u as f32, v as f32, 1.0);
        Vector2::new(p[0] as f64, p[1] as f64)
    });
    let object = tag_corners(opts.tag_size_m);
    let tag = tag_pose::estimate(&object, &corners_n, (intr.fx as f64, intr.fy as f64))
        .ok_or_else(|| "the tag's pose could not be computed from its corners".to_string())?;
    if tag.tilt_deg < opts.min_tilt_deg {
        return Err(format!(
            "the tag is seen nearly face-on ({:.1} deg from its normal, at least {:.0} needed): its tilt can flip; turn the tag board away from the camera",
            tag.tilt_deg, opts.min_tilt_deg
        ));
    }
    if tag.alt_rms_px < AMBIGUOUS_ALT_PX.max(AMBIGUOUS_ALT_RATIO * tag.rms_px) {
        return Err(format!(
            "the tag's pose is ambiguous: its mirrored pose fits the corners to {:.2} px (best {:.2} px); move closer or tilt the board more",
            tag.alt_rms_px, tag.rms_px
        ));
    }
    Ok(Measured { name: name.to_string(), joints, corners_px: det.corners, corners_n, tag, depth_points: None })
}

/// A pose in the report.
#[derive(Clone, Debug, Serialize)]
pub struct PoseOut {
    pub translation_m: [f64; 3],
    pub quaternion_wxyz: [f64; 4],
    pub rpy_deg: [f64; 3],
}

impl From<&Isometry3<f64>> for PoseOut {
    fn from(x: &Isometry3<f64>) -> Self {
        let q = x.rotation.into_inner();
        let (r, p, y) = x.rotation.euler_angles();
        PoseOut {
            translation_m: x.translation.vector.into(),
            quaternion_wxyz: [q.w, q.i, q.j, q.k],
            rpy_deg: [r.to_degrees(), p.to_degrees(), y.to_degrees()],
        }
    }
}

/// A closed form's answer and how far it is from the refined one.
#[derive(Clone, Debug, Serialize)]
pub struct ClosedForm {
    pub estimate: PoseOut,
    pub vs_refined_mm: f64,
    pub vs_refined_deg: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct ClosedForms {
    pub park_martin: Option<ClosedForm>,
    pub tsai_lenz: Option<ClosedForm>,
    pub difference_mm: f64,
    pub difference_deg: f64,
    /// The two closed forms disagree (more than [`DISAGREE_MM`] or [`DISAGREE_DEG`]).
    pub disagree: bool,
}

/// 1-sigma uncertainties of `X`, about and along `Head`'s axes.
#[derive(Clone, Debug, Serialize)]
pub struct Sigma {
    pub translation_mm: [f64; 3],
    pub rotation_deg: [f64; 3],
}

impl From<&Predicted> for Sigma {
    fn from(p: &Predicted) -> Self {
        Sigma { translation_mm: p.translation_mm.into(), rotation_deg: p.rotation_deg.into() }
    }
}

/// The residuals of the refinement.
#[derive(Clone, Debug, Serialize)]
pub struct Residuals {
    pub rms_px: f64,
    pub max_view_rms_px: f64,
    /// Each view's own `X` (from its tag pose and the refined tag in `base_link`) against the
    /// refined `X`: RMS and largest, millimetres and degrees.
    pub spread_rms_mm: f64,
    pub spread_max_mm: f64,
    pub spread_rms_deg: f64,
    pub spread_max_deg: f64,
    pub per_view_px: Vec<(String, f64)>,
}

/// The whole result.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub mode: &'static str,
    pub views_used: usize,
    /// `camera_link` in `Head`.
    pub estimate: PoseOut,
    pub nominal: PoseOut,
    /// From the refinement's covariance, `σ² (JᵀJ)⁻¹`.
    pub sigma: Sigma,
    /// What the views' geometry alone would give at the assumed corner noise.
    pub predicted_sigma: Sigma,
    pub residuals: Residuals,
    pub closed_forms: Option<ClosedForms>,
    pub tag_in_base: PoseOut,
    pub verdict: Verdict,
    pub depth: Option<DepthSummary>,
    pub iterations: usize,
    #[serde(skip)]
    pub x: Isometry3<f64>,
}

fn diff(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    ((a.translation.vector - b.translation.vector).norm() * 1000.0, a.rotation.angle_to(&b.rotation).to_degrees())
}

/// Solves for `camera_link` in `Head`.
pub fn solve(views: &[Measured], f: (f64, f64), opts: &Options) -> Result<Report, Degenerate> {
    let c = optical_in_camera_link();
    let joints: Vec<HeadJoints> = views.iter().map(|v| v.joints).collect();
    if opts.fixed_tag.is_none() {
        observability::check_poses(&joints)?;
    } else if views.is_empty() {
        return Err(Degenerate::TooFewViews { usable: 0, need: 1 });
    }
    let heads: Vec<Isometry3<f64>> = joints.iter().map(|j| head_in_base(*j)).collect();
    let tags: Vec<Isometry3<f64>> = views.iter().map(|v| v.tag.pose).collect();
    let obs: Vec<Observation> =
        views.iter().zip(&heads).map(|(v, h)| Observation { head: *h, corners: v.corners_n }).collect();
    let problem = Problem { views: &obs, object: tag_corners(opts.tag_size_m), f, fixed_tag: opts.fixed_tag };

    // Starts: the closed forms and the nominal (the CAD prior), each with the tag placed by the
    // first view; the refinement keeps the best fit.
    let (park, tsai) = if opts.fixed_tag.is_none() {
        let m = handeye::motions(&heads, &tags, observability::SAME_POSE_DEG.to_radians());
        (handeye::park_martin(&m), handeye::tsai_lenz(&m))
    } else {
        (None, None)
    };
    let mut starts: Vec<Isometry3<f64>> = vec![opts.nominal * c];
    if let Some(b) = opts.fixed_tag {
        starts.push(heads[0].inverse() * b * tags[0].inverse());
    }
    starts.extend(park.iter().chain(tsai.iter()).copied());
    let best = starts
        .iter()
        .map(|x0| {
            let b0 = opts.fixed_tag.unwrap_or(heads[0] * x0 * tags[0]);
            problem.solve(x0, &b0)
        })
        .min_by(|a, b| a.rms_px.total_cmp(&b.rms_px))
        .expect("at least one start");

    let predicted = observability::predicted(&best.jtj);
    observability::check_predicted(&predicted, opts.tolerances.mm, opts.tolerances.deg)?;
    let sigma = match &best.covariance {
        Some(cov) => Sigma {
            rotation_deg: [cov[(0, 0)], cov[(1, 1)], cov[(2, 2)]].map(|v| v.sqrt().to_degrees()),
            translation_mm: [cov[(3, 3)], cov[(4, 4)], cov[(5, 5)]].map(|v| v.sqrt() * 1000.0),
        },
        None => Sigma { translation_mm: [f64::INFINITY; 3], rotation_deg: [f64::INFINITY; 3] },
    };

    // Each view's own X, given the refined tag in base_link.
    let (mut mm, mut deg) = (Vec::new(), Vec::new());
    for (h, t) in heads.iter().zip(&tags) {
        let xi = h.inverse() * best.tag * t.inverse();
        let (a, b) = diff(&xi, &best.x);
        mm.push(a);
        deg.push(b);
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let maxf = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
    let residuals = Residuals {
        rms_px: best.rms_px,
        max_view_rms_px: maxf(&best.view_rms_px),
        spread_rms_mm: rms(&mm),
        spread_max_mm: maxf(&mm),
        spread_rms_deg: rms(&deg),
        spread_max_deg: maxf(&deg),
        per_view_px: views.iter().map(|v| v.name.clone()).zip(best.view_rms_px.iter().cloned()).collect(),
    };

    let x_link = best.x * c.inverse();
    let closed = |e: &Option<Isometry3<f64>>| {
        e.map(|e| {
            let (a, b) = diff(&e, &best.x);
            ClosedForm { estimate: PoseOut::from(&(e * c.inverse())), vs_refined_mm: a, vs_refined_deg: b }
        })
    };
    let closed_forms = (opts.fixed_tag.is_none()).then(|| {
        let (dmm, ddeg) = match (&park, &tsai) {
            (Some(p), Some(t)) => diff(p, t),
            _ => (f64::INFINITY, f64::INFINITY),
        };
        ClosedForms {
            park_martin: closed(&park),
            tsai_lenz: closed(&tsai),
            difference_mm: dmm,
            difference_deg: ddeg,
            disagree: !(dmm <= DISAGREE_MM && ddeg <= DISAGREE_DEG),
        }
    });

    // The depth check, with the refined tag pose in each view's optical frame.
    let depth_views: Vec<_> = views
        .iter()
        .zip(&heads)
        .filter_map(|(v, h)| {
            let pts = v.depth_points.as_ref()?;
            depth_check::check_view(pts, &((h * best.x).inverse() * best.tag))
        })
        .collect();
    let depth = depth_check::summarise(&depth_views, opts.tag_size_m);

    Ok(Report {
        mode: if opts.fixed_tag.is_some() { "single-view (tag pose known)" } else { "hand-eye" },
        views_used: views.len(),
        estimate: PoseOut::from(&x_link),
        nominal: PoseOut::from(&opts.nominal),
        sigma,
        predicted_sigma: Sigma::from(&predicted),
        residuals,
        closed_forms,
        tag_in_base: PoseOut::from(&best.tag),
        verdict: verdict::judge(&x_link, &opts.nominal, opts.tolerances),
        depth,
        iterations: best.iterations,
        x: x_link,
    })
}

/// A default pose set mixing yaw and pitch (degrees), for live mode and `--plan`.
pub fn plan() -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for (k, yaw) in [-24.0, -12.0, 0.0, 12.0, 24.0].iter().enumerate() {
        let pitches: [f64; 5] = [-14.0, -7.0, 0.0, 7.0, 14.0];
        let pitches = if k % 2 == 0 { pitches } else { pitches.map(|p| -p) };
        for p in pitches {
            out.push((*yaw, p));
        }
    }
    out
}

/// The tag's corner points in `base_link` (for checks).
pub fn tag_points_in_base(tag: &Isometry3<f64>, size: f64) -> [Point3<f64>; 4] {
    tag_corners(size).map(|p| tag * p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// Exact corners from a known X and tag; the solve returns X, and the nominal it was
    /// given (2 deg, 4 mm off) does not pull it.
    #[test]
    fn exact_views_give_the_truth_not_the_nominal() {
        let nominal = Isometry3::from_parts(
            Translation3::new(0.07, 0.0, 0.11),
            UnitQuaternion::from_euler_angles(0.0, 0.15, 0.0),
        );
        let truth = Isometry3::from_parts(Translation3::new(0.073, -0.002, 0.108), nominal.rotation)
            * UnitQuaternion::from_euler_angles(0.01, 0.02, -0.015);
        // A tag 1.3 m ahead, turned 35 deg so it is not face-on; tag z points away from the robot.
        let c = optical_in_camera_link();
        // Tag axes like the optical frame's (z away from the robot), turned 34 deg about z.
        let tag =
            Isometry3::from_parts(Translation3::new(1.3, 0.1, 0.2), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.6))
                * c;
        let object = tag_corners(0.16);
        let opts = Options {
            tag_size_m: 0.16,
            tolerances: Tolerances { mm: 5.0, deg: 1.0 },
            min_tilt_deg: 10.0,
            fixed_tag: None,
            nominal,
        };
        let views: Vec<Measured> = plan()
            .iter()
            .map(|&(y, p)| {
                let joints = HeadJoints { yaw: y.to_radians(), pitch: p.to_radians() };
                let t = (head_in_base(joints) * truth * c).inverse() * tag;
                let corners_n = object.map(|o| tag_pose::project_n(&(t * o)));
                let tp = tag_pose::estimate(&object, &corners_n, (910.0, 908.0)).unwrap();
                Measured {
                    name: format!("{y}"),
                    joints,
                    corners_px: [[0.0; 2]; 4],
                    corners_n,
                    tag: tp,
                    depth_points: None,
                }
            })
            .collect();
        let r = solve(&views, (910.0, 908.0), &opts).unwrap();
        let (mm, deg) = diff(&r.x, &truth);
        assert!(mm < 1e-4 && deg < 1e-5, "{mm} mm {deg} deg: {r:?}");
        assert!(!r.verdict.pass || r.verdict.rotation_error_angle_deg < 1.0);
        assert!(!r.closed_forms.as_ref().unwrap().disagree);
        // Single-view mode with the tag known: one view of a 0.16 m tag at 1.3 m cannot tell
        // the distance to 5 mm / 3 (about 3.4 mm at 0.3 px) and is refused; at 0.45 m it can.
        let one = Options { fixed_tag: Some(tag), ..opts.clone() };
        let e = solve(&views[..1], (910.0, 908.0), &one).unwrap_err().to_string();
        assert!(e.contains("position along Head x"), "{e}");
        let near = Isometry3::from_parts(Translation3::new(0.45, 0.03, 0.25), tag.rotation);
        let joints = HeadJoints::default();
        let t = (head_in_base(joints) * truth * c).inverse() * near;
        let corners_n = object.map(|o| tag_pose::project_n(&(t * o)));
        let tp = tag_pose::estimate(&object, &corners_n, (910.0, 908.0)).unwrap();
        let view =
            Measured { name: "near".into(), joints, corners_px: [[0.0; 2]; 4], corners_n, tag: tp, depth_points: None };
        let r = solve(&[view], (910.0, 908.0), &Options { fixed_tag: Some(near), ..opts.clone() }).unwrap();
        let (mm, deg) = diff(&r.x, &truth);
        assert!(mm < 1e-4 && deg < 1e-5, "{mm} mm {deg} deg");
        // Pure yaw is refused before solving.
        let yaw_only: Vec<Measured> = views
            .iter()
            .cloned()
            .map(|mut v| {
                v.joints.pitch = 0.1;
                v
            })
            .collect();
        assert!(solve(&yaw_only, (910.0, 908.0), &opts).unwrap_err().to_string().contains("pure yaw"));
    }
}
