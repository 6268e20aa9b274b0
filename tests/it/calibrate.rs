//! `pepper-kit calibrate` on synthetic views rendered here.
//!
//! The truth is made independently of the code under test: Pepper's head kinematics from the
//! URDF numbers, the optical frame's axes, a pinhole projection and the tag36h11 bitmap (from
//! the AprilTag C family, `apriltag_to_image`) are written here from their definitions. Each
//! view is the tag board drawn into a 1280x720 image (4x4 supersampled), blurred and noised,
//! with an aligned depth image (mm) and a joint log at 15 Hz around the image stamp.

use std::path::Path;

use image::{GrayImage, ImageBuffer, Luma};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

use crate::common;

// The camera: ROS camera_info convention, pixel (i, j)'s centre at (i, j).
pub(super) const W: u32 = 1280;
pub(super) const H: u32 = 720;
pub(super) const FX: f64 = 910.0;
pub(super) const FY: f64 = 908.0;
pub(super) const CX: f64 = 640.5;
pub(super) const CY: f64 = 360.25;
pub(super) const TAG_SIZE: f64 = 0.16;
/// Half the white board's edge around the tag, metres.
const BOARD_HALF: f64 = 0.15;

pub(super) fn rot(axis: Vector3<f64>, deg: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians())
}

/// Pepper's Head in base_link (pepper_description: HeadYaw about z at (-0.038, 0, 0.1699) m,
/// then HeadPitch about y at the same point).
pub(super) fn head(yaw_deg: f64, pitch_deg: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(-0.038, 0.0, 0.1699),
        rot(Vector3::z(), yaw_deg) * rot(Vector3::y(), pitch_deg),
    )
}

/// The colour optical frame in camera_link: optical x = -y_link, optical y = -z_link, optical
/// z = x_link, its origin 15 mm left of camera_link (realsense2_description's
/// `d435_cam_depth_to_color_offset`).
pub(super) fn optical_in_link() -> Isometry3<f64> {
    let m = Matrix3::from_columns(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    Isometry3::from_parts(
        Translation3::new(0.0, 0.015, 0.0),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)),
    )
}

/// The CAD nominal of the test kit: 65 mm ahead of and 115 mm above the head joints, looking
/// 8 degrees down.
pub(super) fn nominal() -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(0.065, 0.0, 0.115), rot(Vector3::y(), 8.0))
}

/// The tag36h11 bitmap of `id`, 10 x 10 cells (white ring, black ring, 6 x 6 data), rows top
/// to bottom, from the C library's family.
fn tag_bitmap(id: i32) -> Vec<Vec<u8>> {
    unsafe {
        let fam = apriltag_sys::tag36h11_create();
        let im = apriltag_sys::apriltag_to_image(fam, id);
        let (w, h, stride) = ((*im).width as usize, (*im).height as usize, (*im).stride as usize);
        let buf = std::slice::from_raw_parts((*im).buf, stride * h);
        let rows = (0..h).map(|r| buf[r * stride..r * stride + w].to_vec()).collect();
        apriltag_sys::image_u8_destroy(im);
        apriltag_sys::tag36h11_destroy(fam);
        rows
    }
}

/// A scene: the true camera_link in Head, the tag in base_link, the tag's id.
#[derive(Clone)]
pub(super) struct Scene {
    x_true: Isometry3<f64>,
    tag_in_base: Isometry3<f64>,
    bitmap: Option<Vec<Vec<u8>>>,
}

impl Scene {
    pub(super) fn new(x_true: Isometry3<f64>) -> Self {
        // 1.3 m along the nominal optical axis, turned 30 deg about the vertical and tilted
        // 15 deg back (never face-on); tag axes like the optical frame's (z away from the robot).
        let cam = head(0.0, 0.0) * nominal();
        let centre = cam * Point3::new(1.3, 0.0, 0.0);
        let tag_rot = rot(Vector3::z(), 30.0) * optical_in_link().rotation * rot(Vector3::x(), 15.0);
        Scene {
            x_true,
            tag_in_base: Isometry3::from_parts(Translation3::from(centre.coords), tag_rot),
            bitmap: Some(tag_bitmap(0)),
        }
    }

