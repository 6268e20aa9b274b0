//! Runs the perception stages on a simulated scene and scores them against the truth on every
//! frame where a person is truly in view. The truth's field of view is computed here from its
//! definition (the robot within 60 degrees of the true head yaw), not with the code under test.

use std::collections::HashMap;

use nalgebra::Vector3;
use pepper_kit::perception::frames::OutputFrame;
use pepper_kit::perception::pipeline::{PerceiveParams, Perceiver, PersonState};

use super::scenes::Scene;
use super::{SensorNoise, Simulator, Truth, angle_to, d435_intrinsics, wrap};

/// Errors of one quantity, frame by frame.
#[derive(Clone, Debug, Default)]
pub struct Errors(pub Vec<f32>);

impl Errors {
    pub fn add(&mut self, e: f32) {
        self.0.push(e.abs());
    }

    pub fn n(&self) -> usize {
        self.0.len()
    }

    /// The `q` quantile (0..=1); NaN when empty.
    pub fn quantile(&self, q: f64) -> f32 {
        if self.0.is_empty() {
            return f32::NAN;
        }
        let mut v = self.0.clone();
        v.sort_by(f32::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize]
    }

    pub fn median(&self) -> f32 {
        self.quantile(0.5)
    }

    pub fn p90(&self) -> f32 {
        self.quantile(0.9)
    }

    /// The share of the errors at most `x`; NaN when empty.
    pub fn share_within(&self, x: f32) -> f64 {
        self.0.iter().filter(|&&e| e <= x).count() as f64 / self.0.len() as f64
    }

    pub fn extend(&mut self, other: &Errors) {
        self.0.extend_from_slice(&other.0);
    }
}

/// How often an answer agrees with the truth.
#[derive(Clone, Copy, Debug, Default)]
pub struct Agreement {
    pub agree: usize,
    pub total: usize,
}

impl Agreement {
    pub fn add(&mut self, agrees: bool) {
        self.total += 1;
        self.agree += usize::from(agrees);
    }

    pub fn share(&self) -> f64 {
        self.agree as f64 / self.total.max(1) as f64
    }

    pub fn merge(&mut self, o: &Agreement) {
        self.agree += o.agree;
        self.total += o.total;
    }
}

/// Half the field of view: the robot is in view within this angle of the head's direction.
pub const HALF_FOV_DEG: f32 = 60.0;

/// Frames whose robot is within this of the field of view's edge are "at the edge", where a
/// few degrees of gaze error flip the answer.
pub const EDGE_DEG: f32 = 5.0;

/// Scores of one scene (or of several, merged).
#[derive(Clone, Debug, Default)]
pub struct Scores {
    pub frames: usize,
    /// (frame, person) pairs where the person is truly in view, and those reported.
    pub present: usize,
    pub covered: usize,
    /// Reported people matching no one in view.
    pub ghosts: usize,
    pub torso: Errors,
    pub torso_profile: Errors,
    pub gaze: Errors,
    /// The same errors in units of the sigma reported with them (`torso_yaw_sigma_deg`,
    /// `gaze_yaw_sigma_deg`).
    pub torso_z: Errors,
    pub gaze_z: Errors,
    /// `robot_in_fov` against the truth on every matched frame, and on those where the robot
    /// is more than [`EDGE_DEG`] from the edge of the person's true field of view.
    pub fov: Agreement,
    pub fov_clear_of_edge: Agreement,
    /// `robot_view_angle_deg` against the true angle between the head's direction and the
    /// robot.
    pub view_angle: Errors,
    pub position_m: Errors,
    pub id_switches: usize,
    /// The most ID switches in any one scene merged in.
    pub worst_scene_switches: usize,
}

impl Scores {
    pub fn coverage(&self) -> f64 {
        self.covered as f64 / self.present.max(1) as f64
    }

    pub fn fov_accuracy(&self) -> f64 {
        self.fov.share()
    }

    /// The share of the matched frames with the robot within [`EDGE_DEG`] of the edge.
    pub fn at_the_edge(&self) -> f64 {
        1.0 - self.fov_clear_of_edge.total as f64 / self.fov.total.max(1) as f64
    }

    pub fn merge(&mut self, o: &Scores) {
        self.frames += o.frames;
        self.present += o.present;
        self.covered += o.covered;
        self.ghosts += o.ghosts;
        self.torso.extend(&o.torso);
        self.torso_profile.extend(&o.torso_profile);
        self.gaze.extend(&o.gaze);
        self.torso_z.extend(&o.torso_z);
        self.gaze_z.extend(&o.gaze_z);
        self.fov.merge(&o.fov);
        self.fov_clear_of_edge.merge(&o.fov_clear_of_edge);
        self.view_angle.extend(&o.view_angle);
        self.position_m.extend(&o.position_m);
        self.id_switches += o.id_switches;
        self.worst_scene_switches = self.worst_scene_switches.max(o.id_switches).max(o.worst_scene_switches);
    }
}

