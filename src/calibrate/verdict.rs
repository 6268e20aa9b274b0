//! The measured `camera_link` in `Head` against the CAD nominal, pass or fail on the kit's
//! tolerances. The translation error is along `Head`'s axes (x forward, y left, z up); the
//! rotation error is `R_nominalᵀ R_measured` as a rotation vector in the nominal
//! `camera_link`'s axes: roll about its x (the optical axis), pitch about y, yaw about z.

use nalgebra::{Isometry3, Vector3};
use serde::Serialize;

/// Tolerances, from the kit description's `[calibration]`.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Tolerances {
    pub mm: f64,
    pub deg: f64,
}

/// The comparison with the nominal.
#[derive(Clone, Debug, Serialize)]
pub struct Verdict {
    /// Measured minus nominal, along Head x, y, z, millimetres.
    pub translation_error_mm: [f64; 3],
    pub translation_error_norm_mm: f64,
    /// Roll, pitch, yaw about the nominal camera_link's axes, degrees.
    pub rotation_error_deg: [f64; 3],
    pub rotation_error_angle_deg: f64,
    pub tolerance_mm: f64,
    pub tolerance_deg: f64,
    pub pass: bool,
    /// What is off, one line each, empty when it passes.
    pub findings: Vec<String>,
}

const HEAD_AXES: [&str; 3] = ["x (forward)", "y (left)", "z (up)"];
const CAMERA_AXES: [(&str, &str); 3] = [
    (
        "roll about the optical axis",
        "the mount is seated crooked (twisted on the head) or the camera is rotated on its screws",
    ),
    ("pitch (tilt up/down)", "the mount is bent, or not seated flat front to back"),
    ("yaw (turn left/right)", "the mount is seated crooked (turned on the head)"),
];

/// Judges `measured` (camera_link in Head) against `nominal`.
pub fn judge(measured: &Isometry3<f64>, nominal: &Isometry3<f64>, tol: Tolerances) -> Verdict {
    let dt: Vector3<f64> = (measured.translation.vector - nominal.translation.vector) * 1000.0;
    let dr = (nominal.rotation.inverse() * measured.rotation).scaled_axis().map(f64::to_degrees);
    let angle = nominal.rotation.angle_to(&measured.rotation).to_degrees();
    let mut findings = Vec::new();
    if angle > tol.deg {
        let k = dr.iamax();
        let (axis, cause) = CAMERA_AXES[k];
        findings.push(format!(
            "rotation off by {angle:.2} deg (limit {:.2}), mostly {axis}: {:+.2} deg (roll {:+.2}, pitch {:+.2}, yaw {:+.2}); likely {cause}",
            tol.deg, dr[k], dr.x, dr.y, dr.z
        ));
    }
    if dt.norm() > tol.mm {
        let k = dt.iamax();
        findings.push(format!(
            "position off by {:.1} mm (limit {:.1}), mostly along Head {}: {:+.1} mm (x {:+.1}, y {:+.1}, z {:+.1}); likely {}",
            dt.norm(),
            tol.mm,
            HEAD_AXES[k],
            dt[k],
            dt.x,
            dt.y,
            dt.z,
            if angle > tol.deg {
                "the rotation above carrying the camera away (a bent or crooked mount)"
            } else {
                "the camera not screwed home on the mount, or the mount not pushed down onto the head"
            }
        ));
    }
    Verdict {
        translation_error_mm: dt.into(),
        translation_error_norm_mm: dt.norm(),
        rotation_error_deg: dr.into(),
        rotation_error_angle_deg: angle,
        tolerance_mm: tol.mm,
        tolerance_deg: tol.deg,
        pass: findings.is_empty(),
        findings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn names_the_axis_and_the_amount() {
        let tol = Tolerances { mm: 5.0, deg: 1.0 };
        let nominal =
            Isometry3::from_parts(Translation3::new(0.05, 0.0, 0.12), UnitQuaternion::from_euler_angles(0.0, 0.2, 0.0));
        assert!(judge(&nominal, &nominal, tol).pass);
        // Bent 3 degrees about camera_link's y: a pitch error of +3.
        let bent = nominal * UnitQuaternion::from_euler_angles(0.0, 3f64.to_radians(), 0.0);
        let v = judge(&bent, &nominal, tol);
        assert!(!v.pass && (v.rotation_error_deg[1] - 3.0).abs() < 1e-9, "{v:?}");
        assert!(v.findings[0].contains("pitch") && v.findings[0].contains("+3.00 deg"), "{v:?}");
        // 6 mm back along Head x, no rotation.
        let back = Isometry3::from_parts(Translation3::new(0.044, 0.0, 0.12), nominal.rotation);
        let v = judge(&back, &nominal, tol);
        assert!(!v.pass && v.findings.len() == 1 && v.findings[0].contains("-6.0 mm"), "{v:?}");
        assert!(v.findings[0].contains("Head x") && v.findings[0].contains("screwed home"), "{v:?}");
        // Within tolerance on both.
        let close = Isometry3::from_parts(Translation3::new(0.053, 0.001, 0.12), bent.rotation);
        assert!(!judge(&close, &nominal, tol).pass);
        let close = nominal * UnitQuaternion::from_euler_angles(0.01, 0.0, 0.0);
        assert!(judge(&close, &nominal, tol).pass);
    }
}
