//! The depth check: a plane fitted to the depth image's points on the tag (inside its corners,
//! shrunk to keep clear of the edges), and the tag centre's distance along its line of sight
//! on that plane against the distance the tag pose gives. The pose's distance scales with the
//! tag size given on the command line, the depth's with the depth scale: a wrong tag size (or
//! a depth scale off by a factor) shows as a ratio away from 1, which the hand-eye residuals
//! alone do not show.

use image::{ImageBuffer, Luma};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use serde::Serialize;

use crate::perception::camera::Intrinsics;

/// The largest accepted |depth / pose - 1| (the D435's depth is good to about 1 % at 1-2 m).
pub const MAX_RATIO_ERROR: f64 = 0.02;
/// The fewest depth points on the tag for a plane.
pub const MIN_POINTS: usize = 50;

/// One view's check.
#[derive(Clone, Debug, Serialize)]
pub struct ViewDepth {
    pub points: usize,
    pub plane_rms_mm: f64,
    pub depth_distance_m: f64,
    pub pose_distance_m: f64,
    /// Angle between the plane's normal and the pose's tag normal, degrees.
    pub normal_angle_deg: f64,
}

/// Optical-frame points of the depth pixels inside `quad` (shrunk by `shrink` about its
/// centre); `depth_unit_m` is the depth image's unit (0.001 for millimetres).
pub fn points_in_quad(
    depth: &ImageBuffer<Luma<u16>, Vec<u16>>,
    intr: &Intrinsics,
    quad: &[[f64; 2]; 4],
    shrink: f64,
    depth_unit_m: f64,
) -> Vec<Vector3<f64>> {
    let c = quad.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0] / 4.0, a[1] + p[1] / 4.0]);
    let q: Vec<[f64; 2]> =
        quad.iter().map(|p| [c[0] + (p[0] - c[0]) * shrink, c[1] + (p[1] - c[1]) * shrink]).collect();
    let (lo_u, hi_u) = q.iter().fold((f64::MAX, f64::MIN), |(l, h), p| (l.min(p[0]), h.max(p[0])));
    let (lo_v, hi_v) = q.iter().fold((f64::MAX, f64::MIN), |(l, h), p| (l.min(p[1]), h.max(p[1])));
    let inside = |u: f64, v: f64| {
        // Same side of all four edges (either winding).
        let s: Vec<f64> = (0..4)
            .map(|k| {
                let (a, b) = (q[k], q[(k + 1) % 4]);
                (b[0] - a[0]) * (v - a[1]) - (b[1] - a[1]) * (u - a[0])
            })
            .collect();
        s.iter().all(|x| *x > 0.0) || s.iter().all(|x| *x < 0.0)
    };
    let mut out = Vec::new();
    let (w, h) = depth.dimensions();
    for v in lo_v.ceil().max(0.0) as u32..=(hi_v.floor().min(h as f64 - 1.0)).max(0.0) as u32 {
        for u in lo_u.ceil().max(0.0) as u32..=(hi_u.floor().min(w as f64 - 1.0)).max(0.0) as u32 {
            let d = depth.get_pixel(u, v).0[0];
            if d == 0 || !inside(u as f64, v as f64) {
                continue;
            }
            let p = intr.deproject(u as f32, v as f32, (d as f64 * depth_unit_m) as f32);
            out.push(Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64));
        }
    }
    out
}

/// Fits a plane (centroid, unit normal, RMS distance) by least squares.
pub fn fit_plane(points: &[Vector3<f64>]) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
    if points.len() < 3 {
        return None;
    }
    let c = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let mut m = Matrix3::zeros();
    for p in points {
        m += (p - c) * (p - c).transpose();
    }
    let eig = m.symmetric_eigen();
    let (k, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let n = eig.eigenvectors.column(k).into_owned().normalize();
    let rms = (points.iter().map(|p| (p - c).dot(&n).powi(2)).sum::<f64>() / points.len() as f64).sqrt();
    Some((c, n, rms))
}

/// One view: the depth points against the tag pose in the optical frame.
pub fn check_view(points: &[Vector3<f64>], tag_in_optical: &Isometry3<f64>) -> Option<ViewDepth> {
    if points.len() < MIN_POINTS {
        return None;
    }
    let (c, n, rms) = fit_plane(points)?;
    let centre = tag_in_optical * Point3::origin();
    let ray = centre.coords.normalize();
    let denom = ray.dot(&n);
    if denom.abs() < 1e-3 {
        return None;
    }
    let depth_distance = c.dot(&n) / denom;
    let tag_n = tag_in_optical.rotation * Vector3::z();
    Some(ViewDepth {
        points: points.len(),
        plane_rms_mm: rms * 1000.0,
        depth_distance_m: depth_distance,
        pose_distance_m: centre.coords.norm(),
        normal_angle_deg: tag_n.dot(&n).abs().clamp(0.0, 1.0).acos().to_degrees(),
    })
}

/// All views' checks summed up.
#[derive(Clone, Debug, Serialize)]
pub struct DepthSummary {
    pub views: usize,
    /// Median of depth distance / pose distance.
    pub ratio: f64,
    /// Median of depth distance - pose distance, millimetres.
    pub error_mm: f64,
    pub median_plane_rms_mm: f64,
    pub pass: bool,
    /// The tag size that would make the two agree, metres (when the depth scale is right).
    pub implied_tag_size_m: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

pub fn summarise(views: &[ViewDepth], tag_size_m: f64) -> Option<DepthSummary> {
    if views.is_empty() {
        return None;
    }
    let ratio = median(views.iter().map(|v| v.depth_distance_m / v.pose_distance_m).collect());
    Some(DepthSummary {
        views: views.len(),
        ratio,
        error_mm: median(views.iter().map(|v| (v.depth_distance_m - v.pose_distance_m) * 1000.0).collect()),
        median_plane_rms_mm: median(views.iter().map(|v| v.plane_rms_mm).collect()),
        pass: (ratio - 1.0).abs() <= MAX_RATIO_ERROR,
        implied_tag_size_m: tag_size_m * ratio,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn a_plane_at_the_tag_agrees_and_a_scaled_one_does_not() {
        let tag =
            Isometry3::from_parts(Translation3::new(0.1, 0.0, 1.3), UnitQuaternion::from_euler_angles(0.0, 0.5, 0.0));
        let pts: Vec<Vector3<f64>> = (0..100)
            .map(|k| (tag * Point3::new((k % 10) as f64 * 0.01 - 0.05, (k / 10) as f64 * 0.01 - 0.05, 0.0)).coords)
            .collect();
        let v = check_view(&pts, &tag).unwrap();
        assert!((v.depth_distance_m - v.pose_distance_m).abs() < 1e-9 && v.normal_angle_deg < 1e-6, "{v:?}");
        let scaled: Vec<_> = pts.iter().map(|p| p * 1.07).collect();
        let v2 = check_view(&scaled, &tag).unwrap();
        let s = summarise(&[v2], 0.15).unwrap();
        assert!(!s.pass && (s.ratio - 1.07).abs() < 1e-9 && (s.implied_tag_size_m - 0.1605).abs() < 1e-9, "{s:?}");
        assert!(summarise(&[v], 0.16).unwrap().pass);
        assert!(check_view(&pts[..10], &tag).is_none());
    }
}
