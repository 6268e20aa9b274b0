//! Multi-person tracking: stable IDs across frames and per-person Kalman filters.
//!
//! Each frame, predicted tracks and observed people are matched by the Hungarian method on
//! horizontal distance (plus a small cost for disagreeing torso yaws, which keeps two people
//! who cross close together apart), inside a gate that widens with the time since a track was
//! last seen. A track is reported once it has `min_hits` hits, and through short misses (a
//! missed detection, a person hidden behind another) with `seen: false` at its predicted
//! position. After `max_misses` missed frames or `max_coast_s` seconds it is lost: no longer
//! reported, and frozen where it was last seen (not extrapolated: people who leave the view
//! turn round and come back). For `reentry_grace_s` seconds a person who appears within
//! `reentry_gate_m + reentry_speed_mps x time gone` (at most `reentry_max_m`) of that place
//! gets the lost ID back.
//!
//! Every track has its own filters: constant-velocity position, and angle-wrapped yaw filters
//! for the torso and the gaze. Each yaw measurement comes with its own sigma (the spread of the
//! orientation stage's posterior, so profile views and ambiguous frames weigh less). A yaw
//! innovation larger than `yaw_outlier_deg` and three sigmas is held back; when such
//! disagreements keep coming (`yaw_outlier_frames` more than agreements), the filter starts
//! again from the measurements instead of rejecting them. The walking direction is a weak
//! prior only: it is used when a frame has no torso measurement at all, with a wide sigma, and
//! it is never gated against.

use nalgebra::Vector3;
use pathfinding::prelude::{Matrix, kuhn_munkres_min};
use serde::{Deserialize, Serialize};

use super::kalman::{PositionFilter, TwoSpeedAngleFilter};
use super::orient::{Estimate, wrap_deg};

/// `[track]` settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerParams {
    /// Hits before a new track is reported.
    pub min_hits: u32,
    /// Missed frames after which a track is lost (no longer reported; it may come back).
    pub max_misses: u32,
    /// Seconds unseen after which a track is lost, however few frames that is.
    pub max_coast_s: f64,
    /// A lost person who reappears within this many seconds keeps their ID.
    pub reentry_grace_s: f64,
    /// No new track is started this close to a tracked person, metres.
    pub min_separation_m: f32,
    /// Association gate around a predicted position, metres (horizontal).
    pub gate_m: f32,
    /// The gate grows by this speed times the time since the track was last seen.
    pub max_speed_mps: f32,
    /// Gate around the place a track was lost, metres, growing at `reentry_speed_mps` with
    /// the time gone, up to `reentry_max_m`.
    pub reentry_gate_m: f32,
    pub reentry_speed_mps: f32,
    pub reentry_max_m: f32,
    /// People farther than this from the camera (horizontally) are ignored, metres.
    pub max_range_m: f32,
    /// Position measurement noise, metres (one sigma per axis), at 2 m; it grows with the
    /// depth noise beyond.
    pub position_sigma_m: f32,
    /// Position process noise: acceleration spectral density, (m/s^2)^2/Hz.
    pub position_accel_noise: f64,
    /// Yaw process noise: angular acceleration spectral density, (deg/s^2)^2/Hz, of the yaw
    /// filters' agile model (a person turning) and of their steady one (holding still), and
    /// the rate at which one becomes the other, per second.
    pub yaw_accel_noise: f64,
    pub yaw_steady_accel_noise: f64,
    pub yaw_model_switch_hz: f64,
    /// The smallest sigma a yaw measurement is given, degrees.
    pub yaw_sigma_floor_deg: f32,
    /// Yaw innovations above this (and three sigmas) are disagreements, degrees.
    pub yaw_outlier_deg: f32,
    /// Disagreements (net of agreements) after which the yaw filter starts again.
    pub yaw_outlier_frames: u32,
    /// Consecutive confident disagreements (sigma at most `yaw_turn_sigma_deg`) that agree
    /// with each other, after which the yaw filter starts again sooner: a quick turn, not a
    /// one-off left/right swap nor an ambiguous back view.
    pub yaw_turn_frames: u32,
    pub yaw_turn_sigma_deg: f32,
    /// A torso yaw not measured for this long is reported as missing, seconds.
    pub heading_hold_s: f64,
    /// Faster than this, and only in a frame without a torso measurement, the walking
    /// direction stands in for it with `walk_heading_sigma_deg`. 0 turns it off.
    pub walk_speed_mps: f32,
    pub walk_heading_sigma_deg: f32,
    /// Association cost, in metres, of two torso yaws facing opposite ways.
    pub yaw_association_m: f32,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            min_hits: 3,
            max_misses: 15,
            max_coast_s: 0.5,
            reentry_grace_s: 10.0,
            min_separation_m: 0.3,
            gate_m: 0.6,
            max_speed_mps: 2.0,
            reentry_gate_m: 0.8,
            reentry_speed_mps: 0.3,
            reentry_max_m: 2.5,
            max_range_m: 7.0,
            position_sigma_m: 0.05,
            position_accel_noise: 4.0,
            yaw_accel_noise: 160000.0,
            yaw_steady_accel_noise: 5000.0,
            yaw_model_switch_hz: 1.5,
            yaw_sigma_floor_deg: 4.0,
            yaw_outlier_deg: 60.0,
            yaw_outlier_frames: 4,
            yaw_turn_frames: 2,
            yaw_turn_sigma_deg: 15.0,
            heading_hold_s: 0.5,
            walk_speed_mps: 0.5,
            walk_heading_sigma_deg: 45.0,
            yaw_association_m: 0.3,
        }
    }
}

