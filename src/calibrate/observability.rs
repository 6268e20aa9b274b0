//! Refusing view sets that cannot determine the extrinsic. Degenerate sets fit well (small
//! residuals, an answer near the start), so nothing here looks at residuals:
//! - before solving, from the head angles alone: enough views, not all at one pose, and head
//!   motions about more than one axis (pure yaw leaves the camera's height in `Head`
//!   undetermined, pure pitch its sideways offset);
//! - after solving, from the refinement's information matrix `JᵀJ`: the 1-sigma uncertainty of
//!   `X` that corners good to [`ASSUMED_CORNER_NOISE_PX`] would give (the views' geometry, not
//!   their luck) must be at most a third of the tolerances.

use nalgebra::{DMatrix, Isometry3, Matrix3, Vector3};

use crate::perception::head::{HeadJoints, head_in_base};

/// The fewest views the refinement accepts (10 or more are recommended).
pub const MIN_VIEWS: usize = 4;
/// Head poses closer than this (degrees) count as the same pose.
pub const SAME_POSE_DEG: f64 = 2.0;
/// The second moment of the motion axes below which they are called one axis.
pub const MIN_AXIS_SPREAD: f64 = 0.01;
/// The corner noise the observability check assumes, pixels (AprilTag 3 on a sharp image).
pub const ASSUMED_CORNER_NOISE_PX: f64 = 0.3;

/// Why a view set is refused.
#[derive(Clone, Debug, PartialEq)]
pub enum Degenerate {
    TooFewViews { usable: usize, need: usize },
    SamePose { views: usize, yaw_deg: f64, pitch_deg: f64 },
    OneAxis { which: &'static str },
    Unobservable { what: String, sigma: f64, limit: f64, unit: &'static str },
}

impl std::fmt::Display for Degenerate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Degenerate::TooFewViews { usable, need } => {
                write!(
                    f,
                    "too few views: {usable} usable, the calibration needs at least {need} (10 or more recommended)"
                )
            }
            Degenerate::SamePose { views, yaw_deg, pitch_deg } => write!(
                f,
                "all {views} views are at the same head pose (HeadYaw {yaw_deg:.1} deg, HeadPitch {pitch_deg:.1} deg): the head must move between views"
            ),
            Degenerate::OneAxis { which } => write!(
                f,
                "the head only turned about one axis ({which}): that leaves part of the camera's pose unobservable"
            ),
            Degenerate::Unobservable { what, sigma, limit, unit } => write!(
                f,
                "the views do not determine {what}: its 1-sigma uncertainty would be {sigma:.3} {unit} at {ASSUMED_CORNER_NOISE_PX} px corner noise, more than the {limit:.3} {unit} needed"
            ),
        }
    }
}

/// The hint for a refusal.
pub const HINT: &str = "take views that mix large HeadYaw and HeadPitch (e.g. yaw -25..25 deg with pitch -15..15 deg, tag always in view); `calibrate --plan` prints a pose set";

/// Checks on the head angles of the usable views, before solving.
pub fn check_poses(joints: &[HeadJoints]) -> Result<(), Degenerate> {
    if joints.len() < MIN_VIEWS {
        return Err(Degenerate::TooFewViews { usable: joints.len(), need: MIN_VIEWS });
    }
    let heads: Vec<Isometry3<f64>> = joints.iter().map(|j| head_in_base(*j)).collect();
    let mut m = Matrix3::<f64>::zeros();
    let mut pairs = 0usize;
    let mut max_angle = 0.0f64;
    for i in 0..heads.len() {
        for j in i + 1..heads.len() {
            let a = heads[j].inverse() * heads[i];
            let angle = a.rotation.angle();
            max_angle = max_angle.max(angle);
            if angle.to_degrees() > SAME_POSE_DEG
                && let Some(axis) = a.rotation.axis()
            {
                m += axis.into_inner() * axis.into_inner().transpose();
                pairs += 1;
            }
        }
    }
    if max_angle.to_degrees() <= SAME_POSE_DEG {
        return Err(Degenerate::SamePose {
            views: joints.len(),
            yaw_deg: joints[0].yaw.to_degrees(),
            pitch_deg: joints[0].pitch.to_degrees(),
        });
    }
    let mut ev: Vec<f64> = (m / pairs as f64).symmetric_eigen().eigenvalues.iter().cloned().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    if ev[1] < MIN_AXIS_SPREAD {
        let spread = |f: fn(&HeadJoints) -> f64| {
            let (lo, hi) = joints.iter().map(f).fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(v), h.max(v)));
            (hi - lo).to_degrees()
        };
        let which = if spread(|j| j.pitch) < SAME_POSE_DEG {
            "pure yaw: HeadPitch never changed"
        } else if spread(|j| j.yaw) < SAME_POSE_DEG {
            "pure pitch: HeadYaw never changed"
        } else {
            "every motion turned about the same axis"
        };
        return Err(Degenerate::OneAxis { which });
    }
    Ok(())
}