    /// The tag in the optical frame at these head angles.
    pub(super) fn tag_in_optical(&self, yaw: f64, pitch: f64) -> Isometry3<f64> {
        (head(yaw, pitch) * self.x_true * optical_in_link()).inverse() * self.tag_in_base
    }

    /// Where the ray through pixel position (u, v) meets the tag plane: tag-frame (x, y) and the
    /// optical z.
    fn hit(t: &Isometry3<f64>, u: f64, v: f64) -> Option<(f64, f64, f64)> {
        let d = Vector3::new((u - CX) / FX, (v - CY) / FY, 1.0);
        let n = t.rotation * Vector3::z();
        let p0 = t.translation.vector;
        let denom = n.dot(&d);
        if denom.abs() < 1e-9 {
            return None;
        }
        let s = n.dot(&p0) / denom;
        if s <= 0.0 {
            return None;
        }
        let q = t.inverse() * Point3::from(d * s);
        Some((q.x, q.y, s))
    }

    fn shade(&self, qx: f64, qy: f64) -> f64 {
        if qx.abs() > BOARD_HALF || qy.abs() > BOARD_HALF {
            return 100.0 + 20.0 * (qx * 7.0).sin();
        }
        let cell = TAG_SIZE / 8.0;
        let (c, r) = ((qx / cell + 5.0).floor(), (qy / cell + 5.0).floor());
        match &self.bitmap {
            Some(b) if (0.0..10.0).contains(&c) && (0.0..10.0).contains(&r) => {
                if b[r as usize][c as usize] > 127 {
                    220.0
                } else {
                    30.0
                }
            }
            _ => 220.0,
        }
    }

    /// The colour (grey) and depth images at these head angles.
    pub(super) fn render(
        &self,
        yaw: f64,
        pitch: f64,
        rng: &mut StdRng,
    ) -> (GrayImage, ImageBuffer<Luma<u16>, Vec<u16>>) {
        let t = self.tag_in_optical(yaw, pitch);
        let (w, h) = (W as usize, H as usize);
        let mut img = vec![0.0f64; w * h];
        let mut depth = ImageBuffer::<Luma<u16>, Vec<u16>>::from_pixel(W, H, Luma([2500]));
        let depth_noise = Normal::new(0.0, 2.0).unwrap();
        // The board's bounding box in the image (own projection of its corners).
        let mut bb = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let p = t * Point3::new(sx * BOARD_HALF, sy * BOARD_HALF, 0.0);
            let (u, v) = (FX * p.x / p.z + CX, FY * p.y / p.z + CY);
            bb = (bb.0.min(u), bb.1.min(v), bb.2.max(u), bb.3.max(v));
        }
        for y in 0..h {
            for x in 0..w {
                let inside = (x as f64) > bb.0 - 2.0
                    && (x as f64) < bb.2 + 2.0
                    && (y as f64) > bb.1 - 2.0
                    && (y as f64) < bb.3 + 2.0;
                if !inside {
                    img[y * w + x] = 100.0 + 20.0 * (x as f64 * 0.01).sin();
                    continue;
                }
                let mut acc = 0.0;
                for a in 0..4 {
                    for b in 0..4 {
                        let (u, v) = (x as f64 - 0.5 + (a as f64 + 0.5) / 4.0, y as f64 - 0.5 + (b as f64 + 0.5) / 4.0);
                        acc += Self::hit(&t, u, v).map(|(qx, qy, _)| self.shade(qx, qy)).unwrap_or(100.0);
                    }
                }
                img[y * w + x] = acc / 16.0;
                if let Some((qx, qy, z)) = Self::hit(&t, x as f64, y as f64)
                    && qx.abs() <= BOARD_HALF
                    && qy.abs() <= BOARD_HALF
                {
                    let mm = (z * 1000.0 + depth_noise.sample(rng)).round();
                    depth.put_pixel(x as u32, y as u32, Luma([mm as u16]));
                }
            }
        }
        // Gaussian blur (sigma 0.8 px, separable), then noise (sigma 2 grey levels).
        let k: Vec<f64> = (-3..=3).map(|i: i32| (-(i * i) as f64 / (2.0 * 0.64)).exp()).collect();
        let ks: f64 = k.iter().sum();
        let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
            let mut out = vec![0.0; w * h];
            for y in 0..h {
                for x in 0..w {
                    let mut s = 0.0;
                    for (i, kv) in k.iter().enumerate() {
                        let o = i as isize - 3;
                        let (xx, yy) = if horizontal {
                            ((x as isize + o).clamp(0, w as isize - 1) as usize, y)
                        } else {
                            (x, (y as isize + o).clamp(0, h as isize - 1) as usize)
                        };
                        s += kv * src[yy * w + xx];
                    }
                    out[y * w + x] = s / ks;
                }
            }
            out
        };
        let blurred = pass(&pass(&img, true), false);
        let noise = Normal::new(0.0, 2.0).unwrap();
        let gray = GrayImage::from_fn(W, H, |x, y| {
            Luma([(blurred[y as usize * w + x as usize] + noise.sample(rng)).round().clamp(0.0, 255.0) as u8])
        });
        (gray, depth)
    }
}

