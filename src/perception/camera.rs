//! Camera intrinsics: reading a ROS `camera_info` YAML file, and librealsense's projection
//! and deprojection (`rs2_project_point_to_pixel`, `rs2_deproject_pixel_to_point`) for every
//! distortion model librealsense can deproject.
//!
//! Points here are in the optical frame (x right, y down, z forward, metres); pixels in
//! librealsense's convention, where `(0, 0)` is the centre of the top-left pixel.
//!
//! Two camera_info layouts are read: the camera_calibration_parsers file
//! (`image_width`, `camera_matrix: {rows, cols, data}`, `distortion_model`,
//! `distortion_coefficients`) and a `rostopic echo` of a `sensor_msgs/CameraInfo`
//! (`width`, `K`, `D`, `distortion_model`). `plumb_bob` and `rational_polynomial` mean, as in
//! ROS and OpenCV, that the image is distorted by the Brown-Conrady model (deprojected by
//! iterative undistortion); `equidistant` is Kannala-Brandt. The RealSense driver writes
//! `plumb_bob` for its inverse Brown-Conrady streams, whose coefficients are zero on the D435
//! colour stream in practice; name `inverse_brown_conrady` explicitly when they are not.
//! Each model's `D` is checked: plumb_bob (and brown_conrady, inverse_brown_conrady) takes 5
//! coefficients, rational_polynomial 8 (k4..k6 must be zero), equidistant (kannala_brandt4,
//! fisheye) 4 and ftheta 1; too few, non-zero extras or a non-finite value is an error naming
//! the file (or, on the live node, the topic), the model and both counts.
//!
//! Zero coefficients keep their model. Brown-Conrady (either way) with all-zero coefficients is
//! the pinhole and becomes [`Distortion::None`]. Kannala-Brandt with all-zero coefficients is
//! still the equidistant fisheye projection, `r = f * theta` (librealsense applies it whatever
//! the coefficients), not the pinhole's `r = f * tan(theta)`. F-theta (the field-of-view model,
//! `r_d = atan(2 r tan(w/2)) / w`) with `w = 0` divides zero by zero in librealsense's
//! projection (NaN) and collapses every pixel onto the optical axis in its deprojection; the
//! limit `w -> 0` of both is the pinhole (`r_d = r`), which is used here. `w` must be in
//! `[0, pi)`.
//!
//! One deliberate difference from librealsense: its F-theta deprojection divides by
//! `atan(2 tan(w/2))` where the inverse of its own projection needs `2 tan(w/2)`; the exact
//! inverse is used here (F-theta is a fisheye model, not used by the D435 streams).

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};

/// A distortion model with its coefficients (librealsense's order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Distortion {
    None,
    /// `[k1, k2, p1, p2, k3]`, the image distorted (OpenCV/ROS `plumb_bob`).
    BrownConrady([f32; 5]),
    /// `[k1, k2, p1, p2, k3]`, RealSense's inverse Brown-Conrady.
    InverseBrownConrady([f32; 5]),
    /// `[k1, k2, k3, k4]`, fisheye (`equidistant` in ROS).
    KannalaBrandt4([f32; 4]),
    /// The field-of-view model with its one coefficient.
    FTheta(f32),
}

/// Pinhole intrinsics with a distortion model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub ppx: f32,
    pub ppy: f32,
    pub distortion: Distortion,
}

#[derive(Deserialize)]
struct YamlMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

/// camera_calibration_parsers' file layout.
#[derive(Deserialize)]
struct CalibrationFile {
    image_width: u32,
    image_height: u32,
    camera_matrix: YamlMatrix,
    #[serde(default)]
    distortion_model: Option<String>,
    #[serde(default)]
    distortion_coefficients: Option<YamlMatrix>,
}

/// `rostopic echo` of sensor_msgs/CameraInfo.
#[derive(Deserialize)]
#[allow(non_snake_case)]
struct CameraInfoMessage {
    width: u32,
    height: u32,
    K: Vec<f64>,
    #[serde(default)]
    D: Vec<f64>,
    #[serde(default)]
    distortion_model: String,
}

