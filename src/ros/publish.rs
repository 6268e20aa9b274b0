//! The output messages of one processed frame, built from the pipeline's [`FrameState`]
//! (pure: no ROS connection here). Everything is stamped with the image's own stamp and given
//! in the frame the pipeline reports in (`camera_link`, or `base_link` with extrinsics).
//!
//! - `people_det_msgs/HumanDetectionFovArray`, the paper's message (with the corrected
//!   array): per person the ID, the 2D joints in image pixels (`visible` is the keypoint
//!   score; `neck` and `chest` are the shoulder midpoint, which COCO lacks), the position and
//!   the torso (`body_orientation`) and gaze (`head_orientation`) rotations about z. An
//!   orientation that is not known is the zero quaternion, which no rotation is.
//! - ROS4HRI (REP-155): the tracked body IDs, each body's normalised `Skeleton2D` (18 points,
//!   neck = shoulder midpoint) and position, and the TF frames `body_<id>` (at the position,
//!   x along the torso, z up) and `gaze_<id>` (at the head, optical convention: z along the
//!   gaze, x to the person's right, y down).
//! - RViz markers: the skeleton, the torso arrow (green), the gaze arrow (red) and the 120
//!   degree field of view as a sector; a DELETEALL first so people who left disappear.
//! - The IDs of the people who do not see the robot (turned away), the original's warning.
//! - With a calibration in `Head`: the calibration itself, `Head -> camera_link`, once on the
//!   latched `/tf_static` ([`head_mount_tf`]), so tf chains naoqi_driver's `base_link -> Head`
//!   to the camera.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::msgs::{geometry_msgs, hri_msgs, people_det_msgs, std_msgs, tf2_msgs, visualization_msgs};
use crate::perception::keypoints::{Kp, SKELETON};
use crate::perception::lift::Person3D;
use crate::perception::pipeline::{FrameState, PersonState};
use roslibrust::codegen::integral_types::Time;

/// The ROS4HRI ID of a tracked person (REP-155 IDs are strings; topic names need a letter).
pub fn body_id(track: u32) -> String {
    format!("b{track}")
}

/// Everything published for one frame.
#[derive(Clone, Debug, Default)]
pub struct FrameMessages {
    pub fov: people_det_msgs::HumanDetectionFovArray,
    pub tracked: hri_msgs::IdsList,
    /// Per body: its ID, skeleton and position.
    pub bodies: Vec<(String, hri_msgs::Skeleton2D, geometry_msgs::PointStamped)>,
    pub tf: tf2_msgs::TFMessage,
    pub markers: visualization_msgs::MarkerArray,
    pub turned_away: hri_msgs::IdsList,
}

/// How the markers look.
#[derive(Clone, Debug)]
pub struct MarkerStyle {
    pub arrow_length_m: f32,
    pub fov_radius_m: f32,
    pub fov_deg: f32,
}

pub(crate) fn header(stamp: &Time, frame_id: &str) -> std_msgs::Header {
    std_msgs::Header { seq: 0, stamp: stamp.clone(), frame_id: frame_id.to_string() }
}

fn point(v: &Vector3<f32>) -> geometry_msgs::Point {
    geometry_msgs::Point { x: v.x as f64, y: v.y as f64, z: v.z as f64 }
}

fn quat(q: Option<[f32; 4]>) -> geometry_msgs::Quaternion {
    let [w, x, y, z] = q.unwrap_or([0.0; 4]);
    geometry_msgs::Quaternion { x: x as f64, y: y as f64, z: z as f64, w: w as f64 }
}

fn quat_of(q: &UnitQuaternion<f32>) -> geometry_msgs::Quaternion {
    quat(Some([q.w, q.i, q.j, q.k]))
}

/// A 2D keypoint `(x, y, score)` (model pixels) as a Joint2D: the pixel it lies in.
fn joint(k: [f32; 3]) -> people_det_msgs::Joint2D {
    people_det_msgs::Joint2D { x: k[0].max(0.0).floor() as u32, y: k[1].max(0.0).floor() as u32, visible: k[2] }
}