/// One view to write: head angles (degrees) and whether the head is moving at the image.
#[derive(Clone, Copy)]
pub(super) struct Pose {
    pub(super) yaw: f64,
    pub(super) pitch: f64,
    moving: bool,
}

fn poses(list: &[(f64, f64)]) -> Vec<Pose> {
    list.iter().map(|&(yaw, pitch)| Pose { yaw, pitch, moving: false }).collect()
}

/// 25 poses mixing yaw -24..24 and pitch -14..14 degrees (written here, not the command's plan).
pub(super) fn grid() -> Vec<Pose> {
    let mut out = Vec::new();
    for yaw in [-24.0, -12.0, 0.0, 12.0, 24.0] {
        for pitch in [-14.0, -7.0, 0.0, 7.0, 14.0] {
            out.push(Pose { yaw, pitch, moving: false });
        }
    }
    out
}

pub(super) fn write_pose(path: &Path, parent: &str, child: &str, p: &Isometry3<f64>) {
    let t = p.translation.vector;
    let q = p.rotation.into_inner();
    std::fs::write(
        path,
        format!(
            "parent: {parent}\nchild: {child}\ntranslation: [{}, {}, {}]\nquaternion_wxyz: [{}, {}, {}, {}]\n",
            t.x, t.y, t.z, q.w, q.i, q.j, q.k
        ),
    )
    .unwrap();
}

/// Writes a views folder of `scene` at `poses` into `dir`, and the nominal beside it.
fn write_views(dir: &Path, scene: &Scene, poses: &[Pose], seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    std::fs::create_dir_all(dir.join("color")).unwrap();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    std::fs::write(
        dir.join("camera_info.yaml"),
        format!(
            "image_width: {W}\nimage_height: {H}\ncamera_name: color\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{FX}, 0, {CX}, 0, {FY}, {CY}, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n"
        ),
    )
    .unwrap();
    let mut stamps = String::new();
    let mut joints = String::from("stamp,HeadYaw,HeadPitch\n");
    let enc = Normal::new(0.0, 5e-5).unwrap();
    for (k, p) in poses.iter().enumerate() {
        let name = format!("{k:06}");
        let stamp = 10.0 + 2.0 * k as f64;
        stamps.push_str(&format!("{name} {stamp:.6}\n"));
        // /joint_states at 15 Hz over a second around the image.
        for s in 0..15 {
            let ts = stamp - 0.5 + s as f64 / 15.0 + 0.01;
            let drift = if p.moving { (ts - stamp) * 10.0 } else { 0.0 }; // 10 deg/s
            joints.push_str(&format!(
                "{ts:.6},{:.7},{:.7}\n",
                (p.yaw + drift).to_radians() + enc.sample(&mut rng),
                p.pitch.to_radians() + enc.sample(&mut rng)
            ));
        }
        let (gray, depth) = scene.render(p.yaw, p.pitch, &mut rng);
        gray.save(dir.join("color").join(format!("{name}.png"))).unwrap();
        depth.save(dir.join("depth").join(format!("{name}.png"))).unwrap();
    }
    std::fs::write(dir.join("stamps.txt"), stamps).unwrap();
    std::fs::write(dir.join("joints.csv"), joints).unwrap();
    write_pose(&dir.join("nominal.yaml"), "Head", "camera_link", &nominal());
}

fn calibrate(dir: &Path, extra: &[&str]) -> std::process::Output {
    let views = dir.join("views");
    calibrate_views(dir, &views, &views.join("nominal.yaml"), &dir.join("out"), extra)
}