/// The coefficient names of each supported `distortion_model`, in ROS's `D` order.
const MODELS: [(&str, &[&str]); 9] = [
    ("plumb_bob", &["k1", "k2", "p1", "p2", "k3"]),
    ("brown_conrady", &["k1", "k2", "p1", "p2", "k3"]),
    ("rational_polynomial", &["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"]),
    ("inverse_brown_conrady", &["k1", "k2", "p1", "p2", "k3"]),
    ("equidistant", &["k1", "k2", "k3", "k4"]),
    ("kannala_brandt4", &["k1", "k2", "k3", "k4"]),
    ("fisheye", &["k1", "k2", "k3", "k4"]),
    ("ftheta", &["w"]),
    ("none", &[]),
];

/// The first `N` coefficients as `f32`; the caller has checked there are at least `N`.
fn coeffs<const N: usize>(d: &[f64]) -> [f32; N] {
    let mut out = [0.0; N];
    for (o, v) in out.iter_mut().zip(d) {
        *o = *v as f32;
    }
    out
}

/// The distortion of a camera_info `distortion_model` name and `D` coefficients.
///
/// Each model takes its own number of coefficients (plumb_bob, brown_conrady and
/// inverse_brown_conrady 5, rational_polynomial 8, equidistant 4, ftheta 1, none 0); fewer is
/// an error naming the model and both counts, and so are extra ones unless they are zero. Every
/// coefficient must be finite. The error text does not name the file or topic: the caller adds it.
pub fn distortion_from_ros(model: &str, d: &[f64]) -> std::result::Result<Distortion, String> {
    if let Some((i, v)) = d.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(format!("distortion coefficient D[{i}] is {v}, not a finite number (distortion model '{model}')"));
    }
    let all_zero = d.iter().all(|v| *v == 0.0);
    let key = if model.is_empty() { "none" } else { model };
    let Some((_, names)) = MODELS.iter().find(|(m, _)| *m == key) else {
        let supported: Vec<&str> = MODELS.iter().map(|(m, _)| *m).collect();
        return Err(format!("unsupported distortion model '{model}' (supported: {})", supported.join(", ")));
    };
    let n = names.len();
    if key == "none" {
        return if all_zero {
            Ok(Distortion::None)
        } else {
            Err(format!(
                "{} non-zero distortion coefficients but no distortion_model: name the model (plumb_bob, equidistant, ...)",
                d.len()
            ))
        };
    }
    if d.len() < n {
        return Err(format!(
            "distortion model '{model}' needs {n} coefficients ({}), D has {}",
            names.join(", "),
            d.len()
        ));
    }
    if d[n..].iter().any(|v| *v != 0.0) {
        return Err(format!(
            "distortion model '{model}' takes {n} coefficients ({}), D has {} and the extra ones are not zero: is the model right?",
            names.join(", "),
            d.len()
        ));
    }
    match key {
        // Zero Brown-Conrady coefficients are the pinhole; zero fisheye ones are not (see the module docs).
        "plumb_bob" | "brown_conrady" | "rational_polynomial" if all_zero => Ok(Distortion::None),
        "plumb_bob" | "brown_conrady" => Ok(Distortion::BrownConrady(coeffs(d))),
        "rational_polynomial" => {
            if d[5..8].iter().any(|v| *v != 0.0) {
                return Err("rational_polynomial with non-zero k4..k6 is not supported by librealsense's deprojection"
                    .to_string());
            }
            Ok(Distortion::BrownConrady(coeffs(d)))
        }
        "inverse_brown_conrady" if all_zero => Ok(Distortion::None),
        "inverse_brown_conrady" => Ok(Distortion::InverseBrownConrady(coeffs(d))),
        "equidistant" | "kannala_brandt4" | "fisheye" => Ok(Distortion::KannalaBrandt4(coeffs(d))),
        "ftheta" if !(0.0..std::f64::consts::PI).contains(&d[0]) => {
            Err(format!("ftheta's field of view w = {} must be in [0, pi) radians (0 means no distortion)", d[0]))
        }
        "ftheta" => Ok(Distortion::FTheta(d[0] as f32)),
        other => Err(format!("unsupported distortion model '{other}'")),
    }
}