/// The shoulder midpoint in 2D, scored by the weaker shoulder.
fn neck_2d(p: &Person3D) -> [f32; 3] {
    let (l, r) = (p.detection.keypoints[Kp::LeftShoulder as usize], p.detection.keypoints[Kp::RightShoulder as usize]);
    [(l[0] + r[0]) / 2.0, (l[1] + r[1]) / 2.0, l[2].min(r[2])]
}

fn body_joints(p: &Person3D, id: u32, h: &std_msgs::Header) -> people_det_msgs::HumanBodyJoints {
    let k = |kp: Kp| joint(p.detection.keypoints[kp as usize]);
    let neck = joint(neck_2d(p));
    people_det_msgs::HumanBodyJoints {
        header: h.clone(),
        person_ID: id,
        nose: k(Kp::Nose),
        neck: neck.clone(),
        right_shoulder: k(Kp::RightShoulder),
        right_elbow: k(Kp::RightElbow),
        right_wrist: k(Kp::RightWrist),
        left_shoulder: k(Kp::LeftShoulder),
        left_elbow: k(Kp::LeftElbow),
        left_wrist: k(Kp::LeftWrist),
        right_hip: k(Kp::RightHip),
        right_knee: k(Kp::RightKnee),
        right_ankle: k(Kp::RightAnkle),
        left_hip: k(Kp::LeftHip),
        left_knee: k(Kp::LeftKnee),
        left_ankle: k(Kp::LeftAnkle),
        right_eye: k(Kp::RightEye),
        left_eye: k(Kp::LeftEye),
        right_ear: k(Kp::RightEar),
        left_ear: k(Kp::LeftEar),
        chest: neck,
    }
}

/// The COCO keypoints in Skeleton2D's order (index 1, the neck, is the shoulder midpoint).
const SKELETON2D_ORDER: [Option<Kp>; 18] = [
    Some(Kp::Nose),
    None,
    Some(Kp::RightShoulder),
    Some(Kp::RightElbow),
    Some(Kp::RightWrist),
    Some(Kp::LeftShoulder),
    Some(Kp::LeftElbow),
    Some(Kp::LeftWrist),
    Some(Kp::RightHip),
    Some(Kp::RightKnee),
    Some(Kp::RightAnkle),
    Some(Kp::LeftHip),
    Some(Kp::LeftKnee),
    Some(Kp::LeftAnkle),
    Some(Kp::LeftEye),
    Some(Kp::RightEye),
    Some(Kp::LeftEar),
    Some(Kp::RightEar),
];

fn skeleton2d(p: &Person3D, h: &std_msgs::Header, width: u32, height: u32) -> hri_msgs::Skeleton2D {
    let skeleton = SKELETON2D_ORDER
        .iter()
        .map(|k| {
            let [x, y, c] = k.map_or_else(|| neck_2d(p), |k| p.detection.keypoints[k as usize]);
            hri_msgs::NormalizedPointOfInterest2D {
                x: (x / width as f32).clamp(0.0, 1.0),
                y: (y / height as f32).clamp(0.0, 1.0),
                c,
            }
        })
        .collect();
    hri_msgs::Skeleton2D { header: h.clone(), skeleton }
}

/// The gaze frame's rotation: z along the horizontal gaze, x to the right, y down.
fn gaze_rotation(yaw_deg: f32) -> UnitQuaternion<f32> {
    let (s, c) = yaw_deg.to_radians().sin_cos();
    let z = Vector3::new(c, s, 0.0);
    let x = Vector3::new(s, -c, 0.0);
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])))
}

pub(crate) fn transform(
    h: &std_msgs::Header,
    child: String,
    at: &Vector3<f32>,
    q: &UnitQuaternion<f32>,
) -> geometry_msgs::TransformStamped {
    geometry_msgs::TransformStamped {
        header: h.clone(),
        child_frame_id: child,
        transform: geometry_msgs::Transform {
            translation: geometry_msgs::Vector3 { x: at.x as f64, y: at.y as f64, z: at.z as f64 },
            rotation: quat_of(q),
        },
    }
}