/// The predicted 1-sigma uncertainty of `X` (the first 6 parameters: rotation about `Head`'s
/// axes, translation along them) from the refinement's `JᵀJ` at [`ASSUMED_CORNER_NOISE_PX`];
/// infinite along directions the views do not see.
#[derive(Clone, Debug)]
pub struct Predicted {
    pub rotation_deg: Vector3<f64>,
    pub translation_mm: Vector3<f64>,
}

pub fn predicted(jtj: &DMatrix<f64>) -> Predicted {
    let s2 = ASSUMED_CORNER_NOISE_PX * ASSUMED_CORNER_NOISE_PX;
    // A ridge far below any observable direction keeps the inverse finite, so an unobservable
    // direction shows as a huge uncertainty on the parameters it involves (not on all of them).
    let max = jtj.diagonal().iter().cloned().fold(0.0, f64::max).max(1e-300);
    let ridged = jtj + DMatrix::<f64>::identity(jtj.nrows(), jtj.ncols()) * (max * 1e-12);
    match super::refine::covariance_of(&ridged, s2) {
        Some(c) => Predicted {
            rotation_deg: Vector3::new(c[(0, 0)], c[(1, 1)], c[(2, 2)]).map(|v| v.sqrt().to_degrees()),
            translation_mm: Vector3::new(c[(3, 3)], c[(4, 4)], c[(5, 5)]).map(|v| v.sqrt() * 1000.0),
        },
        None => {
            Predicted { rotation_deg: Vector3::repeat(f64::INFINITY), translation_mm: Vector3::repeat(f64::INFINITY) }
        }
    }
}

/// Refuses a solution whose predicted uncertainty exceeds a third of the tolerances (so that a
/// mount at the tolerance's edge is told apart from a good one at 3 sigma).
pub fn check_predicted(p: &Predicted, tolerance_mm: f64, tolerance_deg: f64) -> Result<(), Degenerate> {
    let quantities = [
        ("position along", &p.translation_mm, tolerance_mm / 3.0, "mm"),
        ("rotation about", &p.rotation_deg, tolerance_deg / 3.0, "deg"),
    ];
    for (kind, sigmas, limit, unit) in quantities {
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            let s = sigmas[k];
            // NaN counts as unobservable.
            if s.is_nan() || s > limit {
                return Err(Degenerate::Unobservable {
                    what: format!("the camera's {kind} Head {axis}"),
                    sigma: s,
                    limit,
                    unit,
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn j(yaw_deg: f64, pitch_deg: f64) -> HeadJoints {
        HeadJoints { yaw: yaw_deg.to_radians(), pitch: pitch_deg.to_radians() }
    }

    #[test]
    fn pose_checks_name_the_degeneracy() {
        assert!(matches!(check_poses(&[j(0.0, 0.0), j(10.0, 5.0)]), Err(Degenerate::TooFewViews { usable: 2, .. })));
        let same = vec![j(5.0, 3.0); 8];
        assert!(matches!(check_poses(&same), Err(Degenerate::SamePose { views: 8, .. })));
        let yaw: Vec<_> = (0..8).map(|k| j(-20.0 + 5.0 * k as f64, 4.0)).collect();
        let e = check_poses(&yaw).unwrap_err();
        assert!(e.to_string().contains("pure yaw"), "{e}");
        let pitch: Vec<_> = (0..8).map(|k| j(3.0, -15.0 + 4.0 * k as f64)).collect();
        assert!(check_poses(&pitch).unwrap_err().to_string().contains("pure pitch"));
        let mixed: Vec<_> = (0..8).map(|k| j(-20.0 + 6.0 * k as f64, if k % 2 == 0 { -12.0 } else { 12.0 })).collect();
        check_poses(&mixed).unwrap();
    }

    #[test]
    fn a_singular_information_matrix_is_unobservable() {
        let mut jtj = DMatrix::<f64>::identity(12, 12) * 1e6;
        jtj[(5, 5)] = 0.0;
        let p = predicted(&jtj);
        assert!(p.translation_mm.z > 1e3 && p.translation_mm.x < 1.0, "{p:?}");
        let e = check_predicted(&p, 5.0, 1.0).unwrap_err();
        assert!(e.to_string().contains("position along Head z"), "{e}");
        let good = predicted(&(DMatrix::<f64>::identity(12, 12) * 1e12));
        check_predicted(&good, 5.0, 1.0).unwrap();
    }
}