/// `calibrate --views VIEWS --tag-size 0.16 --nominal NOMINAL --out OUT EXTRA` in `dir`.
pub(super) fn calibrate_views(
    dir: &Path,
    views: &Path,
    nominal: &Path,
    out: &Path,
    extra: &[&str],
) -> std::process::Output {
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let mut args = vec!["calibrate".to_string(), "--views".into(), s(views), "--tag-size".into(), "0.16".into()];
    args.extend(["--nominal".into(), s(nominal), "--out".into(), s(out)]);
    args.extend(extra.iter().map(|a| a.to_string()));
    common::run_in(dir, &args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// A rendered depth image as realsense2_camera's aligned depth (16UC1, mm).
pub(super) fn depth_msg(
    header: pepper_kit::ros::msgs::std_msgs::Header,
    depth: &ImageBuffer<Luma<u16>, Vec<u16>>,
) -> pepper_kit::ros::msgs::sensor_msgs::Image {
    pepper_kit::ros::msgs::sensor_msgs::Image {
        header,
        height: H,
        width: W,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: W * 2,
        data: depth.as_raw().iter().flat_map(|v| v.to_le_bytes()).collect(),
    }
}

/// The camera_info of the rendered camera.
pub(super) fn camera_info(
    header: pepper_kit::ros::msgs::std_msgs::Header,
) -> pepper_kit::ros::msgs::sensor_msgs::CameraInfo {
    pepper_kit::ros::msgs::sensor_msgs::CameraInfo {
        header,
        height: H,
        width: W,
        distortion_model: "plumb_bob".into(),
        D: vec![0.0; 5],
        K: [FX, 0.0, CX, 0.0, FY, CY, 0.0, 0.0, 1.0],
        R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P: [FX, 0.0, CX, 0.0, 0.0, FY, CY, 0.0, 0.0, 0.0, 1.0, 0.0],
        ..Default::default()
    }
}

pub(super) fn pose_of(v: &serde_json::Value) -> Isometry3<f64> {
    let t: Vec<f64> = v["translation_m"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let q: Vec<f64> = v["quaternion_wxyz"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3])),
    )
}

pub(super) fn err(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    ((a.translation.vector - b.translation.vector).norm() * 1000.0, a.rotation.angle_to(&b.rotation).to_degrees())
}

/// A mount within print tolerance of the nominal: 3.5 mm and 0.87 deg off.
pub(super) fn printed_mount() -> Isometry3<f64> {
    let n = nominal();
    Isometry3::from_parts(
        Translation3::from(n.translation.vector + Vector3::new(0.0025, -0.0015, 0.0020)),
        n.rotation * rot(Vector3::new(0.4, -0.6, 0.5), 0.87),
    )
}