/// Matches reported people to the truths in view within 0.8 m, minimising the total
/// distance (an optimal assignment: a greedy one would swap two people who pass close).
fn assign(people: &[PersonState], truth: &[Truth]) -> Vec<(usize, usize)> {
    use pathfinding::prelude::{Matrix, kuhn_munkres_min};
    const FAR: i64 = 1_000_000;
    let in_view: Vec<usize> = (0..truth.len()).filter(|&k| truth[k].in_view).collect();
    if people.is_empty() || in_view.is_empty() {
        return Vec::new();
    }
    let cost = |i: usize, k: usize| {
        let (p, t) = (&people[i], &truth[k]);
        let d = ((p.position[0] - t.pelvis.x).powi(2) + (p.position[1] - t.pelvis.y).powi(2)).sqrt();
        if d < 0.8 { (d * 1000.0) as i64 } else { FAR }
    };
    // Rows must not outnumber columns.
    let transpose = people.len() > in_view.len();
    let (rows, cols) = if transpose { (in_view.len(), people.len()) } else { (people.len(), in_view.len()) };
    let mut m = Matrix::new(rows, cols, FAR);
    for r in 0..rows {
        for c in 0..cols {
            m[(r, c)] = if transpose { cost(c, in_view[r]) } else { cost(r, in_view[c]) };
        }
    }
    let (_, assignment) = kuhn_munkres_min(&m);
    assignment
        .iter()
        .enumerate()
        .filter(|&(r, &c)| m[(r, c)] < FAR)
        .map(|(r, &c)| if transpose { (c, in_view[r]) } else { (r, in_view[c]) })
        .collect()
}

