//! Closed-form eye-in-hand calibration, `A X = X B`: `A = H_j⁻¹ H_i` (the head's motion between
//! views i and j, in `Head`), `B = T_j T_i⁻¹` (the tag's apparent motion in the optical frame),
//! `X` the optical frame in `Head`. Two solvers, which should agree:
//! - Park-Martin: the rotation that best maps the camera motions' rotation vectors onto the
//!   head's (`α_A = R_X α_B`, least squares, SVD);
//! - Tsai-Lenz: the modified Rodrigues vectors, `skew(P_A + P_B) P'_X = P_B - P_A`.
//!
//! Both then solve `(R_A - I) t_X = R_X t_B - t_A` for the translation. They work from relative
//! motions, which amplify corner noise: they start [`super::refine`], they are not the answer.

use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// One relative motion pair.
#[derive(Clone, Copy, Debug)]
pub struct Motion {
    pub a: Isometry3<f64>,
    pub b: Isometry3<f64>,
}

/// All view pairs whose head rotation differs by more than `min_angle_rad`.
pub fn motions(heads: &[Isometry3<f64>], tags: &[Isometry3<f64>], min_angle_rad: f64) -> Vec<Motion> {
    let mut out = Vec::new();
    for i in 0..heads.len() {
        for j in i + 1..heads.len() {
            let a = heads[j].inverse() * heads[i];
            if a.rotation.angle() > min_angle_rad {
                out.push(Motion { a, b: tags[j] * tags[i].inverse() });
            }
        }
    }
    out
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The translation given the rotation, least squares over all motions.
fn translation(motions: &[Motion], r: &UnitQuaternion<f64>) -> Option<Vector3<f64>> {
    let n = motions.len();
    let mut a = DMatrix::<f64>::zeros(3 * n, 3);
    let mut b = DVector::<f64>::zeros(3 * n);
    for (k, m) in motions.iter().enumerate() {
        let ra = m.a.rotation.to_rotation_matrix().into_inner() - Matrix3::identity();
        a.view_mut((3 * k, 0), (3, 3)).copy_from(&ra);
        let rhs = r * m.b.translation.vector - m.a.translation.vector;
        b.rows_mut(3 * k, 3).copy_from(&rhs);
    }
    let x = a.svd(true, true).solve(&b, 1e-12).ok()?;
    Some(Vector3::new(x[0], x[1], x[2]))
}

/// Park-Martin.
pub fn park_martin(motions: &[Motion]) -> Option<Isometry3<f64>> {
    if motions.len() < 2 {
        return None;
    }
    let mut m = Matrix3::<f64>::zeros();
    for mo in motions {
        m += mo.a.rotation.scaled_axis() * mo.b.rotation.scaled_axis().transpose();
    }
    let r = super::tag_pose::nearest_rotation(&m);
    let q = UnitQuaternion::from_rotation_matrix(&r);
    Some(Isometry3::from_parts(Translation3::from(translation(motions, &q)?), q))
}

/// Tsai-Lenz.
pub fn tsai_lenz(motions: &[Motion]) -> Option<Isometry3<f64>> {
    if motions.len() < 2 {
        return None;
    }
    let n = motions.len();
    let mut a = DMatrix::<f64>::zeros(3 * n, 3);
    let mut b = DVector::<f64>::zeros(3 * n);
    let modified_rodrigues = |q: &UnitQuaternion<f64>| {
        let (axis, angle) = q.axis_angle().map(|(ax, an)| (ax.into_inner(), an)).unwrap_or((Vector3::z(), 0.0));
        axis * 2.0 * (angle / 2.0).sin()
    };
    for (k, m) in motions.iter().enumerate() {
        let (pa, pb) = (modified_rodrigues(&m.a.rotation), modified_rodrigues(&m.b.rotation));
        a.view_mut((3 * k, 0), (3, 3)).copy_from(&skew(&(pa + pb)));
        b.rows_mut(3 * k, 3).copy_from(&(pb - pa));
    }
    let x = a.svd(true, true).solve(&b, 1e-12).ok()?;
    let pp = Vector3::new(x[0], x[1], x[2]);
    let p = 2.0 * pp / (1.0 + pp.norm_squared()).sqrt();
    let pn2 = p.norm_squared();
    let rm =
        Matrix3::identity() * (1.0 - pn2 / 2.0) + 0.5 * (p * p.transpose() + (4.0 - pn2).max(0.0).sqrt() * skew(&p));
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rm));
    Some(Isometry3::from_parts(Translation3::from(translation(motions, &q)?), q))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::head::{HeadJoints, head_in_base};

    #[test]
    fn both_recover_x_from_exact_motions() {
        let x = Isometry3::from_parts(
            Translation3::new(0.06, 0.01, 0.12),
            UnitQuaternion::from_euler_angles(-1.6, 0.1, -1.5),
        );
        let b =
            Isometry3::from_parts(Translation3::new(1.3, 0.1, 0.3), UnitQuaternion::from_euler_angles(0.2, 1.2, 2.9));
        let joints = [(0.0, 0.0), (0.3, 0.1), (-0.3, -0.15), (0.2, -0.2), (-0.1, 0.25)];
        let heads: Vec<_> = joints.iter().map(|&(yaw, pitch)| head_in_base(HeadJoints { yaw, pitch })).collect();
        let tags: Vec<_> = heads.iter().map(|h| (h * x).inverse() * b).collect();
        let m = motions(&heads, &tags, 0.01);
        for (name, est) in [("park", park_martin(&m).unwrap()), ("tsai", tsai_lenz(&m).unwrap())] {
            assert!((est.translation.vector - x.translation.vector).norm() < 1e-9, "{name} {est:?}");
            assert!(est.rotation.angle_to(&x.rotation) < 1e-9, "{name}");
        }
    }
}