impl TrackerParams {
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("track.gate_m", self.gate_m as f64),
            ("track.reentry_gate_m", self.reentry_gate_m as f64),
            ("track.reentry_max_m", self.reentry_max_m as f64),
            ("track.max_range_m", self.max_range_m as f64),
            ("track.position_sigma_m", self.position_sigma_m as f64),
            ("track.yaw_sigma_floor_deg", self.yaw_sigma_floor_deg as f64),
            ("track.yaw_outlier_deg", self.yaw_outlier_deg as f64),
            ("track.yaw_turn_sigma_deg", self.yaw_turn_sigma_deg as f64),
            ("track.walk_heading_sigma_deg", self.walk_heading_sigma_deg as f64),
            ("track.position_accel_noise", self.position_accel_noise),
            ("track.yaw_accel_noise", self.yaw_accel_noise),
            ("track.yaw_steady_accel_noise", self.yaw_steady_accel_noise),
            ("track.yaw_model_switch_hz", self.yaw_model_switch_hz),
        ];
        for (key, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{key} = {v} must be positive"));
            }
        }
        let non_negative = [
            ("track.reentry_grace_s", self.reentry_grace_s),
            ("track.max_coast_s", self.max_coast_s),
            ("track.heading_hold_s", self.heading_hold_s),
            ("track.max_speed_mps", self.max_speed_mps as f64),
            ("track.reentry_speed_mps", self.reentry_speed_mps as f64),
            ("track.walk_speed_mps", self.walk_speed_mps as f64),
            ("track.yaw_association_m", self.yaw_association_m as f64),
            ("track.min_separation_m", self.min_separation_m as f64),
        ];
        for (key, v) in non_negative {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("{key} = {v} must not be negative"));
            }
        }
        if self.min_hits == 0 {
            return Err("track.min_hits must be at least 1".to_string());
        }
        if self.yaw_outlier_frames == 0 || self.yaw_turn_frames == 0 {
            return Err("track.yaw_outlier_frames and track.yaw_turn_frames must be at least 1".to_string());
        }
        Ok(())
    }
}

/// One observed person for the tracker.
#[derive(Clone, Debug)]
pub struct Observation {
    pub position: Vector3<f32>,
    /// Sigma of the position, metres per axis.
    pub position_sigma_m: f32,
    /// How well the person is seen (e.g. the number of keypoints with depth): of two
    /// observations closer than `min_separation_m`, the better seen one is kept.
    pub quality: f32,
    pub torso: Option<Estimate>,
    pub gaze: Option<Estimate>,
}

/// A yaw filter with its bookkeeping.
#[derive(Clone, Debug)]
struct YawTrack {
    filter: TwoSpeedAngleFilter,
    last_measured: f64,
    /// Disagreements net of agreements since the last restart.
    disagreements: u32,
    /// The latest run of consecutive disagreements agreeing with each other: the last one's
    /// yaw and variance, and how many.
    turn: Option<(f32, f64, u32)>,
}