#[test]
fn calibrate_recovers_a_mount_off_the_nominal_by_print_tolerance() {
    let dir = tempfile::tempdir().unwrap();
    let truth = printed_mount();
    let (nmm, ndeg) = err(&nominal(), &truth);
    assert!(nmm > 1.0 && ndeg > 0.1, "the nominal must fail the accuracy bound: {nmm} mm {ndeg} deg");
    let mut views = grid();
    views.push(Pose { yaw: 5.0, pitch: 3.0, moving: true });
    write_views(&dir.path().join("views"), &Scene::new(truth), &views, 1);
    let t0 = std::time::Instant::now();
    let o = calibrate(dir.path(), &["--json", "--check"]);
    let secs = t0.elapsed().as_secs_f64();
    assert_eq!(common::code(&o), 0, "{}\n{}", common::stdout(&o), common::stderr(&o));
    let lines = common::json_lines(&o);
    let r = &lines[0];
    let est = pose_of(&r["estimate"]);
    let (mm, deg) = err(&est, &truth);
    eprintln!(
        "recovered: {mm:.3} mm {deg:.4} deg off the truth (nominal {nmm:.2} mm {ndeg:.3} deg); rms {} px; spread {} mm {} deg; sigma {} {}; {secs:.1} s",
        r["residuals"]["rms_px"],
        r["residuals"]["spread_rms_mm"],
        r["residuals"]["spread_rms_deg"],
        r["sigma"]["translation_mm"],
        r["sigma"]["rotation_deg"]
    );
    assert!(mm < 1.0 && deg < 0.1, "{mm} mm {deg} deg: {r}");
    assert_eq!(r["views_used"], 25, "{r}");
    let rejected = r["rejected"].as_array().unwrap();
    assert!(rejected.len() == 1 && rejected[0]["reason"].as_str().unwrap().contains("moving"), "{r}");
    assert_eq!(r["verdict"]["pass"], true, "{r}");
    assert_eq!(r["closed_forms"]["disagree"], false, "{r}");
    assert!(r["residuals"]["rms_px"].as_f64().unwrap() < 0.5, "{r}");
    let sig = r["sigma"]["translation_mm"].as_array().unwrap();
    assert!(sig.iter().all(|s| s.as_f64().unwrap() > 0.0 && s.as_f64().unwrap() < 1.0), "{r}");
    assert!(r["depth"]["pass"] == true && (r["depth"]["ratio"].as_f64().unwrap() - 1.0).abs() < 0.01, "{r}");
    // The files: the runtime's extrinsics format with parent Head, the URDF joint, the TF line.
    let yaml = std::fs::read_to_string(dir.path().join("out/extrinsics.yaml")).unwrap();
    assert!(yaml.contains("parent: Head\nchild: camera_link\n"), "{yaml}");
    let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(&yaml).unwrap();
    let t = v["translation"].as_sequence().unwrap();
    assert!((t[0].as_f64().unwrap() - truth.translation.x).abs() < 1e-3, "{yaml}");
    let urdf = std::fs::read_to_string(dir.path().join("out/head_to_camera.urdf.xacro")).unwrap();
    assert!(
        urdf.contains("<joint name=\"head_to_camera\" type=\"fixed\">") && urdf.contains("<parent link=\"Head\"/>")
    );
    let tf = std::fs::read_to_string(dir.path().join("out/static_transform_publisher.txt")).unwrap();
    assert!(
        tf.starts_with("rosrun tf2_ros static_transform_publisher ") && tf.trim_end().ends_with("Head camera_link")
    );

    // Without --nominal, the nominal is the kit's CAD mount (`cad::camera_in_head`), and the
    // tolerances the kit's; the estimate does not depend on it.
    let views = dir.path().join("views");
    let out = dir.path().join("out2");
    let o = common::run_in(
        dir.path(),
        &[
            "calibrate",
            "--views",
            views.to_str().unwrap(),
            "--tag-size",
            "0.16",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ],
    );
    assert_eq!(common::code(&o), 0, "{}", common::stderr(&o));
    let r2 = &common::json_lines(&o)[0];
    let (kit, _) = pepper_kit::kit::Kit::load(None).unwrap();
    let cad = pepper_kit::cad::camera_in_head(&kit);
    let (dmm, ddeg) = err(&pose_of(&r2["nominal"]), &cad);
    assert!(dmm < 1e-6 && ddeg < 1e-6, "{r2}");
    assert_eq!(r2["verdict"]["tolerance_mm"].as_f64().unwrap(), kit.calibration.tolerance_mm);
    let (emm, edeg) = err(&pose_of(&r2["estimate"]), &est);
    assert!(emm < 1e-3 && edeg < 1e-4, "the nominal is a start, not a prior that pulls: {emm} mm {edeg} deg");
}

