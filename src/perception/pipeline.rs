//! One frame through the geometric stages: lift, orient, track, field of view. Detection is
//! separate (it may run on the network or come from a recording); this part is pure and
//! deterministic given its inputs.

use nalgebra::Vector3;
use serde::Serialize;
use serde::ser::SerializeMap;

use super::camera::Intrinsics;
use super::depth::DepthImage;
use super::fov::{FovParams, most_engaged, robot_in_fov, turned_away};
use super::frames::OutputFrame;
use super::keypoints::{KEYPOINT_NAMES, NUM_KEYPOINTS, Person2D};
use super::lift::{LiftParams, Person3D, behind_surface, lift};
use super::orient::{Heading, OrientParams, orient, yaw_quaternion};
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
    /// Rotations about z from forward to the torso / gaze direction, `[w, x, y, z]`.
    pub torso_quat: Option<[f32; 4]>,
    pub gaze_quat: Option<[f32; 4]>,
    /// This frame's unfiltered yaws.
    pub torso_yaw_raw_deg: Option<f32>,
    pub gaze_yaw_raw_deg: Option<f32>,
    /// Whether the robot is in this person's 120 degree field of view (from the gaze, or from
    /// the torso when the gaze is missing); null when neither is known.
    pub robot_in_fov: Option<bool>,
    pub turned_away: Option<bool>,
    /// The closest person with the robot in their field of view.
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
    pub frame: OutputFrame,
    tracker: Tracker,
}

fn arr(v: &Vector3<f32>) -> [f32; 3] {
    [v.x, v.y, v.z]
}

impl Perceiver {
    pub fn new(params: PerceiveParams, intrinsics: Intrinsics, frame: OutputFrame) -> Self {
        Perceiver { tracker: Tracker::new(params.track.clone()), params, intrinsics, frame }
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
        let lifted: Vec<Person3D> =
            detections.iter().map(|d| lift(d, depth, &self.intrinsics, &self.frame, &p.lift)).collect();
        let camera = self.frame.camera_position();
        // The people the tracker can place (those with a position), and where each came from.
        let (indices, observations): (Vec<usize>, Vec<Observation>) = lifted
            .iter()
            .enumerate()
            .filter_map(|(i, person)| {
                let surface = person.position()?;
                let position = behind_surface(surface, &camera, p.lift.surface_to_centre_m);
                let (torso, gaze) = orient(person, &p.orient);
                let quality = person.keypoints.iter().flatten().count() as f32;
                Some((i, Observation { position, quality, torso, gaze }))
            })
            .unzip();
        let tracked = self.tracker.update(stamp, &observations, &camera);

        let mut people = Vec::with_capacity(tracked.len());
        for t in &tracked {
            let person = &lifted[indices[t.observation]];
            let (raw_torso, raw_gaze) = (observations[t.observation].torso, observations[t.observation].gaze);
            let torso = t.torso_yaw_deg.map(Heading::from_yaw_deg);
            let gaze = t.gaze_yaw_deg.map(Heading::from_yaw_deg);
            let head = person.head().unwrap_or(t.position);
            let look = gaze.or(torso);
            let mut kp = [None; NUM_KEYPOINTS];
            for (o, k) in kp.iter_mut().zip(&person.keypoints) {
                *o = k.as_ref().map(arr);
            }
            people.push(PersonState {
                id: t.id,
                bbox: person.detection.bbox,
                score: person.detection.score,
                position: arr(&t.position),
                velocity: arr(&t.velocity),
                distance_m: (t.position.xy() - camera.xy()).norm(),
                keypoints_3d: Keypoints3D(kp),
                torso_yaw_deg: t.torso_yaw_deg,
                gaze_yaw_deg: t.gaze_yaw_deg,
                torso_quat: t.torso_yaw_deg.map(yaw_quaternion),
                gaze_quat: t.gaze_yaw_deg.map(yaw_quaternion),
                torso_yaw_raw_deg: raw_torso.map(|h| h.yaw_deg),
                gaze_yaw_raw_deg: raw_gaze.map(|h| h.yaw_deg),
                robot_in_fov: look.and_then(|h| robot_in_fov(&head, h.dir, &camera, &p.fov)),
                turned_away: torso.and_then(|h| turned_away(&t.position, h.dir, &camera, &p.fov)),
                engaged: false,
            });
        }
        let positions: Vec<Vector3<f32>> = tracked.iter().map(|t| t.position).collect();
        let engaged =
            most_engaged(people.iter().zip(&positions).map(|(s, p)| (s.robot_in_fov == Some(true), p)), &camera);
        if let Some(i) = engaged {
            people[i].engaged = true;
        }
        FrameState {
            frame: frame.to_string(),
            stamp,
            frame_id: self.frame.name.clone(),
            engaged_id: engaged.map(|i| people[i].id),
            lifted: tracked.iter().map(|t| lifted[indices[t.observation]].clone()).collect(),
            people,
        }
    }
}