impl YawTrack {
    /// Last measured at most `hold_s` seconds before `now`.
    fn measured_within(&self, now: f64, hold_s: f64) -> bool {
        now - self.last_measured <= hold_s
    }
}

#[derive(Clone, Debug)]
struct Track {
    id: u32,
    position: PositionFilter,
    torso: Option<YawTrack>,
    gaze: Option<YawTrack>,
    hits: u32,
    misses: u32,
    last_seen: f64,
    reported: bool,
    /// Lost and frozen where last seen.
    frozen: bool,
    /// The gaze was measured in the latest frame the person was seen.
    gaze_now: bool,
}

impl Track {
    /// A track is lost (no longer reported, kept for re-entry) after `max_misses` missed
    /// frames or `max_coast_s` seconds unseen, whichever comes first.
    fn is_lost(&self, p: &TrackerParams, now: f64) -> bool {
        self.misses > p.max_misses || now - self.last_seen > p.max_coast_s
    }
}

/// What the tracker says about one person in this frame.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedPerson {
    /// Index of the observation in the frame's list; `None` when the person was not seen
    /// this frame (a short miss) and is reported where the filter predicts.
    pub observation: Option<usize>,
    pub id: u32,
    pub position: Vector3<f32>,
    pub velocity: Vector3<f32>,
    /// Filtered torso yaw, degrees, and its sigma; missing when not measured for
    /// `heading_hold_s`.
    pub torso: Option<Estimate>,
    /// Filtered gaze yaw and its sigma; missing unless measured this frame, or, when the
    /// person is not seen at all this frame, in the last frame they were (for at most
    /// `heading_hold_s`): a missed detection says nothing about where they look, a face
    /// no longer seen does.
    pub gaze: Option<Estimate>,
}

/// The multi-person tracker.
#[derive(Clone, Debug)]
pub struct Tracker {
    pub params: TrackerParams,
    tracks: Vec<Track>,
    next_id: u32,
    last_stamp: Option<f64>,
}

/// What a reported track says this frame; gives the track its ID on first report.
fn report(t: &mut Track, observation: Option<usize>, next_id: &mut u32, p: &TrackerParams, now: f64) -> TrackedPerson {
    if !t.reported {
        t.reported = true;
        t.id = *next_id;
        *next_id += 1;
    }
    TrackedPerson {
        observation,
        id: t.id,
        position: t.position.position(),
        velocity: t.position.velocity(),
        torso: t.torso.as_ref().filter(|y| y.measured_within(now, p.heading_hold_s)).map(filtered),
        gaze: t
            .gaze
            .as_ref()
            .filter(|y| t.gaze_now && (observation.is_some() || y.measured_within(now, p.heading_hold_s)))
            .map(filtered),
    }
}

fn filtered(y: &YawTrack) -> Estimate {
    Estimate { yaw_deg: y.filter.yaw_deg(), sigma_deg: y.filter.sigma_deg() }
}

impl Tracker {
    pub fn new(params: TrackerParams) -> Self {
        Tracker { params, tracks: Vec::new(), next_id: 1, last_stamp: None }
    }

    /// Number of tracks held (reported, tentative and lost).
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// Whether a reported ID is still held (reported, or lost within its grace period).
    pub fn holds(&self, id: u32) -> bool {
        self.tracks.iter().any(|t| t.reported && t.id == id)
    }

    fn gate(&self, t: &Track, now: f64) -> f32 {
        let p = &self.params;
        let unseen = (now - t.last_seen).max(0.0) as f32;
        if t.is_lost(p, now) {
            (p.reentry_gate_m + p.reentry_speed_mps * unseen).min(p.reentry_max_m.max(p.reentry_gate_m))
        } else {
            p.gate_m + p.max_speed_mps * (unseen - 0.1).max(0.0)
        }
    }

    /// Association cost of a track and an observation, metres; `None` outside the gate.
    fn cost(&self, t: &Track, o: &Observation, now: f64) -> Option<f32> {
        let d = (t.position.position().xy() - o.position.xy()).norm();
        if d > self.gate(t, now) {
            return None;
        }
        let yaw = match (&t.torso, &o.torso) {
            (Some(y), Some(m)) if y.filter.sigma_deg() < 30.0 && m.sigma_deg < 30.0 => {
                let diff = y.filter.innovation(m.yaw_deg).to_radians() as f32;
                self.params.yaw_association_m * (1.0 - diff.cos()) / 2.0
            }
            _ => 0.0,
        };
        Some(d + yaw)
    }

