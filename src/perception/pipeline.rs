//! One frame through the geometric stages: lift, orient, track, field of view. Detection is
//! separate (it may run on the network or come from a recording); this part is pure and
//! deterministic given its inputs.

use std::collections::HashMap;

use nalgebra::Vector3;
use serde::Serialize;
use serde::ser::SerializeMap;

use super::camera::Intrinsics;
use super::decode::{area, intersection};
use super::depth::DepthImage;
use super::fov::{FovParams, angle_to, engaged_with_hysteresis, turned_away, within_fov};
use super::frames::OutputFrame;
use super::keypoints::{KEYPOINT_NAMES, MISSING, NUM_KEYPOINTS, Person2D};
use super::lift::{LiftParams, Person3D, lift};
use super::orient::{Heading, OrientParams, orient, pelvis, yaw_quaternion};
use super::register::DepthLookup;
use super::track::{Observation, Tracker, TrackerParams};
use crate::error::{Error, Result};

/// 3D keypoints by name, in COCO order; missing ones are `null`.
#[derive(Clone, Debug, PartialEq)]
pub struct Keypoints3D(pub [Option<[f32; 3]>; NUM_KEYPOINTS]);

impl Serialize for Keypoints3D {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(NUM_KEYPOINTS))?;
        for (name, p) in KEYPOINT_NAMES.iter().zip(&self.0) {
            map.serialize_entry(name, p)?;
        }
        map.end()
    }
}

/// One tracked person in one frame, as `perceive --json` prints it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PersonState {
    pub id: u32,
    /// Detected this frame; false while the person is missing for a moment (a missed
    /// detection, hidden behind someone), reported at the predicted position with the last
    /// box and no keypoints.
    pub seen: bool,
    pub bbox: [f32; 4],
    pub score: f32,
    /// Filtered position (pelvis), metres in the output frame.
    pub position: [f32; 3],
    pub velocity: [f32; 3],
    /// Horizontal distance from the camera, metres.
    pub distance_m: f32,
    pub keypoints_3d: Keypoints3D,
    /// Filtered yaws in degrees, (-180, 180]; null when not measured recently.
    pub torso_yaw_deg: Option<f32>,
    pub gaze_yaw_deg: Option<f32>,
    /// Their standard deviations, degrees.
    pub torso_yaw_sigma_deg: Option<f32>,
    pub gaze_yaw_sigma_deg: Option<f32>,
    /// Rotations about z from forward to the torso / gaze direction, `[w, x, y, z]`.
    pub torso_quat: Option<[f32; 4]>,
    pub gaze_quat: Option<[f32; 4]>,
    /// This frame's unfiltered yaws.
    pub torso_yaw_raw_deg: Option<f32>,
    pub gaze_yaw_raw_deg: Option<f32>,
    /// Whether the robot is in this person's 120 degree field of view (from the gaze, or from
    /// the torso when the gaze is missing); null when neither is known.
    pub robot_in_fov: Option<bool>,
    /// The horizontal angle between where the person looks (as for `robot_in_fov`) and the
    /// direction from their head to the robot, degrees in [0, 180]: `robot_in_fov` is this at
    /// most half `fov.fov_deg`. Near the edge a consumer can apply its own margin or hysteresis.
    pub robot_view_angle_deg: Option<f32>,
    /// What `robot_in_fov` was judged from: `"gaze"`, `"torso"`, or null.
    pub fov_source: Option<&'static str>,
    pub turned_away: Option<bool>,
    /// The closest person with the robot in their field of view, kept while they stay in it
    /// and no one else is `fov.engaged_margin_m` closer.
    pub engaged: bool,
}

/// The frame's people with the frame they are given in.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameState {
    pub frame: String,
    pub stamp: f64,
    pub frame_id: String,
    pub engaged_id: Option<u32>,
    pub people: Vec<PersonState>,
    /// The head's angles this frame was placed with, when the camera is on the head.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub head: Option<super::joints::HeadState>,
    /// The lifted people of this frame, for drawing (not serialised).
    #[serde(skip)]
    pub lifted: Vec<Person3D>,
}

/// The settings of the geometric stages.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PerceiveParams {
    pub lift: LiftParams,
    pub orient: OrientParams,
    pub track: TrackerParams,
    pub fov: FovParams,
}

/// Lift, orient, track and field of view, frame after frame.
pub struct Perceiver {
    pub params: PerceiveParams,
    pub intrinsics: Intrinsics,
    /// The output frame and the camera's pose in it, read afresh by every frame: a camera on
    /// the moving head gets its pose set before each frame ([`Perceiver::place_head`]), and
    /// lifting, the tracker's range, the distances and the field of view all use that pose.
    pub frame: OutputFrame,
    tracker: Tracker,
    /// The last detection of each reported person (for a frame where they are missed).
    last_detection: HashMap<u32, Person2D>,
    engaged: Option<u32>,
}