/// Runs a scene at 30 fps through lift, orient, track and field of view.
pub fn run_scene(scene: &Scene, noise: SensorNoise, seed: u64, params: &PerceiveParams) -> Scores {
    let intr = d435_intrinsics(1.0);
    let mut sim = Simulator::new(intr, noise, seed);
    sim.pitch_deg = scene.pitch_deg;
    let frame = if scene.pitch_deg == 0.0 {
        OutputFrame::default()
    } else {
        OutputFrame::levelled(sim.accel_optical(), "camera_level").expect("a valid accelerometer reading")
    };
    let mut perceiver = Perceiver::new(params.clone(), intr, frame);
    // The simulator's world is centred on the colour camera, the output frame on camera_link
    // (level, no yaw): the colour camera is to camera_link's left.
    let camera = Vector3::new(0.0, super::COLOR_LEFT_OF_CAMERA_LINK_M as f32, 0.0);
    let mut scores = Scores::default();
    let mut last_id: HashMap<usize, u32> = HashMap::new();
    let frames = (scene.duration * 30.0) as usize;
    // Debugging switches, read once per scene.
    let fov_debug = std::env::var("PEPPER_FOV_DEBUG").is_ok();
    let trace = std::env::var("PEPPER_TRACE").is_ok_and(|s| scene.name.starts_with(&s));
    for i in 0..frames {
        let t = i as f64 / 30.0;
        let poses = (scene.poses)(t as f32);
        let f = sim.frame(&poses, false, params.lift.radius_px);
        let state = perceiver.process(&format!("{i:06}"), t, &f.detections, &f.depth).expect("frame processes");
        scores.frames += 1;
        let truths: Vec<Truth> =
            f.truth.iter().map(|t| Truth { pelvis: t.pelvis + camera, head: t.head + camera, ..t.clone() }).collect();
        scores.present += truths.iter().filter(|t| t.in_view).count();
        let pairs = assign(&state.people, &truths);
        scores.ghosts += state.people.len() - pairs.len();
        for (pi, who) in pairs {
            let (p, truth) = (&state.people[pi], &truths[who]);
            scores.covered += 1;
            scores.position_m.add((Vector3::from(p.position).xy() - truth.pelvis.xy()).norm());
            if last_id.insert(who, p.id).is_some_and(|prev| prev != p.id) {
                scores.id_switches += 1;
                if fov_debug {
                    eprintln!(
                        "SWITCH {} t={t:.2} who={who} id={} seen={} pos={:?} truth={:?} all={:?}",
                        scene.name,
                        p.id,
                        p.seen,
                        p.position,
                        truth.pelvis,
                        state.people.iter().map(|q| (q.id, q.seen, q.position[0], q.position[1])).collect::<Vec<_>>()
                    );
                }
            }
            let view = angle_to(truth.torso_yaw, &truth.pelvis, &camera);
            if let Some(yaw) = p.torso_yaw_deg {
                let e = wrap(yaw - truth.torso_yaw);
                scores.torso.add(e);
                scores.torso_z.add(e / p.torso_yaw_sigma_deg.expect("a torso yaw comes with its sigma"));
                if (70.0..=110.0).contains(&view) {
                    scores.torso_profile.add(e);
                }
            }
            if let Some(yaw) = p.gaze_yaw_deg {
                let e = wrap(yaw - truth.head_yaw);
                scores.gaze.add(e);
                scores.gaze_z.add(e / p.gaze_yaw_sigma_deg.expect("a gaze yaw comes with its sigma"));
            }
            // The truth: the robot (the camera) within half the 120 degree field of view of
            // the head's direction; a face not seen says "not in view".
            let truth_angle = angle_to(truth.head_yaw, &truth.head, &camera);
            let truth_fov = truth_angle <= HALF_FOV_DEG;
            if trace {
                eprintln!(
                    "TRACE t={t:.2} id={} who={who} at=({:.2},{:.2}) angle={:.1} head={:.1} gaze={:?}±{:?} raw={:?} torso={:.0} est={:?} raw={:?} fov={:?} truth={truth_fov} seen={}",
                    p.id,
                    truth.head.x - camera.x,
                    truth.head.y - camera.y,
                    truth_angle,
                    truth.head_yaw,
                    p.gaze_yaw_deg.map(|v| (v * 10.0).round() / 10.0),
                    p.gaze_yaw_sigma_deg.map(|v| v.round()),
                    p.gaze_yaw_raw_deg.map(|v| (v * 10.0).round() / 10.0),
                    truth.torso_yaw,
                    p.torso_yaw_deg.map(|v| v.round()),
                    p.torso_yaw_raw_deg.map(|v| v.round()),
                    p.robot_in_fov,
                    p.seen
                );
            }
            if let Some(angle) = p.robot_view_angle_deg {
                scores.view_angle.add(angle - truth_angle);
            }
            assert_eq!(
                p.robot_in_fov,
                p.robot_view_angle_deg.map(|a| a <= params.fov.fov_deg / 2.0),
                "{}: robot_in_fov is the view angle within the half field of view",
                scene.name
            );
            let agrees = p.robot_in_fov.unwrap_or(false) == truth_fov;
            scores.fov.add(agrees);
            if (truth_angle - HALF_FOV_DEG).abs() > EDGE_DEG {
                scores.fov_clear_of_edge.add(agrees);
            }
            if !agrees && fov_debug {
                eprintln!(
                    "FOV {} t={t:.2} id={} truth_angle={:.0} head={:.0} torso={:.0} src={:?} gaze={:?}±{:?} raw={:?} torso_est={:?} seen={}",
                    scene.name,
                    p.id,
                    truth_angle,
                    truth.head_yaw,
                    truth.torso_yaw,
                    p.fov_source,
                    p.gaze_yaw_deg.map(|v| v.round()),
                    p.gaze_yaw_sigma_deg.map(|v| v.round()),
                    p.gaze_yaw_raw_deg.map(|v| v.round()),
                    p.torso_yaw_deg.map(|v| v.round()),
                    p.seen
                );
            }
        }
    }
    scores
}

/// A Markdown table row of a scene's scores.
pub fn row(name: &str, s: &Scores) -> String {
    format!(
        "| {name} | {} | {:.1} % | {:.1} / {:.1} | {:.1} ({}) | {:.1} / {:.1} ({}) | {:.0} / {:.0} %; {:.0} / {:.0} % | {:.1} % | {:.1} % ({:.0} % at the edge) | {} | {:.3} | {} |",
        s.frames,
        100.0 * s.coverage(),
        s.torso.median(),
        s.torso.p90(),
        s.torso_profile.median(),
        s.torso_profile.n(),
        s.gaze.median(),
        s.gaze.p90(),
        s.gaze.n(),
        100.0 * s.torso_z.share_within(1.0),
        100.0 * s.torso_z.share_within(2.0),
        100.0 * s.gaze_z.share_within(1.0),
        100.0 * s.gaze_z.share_within(2.0),
        100.0 * s.fov_accuracy(),
        100.0 * s.fov_clear_of_edge.share(),
        100.0 * s.at_the_edge(),
        s.id_switches,
        s.position_m.median(),
        s.ghosts,
    )
}

pub const HEADER: &str = "| scene | frames | coverage | torso yaw error median / p90 (deg) | in profile, median (frames) | gaze error median / p90 (frames) | errors within 1 / 2 sigma, torso; gaze | field-of-view accuracy | the same, the robot more than 5 degrees from the edge (frames within 5) | ID switches | position error median (m) | ghosts |\n|---|---|---|---|---|---|---|---|---|---|---|---|";