    /// Matches `tracks` (indices into self.tracks) with unmatched observations.
    fn associate(&self, tracks: &[usize], obs: &[Observation], free: &[usize], now: f64) -> Vec<(usize, usize)> {
        if tracks.is_empty() || free.is_empty() {
            return Vec::new();
        }
        const FAR: i64 = 1_000_000_000;
        let cost =
            |ti: usize, oi: usize| self.cost(&self.tracks[ti], &obs[oi], now).map_or(FAR, |c| (c * 1000.0) as i64);
        let transpose = tracks.len() > free.len();
        let (rows, cols) = if transpose { (free.len(), tracks.len()) } else { (tracks.len(), free.len()) };
        let mut m = Matrix::new(rows, cols, FAR);
        for r in 0..rows {
            for c in 0..cols {
                let (ti, oi) = if transpose { (tracks[c], free[r]) } else { (tracks[r], free[c]) };
                m[(r, c)] = cost(ti, oi);
            }
        }
        let (_, assignment) = kuhn_munkres_min(&m);
        assignment
            .iter()
            .enumerate()
            .filter(|&(r, &c)| m[(r, c)] < FAR)
            .map(|(r, &c)| if transpose { (tracks[c], free[r]) } else { (tracks[r], free[c]) })
            .collect()
    }

    /// Feeds one yaw measurement to a yaw slot, starting the filter if there is none (or its
    /// last measurement is too old). Disagreements are held back until they outnumber the
    /// agreements by `yaw_outlier_frames`; then the filter starts again from the measurement.
    fn update_yaw(&self, slot: &mut Option<YawTrack>, m: Estimate, now: f64) {
        let p = &self.params;
        let r = (m.sigma_deg.max(p.yaw_sigma_floor_deg) as f64).powi(2);
        let fresh = YawTrack {
            filter: TwoSpeedAngleFilter::new(
                m.yaw_deg,
                r,
                900.0,
                [p.yaw_steady_accel_noise, p.yaw_accel_noise],
                p.yaw_model_switch_hz,
            ),
            last_measured: now,
            disagreements: 0,
            turn: None,
        };
        let Some(y) = slot.as_mut().filter(|y| y.measured_within(now, p.heading_hold_s + 1.0)) else {
            *slot = Some(fresh);
            return;
        };
        let innovation = y.filter.innovation(m.yaw_deg).abs();
        let gate = (p.yaw_outlier_deg as f64).max(3.0 * y.filter.innovation_var(r).sqrt());
        if innovation > gate {
            y.disagreements += 1;
            let run = match y.turn {
                _ if m.sigma_deg > p.yaw_turn_sigma_deg => 0,
                Some((yaw, r0, n)) if (wrap_deg(m.yaw_deg - yaw).abs() as f64) <= 3.0 * (r + r0).sqrt() => n + 1,
                _ => 1,
            };
            y.turn = (run > 0).then_some((m.yaw_deg, r, run));
            if y.disagreements >= p.yaw_outlier_frames || run >= p.yaw_turn_frames {
                *y = fresh;
            }
            return;
        }
        y.turn = None;
        y.disagreements = y.disagreements.saturating_sub(1);
        y.filter.update(m.yaw_deg, r);
        y.last_measured = now;
    }

    /// Updates a track's yaw filters with an observation.
    fn observe_headings(&self, track: &mut Track, o: &Observation, now: f64) {
        let p = &self.params;
        match o.torso {
            Some(m) => self.update_yaw(&mut track.torso, m, now),
            None => {
                // A weak prior: people mostly face where they walk. Never a reason to reject
                // or restart, and never the only thing that keeps a torso yaw alive.
                let v = track.position.velocity();
                if p.walk_speed_mps > 0.0 && v.xy().norm() > p.walk_speed_mps && track.hits >= p.min_hits {
                    let walking = v.y.atan2(v.x).to_degrees();
                    if let Some(y) = track.torso.as_mut().filter(|y| y.filter.innovation(walking).abs() < 90.0) {
                        y.filter.update(walking, (p.walk_heading_sigma_deg as f64).powi(2));
                    }
                }
            }
        }
        track.gaze_now = o.gaze.is_some();
        if let Some(m) = o.gaze {
            self.update_yaw(&mut track.gaze, m, now);
        }
    }