/// Drops the depth of keypoints hidden behind someone nearer, which took the nearer person's
/// depth. A person partly hidden so overlaps another in the image, has their torso not all
/// seen (four shoulders and hips), and keypoints much nearer than the size of their torso in
/// the image says (an adult's `assumed_torso_length_m`, neck to pelvis, spans
/// `focal x length / depth` pixels); those keypoints lose their 3D point and the person's
/// depth is taken from the rest. A child in front of an adult is seen whole and keeps all.
pub fn drop_occluded_depths(people: &mut [Person3D], params: &OrientParams) {
    use super::keypoints::Kp;
    let torso = [Kp::LeftShoulder, Kp::RightShoulder, Kp::LeftHip, Kp::RightHip];
    let overlaps = |a: &[f32; 4], b: &[f32; 4]| intersection(a, b) > 0.1 * area(a);
    let boxes: Vec<[f32; 4]> = people.iter().map(|p| p.detection.bbox).collect();
    for (i, person) in people.iter_mut().enumerate() {
        let d = &person.detection;
        if torso.iter().all(|&k| d.kp(k)[2] >= params.seen_score)
            || !boxes.iter().enumerate().any(|(j, other)| j != i && overlaps(&d.bbox, other))
        {
            continue;
        }
        let placed = |a: Kp, b: Kp| {
            let (pa, pb) = (d.kp(a), d.kp(b));
            (pa[2] > 0.0 && pb[2] > 0.0).then(|| [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0])
        };
        let (Some(neck), Some(hips)) = (placed(Kp::LeftShoulder, Kp::RightShoulder), placed(Kp::LeftHip, Kp::RightHip))
        else {
            continue;
        };
        let torso_px = (neck[0] - hips[0]).hypot(neck[1] - hips[1]);
        let by_size = person.focal_px * params.assumed_torso_length_m / torso_px.max(1.0);
        let mut depths = Vec::new();
        for k in 0..person.keypoints.len() {
            let (Some(q), Some(ray)) = (person.keypoints[k], person.rays[k]) else { continue };
            let z = (q - person.camera).norm() / ray.norm().max(1e-6);
            if z < 0.8 * by_size {
                person.keypoints[k] = None;
            } else {
                depths.push(z);
            }
        }
        depths.sort_unstable_by(f32::total_cmp);
        person.depth_m = (!depths.is_empty()).then(|| depths[depths.len() / 2]).or(Some(by_size));
    }
}

fn arr(v: &Vector3<f32>) -> [f32; 3] {
    [v.x, v.y, v.z]
}

impl Perceiver {
    pub fn new(params: PerceiveParams, intrinsics: Intrinsics, frame: OutputFrame) -> Self {
        Perceiver {
            tracker: Tracker::new(params.track.clone()),
            params,
            intrinsics,
            frame,
            last_detection: HashMap::new(),
            engaged: None,
        }
    }

    /// Places the camera for the head's angles of the next frame (a camera not on the head
    /// stays where it is).
    pub fn place_head(&mut self, joints: super::head::HeadJoints) {
        self.frame.set_head(joints);
    }

    /// Processes one frame's detections with its aligned depth image.
    pub fn process(
        &mut self,
        frame: &str,
        stamp: f64,
        detections: &[Person2D],
        depth: &DepthImage,
    ) -> Result<FrameState> {
        if (depth.width, depth.height) != (self.intrinsics.width, self.intrinsics.height) {
            return Err(Error::input(
                format!("depth/{frame}"),
                format!(
                    "depth is {}x{} but camera_info says {}x{}",
                    depth.width, depth.height, self.intrinsics.width, self.intrinsics.height
                ),
            )
            .with_hint(
                "use the depth aligned to the colour stream (realsense2_camera align_depth:=true) and its camera_info",
            ));
        }
        Ok(self.process_lookup(frame, stamp, detections, depth))
    }