/// The calibration `Head -> camera_link` as a `/tf_static` message stamped `stamp`.
pub fn head_mount_tf(mount: &nalgebra::Isometry3<f64>, stamp: &Time) -> tf2_msgs::TFMessage {
    let m = mount.cast::<f32>();
    let h = header(stamp, crate::perception::frames::HEAD_FRAME);
    let mut t = transform(&h, "camera_link".to_string(), &m.translation.vector, &m.rotation);
    // Full precision for the static transform (the f32 round trip only loses micrometres, but
    // there is no need).
    let v = mount.translation.vector;
    t.transform.translation = geometry_msgs::Vector3 { x: v.x, y: v.y, z: v.z };
    let q = mount.rotation;
    t.transform.rotation = geometry_msgs::Quaternion { x: q.i, y: q.j, z: q.k, w: q.w };
    tf2_msgs::TFMessage { transforms: vec![t] }
}

fn colour(r: f32, g: f32, b: f32, a: f32) -> std_msgs::ColorRGBA {
    std_msgs::ColorRGBA { r, g, b, a }
}

fn marker(
    h: &std_msgs::Header,
    ns: &str,
    id: u32,
    kind: u8,
    scale: [f64; 3],
    rgba: std_msgs::ColorRGBA,
) -> visualization_msgs::Marker {
    visualization_msgs::Marker {
        header: h.clone(),
        ns: ns.to_string(),
        id: id as i32,
        r#type: kind as i32,
        action: visualization_msgs::Marker::ADD as i32,
        pose: geometry_msgs::Pose { orientation: quat(Some([1.0, 0.0, 0.0, 0.0])), ..Default::default() },
        scale: geometry_msgs::Vector3 { x: scale[0], y: scale[1], z: scale[2] },
        color: rgba,
        ..Default::default()
    }
}

fn direction(yaw_deg: f32) -> Vector3<f32> {
    let (s, c) = yaw_deg.to_radians().sin_cos();
    Vector3::new(c, s, 0.0)
}

fn person_markers(
    h: &std_msgs::Header,
    s: &PersonState,
    p: &Person3D,
    style: &MarkerStyle,
) -> Vec<visualization_msgs::Marker> {
    use visualization_msgs::Marker as M;
    let mut out = Vec::new();
    let mut limbs = marker(h, "skeleton", s.id, M::LINE_LIST, [0.02, 0.0, 0.0], colour(1.0, 1.0, 1.0, 1.0));
    for (a, b) in SKELETON {
        if let (Some(a), Some(b)) = (p.kp(a), p.kp(b)) {
            limbs.points.extend([point(&a), point(&b)]);
        }
    }
    if !limbs.points.is_empty() {
        out.push(limbs);
    }
    let position = Vector3::from(s.position);
    let head = p.head().unwrap_or(position);
    let arrow = |ns: &str, from: &Vector3<f32>, yaw: f32, rgba| {
        let mut m = marker(h, ns, s.id, M::ARROW, [0.04, 0.08, 0.1], rgba);
        m.points = vec![point(from), point(&(from + direction(yaw) * style.arrow_length_m))];
        m
    };
    if let Some(yaw) = s.torso_yaw_deg {
        out.push(arrow("torso", &position, yaw, colour(0.0, 1.0, 0.0, 1.0)));
    }
    if let Some(yaw) = s.gaze_yaw_deg {
        out.push(arrow("gaze", &head, yaw, colour(1.0, 0.0, 0.0, 1.0)));
    }
    if let Some(yaw) = s.gaze_yaw_deg.or(s.torso_yaw_deg) {
        // The field of view as a triangle fan at head height, yellow when it holds the robot.
        let rgba = match s.robot_in_fov {
            Some(true) => colour(1.0, 0.9, 0.0, 0.35),
            _ => colour(0.5, 0.5, 0.5, 0.25),
        };
        let mut fan = marker(h, "fov", s.id, M::TRIANGLE_LIST, [1.0, 1.0, 1.0], rgba);
        let steps = 12;
        let half = style.fov_deg / 2.0;
        for i in 0..steps {
            let a0 = yaw - half + style.fov_deg * i as f32 / steps as f32;
            let a1 = yaw - half + style.fov_deg * (i + 1) as f32 / steps as f32;
            fan.points.extend([
                point(&head),
                point(&(head + direction(a0) * style.fov_radius_m)),
                point(&(head + direction(a1) * style.fov_radius_m)),
            ]);
        }
        out.push(fan);
    }
    out
}