    /// Advances to `stamp` (seconds) with this frame's observations; `camera` is the camera
    /// position in the same frame. Returns the reported people: those seen this frame, in
    /// observation order, then those missed this frame.
    pub fn update(&mut self, stamp: f64, observations: &[Observation], camera: &Vector3<f32>) -> Vec<TrackedPerson> {
        let dt = match self.last_stamp {
            Some(last) if stamp >= last => stamp - last,
            Some(last) => {
                tracing::warn!(stamp, last, "time went backwards: the tracker starts again");
                self.tracks.clear();
                0.0
            }
            None => 0.0,
        };
        self.last_stamp = Some(stamp);
        let p = self.params.clone();
        for t in &mut self.tracks {
            if t.is_lost(&p, stamp) {
                // Frozen where last seen: the last velocity says nothing about where a person
                // who left will come back.
                if !t.frozen {
                    t.frozen = true;
                    t.position.damp_velocity();
                }
                continue;
            }
            t.position.predict(dt);
            for y in [&mut t.torso, &mut t.gaze].into_iter().flatten() {
                y.filter.predict(dt);
            }
        }

        // Ignore people beyond the range.
        let in_range: Vec<usize> = (0..observations.len())
            .filter(|&i| (observations[i].position.xy() - camera.xy()).norm() <= p.max_range_m)
            .collect();

        // Two observations in one place are one person seen twice (typically someone hidden
        // behind another, whose keypoints took the nearer person's depth): keep the better one.
        let duplicate = |i: usize| {
            in_range.iter().any(|&j| {
                let (a, b) = (&observations[i], &observations[j]);
                j != i
                    && (a.position.xy() - b.position.xy()).norm() < p.min_separation_m
                    && (b.quality > a.quality || (b.quality == a.quality && j < i))
            })
        };
        let in_range: Vec<usize> = in_range.iter().copied().filter(|&i| !duplicate(i)).collect();

        // Active tracks first, then lost ones within their grace period.
        let active: Vec<usize> = (0..self.tracks.len()).filter(|&i| !self.tracks[i].is_lost(&p, stamp)).collect();
        let lost: Vec<usize> = (0..self.tracks.len()).filter(|&i| self.tracks[i].is_lost(&p, stamp)).collect();
        let mut matches = self.associate(&active, observations, &in_range, stamp);
        let free: Vec<usize> = in_range.iter().copied().filter(|o| !matches.iter().any(|m| m.1 == *o)).collect();
        matches.extend(self.associate(&lost, observations, &free, stamp));

        let mut matched_tracks = vec![false; self.tracks.len()];
        for &(ti, oi) in &matches {
            matched_tracks[ti] = true;
            let o = &observations[oi];
            let mut track = self.tracks[ti].clone();
            track.frozen = false;
            track.position.update(o.position, (o.position_sigma_m as f64).powi(2));
            track.hits += 1;
            self.observe_headings(&mut track, o, stamp);
            track.misses = 0;
            track.last_seen = stamp;
            self.tracks[ti] = track;
        }
        for (t, matched) in self.tracks.iter_mut().zip(&matched_tracks) {
            if !matched {
                t.misses += 1;
            }
        }

        // Births, except where a matched track already is: two people cannot stand in one
        // place, and a person hidden behind another gets the nearer one's depth.
        let taken: Vec<usize> = matches.iter().map(|m| m.1).collect();
        let occupied: Vec<Vector3<f32>> = matches.iter().map(|m| self.tracks[m.0].position.position()).collect();
        for &oi in in_range.iter().filter(|o| !taken.contains(o)) {
            let o = &observations[oi];
            if occupied.iter().any(|q| (q.xy() - o.position.xy()).norm() < p.min_separation_m) {
                continue;
            }
            let r_pos = (o.position_sigma_m as f64).powi(2);
            let mut track = Track {
                id: 0,
                position: PositionFilter::new(o.position, r_pos, 1.0, p.position_accel_noise),
                torso: None,
                gaze: None,
                hits: 1,
                misses: 0,
                last_seen: stamp,
                reported: false,
                frozen: false,
                gaze_now: false,
            };
            self.observe_headings(&mut track, o, stamp);
            self.tracks.push(track);
            matches.push((self.tracks.len() - 1, oi));
        }

        // Report tracks matched this frame with enough hits (IDs are given on first report),
        // then reported tracks that are only missing for a moment.
        let mut out = Vec::new();
        for &(ti, oi) in &matches {
            let t = &mut self.tracks[ti];
            if t.hits >= p.min_hits || t.reported {
                out.push(report(t, Some(oi), &mut self.next_id, &p, stamp));
            }
        }
        out.sort_by_key(|t| t.observation);
        for (ti, t) in self.tracks.iter_mut().enumerate() {
            if t.reported && !matched_tracks.get(ti).copied().unwrap_or(true) && !t.is_lost(&p, stamp) {
                out.push(report(t, None, &mut self.next_id, &p, stamp));
            }
        }
        // Deaths: tentative tracks once lost, lost tracks past their grace period.
        self.tracks.retain(|t| !(t.is_lost(&p, stamp) && (!t.reported || stamp - t.last_seen > p.reentry_grace_s)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::orient::wrap_deg;

    fn obs(x: f32, y: f32) -> Observation {
        Observation {
            position: Vector3::new(x, y, 1.0),
            position_sigma_m: 0.05,
            quality: 17.0,
            torso: Some(Estimate { yaw_deg: 180.0, sigma_deg: 8.0 }),
            gaze: None,
        }
    }

    fn facing(mut o: Observation, yaw: f32, sigma: f32) -> Observation {
        o.torso = Some(Estimate { yaw_deg: yaw, sigma_deg: sigma });
        o
    }

    #[test]
    fn ids_are_reported_after_min_hits_and_stay() {
        let mut t = Tracker::new(TrackerParams::default());
        let cam = Vector3::zeros();
        assert!(t.update(0.0, &[obs(2.0, 0.0)], &cam).is_empty());
        assert!(t.update(0.1, &[obs(2.0, 0.01)], &cam).is_empty());
        let out = t.update(0.2, &[obs(2.0, 0.02)], &cam);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].id, 1);
        let out = t.update(0.3, &[obs(2.0, 0.03)], &cam);
        assert_eq!(out[0].id, 1);
        assert!((out[0].torso.unwrap().yaw_deg - 180.0).abs() < 1e-3);
    }

    #[test]
    fn people_beyond_the_range_are_ignored_and_those_within_seven_metres_are_not() {
        let mut t = Tracker::new(TrackerParams::default());
        for i in 0..5 {
            assert!(t.update(i as f64 * 0.1, &[obs(7.5, 0.0)], &Vector3::zeros()).is_empty());
        }
        assert!(t.is_empty());
        let mut last = Vec::new();
        for i in 5..10 {
            last = t.update(i as f64 * 0.1, &[obs(6.5, 1.0)], &Vector3::zeros());
        }
        assert_eq!(last.len(), 1);
    }

    #[test]
    fn a_single_missed_detection_keeps_the_person_reported_unseen() {
        let mut t = Tracker::new(TrackerParams::default());
        let cam = Vector3::zeros();
        for i in 0..10 {
            t.update(i as f64 / 30.0, &[obs(2.0, 0.03 * i as f32)], &cam);
        }
        let out = t.update(10.0 / 30.0, &[], &cam);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].observation, None);
        // Where the filter predicts: still walking at about 0.9 m/s along y.
        assert!(out[0].position.y > 0.28, "{:?}", out[0].position);
        let back = t.update(11.0 / 30.0, &[obs(2.0, 0.33)], &cam);
        assert_eq!((back[0].id, back[0].observation), (1, Some(0)));
        // After max_coast_s unseen, no longer reported.
        let mut stamp = 11.0 / 30.0;
        let mut out = back;
        for _ in 0..20 {
            stamp += 1.0 / 30.0;
            out = t.update(stamp, &[], &cam);
        }
        assert!(out.is_empty(), "{out:?}");
    }

    #[test]
    fn a_lost_person_is_looked_for_where_they_were_lost_not_where_they_were_heading() {
        let p = TrackerParams::default();
        let cam = Vector3::zeros();
        let walk_out = |t: &mut Tracker| {
            // Walking at 1 m/s along +y, then gone at y = 1.
            for i in 0..=30 {
                t.update(i as f64 / 30.0, &[obs(3.0, i as f32 / 30.0)], &cam);
            }
        };
        // Back 4 s later where they left: the same person.
        let mut t = Tracker::new(p.clone());
        walk_out(&mut t);
        for i in 1..120 {
            t.update(1.0 + i as f64 / 30.0, &[], &cam);
        }
        assert_eq!(t.update(5.0, &[obs(3.0, 1.1)], &cam)[0].id, 1);
        // A stranger where the old velocity would have carried the person (y = 5) is new.
        let mut t = Tracker::new(p.clone());
        walk_out(&mut t);
        let mut out = Vec::new();
        for i in 0..3 {
            out = t.update(5.0 + i as f64 / 30.0, &[obs(3.0, 3.5)], &cam);
        }
        assert_eq!(out[0].id, 2, "{out:?}");
    }

    #[test]
    fn a_short_absence_keeps_the_id_and_a_long_one_does_not() {
        let p = TrackerParams::default();
        let mut t = Tracker::new(p.clone());
        let cam = Vector3::zeros();
        let mut stamp = 0.0;
        for _ in 0..5 {
            t.update(stamp, &[obs(2.0, 0.0)], &cam);
            stamp += 0.1;
        }
        for _ in 0..50 {
            assert!(t.update(stamp, &[], &cam).iter().all(|t| t.observation.is_none()));
            stamp += 0.1;
        }
        assert_eq!(t.update(stamp, &[obs(2.3, 0.2)], &cam)[0].id, 1);
        stamp += p.reentry_grace_s + 1.0;
        t.update(stamp, &[], &cam);
        let mut last = Vec::new();
        for _ in 0..3 {
            stamp += 0.1;
            last = t.update(stamp, &[obs(2.0, 0.0)], &cam);
        }
        assert_eq!(last[0].id, 2);
    }

    #[test]
    fn walking_backwards_keeps_the_torso_facing_the_robot() {
        // Facing the camera (180) while walking away from it (+x) at 1 m/s.
        let mut t = Tracker::new(TrackerParams::default());
        let cam = Vector3::zeros();
        let mut out = Vec::new();
        for i in 0..60 {
            let o = facing(obs(1.5 + i as f32 / 30.0, 0.0), 180.0, 12.0);
            out = t.update(i as f64 / 30.0, &[o], &cam);
        }
        let yaw = out[0].torso.unwrap().yaw_deg;
        assert!(wrap_deg(yaw - 180.0).abs() < 5.0, "{yaw}");
        // Without torso measurements the walking direction is a weak prior only.
        for i in 60..63 {
            let mut o = obs(1.5 + i as f32 / 30.0, 0.0);
            o.torso = None;
            out = t.update(i as f64 / 30.0, &[o], &cam);
        }
        let yaw = out[0].torso.unwrap().yaw_deg;
        assert!(wrap_deg(yaw - 180.0).abs() < 60.0, "{yaw}");
    }

    #[test]
    fn a_single_left_right_swap_is_ignored_and_a_lasting_turn_is_followed() {
        let mut t = Tracker::new(TrackerParams::default());
        let cam = Vector3::zeros();
        for i in 0..5 {
            t.update(i as f64 / 30.0, &[obs(2.0, 0.0)], &cam);
        }
        let out = t.update(5.0 / 30.0, &[facing(obs(2.0, 0.0), 0.0, 8.0)], &cam);
        assert!((out[0].torso.unwrap().yaw_deg - 180.0).abs() < 1.0, "{:?}", out[0].torso);
        // The person really turned round: after a few frames the filter follows.
        let mut out = out;
        for i in 6..14 {
            out = t.update(i as f64 / 30.0, &[facing(obs(2.0, 0.0), 0.0, 8.0)], &cam);
        }
        assert!(wrap_deg(out[0].torso.unwrap().yaw_deg).abs() < 10.0, "{:?}", out[0].torso);
    }

    #[test]
    fn a_quick_confident_turn_is_followed_from_its_second_frame_and_a_vague_one_later() {
        let turn = |sigma: f32| {
            let mut t = Tracker::new(TrackerParams::default());
            let cam = Vector3::zeros();
            for i in 0..5 {
                t.update(i as f64 / 30.0, &[facing(obs(2.0, 0.0), 180.0, 8.0)], &cam);
            }
            (5..9)
                .map(|i| {
                    t.update(i as f64 / 30.0, &[facing(obs(2.0, 0.0), 90.0, sigma)], &cam)[0].torso.unwrap().yaw_deg
                })
                .collect::<Vec<f32>>()
        };
        let quick = turn(8.0);
        assert!((quick[0] - 180.0).abs() < 1.0 && (quick[1] - 90.0).abs() < 1.0, "{quick:?}");
        // Measurements too vague to be sure of (a back view): the count of disagreements decides.
        let vague = turn(20.0);
        assert!(vague[..3].iter().all(|y| (y - 180.0).abs() < 1.0) && (vague[3] - 90.0).abs() < 1.0, "{vague:?}");
    }

    #[test]
    fn the_gaze_is_never_stale() {
        let mut t = Tracker::new(TrackerParams::default());
        let cam = Vector3::zeros();
        let mut with_gaze = obs(2.0, 0.0);
        with_gaze.gaze = Some(Estimate { yaw_deg: 180.0, sigma_deg: 10.0 });
        for i in 0..5 {
            assert!(t.update(i as f64 / 30.0, &[with_gaze.clone()], &cam).iter().all(|p| p.gaze.is_some()));
        }
        let out = t.update(5.0 / 30.0, &[facing(obs(2.0, 0.0), 0.0, 8.0)], &cam);
        assert_eq!(out[0].gaze, None);
        // Nor does it come back while the person is missed after that.
        let out = t.update(6.0 / 30.0, &[], &cam);
        assert_eq!((out.len(), out[0].gaze), (1, None));
    }

    #[test]
    fn a_missed_detection_holds_the_gaze_for_a_moment() {
        let mut t = Tracker::new(TrackerParams { heading_hold_s: 0.2, ..TrackerParams::default() });
        let cam = Vector3::zeros();
        let mut with_gaze = obs(2.0, 0.0);
        with_gaze.gaze = Some(Estimate { yaw_deg: 150.0, sigma_deg: 6.0 });
        for i in 0..5 {
            t.update(i as f64 / 30.0, &[with_gaze.clone()], &cam);
        }
        // Not detected at all: the gaze from the frame before, a little less certain.
        let seen = t.update(5.0 / 30.0, &[with_gaze.clone()], &cam)[0].gaze.unwrap();
        let missed = t.update(6.0 / 30.0, &[], &cam);
        let held = missed[0].gaze.expect("the gaze held through a missed detection");
        assert!((held.yaw_deg - 150.0).abs() < 1.0 && held.sigma_deg > seen.sigma_deg, "{seen:?} {held:?}");
        // Missed for longer than heading_hold_s: still reported, without a gaze.
        let mut out = missed;
        for i in 7..13 {
            out = t.update(i as f64 / 30.0, &[], &cam);
        }
        assert_eq!((out.len(), out[0].gaze), (1, None), "{out:?}");
    }

    #[test]
    fn two_people_crossing_close_keep_their_ids() {
        // Two people walking across at 0.9 m/s in opposite directions, 0.35 m apart in depth,
        // each facing where they walk; the far one hidden (no observation) for 0.4 s.
        let mut t = Tracker::new(TrackerParams::default());
        let cam = Vector3::zeros();
        let mut first: Option<(u32, u32)> = None;
        for i in 0..90 {
            let s = i as f64 / 30.0;
            let ya = -1.35 + 0.9 * s as f32;
            let yb = 1.35 - 0.9 * s as f32;
            let a = facing(obs(3.0, ya), 90.0, 10.0);
            let b = facing(obs(3.35, yb), -90.0, 10.0);
            let hidden = (ya - yb).abs() < 0.36;
            let frame: Vec<Observation> = if hidden { vec![a] } else { vec![a, b] };
            let out = t.update(s, &frame, &cam);
            let id_of = |y: f32| out.iter().find(|p| (p.position.y - y).abs() < 0.2).map(|p| p.id);
            if let (Some(ia), Some(ib)) = (id_of(ya), id_of(yb)) {
                match first {
                    None => first = Some((ia, ib)),
                    Some(ids) if !hidden => assert_eq!(ids, (ia, ib), "at {s:.2} s"),
                    _ => {}
                }
            }
        }
        assert!(first.is_some());
    }
}