impl Intrinsics {
    /// Parses a camera_info YAML text; `path` names it in errors.
    pub fn from_camera_info(text: &str, path: &Path) -> Result<Self> {
        let bad = |reason: String| {
            Error::input(path, reason).with_hint(
                "expected a ROS camera_info YAML (camera_calibration_parsers format, or `rostopic echo -n 1 .../camera_info`)",
            )
        };
        // A `rostopic echo` ends with a `---` document separator: keep the first document.
        let first = text.split("\n---").next().unwrap_or(text);
        let value: serde_yaml_ng::Value =
            serde_yaml_ng::from_str(first).map_err(|e| bad(format!("not valid YAML: {e}")))?;
        let (w, h, k, model, d) = if value.get("camera_matrix").is_some() {
            let f: CalibrationFile =
                serde_yaml_ng::from_value(value).map_err(|e| bad(format!("malformed camera_info: {e}")))?;
            if f.camera_matrix.rows != 3 || f.camera_matrix.cols != 3 || f.camera_matrix.data.len() != 9 {
                return Err(bad("camera_matrix must be 3 x 3 with 9 values".to_string()));
            }
            let d = f.distortion_coefficients.map(|m| m.data).unwrap_or_default();
            (f.image_width, f.image_height, f.camera_matrix.data, f.distortion_model.unwrap_or_default(), d)
        } else if value.get("K").is_some() {
            let m: CameraInfoMessage =
                serde_yaml_ng::from_value(value).map_err(|e| bad(format!("malformed camera_info: {e}")))?;
            if m.K.len() != 9 {
                return Err(bad(format!("K must have 9 values, it has {}", m.K.len())));
            }
            (m.width, m.height, m.K, m.distortion_model, m.D)
        } else {
            return Err(bad("no camera_matrix (calibration file) or K (camera_info message) found".to_string()));
        };
        let distortion = distortion_from_ros(&model, &d).map_err(|reason| {
            Error::input(path, reason).with_hint(
                "use the camera_info the camera driver published (`rostopic echo -n 1 .../camera_info`), or correct distortion_model and its coefficients",
            )
        })?;
        let intr = Intrinsics {
            width: w,
            height: h,
            fx: k[0] as f32,
            fy: k[4] as f32,
            ppx: k[2] as f32,
            ppy: k[5] as f32,
            distortion,
        };
        if w == 0 || h == 0 || !(intr.fx > 0.0 && intr.fy > 0.0) {
            return Err(bad(format!(
                "image size {w}x{h} and focal lengths fx={} fy={} must be positive",
                intr.fx, intr.fy
            )));
        }
        Ok(intr)
    }