#[test]
fn a_bent_mount_fails_the_check_naming_the_axis_and_the_amount() {
    let dir = tempfile::tempdir().unwrap();
    // Bent 5 degrees about camera_link's y (the camera tilts further down).
    let bent = nominal() * rot(Vector3::y(), 5.0);
    let sparse: Vec<Pose> = grid().into_iter().step_by(2).collect();
    write_views(&dir.path().join("views"), &Scene::new(bent), &sparse, 2);
    let o = calibrate(dir.path(), &["--check"]);
    assert_eq!(common::code(&o), 1, "{}\n{}", common::stdout(&o), common::stderr(&o));
    let e = common::stderr(&o);
    assert!(e.contains("out of tolerance") && e.contains("pitch"), "{e}");
    // The amount: "+5.0x deg" or "+4.9x deg".
    let amount: f64 = e.split("pitch (tilt up/down): ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!((amount - 5.0).abs() < 0.1, "{amount}: {e}");
    // Without --check the measurement is still written, and says FAIL.
    let o = calibrate(dir.path(), &[]);
    assert_eq!(common::code(&o), 0);
    assert!(common::stdout(&o).contains("FAIL"), "{}", common::stdout(&o));
}

/// The C library's corners have pixel centres at +0.5: once moved, they match the truth's
/// projection (in the ROS convention) without bias; the raw ones would be half a pixel off.
#[test]
fn detected_corners_are_in_the_ros_pixel_convention() {
    let scene = Scene::new(nominal());
    let mut rng = StdRng::seed_from_u64(3);
    let mut det = pepper_kit::calibrate::detect::TagDetector::new("tag36h11").unwrap();
    let (mut bias_u, mut bias_v, mut n) = (0.0, 0.0, 0.0);
    for (yaw, pitch) in [(0.0, 0.0), (-15.0, 8.0), (18.0, -10.0)] {
        let (gray, _) = scene.render(yaw, pitch, &mut rng);
        let d = det.detect(&gray);
        assert_eq!(d.len(), 1, "one tag");
        let t = scene.tag_in_optical(yaw, pitch);
        let s = TAG_SIZE / 2.0;
        // The corners in the tag frame (x right, y down), in the order AprilTag reports them.
        for (k, (x, y)) in [(-s, s), (s, s), (s, -s), (-s, -s)].iter().enumerate() {
            let p = t * Point3::new(*x, *y, 0.0);
            let (u, v) = (FX * p.x / p.z + CX, FY * p.y / p.z + CY);
            let [du, dv] = [d[0].corners[k][0] - u, d[0].corners[k][1] - v];
            assert!(du.abs() < 0.5 && dv.abs() < 0.5, "corner {k}: {du} {dv}");
            bias_u += du;
            bias_v += dv;
            n += 1.0;
        }
    }
    let (bu, bv) = (bias_u / n, bias_v / n);
    eprintln!("corner bias {bu:.3} {bv:.3} px");
    assert!(bu.abs() < 0.15 && bv.abs() < 0.15, "mean corner bias {bu} {bv} px");
}

#[test]
fn degenerate_view_sets_are_refused_with_the_reason() {
    let scene = Scene::new(printed_mount());
    let cases: Vec<(&str, Vec<Pose>, &str)> = vec![
        ("same", poses(&[(6.0, 4.0); 6]), "same head pose"),
        ("few", poses(&[(-20.0, -10.0), (0.0, 10.0), (20.0, 0.0)]), "too few views"),
        ("yaw", poses(&[(-24.0, 0.0), (-12.0, 0.0), (0.0, 0.0), (12.0, 0.0), (24.0, 0.0), (6.0, 0.0)]), "pure yaw"),
    ];
    for (name, views, needle) in cases {
        let dir = tempfile::tempdir().unwrap();
        write_views(&dir.path().join("views"), &scene, &views, 4);
        let o = calibrate(dir.path(), &["--json"]);
        let e = common::stderr(&o);
        assert_eq!(common::code(&o), 2, "{name}: {e}");
        assert!(e.contains(needle) && e.contains("hint:"), "{name}: {e}");
        let j = common::json_lines(&o);
        assert!(j.last().unwrap()["error"].as_str().unwrap().contains(needle), "{name}");
        assert!(!dir.path().join("out/extrinsics.yaml").exists(), "{name}: nothing written");
    }
}

#[test]
fn no_tag_and_a_wrong_tag_size_are_refused() {
    // No tag: the board is blank.
    let dir = tempfile::tempdir().unwrap();
    let mut blank = Scene::new(printed_mount());
    blank.bitmap = None;
    write_views(&dir.path().join("views"), &blank, &poses(&[(-10.0, -5.0), (0.0, 5.0), (10.0, 0.0), (5.0, -8.0)]), 5);
    let o = calibrate(dir.path(), &[]);
    let e = common::stderr(&o);
    assert_eq!(common::code(&o), 2, "{e}");
    assert!(e.contains("no tag36h11 tag found in any of the 4 images") && e.contains("hint:"), "{e}");

    // The tag is 0.16 m; told 0.15 m, the pose puts it 6 % too close: the depth check says so.
    let dir = tempfile::tempdir().unwrap();
    let sparse: Vec<Pose> = grid().into_iter().step_by(2).collect();
    write_views(&dir.path().join("views"), &Scene::new(printed_mount()), &sparse, 6);
    let views = dir.path().join("views");
    let out = dir.path().join("out");
    let o = common::run_in(
        dir.path(),
        &[
            "calibrate",
            "--views",
            views.to_str().unwrap(),
            "--tag-size",
            "0.15",
            "--nominal",
            views.join("nominal.yaml").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let e = common::stderr(&o);
    assert_eq!(common::code(&o), 2, "{e}");
    assert!(e.contains("depth check failed") && e.contains("--tag-size"), "{e}");
    let implied: f64 = e.split("would have to be ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!((implied - TAG_SIZE).abs() < 0.003, "{implied}: {e}");
}

/// `--bag`: the same rendered views as a bag of realsense2_camera's topics and naoqi_driver's
/// /joint_states (written with the project's bag writer), each image published 3 times at
/// 30 Hz, plus frames taken while the head moves.
#[test]
fn calibrate_reads_a_bag() {
    use pepper_kit::ros::msgs::{sensor_msgs, std_msgs};
    use pepper_kit::ros::replay::encode;
    use roslibrust::RosMessageType;
    use roslibrust::codegen::integral_types::Time;

    let dir = tempfile::tempdir().unwrap();
    let truth = printed_mount();
    let scene = Scene::new(truth);
    let mut rng = StdRng::seed_from_u64(7);
    let path = dir.path().join("views.bag");
    let mut bag = pepper_kit::bag::BagWriter::create(&path).unwrap();
    let d = |m: &roslibrust::MessageDescriptor| (m.ros_type_name, m.md5sum, m.definition);
    let conn = |bag: &mut pepper_kit::bag::BagWriter, topic: &str, m: (&str, &str, &str)| {
        bag.add_connection(topic, m.0, m.1, m.2)
    };
    let colour = conn(&mut bag, "/camera/color/image_raw", d(&sensor_msgs::Image::DESCRIPTION));
    let info = conn(&mut bag, "/camera/color/camera_info", d(&sensor_msgs::CameraInfo::DESCRIPTION));
    let depth_c = conn(&mut bag, "/camera/aligned_depth_to_color/image_raw", d(&sensor_msgs::Image::DESCRIPTION));
    let joints_c = conn(&mut bag, "/joint_states", d(&sensor_msgs::JointState::DESCRIPTION));
    let header = |stamp: f64| std_msgs::Header {
        seq: 0,
        stamp: Time { secs: stamp.floor() as i32, nsecs: ((stamp - stamp.floor()) * 1e9) as i32 },
        frame_id: "camera_color_optical_frame".into(),
    };
    let bt = |stamp: f64| pepper_kit::bag::Time::new(stamp.floor() as u32, ((stamp - stamp.floor()) * 1e9) as u32);
    let enc = Normal::new(0.0, 5e-5).unwrap();
    let views: Vec<Pose> = grid().into_iter().step_by(2).collect();
    // Messages in time order: per view, the joints before, the images, the joints after.
    for (k, p) in views.iter().enumerate() {
        let stamp = 10.0 + 2.0 * k as f64;
        let (gray, depth) = scene.render(p.yaw, p.pitch, &mut rng);
        let mut msgs: Vec<(f64, u32, Vec<u8>)> = Vec::new();
        for s in 0..30 {
            // From 1 s before the image (the head still moving in the first half second) to 1 s after.
            let ts = stamp - 1.0 + s as f64 / 15.0 + 0.01;
            let moving = if ts < stamp - 0.5 { (stamp - 0.5 - ts) * 20.0 } else { 0.0 };
            let js = sensor_msgs::JointState {
                header: header(ts),
                name: vec!["HeadYaw".into(), "HeadPitch".into(), "HipRoll".into()],
                position: vec![
                    (p.yaw + moving).to_radians() + enc.sample(&mut rng),
                    p.pitch.to_radians() + enc.sample(&mut rng),
                    0.0,
                ],
                velocity: vec![],
                effort: vec![],
            };
            msgs.push((ts, joints_c, encode(&js).unwrap()));
        }
        let rgb = image::DynamicImage::ImageLuma8(gray).to_rgb8();
        // A frame while the head still moves, then the settled one 3 times at 30 Hz.
        for ts in [stamp - 0.7, stamp, stamp + 0.033, stamp + 0.066] {
            let img = sensor_msgs::Image {
                header: header(ts),
                height: H,
                width: W,
                encoding: "rgb8".into(),
                is_bigendian: 0,
                step: W * 3,
                data: rgb.as_raw().clone(),
            };
            msgs.push((ts, colour, encode(&img).unwrap()));
            let ci = camera_info(header(ts));
            msgs.push((ts, info, encode(&ci).unwrap()));
            let dm = depth_msg(header(ts + 0.002), &depth);
            msgs.push((ts + 0.002, depth_c, encode(&dm).unwrap()));
        }
        msgs.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (ts, c, data) in msgs {
            bag.write(c, bt(ts), &data).unwrap();
        }
    }
    bag.finish().unwrap();
    let nominal_file = dir.path().join("nominal.yaml");
    write_pose(&nominal_file, "Head", "camera_link", &nominal());
    let out = dir.path().join("out");
    let o = common::run_in(
        dir.path(),
        &[
            "calibrate",
            "--bag",
            path.to_str().unwrap(),
            "--tag-size",
            "0.16",
            "--nominal",
            nominal_file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--json",
        ],
    );
    assert_eq!(common::code(&o), 0, "{}\n{}", common::stdout(&o), common::stderr(&o));
    let r = &common::json_lines(&o)[0];
    assert_eq!(r["views_used"], views.len(), "one view per pose: {r}");
    let rejected = r["rejected"].as_array().unwrap();
    assert!(
        rejected.iter().any(|x| x["view"].as_str().unwrap().starts_with(&format!("{} colour frames", views.len()))),
        "{r}"
    );
    let (mm, deg) = err(&pose_of(&r["estimate"]), &truth);
    eprintln!("bag: {mm:.3} mm {deg:.4} deg off the truth");
    assert!(mm < 1.0 && deg < 0.1, "{mm} mm {deg} deg: {r}");
    assert_eq!(r["depth"]["views"], views.len(), "{r}");
}

/// Single-view mode (`--tag-in-base`): one view of a tag whose pose in base_link is known
/// (0.45 m ahead of the camera, turned 30 degrees and tilted 15), the head still. The print-
/// tolerance mount is measured and passes `--check`; a mount bent 5 degrees fails it, naming the
/// axis and the amount.
#[test]
fn single_view_mode_checks_the_mount_against_a_tag_at_a_known_pose() {
    let near_tag = {
        let centre = head(0.0, 0.0) * nominal() * Point3::new(0.45, 0.0, 0.0);
        let r = rot(Vector3::z(), 30.0) * optical_in_link().rotation * rot(Vector3::x(), 15.0);
        Isometry3::from_parts(Translation3::from(centre.coords), r)
    };
    let bent = nominal() * rot(Vector3::y(), 5.0);
    for (name, truth, code) in [("print tolerance", printed_mount(), 0), ("bent", bent, 1)] {
        let dir = tempfile::tempdir().unwrap();
        let mut scene = Scene::new(truth);
        scene.tag_in_base = near_tag;
        write_views(&dir.path().join("views"), &scene, &poses(&[(4.0, -3.0)]), 8);
        let tag_file = dir.path().join("tag.yaml");
        write_pose(&tag_file, "base_link", "tag", &near_tag);
        let o = calibrate(dir.path(), &["--tag-in-base", tag_file.to_str().unwrap(), "--check", "--json"]);
        let e = common::stderr(&o);
        assert_eq!(common::code(&o), code, "{name}: {e}\n{}", common::stdout(&o));
        let r = &common::json_lines(&o)[0];
        assert_eq!(r["mode"], "single-view (tag pose known)", "{name}: {r}");
        assert_eq!(r["views_used"], 1, "{name}: {r}");
        let (mm, deg) = err(&pose_of(&r["estimate"]), &truth);
        eprintln!("single view, {name} mount: {mm:.3} mm {deg:.4} deg off the truth");
        assert!(mm < 1.0 && deg < 0.1, "{name}: {mm} mm {deg} deg: {r}");
        if code == 0 {
            assert_eq!(r["verdict"]["pass"], true, "{name}: {r}");
        } else {
            assert!(e.contains("out of tolerance") && e.contains("pitch"), "{name}: {e}");
            let amount: f64 =
                e.split("pitch (tilt up/down): ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
            assert!((amount - 5.0).abs() < 0.2, "{name}: {amount}: {e}");
        }
    }
}