/// The messages of one frame. `stamp` is the image's stamp; `image_size` the colour image's.
pub fn frame_messages(state: &FrameState, stamp: &Time, image_size: (u32, u32), style: &MarkerStyle) -> FrameMessages {
    let h = header(stamp, &state.frame_id);
    let mut msgs = FrameMessages {
        fov: people_det_msgs::HumanDetectionFovArray { header: h.clone(), people: Vec::new() },
        tracked: hri_msgs::IdsList { header: h.clone(), ids: Vec::new() },
        turned_away: hri_msgs::IdsList { header: h.clone(), ids: Vec::new() },
        ..Default::default()
    };
    let mut clear = marker(&h, "", 0, 0, [0.0; 3], colour(0.0, 0.0, 0.0, 0.0));
    clear.action = visualization_msgs::Marker::DELETEALL as i32;
    msgs.markers.markers.push(clear);
    for (s, p) in state.people.iter().zip(&state.lifted) {
        let id = body_id(s.id);
        let position = Vector3::from(s.position);
        msgs.fov.people.push(people_det_msgs::HumanDetectionFov {
            header: h.clone(),
            person_ID: s.id,
            body_joints: body_joints(p, s.id, &h),
            position: point(&position),
            body_orientation: quat(s.torso_quat),
            head_orientation: quat(s.gaze_quat),
        });
        msgs.tracked.ids.push(id.clone());
        let position_msg = geometry_msgs::PointStamped { header: h.clone(), point: point(&position) };
        msgs.bodies.push((id.clone(), skeleton2d(p, &h, image_size.0, image_size.1), position_msg));
        if let Some(yaw) = s.torso_yaw_deg {
            let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw.to_radians());
            msgs.tf.transforms.push(transform(&h, format!("body_{id}"), &position, &q));
        }
        if let Some(yaw) = s.gaze_yaw_deg {
            let head = p.head().unwrap_or(position);
            msgs.tf.transforms.push(transform(&h, format!("gaze_{id}"), &head, &gaze_rotation(yaw)));
        }
        if s.robot_in_fov == Some(false) || s.turned_away == Some(true) {
            msgs.turned_away.ids.push(id);
        }
        msgs.markers.markers.extend(person_markers(&h, s, p, style));
    }
    msgs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_head_mount_goes_on_tf_static_as_head_to_camera_link() {
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.0, 10f64.to_radians(), 0.0);
        let mount = nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(0.05, 0.0, 0.24), q);
        let tf = head_mount_tf(&mount, &Time { secs: 7, nsecs: 5 });
        assert_eq!(tf.transforms.len(), 1);
        let t = &tf.transforms[0];
        assert_eq!((t.header.frame_id.as_str(), t.child_frame_id.as_str()), ("Head", "camera_link"));
        assert_eq!((t.header.stamp.secs, t.header.stamp.nsecs), (7, 5));
        let (v, r) = (&t.transform.translation, &t.transform.rotation);
        assert_eq!((v.x, v.y, v.z), (0.05, 0.0, 0.24));
        let half = 5f64.to_radians();
        assert!((r.w - half.cos()).abs() < 1e-12 && (r.y - half.sin()).abs() < 1e-12 && r.x == 0.0 && r.z == 0.0);
    }

    #[test]
    fn the_gaze_frame_looks_along_the_gaze_with_y_down() {
        for yaw in [0.0f32, 37.0, -120.0, 180.0] {
            let q = gaze_rotation(yaw);
            let z = q * Vector3::z();
            let x = q * Vector3::x();
            let y = q * Vector3::y();
            assert!((z - direction(yaw)).norm() < 1e-5, "{yaw}: z {z}");
            assert!((y - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-5, "{yaw}: y {y}");
            // x is the person's right: looking along +x (yaw 0) the right is -y.
            assert!((x - Vector3::new(direction(yaw).y, -direction(yaw).x, 0.0)).norm() < 1e-5);
        }
    }

    /// A person whose keypoint `k` is at pixel (10 k + 5, 20 k + 5) with score k / 20.
    fn numbered_person() -> Person3D {
        let mut keypoints = [[0.0f32; 3]; 17];
        for (k, kp) in keypoints.iter_mut().enumerate() {
            *kp = [10.0 * k as f32 + 5.0, 20.0 * k as f32 + 5.0, k as f32 / 20.0];
        }
        let detection = crate::perception::Person2D { bbox: [0.0, 0.0, 200.0, 400.0], score: 0.9, keypoints };
        Person3D::unplaced(detection)
    }

    #[test]
    fn skeleton2d_follows_the_message_constants() {
        use crate::perception::keypoints::KEYPOINT_NAMES;
        let p = numbered_person();
        let s = skeleton2d(&p, &std_msgs::Header::default(), 400, 800);
        assert_eq!(s.skeleton.len(), 18);
        let coco = |name: &str| KEYPOINT_NAMES.iter().position(|n| *n == name).unwrap() as f32;
        // Each Skeleton2D constant (from hri_msgs' own .msg file) holds its COCO keypoint.
        type S = hri_msgs::Skeleton2D;
        for (index, name) in [
            (S::NOSE, "nose"),
            (S::RIGHT_SHOULDER, "right_shoulder"),
            (S::LEFT_WRIST, "left_wrist"),
            (S::RIGHT_HIP, "right_hip"),
            (S::LEFT_ANKLE, "left_ankle"),
            (S::LEFT_EYE, "left_eye"),
            (S::RIGHT_EYE, "right_eye"),
            (S::LEFT_EAR, "left_ear"),
            (S::RIGHT_EAR, "right_ear"),
        ] {
            let k = coco(name);
            let pt = &s.skeleton[index as usize];
            assert_eq!((pt.x, pt.y, pt.c), ((10.0 * k + 5.0) / 400.0, (20.0 * k + 5.0) / 800.0, k / 20.0), "{name}");
        }
        // The neck is the shoulder midpoint, scored by the weaker shoulder.
        let (l, r) = (coco("left_shoulder"), coco("right_shoulder"));
        let neck = &s.skeleton[S::NECK as usize];
        assert_eq!((neck.x, neck.c), ((10.0 * (l + r) / 2.0 + 5.0) / 400.0, l.min(r) / 20.0));
    }

    #[test]
    fn body_joints_carry_the_paper_names() {
        let p = numbered_person();
        let j = body_joints(&p, 7, &std_msgs::Header::default());
        assert_eq!((j.person_ID, j.nose.x, j.left_eye.x, j.right_eye.x), (7, 5, 15, 25));
        assert_eq!((j.right_shoulder.x, j.left_hip.y, j.right_ankle.y), (65, 225, 325));
        // chest and neck: the shoulder midpoint (COCO has neither).
        assert_eq!((j.chest.x, j.neck.x), (60, 60));
    }

    #[test]
    fn joints_are_the_pixel_they_lie_in() {
        let j = joint([12.9, 0.2, 0.7]);
        assert_eq!((j.x, j.y, j.visible), (12, 0, 0.7));
        assert_eq!(joint([-3.0, 5.0, 0.1]).x, 0);
    }
}