    /// Processes one frame's detections with any source of depth for colour pixels (an
    /// aligned image, or an unaligned one registered on demand).
    pub fn process_lookup(
        &mut self,
        frame: &str,
        stamp: f64,
        detections: &[Person2D],
        depth: &(impl DepthLookup + ?Sized),
    ) -> FrameState {
        let p = &self.params;
        let mut lifted: Vec<Person3D> =
            detections.iter().map(|d| lift(d, depth, &self.intrinsics, &self.frame, &p.lift)).collect();
        drop_occluded_depths(&mut lifted, &p.orient);
        let camera = self.frame.camera_position();
        // The people the tracker can place (those with a position), and where each came from.
        let (indices, observations): (Vec<usize>, Vec<Observation>) = lifted
            .iter()
            .enumerate()
            .filter_map(|(i, person)| {
                let o = orient(person, &p.orient, p.lift.depth_noise_per_m2);
                let position = pelvis(person, &o, &p.orient, p.lift.surface_to_centre_m)?;
                let z = person.depth_m.unwrap_or(2.0);
                let position_sigma_m = p.track.position_sigma_m.hypot(p.lift.depth_noise_per_m2 * z * z);
                let quality = person.keypoints.iter().flatten().count() as f32;
                Some((i, Observation { position, position_sigma_m, quality, torso: o.torso, gaze: o.gaze }))
            })
            .unzip();
        let tracked = self.tracker.update(stamp, &observations, &camera);

        let mut people = Vec::with_capacity(tracked.len());
        let mut drawn = Vec::with_capacity(tracked.len());
        for t in &tracked {
            let person = match t.observation {
                Some(o) => {
                    let person = lifted[indices[o]].clone();
                    self.last_detection.insert(t.id, person.detection.clone());
                    person
                }
                None => {
                    let mut last = self.last_detection.get(&t.id).cloned().unwrap_or(Person2D {
                        bbox: [0.0; 4],
                        score: 0.0,
                        keypoints: [MISSING; NUM_KEYPOINTS],
                    });
                    last.keypoints = [MISSING; NUM_KEYPOINTS];
                    Person3D::unplaced(last)
                }
            };
            let raw = t.observation.map(|o| &observations[o]);
            let torso = t.torso.map(|e| Heading::from_yaw_deg(e.yaw_deg));
            let gaze = t.gaze.map(|e| Heading::from_yaw_deg(e.yaw_deg));
            let head = person.head().unwrap_or(t.position + Vector3::z() * 0.65);
            let look = gaze.map(|g| (g, "gaze")).or(torso.map(|h| (h, "torso")));
            let robot_view_angle_deg = look.and_then(|(h, _)| angle_to(h.dir, &head, &camera));
            let robot_in_fov = robot_view_angle_deg.map(|a| within_fov(a, &p.fov));
            let mut kp = [None; NUM_KEYPOINTS];
            for (o, k) in kp.iter_mut().zip(&person.keypoints) {
                *o = k.as_ref().map(arr);
            }
            people.push(PersonState {
                id: t.id,
                seen: t.observation.is_some(),
                bbox: person.detection.bbox,
                score: person.detection.score,
                position: arr(&t.position),
                velocity: arr(&t.velocity),
                distance_m: (t.position.xy() - camera.xy()).norm(),
                keypoints_3d: Keypoints3D(kp),
                torso_yaw_deg: t.torso.map(|e| e.yaw_deg),
                gaze_yaw_deg: t.gaze.map(|e| e.yaw_deg),
                torso_yaw_sigma_deg: t.torso.map(|e| e.sigma_deg),
                gaze_yaw_sigma_deg: t.gaze.map(|e| e.sigma_deg),
                torso_quat: t.torso.map(|e| yaw_quaternion(e.yaw_deg)),
                gaze_quat: t.gaze.map(|e| yaw_quaternion(e.yaw_deg)),
                torso_yaw_raw_deg: raw.and_then(|o| o.torso).map(|e| e.yaw_deg),
                gaze_yaw_raw_deg: raw.and_then(|o| o.gaze).map(|e| e.yaw_deg),
                robot_in_fov,
                robot_view_angle_deg,
                fov_source: robot_in_fov.and(look.map(|(_, source)| source)),
                turned_away: torso.and_then(|h| turned_away(&t.position, h.dir, &camera, &p.fov)),
                engaged: false,
            });
            drawn.push(person);
        }
        let tracker = &self.tracker;
        self.last_detection.retain(|id, _| tracker.holds(*id));
        let candidates = people.iter().map(|s| (s.id, s.robot_in_fov == Some(true), s.distance_m));
        self.engaged = engaged_with_hysteresis(candidates, self.engaged, p.fov.engaged_margin_m);
        if let Some(person) = people.iter_mut().find(|s| Some(s.id) == self.engaged) {
            person.engaged = true;
        }
        FrameState {
            frame: frame.to_string(),
            stamp,
            frame_id: self.frame.name.clone(),
            engaged_id: self.engaged,
            head: None,
            lifted: drawn,
            people,
        }
    }
}