    /// Reads a camera_info YAML file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Intrinsics::from_camera_info(&text, path)
    }

    /// `rs2_deproject_pixel_to_point`: the optical-frame point at `depth` metres seen at pixel `(u, v)`.
    pub fn deproject(&self, u: f32, v: f32, depth: f32) -> [f32; 3] {
        let mut x = (u - self.ppx) / self.fx;
        let mut y = (v - self.ppy) / self.fy;
        let (x0, y0) = (x, y);
        match self.distortion {
            Distortion::None => {}
            Distortion::InverseBrownConrady(c) => {
                for _ in 0..10 {
                    let r2 = x * x + y * y;
                    let icdist = 1.0 / (1.0 + ((c[4] * r2 + c[1]) * r2 + c[0]) * r2);
                    let (xq, yq) = (x / icdist, y / icdist);
                    let dx = 2.0 * c[2] * xq * yq + c[3] * (r2 + 2.0 * xq * xq);
                    let dy = 2.0 * c[3] * xq * yq + c[2] * (r2 + 2.0 * yq * yq);
                    x = (x0 - dx) * icdist;
                    y = (y0 - dy) * icdist;
                }
            }
            Distortion::BrownConrady(c) => {
                for _ in 0..10 {
                    let r2 = x * x + y * y;
                    let icdist = 1.0 / (1.0 + ((c[4] * r2 + c[1]) * r2 + c[0]) * r2);
                    let dx = 2.0 * c[2] * x * y + c[3] * (r2 + 2.0 * x * x);
                    let dy = 2.0 * c[3] * x * y + c[2] * (r2 + 2.0 * y * y);
                    x = (x0 - dx) * icdist;
                    y = (y0 - dy) * icdist;
                }
            }
            Distortion::KannalaBrandt4(c) => {
                let rd = (x * x + y * y).sqrt().max(f32::EPSILON);
                let mut theta = rd;
                let mut theta2 = rd * rd;
                for _ in 0..4 {
                    let f = theta * (1.0 + theta2 * (c[0] + theta2 * (c[1] + theta2 * (c[2] + theta2 * c[3])))) - rd;
                    if f.abs() < f32::EPSILON {
                        break;
                    }
                    let df = 1.0
                        + theta2 * (3.0 * c[0] + theta2 * (5.0 * c[1] + theta2 * (7.0 * c[2] + 9.0 * theta2 * c[3])));
                    theta -= f / df;
                    theta2 = theta * theta;
                }
                let r = theta.tan();
                x *= r / rd;
                y *= r / rd;
            }
            Distortion::FTheta(w) => {
                let rd = (x * x + y * y).sqrt().max(f32::EPSILON);
                // The exact inverse of the projection. (librealsense divides by
                // atan(2 tan(w/2)) here, which does not invert its own projection.)
                // w = 0: the limit of both formulas is the pinhole (r = rd), not 0 / 0.
                let r =
                    if w == 0.0 { rd } else { ((w as f64 * rd as f64).tan() / (2.0 * (w as f64 / 2.0).tan())) as f32 };
                x *= r / rd;
                y *= r / rd;
            }
        }
        [depth * x, depth * y, depth]
    }

    /// `rs2_project_point_to_pixel`: the pixel at which an optical-frame point is seen.
    pub fn project(&self, p: [f32; 3]) -> [f32; 2] {
        let mut x = p[0] / p[2];
        let mut y = p[1] / p[2];
        match self.distortion {
            Distortion::None => {}
            Distortion::InverseBrownConrady(c) => {
                let r2 = x * x + y * y;
                let f = 1.0 + c[0] * r2 + c[1] * r2 * r2 + c[4] * r2 * r2 * r2;
                x *= f;
                y *= f;
                let dx = x + 2.0 * c[2] * x * y + c[3] * (r2 + 2.0 * x * x);
                let dy = y + 2.0 * c[3] * x * y + c[2] * (r2 + 2.0 * y * y);
                x = dx;
                y = dy;
            }
            Distortion::BrownConrady(c) => {
                let r2 = x * x + y * y;
                let f = 1.0 + c[0] * r2 + c[1] * r2 * r2 + c[4] * r2 * r2 * r2;
                let dx = x * f + 2.0 * c[2] * x * y + c[3] * (r2 + 2.0 * x * x);
                let dy = y * f + 2.0 * c[3] * x * y + c[2] * (r2 + 2.0 * y * y);
                x = dx;
                y = dy;
            }
            Distortion::KannalaBrandt4(c) => {
                let r = (x * x + y * y).sqrt().max(f32::EPSILON);
                let theta = r.atan();
                let t2 = theta * theta;
                let rd = theta * (1.0 + t2 * (c[0] + t2 * (c[1] + t2 * (c[2] + t2 * c[3]))));
                x *= rd / r;
                y *= rd / r;
            }
            Distortion::FTheta(w) => {
                let r = (x * x + y * y).sqrt().max(f32::EPSILON);
                let rd = if w == 0.0 {
                    r
                } else {
                    (1.0 / w as f64 * (2.0 * r as f64 * (w as f64 / 2.0).tan()).atan()) as f32
                };
                x *= rd / r;
                y *= rd / r;
            }
        }
        [x * self.fx + self.ppx, y * self.fy + self.ppy]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const D435_FILE: &str = "image_width: 1280\nimage_height: 720\ncamera_name: camera\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [910.0, 0, 640.5, 0, 908.0, 360.25, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: [910.0, 0, 640.5, 0, 0, 908.0, 360.25, 0, 0, 0, 1, 0]\n";

    fn pinhole(distortion: Distortion) -> Intrinsics {
        Intrinsics { width: 1280, height: 720, fx: 910.0, fy: 908.0, ppx: 640.5, ppy: 360.25, distortion }
    }

    #[test]
    fn reads_the_calibration_file_layout() {
        let i = Intrinsics::from_camera_info(D435_FILE, Path::new("c.yaml")).unwrap();
        assert_eq!(i, pinhole(Distortion::None));
    }

    #[test]
    fn reads_a_rostopic_echo() {
        let text = "header:\n  seq: 1\n  stamp:\n    secs: 0\n    nsecs: 0\n  frame_id: \"camera_color_optical_frame\"\nheight: 720\nwidth: 1280\ndistortion_model: \"plumb_bob\"\nD: [0.1, -0.2, 0.001, 0.002, 0.05]\nK: [910.0, 0.0, 640.5, 0.0, 908.0, 360.25, 0.0, 0.0, 1.0]\nR: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\nP: [910.0, 0.0, 640.5, 0.0, 0.0, 908.0, 360.25, 0.0, 0.0, 0.0, 1.0, 0.0]\nbinning_x: 0\nbinning_y: 0\nroi:\n  x_offset: 0\n  y_offset: 0\n  height: 0\n  width: 0\n  do_rectify: False\n---\n";
        let i = Intrinsics::from_camera_info(text, Path::new("c.yaml")).unwrap();
        assert_eq!(i.distortion, Distortion::BrownConrady([0.1, -0.2, 0.001, 0.002, 0.05]));
    }

    #[test]
    fn malformed_files_name_the_problem() {
        let p = Path::new("camera_info.yaml");
        for (text, needle) in [
            ("image_width: 1280\n", "no camera_matrix"),
            ("camera_matrix: {rows: 3, cols: 3, data: [1, 2]}\nimage_width: 1\nimage_height: 1\n", "9 values"),
            (
                "K: [1, 0, 1, 0, 1, 1, 0, 0, 1]\nwidth: 10\nheight: 10\ndistortion_model: weird\nD: [1]\n",
                "unsupported distortion",
            ),
            (": : :\n", "not valid YAML"),
            ("K: [0, 0, 1, 0, 0, 1, 0, 0, 1]\nwidth: 10\nheight: 10\n", "must be positive"),
        ] {
            let e = Intrinsics::from_camera_info(text, p).unwrap_err().to_string();
            assert!(e.contains("camera_info.yaml") && e.contains(needle), "{e}");
        }
    }

    /// A `rostopic echo` camera_info with this distortion model and `D` (YAML flow list).
    fn echo_with(model: &str, d: &str) -> String {
        format!(
            "width: 1280\nheight: 720\ndistortion_model: \"{model}\"\nD: [{d}]\nK: [910.0, 0.0, 640.5, 0.0, 908.0, 360.25, 0.0, 0.0, 1.0]\n"
        )
    }

    #[test]
    fn every_model_checks_its_coefficient_count() {
        let p = Path::new("/rec/camera_info.yaml");
        for (model, need, d) in [
            // Four coefficients: rational_polynomial used to index D[5..] and panic.
            ("rational_polynomial", 8, "0.1, 0.01, 0.001, 0.002"),
            ("rational_polynomial", 8, "0.1, 0.01, 0.001, 0.002, 0.003, 0, 0"),
            ("plumb_bob", 5, "0.1, 0.01, 0.001, 0.002"),
            ("inverse_brown_conrady", 5, "0.1"),
            ("equidistant", 4, "0.1, 0.01, 0.001"),
            ("fisheye", 4, "0.1"),
            ("ftheta", 1, ""),
        ] {
            let given = d.split(',').filter(|v| !v.trim().is_empty()).count();
            let e = Intrinsics::from_camera_info(&echo_with(model, d), p).unwrap_err();
            let text = e.to_string();
            assert!(text.contains("/rec/camera_info.yaml"), "{text}");
            assert!(text.contains(&format!("'{model}' needs {need} coefficients")), "{text}");
            assert!(text.contains(&format!("D has {given}")), "{text}");
            assert_eq!(e.exit_code(), 2);
            assert!(e.hint().is_some_and(|h| h.contains("camera_info")));
        }
        // The right count (and zero extras) is accepted; non-zero extras are refused.
        let ok = Intrinsics::from_camera_info(&echo_with("rational_polynomial", "0.1, 0.01, 0, 0, 0.001, 0, 0, 0"), p);
        assert_eq!(ok.unwrap().distortion, Distortion::BrownConrady([0.1, 0.01, 0.0, 0.0, 0.001]));
        let ok = Intrinsics::from_camera_info(&echo_with("plumb_bob", "0.1, 0.01, 0, 0, 0.001, 0, 0, 0"), p);
        assert_eq!(ok.unwrap().distortion, Distortion::BrownConrady([0.1, 0.01, 0.0, 0.0, 0.001]));
        let e = Intrinsics::from_camera_info(&echo_with("plumb_bob", "0.1, 0.01, 0, 0, 0.001, 0.2"), p).unwrap_err();
        assert!(e.to_string().contains("takes 5 coefficients") && e.to_string().contains("D has 6"), "{e}");
        let e = Intrinsics::from_camera_info(&echo_with("", "0.1"), p).unwrap_err();
        assert!(e.to_string().contains("no distortion_model"), "{e}");
    }

    #[test]
    fn non_finite_coefficients_are_refused() {
        let p = Path::new("camera_info.yaml");
        for (model, d, bad) in [
            ("plumb_bob", "0.1, .nan, 0, 0, 0", "D[1] is NaN"),
            ("equidistant", ".inf, 0, 0, 0", "D[0] is inf"),
            ("ftheta", "-.inf", "D[0] is -inf"),
            ("rational_polynomial", "0, 0, 0, 0, 0, 0, 0, .nan", "D[7] is NaN"),
        ] {
            let e = Intrinsics::from_camera_info(&echo_with(model, d), p).unwrap_err().to_string();
            assert!(e.contains("camera_info.yaml") && e.contains(bad) && e.contains("finite"), "{e}");
        }
        // The same check on the ROS path (the live node names the topic around it).
        let e = distortion_from_ros("plumb_bob", &[f64::NAN, 0.0, 0.0, 0.0, 0.0]).unwrap_err();
        assert!(e.contains("D[0]") && e.contains("plumb_bob"), "{e}");
    }

    #[test]
    fn all_zero_equidistant_is_still_the_equidistant_fisheye() {
        let p = Path::new("camera_info.yaml");
        let i = Intrinsics::from_camera_info(&echo_with("equidistant", "0, 0, 0, 0"), p).unwrap();
        assert_eq!(i.distortion, Distortion::KannalaBrandt4([0.0; 4]));
        // Equidistant: a ray at angle theta from the axis lands f * theta from the principal
        // point (the pinhole would put it at f * tan(theta)).
        let (fx, fy, ppx, ppy) = (910.0f64, 908.0f64, 640.5f64, 360.25f64);
        for [x, y] in [[1.0f64, 0.0], [0.3, -0.4], [-0.05, 0.02]] {
            let r = (x * x + y * y).sqrt();
            let theta = r.atan();
            let (u, v) = (ppx + fx * theta * x / r, ppy + fy * theta * y / r);
            let px = i.project([x as f32, y as f32, 1.0]);
            assert!((px[0] as f64 - u).abs() < 1e-3 && (px[1] as f64 - v).abs() < 1e-3, "{px:?} vs {u} {v}");
        }
        // 45 degrees: 910 * pi / 4 = 714.7 px right of centre, not 910.
        assert!((i.project([1.0, 0.0, 1.0])[0] - (640.5 + 714.712)).abs() < 0.01);
        // Back: 0.6 (normalised) from the centre is theta = 0.6 rad, x = tan(0.6) at depth 1.
        let q = i.deproject((ppx + fx * 0.6) as f32, ppy as f32, 2.0);
        assert!((q[0] as f64 - 2.0 * 0.6f64.tan()).abs() < 1e-4 && q[1].abs() < 1e-6, "{q:?}");
    }

    #[test]
    fn ftheta_with_zero_fov_is_the_pinhole_limit_not_nan() {
        let p = Path::new("camera_info.yaml");
        let i = Intrinsics::from_camera_info(&echo_with("ftheta", "0"), p).unwrap();
        assert_eq!(i.distortion, Distortion::FTheta(0.0));
        // The model's own formula at a tiny w, from the definition: r_d = atan(2 r tan(w/2)) / w.
        let w = 1e-4f64;
        for [x, y] in [[0.3f64, -0.4], [1.2, 0.5]] {
            let r = (x * x + y * y).sqrt();
            let rd = (2.0 * r * (w / 2.0).tan()).atan() / w;
            let (u, v) = (640.5 + 910.0 * x * rd / r, 360.25 + 908.0 * y * rd / r);
            let px = i.project([x as f32, y as f32, 1.0]);
            assert!(px.iter().all(|c| c.is_finite()), "{px:?}");
            assert!((px[0] as f64 - u).abs() < 1e-3 && (px[1] as f64 - v).abs() < 1e-3, "{px:?} vs {u} {v}");
            // And it is the pinhole: u = ppx + fx x.
            assert!((px[0] as f64 - (640.5 + 910.0 * x)).abs() < 1e-3);
            let q = i.deproject(px[0], px[1], 2.0);
            assert!((q[0] as f64 - 2.0 * x).abs() < 1e-4 && (q[1] as f64 - 2.0 * y).abs() < 1e-4, "{q:?}");
        }
        for bad in ["-0.1", "3.2"] {
            let e = Intrinsics::from_camera_info(&echo_with("ftheta", bad), p).unwrap_err().to_string();
            assert!(e.contains("camera_info.yaml") && e.contains("[0, pi)"), "{e}");
        }
    }

    #[test]
    fn pinhole_deprojection_by_hand() {
        let i = pinhole(Distortion::None);
        // 91 px right of the principal point at 2 m: x = 91 / 910 * 2 = 0.2 m.
        let p = i.deproject(640.5 + 91.0, 360.25 - 45.4, 2.0);
        assert!((p[0] - 0.2).abs() < 1e-6 && (p[1] + 0.1).abs() < 1e-6 && p[2] == 2.0);
    }

    #[test]
    fn deprojection_inverts_projection_for_every_model() {
        for d in [
            Distortion::None,
            Distortion::BrownConrady([0.1, -0.05, 0.001, -0.002, 0.01]),
            Distortion::InverseBrownConrady([0.05, -0.02, 0.0005, 0.0005, 0.0]),
            Distortion::KannalaBrandt4([0.02, -0.01, 0.003, -0.001]),
            Distortion::FTheta(0.9),
            Distortion::KannalaBrandt4([0.0; 4]),
            Distortion::FTheta(0.0),
        ] {
            let i = pinhole(d);
            for p in [[0.3f32, -0.2, 2.0], [-0.5, 0.35, 1.5], [0.01, 0.02, 3.0]] {
                let px = i.project(p);
                let q = i.deproject(px[0], px[1], p[2]);
                let err = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
                assert!(err < 2e-4, "{d:?} {p:?} -> {px:?} -> {q:?}");
            }
        }
    }
}
