//! The joint refinement: `X` (the optical frame in `Head`) and `B` (the tag in `base_link`)
//! adjusted together on the reprojection error of every corner of every view
//! (Levenberg-Marquardt over nalgebra, numerical Jacobian), the residuals in pixels.
//! Parameters are left perturbations (rotation vector about the parent's axes, radians; then
//! a translation, metres): `[ω_X, t_X, ω_B, t_B]`, or `[ω_X, t_X]` when `B` is known (the
//! single-view mode). The covariance is `σ² (JᵀJ)⁻¹`, `σ²` from the residuals.
//! There is no prior term pulling `X` to the nominal: the verdict needs an estimate that
//! owes nothing to what it is compared with.

use nalgebra::{DMatrix, DVector, Isometry3, Point3, Vector2, Vector3};

use super::perturb;
use super::tag_pose::project_n;

/// One view: the head pose and the tag's corners (normalised, undistorted).
#[derive(Clone, Debug)]
pub struct Observation {
    pub head: Isometry3<f64>,
    pub corners: [Vector2<f64>; 4],
}

/// The problem: views, the tag's corners in its frame, (fx, fy) to weigh errors in pixels, and
/// the tag's pose in `base_link` when it is known.
pub struct Problem<'a> {
    pub views: &'a [Observation],
    pub object: [Point3<f64>; 4],
    pub f: (f64, f64),
    pub fixed_tag: Option<Isometry3<f64>>,
}

/// The refined solution.
#[derive(Clone, Debug)]
pub struct Solution {
    pub x: Isometry3<f64>,
    pub tag: Isometry3<f64>,
    pub rms_px: f64,
    pub view_rms_px: Vec<f64>,
    /// `JᵀJ` at the solution (pixel residuals), parameter order as in the module docs.
    pub jtj: DMatrix<f64>,
    /// `σ² (JᵀJ)⁻¹` (None when singular).
    pub covariance: Option<DMatrix<f64>>,
    pub iterations: usize,
}

impl Problem<'_> {
    fn n_params(&self) -> usize {
        if self.fixed_tag.is_some() { 6 } else { 12 }
    }

    fn apply(&self, x: &Isometry3<f64>, b: &Isometry3<f64>, d: &[f64]) -> (Isometry3<f64>, Isometry3<f64>) {
        let v = |k: usize| Vector3::new(d[k], d[k + 1], d[k + 2]);
        let x2 = perturb(x, &v(0), &v(3));
        let b2 = if d.len() > 6 { perturb(b, &v(6), &v(9)) } else { *b };
        (x2, b2)
    }

    /// Pixel residuals, 8 per view.
    pub fn residuals(&self, x: &Isometry3<f64>, b: &Isometry3<f64>) -> DVector<f64> {
        let mut r = DVector::zeros(8 * self.views.len());
        for (i, v) in self.views.iter().enumerate() {
            let tag_in_cam = (v.head * x).inverse() * b;
            for (k, (o, m)) in self.object.iter().zip(&v.corners).enumerate() {
                let p = tag_in_cam * o;
                let d = if p.z > 1e-6 { project_n(&p) - m } else { Vector2::new(1.0, 1.0) };
                r[8 * i + 2 * k] = d.x * self.f.0;
                r[8 * i + 2 * k + 1] = d.y * self.f.1;
            }
        }
        r
    }

    fn jacobian(&self, x: &Isometry3<f64>, b: &Isometry3<f64>) -> DMatrix<f64> {
        let n = self.n_params();
        let mut j = DMatrix::zeros(8 * self.views.len(), n);
        let h = 1e-7;
        for c in 0..n {
            let mut d = vec![0.0; n];
            d[c] = h;
            let (xp, bp) = self.apply(x, b, &d);
            d[c] = -h;
            let (xm, bm) = self.apply(x, b, &d);
            let col = (self.residuals(&xp, &bp) - self.residuals(&xm, &bm)) / (2.0 * h);
            j.set_column(c, &col);
        }
        j
    }

    /// Levenberg-Marquardt from `x0` and `b0` (ignored when the tag is fixed).
    pub fn solve(&self, x0: &Isometry3<f64>, b0: &Isometry3<f64>) -> Solution {
        let n = self.n_params();
        let mut x = *x0;
        let mut b = self.fixed_tag.unwrap_or(*b0);
        let mut r = self.residuals(&x, &b);
        let mut cost = r.norm_squared();
        let mut lambda = 1e-3;
        let mut iterations = 0;
        for it in 0..100 {
            iterations = it + 1;
            let j = self.jacobian(&x, &b);
            let jtj = j.transpose() * &j;
            let g = j.transpose() * &r;
            let mut accepted = false;
            for _ in 0..12 {
                let mut a = jtj.clone();
                for k in 0..n {
                    a[(k, k)] += lambda * (jtj[(k, k)] + 1e-9);
                }
                let Some(step) = a.cholesky().map(|c| c.solve(&(-&g))) else {
                    lambda *= 10.0;
                    continue;
                };
                let (x2, b2) = self.apply(&x, &b, step.as_slice());
                let r2 = self.residuals(&x2, &b2);
                let c2 = r2.norm_squared();
                if c2 < cost {
                    let gain = cost - c2;
                    x = x2;
                    b = b2;
                    r = r2;
                    cost = c2;
                    lambda = (lambda / 10.0).max(1e-12);
                    accepted = gain > 1e-14 * (1.0 + cost) && step.norm() > 1e-12;
                    break;
                }
                lambda *= 10.0;
            }
            if !accepted {
                break;
            }
        }
        let j = self.jacobian(&x, &b);
        let jtj = j.transpose() * &j;
        let m = r.len();
        let dof = m.saturating_sub(n).max(1) as f64;
        let sigma2 = cost / dof;
        let covariance = covariance_of(&jtj, sigma2);
        let view_rms_px = (0..self.views.len()).map(|i| (r.rows(8 * i, 8).norm_squared() / 4.0).sqrt()).collect();
        Solution { x, tag: b, rms_px: (cost / (m as f64 / 2.0)).sqrt(), view_rms_px, jtj, covariance, iterations }
    }
}

/// `sigma2 (JᵀJ)⁻¹`, or None when `JᵀJ` is numerically singular (relative to its largest
/// eigenvalue).
pub fn covariance_of(jtj: &DMatrix<f64>, sigma2: f64) -> Option<DMatrix<f64>> {
    let eig = jtj.clone().symmetric_eigen();
    let max = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    if max.is_nan() || max <= 0.0 || eig.eigenvalues.iter().any(|&e| e <= max * 1e-14) {
        return None;
    }
    let inv =
        &eig.eigenvectors * DMatrix::from_diagonal(&eig.eigenvalues.map(|e| 1.0 / e)) * eig.eigenvectors.transpose();
    Some(inv * sigma2)
}
