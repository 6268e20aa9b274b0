//! What the calibration writes: `extrinsics.yaml` (`camera_link` in `Head`, the format of
//! [`crate::perception::frames`]), a URDF joint snippet and a `static_transform_publisher`
//! command line. Text only; the command writes the files (atomically).

use nalgebra::Isometry3;

/// The extrinsics YAML; `comment` lines go on top (each gets a `# `).
pub fn extrinsics_yaml(x: &Isometry3<f64>, comment: &[String]) -> String {
    let t = x.translation.vector;
    let q = x.rotation.into_inner();
    let (r, p, y) = x.rotation.euler_angles();
    let mut s = String::new();
    for c in comment {
        s.push_str(&format!("# {c}\n"));
    }
    s.push_str(&format!(
        "parent: Head\nchild: camera_link\ntranslation: [{:.6}, {:.6}, {:.6}]   # metres\n\
         quaternion_wxyz: [{:.9}, {:.9}, {:.9}, {:.9}]\n\
         # the same rotation as rotation_rpy_deg: [{:.4}, {:.4}, {:.4}]\n",
        t.x,
        t.y,
        t.z,
        q.w,
        q.i,
        q.j,
        q.k,
        r.to_degrees(),
        p.to_degrees(),
        y.to_degrees()
    ));
    s
}

/// The URDF/xacro fixed joint `Head` -> `camera_link`.
pub fn urdf_joint(x: &Isometry3<f64>) -> String {
    let t = x.translation.vector;
    let (r, p, y) = x.rotation.euler_angles();
    format!(
        "<joint name=\"head_to_camera\" type=\"fixed\">\n  <parent link=\"Head\"/>\n  <child link=\"camera_link\"/>\n  \
         <origin xyz=\"{:.6} {:.6} {:.6}\" rpy=\"{:.9} {:.9} {:.9}\"/>\n</joint>\n",
        t.x, t.y, t.z, r, p, y
    )
}

/// `rosrun tf2_ros static_transform_publisher x y z qx qy qz qw Head camera_link`.
pub fn static_transform_publisher(x: &Isometry3<f64>) -> String {
    let t = x.translation.vector;
    let q = x.rotation.into_inner();
    format!(
        "rosrun tf2_ros static_transform_publisher {:.6} {:.6} {:.6} {:.9} {:.9} {:.9} {:.9} Head camera_link",
        t.x, t.y, t.z, q.i, q.j, q.k, q.w
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::frames::OutputFrame;
    use nalgebra::{Translation3, UnitQuaternion};
    use std::path::Path;

    #[test]
    fn the_yaml_reads_back_as_the_runtime_reads_it_and_the_urdf_rpy_is_the_same_rotation() {
        let x = Isometry3::from_parts(
            Translation3::new(0.0612, -0.0021, 0.1183),
            UnitQuaternion::from_euler_angles(0.01, 0.21, -0.03),
        );
        let yaml = extrinsics_yaml(&x, &["measured".into()]);
        let f = OutputFrame::from_extrinsics_text(&yaml, Path::new("extrinsics.yaml")).unwrap();
        // A calibration in Head: the runtime reports in base_link through the head's joints.
        assert_eq!(f.name, "base_link");
        let back = f.head_mount.expect("parent Head gives the mount on the head");
        assert!((back.translation.vector - x.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&x.rotation) < 1e-6);
        let urdf = urdf_joint(&x);
        let rpy: Vec<f64> = urdf
            .split("rpy=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        // URDF rpy: fixed axes, R = Rz(yaw) Ry(pitch) Rx(roll).
        let r = UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), rpy[2])
            * UnitQuaternion::from_axis_angle(&nalgebra::Vector3::y_axis(), rpy[1])
            * UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), rpy[0]);
        assert!(r.angle_to(&x.rotation) < 1e-8);
        assert!(urdf.contains("<parent link=\"Head\"/>") && urdf.contains("<child link=\"camera_link\"/>"));
        let line = static_transform_publisher(&x);
        assert!(line.starts_with("rosrun tf2_ros static_transform_publisher 0.061200 -0.002100 0.118300 "));
        assert!(line.ends_with(" Head camera_link"));
    }
}
