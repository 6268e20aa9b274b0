//! The tag's pose in the optical frame from its 4 corners: a homography (DLT on undistorted,
//! normalised image points) decomposed into a rotation and translation, then Gauss-Newton on
//! the corners' reprojection error. A planar square has a second pose that can explain the
//! corners almost as well (the tag's tilt mirrored about the line of sight); views where it
//! does, or where the tag is seen nearly face-on (where that mirror pose merges with the true
//! one and the tilt's sign is not determined), are flagged so they are not used.

use nalgebra::{DMatrix, Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};

use super::perturb;

/// A tag pose with its fit.
#[derive(Clone, Debug)]
pub struct TagPose {
    /// The tag in the optical frame.
    pub pose: Isometry3<f64>,
    /// RMS corner reprojection error, pixels.
    pub rms_px: f64,
    /// RMS error of the mirrored pose once refined, pixels (`INFINITY` when it does not exist).
    pub alt_rms_px: f64,
    /// Angle between the tag's normal and the line of sight to its centre, degrees (0 = face-on).
    pub tilt_deg: f64,
}

/// The normalised image point of an optical-frame point.
pub fn project_n(p: &Point3<f64>) -> Vector2<f64> {
    Vector2::new(p.x / p.z, p.y / p.z)
}

/// RMS pixel error of `pose` against normalised observations (`f` = (fx, fy)).
pub fn rms_px(pose: &Isometry3<f64>, object: &[Point3<f64>; 4], obs: &[Vector2<f64>; 4], f: (f64, f64)) -> f64 {
    let mut ss = 0.0;
    for (o, m) in object.iter().zip(obs) {
        let p = pose * o;
        if p.z <= 0.0 {
            return f64::INFINITY;
        }
        let d = project_n(&p) - m;
        ss += (d.x * f.0).powi(2) + (d.y * f.1).powi(2);
    }
    (ss / 4.0).sqrt()
}

/// The homography from the tag plane (x, y) to normalised image points, by DLT.
fn homography(object: &[Point3<f64>; 4], obs: &[Vector2<f64>; 4]) -> Option<Matrix3<f64>> {
    let mut a = DMatrix::<f64>::zeros(8, 9);
    for (k, (o, m)) in object.iter().zip(obs).enumerate() {
        let (x, y, u, v) = (o.x, o.y, m.x, m.y);
        let r = 2 * k;
        a.row_mut(r).copy_from_slice(&[-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u]);
        a.row_mut(r + 1).copy_from_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
    }
    // The null vector of A: the eigenvector of AᵀA with the smallest eigenvalue.
    let ata = a.transpose() * &a;
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = eig.eigenvectors.column(imin);
    Some(Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]))
}

/// The nearest rotation to `m`.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Rotation3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let d = (u * vt).determinant().signum();
    Rotation3::from_matrix_unchecked(u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt)
}

fn initial_pose(object: &[Point3<f64>; 4], obs: &[Vector2<f64>; 4]) -> Option<Isometry3<f64>> {
    let h = homography(object, obs)?;
    let (h1, h2, h3) = (h.column(0).into_owned(), h.column(1).into_owned(), h.column(2).into_owned());
    let scale = 2.0 / (h1.norm() + h2.norm());
    // The tag is in front of the camera.
    let sign = if h3.z * scale > 0.0 { 1.0 } else { -1.0 };
    let (r1, r2, t) = (h1 * scale * sign, h2 * scale * sign, h3 * scale * sign);
    let r = nearest_rotation(&Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]));
    Some(Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_rotation_matrix(&r)))
}

/// Gauss-Newton (with step halving) on the 4 corners from `start`.
pub fn refine_pose(
    start: &Isometry3<f64>,
    object: &[Point3<f64>; 4],
    obs: &[Vector2<f64>; 4],
    f: (f64, f64),
) -> Isometry3<f64> {
    let mut pose = *start;
    let mut cost = rms_px(&pose, object, obs, f);
    for _ in 0..50 {
        let res = |p: &Isometry3<f64>| -> [f64; 8] {
            let mut r = [0.0; 8];
            for (k, (o, m)) in object.iter().zip(obs).enumerate() {
                let d = project_n(&(p * o)) - m;
                r[2 * k] = d.x * f.0;
                r[2 * k + 1] = d.y * f.1;
            }
            r
        };
        let r0 = res(&pose);
        let mut j = DMatrix::<f64>::zeros(8, 6);
        for c in 0..6 {
            let h = 1e-7;
            let mut d = [0.0; 6];
            d[c] = h;
            let plus = perturb(&pose, &Vector3::new(d[0], d[1], d[2]), &Vector3::new(d[3], d[4], d[5]));
            d[c] = -h;
            let minus = perturb(&pose, &Vector3::new(d[0], d[1], d[2]), &Vector3::new(d[3], d[4], d[5]));
            let (rp, rm) = (res(&plus), res(&minus));
            for r in 0..8 {
                j[(r, c)] = (rp[r] - rm[r]) / (2.0 * h);
            }
        }
        let r0 = DMatrix::from_row_slice(8, 1, &r0);
        let jtj = j.transpose() * &j + DMatrix::identity(6, 6) * 1e-12;
        let Some(step) = jtj.cholesky().map(|c| c.solve(&(-(j.transpose() * r0)))) else { break };
        let mut lambda = 1.0;
        let mut improved = false;
        while lambda > 1e-4 {
            let s = &step * lambda;
            let cand = perturb(&pose, &Vector3::new(s[0], s[1], s[2]), &Vector3::new(s[3], s[4], s[5]));
            let c = rms_px(&cand, object, obs, f);
            if c < cost {
                improved = cost - c > 1e-12;
                pose = cand;
                cost = c;
                break;
            }
            lambda *= 0.5;
        }
        if !improved {
            break;
        }
    }
    pose
}

/// The tag's pose from its corners (normalised, undistorted image points in the ROS
/// convention) and the flip check: `f` = (fx, fy) turns errors into pixels.
pub fn estimate(object: &[Point3<f64>; 4], obs: &[Vector2<f64>; 4], f: (f64, f64)) -> Option<TagPose> {
    let start = initial_pose(object, obs)?;
    let pose = refine_pose(&start, object, obs, f);
    let rms = rms_px(&pose, object, obs, f);
    if !rms.is_finite() {
        return None;
    }
    // The tag's normal (its z, into the tag) and the line of sight to its centre.
    let n = pose.rotation * Vector3::z();
    let v = pose.translation.vector.normalize();
    let tilt_deg = n.dot(&v).clamp(-1.0, 1.0).acos().to_degrees();
    // The mirror pose: the normal reflected about the line of sight, refined.
    let n_alt = 2.0 * n.dot(&v) * v - n;
    let alt_rms_px = match UnitQuaternion::rotation_between(&n, &n_alt) {
        Some(q) if tilt_deg > 0.5 => {
            let start = Isometry3::from_parts(pose.translation, q * pose.rotation);
            let alt = refine_pose(&start, object, obs, f);
            if alt.rotation.angle_to(&pose.rotation).to_degrees() < 1.0 {
                f64::INFINITY // fell back into the same minimum: no distinct second pose
            } else {
                rms_px(&alt, object, obs, f)
            }
        }
        _ => 0.0, // face-on: the mirror is the pose itself
    };
    Some(TagPose { pose, rms_px: rms, alt_rms_px, tilt_deg })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::tag_corners;

    fn obs_of(pose: &Isometry3<f64>, object: &[Point3<f64>; 4]) -> [Vector2<f64>; 4] {
        object.map(|o| project_n(&(pose * o)))
    }

    #[test]
    fn recovers_an_oblique_pose_exactly_and_its_mirror_is_worse() {
        let object = tag_corners(0.16);
        let truth = Isometry3::from_parts(
            Translation3::new(0.1, -0.05, 1.3),
            UnitQuaternion::from_euler_angles(0.3, -0.5, 0.2),
        );
        let est = estimate(&object, &obs_of(&truth, &object), (910.0, 908.0)).unwrap();
        assert!((est.pose.translation.vector - truth.translation.vector).norm() < 1e-6, "{:?}", est.pose);
        assert!(est.pose.rotation.angle_to(&truth.rotation) < 1e-6);
        assert!(est.rms_px < 1e-6 && est.tilt_deg > 20.0, "{est:?}");
        assert!(est.alt_rms_px > 1.0, "{est:?}");
    }

    #[test]
    fn a_face_on_tag_is_reported_with_a_small_tilt() {
        let object = tag_corners(0.16);
        let truth = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.3), UnitQuaternion::identity());
        let est = estimate(&object, &obs_of(&truth, &object), (910.0, 908.0)).unwrap();
        assert!(est.tilt_deg < 1.0, "{est:?}");
    }
}
