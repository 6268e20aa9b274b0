//! Scripted scenes. The paper's validation set: a walk back and forth, the same with arms
//! crossed, a walk with sudden dodges, a zigzag with pronounced head movements, a walk in a
//! circle, and two people crossing. And the cases where a social robot needs it most, where
//! the torso does not face where the person walks: walking backwards while facing the robot,
//! side-steps facing it, walking past turned towards it, turning round at the end of each
//! walk; people at 4-7 m; two people crossing at the same distance, 0.4 m apart; a close
//! person showing only head and shoulders to a camera tilted up; a person who leaves the view
//! and comes back to the same spot after 3 s and after 7 s. Each gives every person's pose at
//! time `t` seconds.

use std::f32::consts::PI;

use super::body::{Arms, Build, Pose};
use super::{at, wrap};

/// A scripted scene.
pub struct Scene {
    pub name: &'static str,
    pub duration: f64,
    pub poses: fn(f32) -> Vec<Pose>,
    /// The camera's pitch, degrees (positive looking up).
    pub pitch_deg: f32,
}

const fn scene(name: &'static str, duration: f64, poses: fn(f32) -> Vec<Pose>) -> Scene {
    Scene { name, duration, poses, pitch_deg: 0.0 }
}

pub const SCENES: [Scene; 14] = [
    scene("walk back and forth", 16.0, walk_back_and_forth),
    scene("arms crossed", 16.0, arms_crossed),
    scene("sudden dodges", 16.0, dodges),
    scene("zigzag, head moving", 16.0, zigzag_head),
    scene("walk in a circle", 16.0, circle),
    scene("two people crossing", 8.0, crossing),
    scene("walking backwards, facing the robot", 14.0, backwards),
    scene("side-steps facing the robot", 12.0, side_steps),
    scene("walking past, turned towards the robot", 12.0, walking_past),
    scene("turning round at the end of each walk", 16.0, turning_round),
    scene("people at 4-7 m", 14.0, far_people),
    scene("crossing at the same distance, 0.4 m apart", 9.0, close_crossing),
    Scene { name: "close: head and shoulders only", duration: 10.0, poses: close_up, pitch_deg: 14.0 },
    scene("leaving the view and coming back", 18.0, leave_and_return),
];

const TALL: Build = Build { height: 1.07, shoulder: 0.205 };
const SHORT: Build = Build { height: 0.92, shoulder: 0.172 };

fn walker(x: f32, y: f32, torso_yaw: f32, head_yaw: f32, stride: f32, build: Build) -> Pose {
    Pose {
        at: at(x, y),
        torso_yaw: wrap(torso_yaw),
        head_yaw: wrap(head_yaw),
        arms: Arms::Swing(stride),
        stride,
        build,
    }
}

/// A yaw that turns from each value of `schedule` to the next, each turn `(time, new yaw)`
/// taking `turn_s` seconds centred on its time (people turn at 200-400 degrees a second, not
/// at once); the turn goes the short way round unless the step is exactly 180 degrees, which
/// turns through +90.
fn turning(t: f32, start: f32, schedule: &[(f32, f32)], turn_s: f32) -> f32 {
    let mut yaw = start;
    let mut from = start;
    for &(at, to) in schedule {
        let step = wrap(to - from);
        let step = if step == -180.0 { 180.0 } else { step };
        yaw += step * ease(t, at - turn_s / 2.0, at + turn_s / 2.0);
        from = to;
    }
    wrap(yaw)
}

/// A smooth step from 0 to 1 over `[a, b]`.
fn ease(t: f32, a: f32, b: f32) -> f32 {
    let u = ((t - a) / (b - a)).clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Position along a back-and-forth path of half-length `half` at `speed`, with a turn of
/// `turn` seconds at each end; returns (offset, heading sign, turn progress 0..1 or None).
fn shuttle(t: f32, half: f32, speed: f32, turn: f32) -> (f32, f32, Option<f32>) {
    let leg = 2.0 * half / speed;
    let period = 2.0 * (leg + turn);
    let p = t.rem_euclid(period);
    if p < leg {
        (-half + speed * p, 1.0, None)
    } else if p < leg + turn {
        (half, 1.0, Some((p - leg) / turn))
    } else if p < 2.0 * leg + turn {
        (half - speed * (p - leg - turn), -1.0, None)
    } else {
        (-half, -1.0, Some((p - 2.0 * leg - turn) / turn))
    }
}

/// Torso yaw while shuttling along y, turning towards the camera at each end.
fn shuttle_yaw(sign: f32, turning: Option<f32>) -> f32 {
    match turning {
        // Walking +y faces +90; the turn goes 90 -> 180 -> 270 (facing the camera midway).
        Some(u) if sign > 0.0 => 90.0 + 180.0 * u,
        Some(u) => -90.0 - 180.0 * u + 360.0,
        None => 90.0 * sign,
    }
}

fn lateral(t: f32, x: f32, arms_crossed: bool) -> Pose {
    let (y, sign, turning) = shuttle(t, 1.2, 0.9, 1.0);
    let yaw = wrap(shuttle_yaw(sign, turning));
    let stride = if turning.is_some() { 0.0 } else { 2.0 * PI * (y + 1.2) / 1.3 };
    Pose {
        at: at(x, y),
        torso_yaw: yaw,
        head_yaw: wrap(yaw + 10.0 * (t * 1.3).sin()),
        arms: if arms_crossed { Arms::Crossed } else { Arms::Swing(stride) },
        stride,
        build: if arms_crossed { SHORT } else { Build::AVERAGE },
    }
}

pub fn walk_back_and_forth(t: f32) -> Vec<Pose> {
    vec![lateral(t, 2.5, false)]
}

pub fn arms_crossed(t: f32) -> Vec<Pose> {
    vec![lateral(t, 2.2, true)]
}

/// Walking towards the camera and away along x, with a quick 0.5 m sidestep (and a twist of the
/// torso) every 2.5 s.
pub fn dodges(t: f32) -> Vec<Pose> {
    let (x, sign, turning) = shuttle(t, 1.0, 0.8, 1.2);
    let x = 2.6 - x;
    // Facing the camera (180) while approaching, away (0) while leaving.
    let base = match turning {
        Some(u) if sign > 0.0 => 180.0 + 180.0 * u,
        Some(u) => 180.0 * u,
        None if sign > 0.0 => 180.0,
        None => 0.0,
    };
    let k = (t / 2.5).floor();
    let phase = t - k * 2.5;
    let step = |p: f32| (p / 0.3).clamp(0.0, 1.0);
    let dir = if (k as i32) % 2 == 0 { 1.0 } else { -1.0 };
    let y = 0.25 * dir * (2.0 * step(phase) - 1.0);
    let twist = if phase < 0.3 { 35.0 * dir * (phase / 0.3 * PI).sin() } else { 0.0 };
    let yaw = wrap(base + twist);
    let stride = 2.0 * PI * t * 0.8 / 1.3;
    vec![walker(x, y, yaw, yaw, stride, TALL)]
}

/// Towards the camera and back on a zigzag (a sine path), looking left and right (+-55 degrees).
pub fn zigzag_head(t: f32) -> Vec<Pose> {
    let (s, sign, turning) = shuttle(t, 0.9, 0.7, 1.0);
    let x = 2.7 - s;
    let wave = 2.0 * PI / 1.8;
    let y = 0.35 * (wave * s).sin();
    // Travelling -x (towards the camera) while sign > 0, +x after the turn.
    let heading = (0.35 * wave * (wave * s).cos() * sign).atan2(-sign).to_degrees();
    // Turning round at the ends, continuous with both legs.
    let yaw = wrap(heading + 180.0 * turning.unwrap_or(0.0));
    let stride = 2.0 * PI * t * 0.7 / 1.3;
    vec![walker(x, y, yaw, yaw + 55.0 * (2.0 * PI * t / 2.2).sin(), stride, Build::AVERAGE)]
}

/// A circle of radius 0.9 m around (2.8, 0), anticlockwise, 8 s per lap.
pub fn circle(t: f32) -> Vec<Pose> {
    let a = 2.0 * PI * t / 8.0;
    let (x, y) = (2.8 + 0.9 * a.cos(), 0.9 * a.sin());
    let yaw = wrap(a.to_degrees() + 90.0);
    let stride = 2.0 * PI * t * 0.7 / 1.3;
    vec![walker(x, y, yaw, yaw, stride, SHORT)]
}

/// Two people walking across the view in opposite directions, the far one hidden by the near
/// one when they cross; they stop at the ends and look at the robot.
pub fn crossing(t: f32) -> Vec<Pose> {
    let walk = |t: f32, x: f32, from: f32, to: f32| {
        let d = (to - from).abs();
        let s = (t - 1.0).clamp(0.0, d / 0.9) * 0.9;
        let moving = t > 1.0 && t < 1.0 + d / 0.9;
        let y = from + s * (to - from).signum();
        let yaw = if moving { 90.0 * (to - from).signum() } else { 180.0 };
        let stride = 2.0 * PI * s / 1.3;
        walker(x, y, yaw, yaw, stride, Build::AVERAGE)
    };
    vec![walk(t, 2.0, -1.1, 1.1), walk(t, 3.0, 1.1, -1.1)]
}

/// Backing away from the robot from 1.6 m to 4 m while facing it, a pause, then coming
/// back, still facing it; looking around a little.
pub fn backwards(t: f32) -> Vec<Pose> {
    let leg = 4.0;
    let x = 1.6 + 2.4 * (ease(t, 0.5, 0.5 + leg) - ease(t, 7.5, 7.5 + leg));
    let head = 180.0 + 20.0 * (t * 0.9).sin();
    vec![walker(x, 0.3 * (t * 0.4).sin(), 180.0 + 8.0 * (t * 0.7).sin(), head, 2.0 * PI * x / 1.3, Build::AVERAGE)]
}

/// Side-steps left and right, 1 m each way, at 2.6 m, facing the robot.
pub fn side_steps(t: f32) -> Vec<Pose> {
    let y = 1.0 * (2.0 * PI * t / 4.0).sin();
    let x = 2.6 + 0.2 * (2.0 * PI * t / 6.0).sin();
    let head = 180.0 + 15.0 * (2.0 * PI * t / 3.0).sin();
    vec![walker(x, y, 170.0 - 12.0 * (2.0 * PI * t / 4.0).cos(), head, 0.0, SHORT)]
}

/// Walking across the view at 3 m, torso turned 45 degrees towards the robot, looking at it;
/// back the other way after a pause.
pub fn walking_past(t: f32) -> Vec<Pose> {
    let s = ease(t, 0.5, 5.0) - ease(t, 6.5, 11.0);
    let y = -1.6 + 3.2 * s;
    let torso = turning(t, 135.0, &[(5.75, -135.0)], 0.8);
    let bearing_to_robot = (-y).atan2(-3.0).to_degrees();
    vec![walker(3.0, y, torso, bearing_to_robot + 10.0 * (t * 1.1).sin(), 2.0 * PI * y / 1.3, TALL)]
}

/// Towards the robot from 4.5 m to 1.5 m, a turn round on the spot (1 s), away again, and a
/// turn round at the far end; facing where they walk.
pub fn turning_round(t: f32) -> Vec<Pose> {
    let (s, sign, turning) = shuttle(t, 1.5, 0.9, 1.0);
    let x = 3.0 - s;
    // Approaching: facing the robot (180); leaving: facing away (0). The turns at the near
    // end go through +90, at the far end through -90.
    let yaw = match turning {
        Some(u) if sign > 0.0 => 180.0 - 180.0 * u,
        Some(u) => -180.0 * u,
        None if sign > 0.0 => 180.0,
        None => 0.0,
    };
    let stride = if turning.is_some() { 0.0 } else { 2.0 * PI * s / 1.3 };
    vec![walker(x, 0.2, yaw, yaw + 12.0 * (t * 1.7).sin(), stride, Build::AVERAGE)]
}

/// One person crossing the room at 6 m, another standing at 4.5 m turning to look at the
/// robot and away.
pub fn far_people(t: f32) -> Vec<Pose> {
    let y = -2.5 + 5.0 * ease(t, 0.5, 7.0) - 5.0 * ease(t, 7.5, 13.5);
    let walking = turning(t, 90.0, &[(7.25, -90.0)], 0.8);
    let turn = 180.0 - 70.0 * (2.0 * PI * t / 7.0).sin();
    vec![
        walker(6.2, y, walking, walking - 30.0 * (t * 0.8).sin(), 2.0 * PI * y / 1.3, TALL),
        walker(4.5, -1.2, turn, turn + 10.0 * (t * 1.3).sin(), 0.0, Build::AVERAGE),
    ]
}

/// Two people crossing at 3.0 and 3.4 m, in opposite directions, facing where they walk; the
/// far one hidden by the near one when they pass.
pub fn close_crossing(t: f32) -> Vec<Pose> {
    let s = ease(t, 1.0, 8.0);
    let (ya, yb) = (-1.5 + 3.0 * s, 1.5 - 3.0 * s);
    let fa = turning(t, 180.0, &[(1.2, 90.0), (7.8, 180.0)], 0.5);
    let fb = turning(t, 180.0, &[(1.2, -90.0), (7.8, 180.0)], 0.5);
    vec![
        walker(3.0, ya, fa, fa + 10.0 * (t * 1.5).sin(), 2.0 * PI * ya / 1.3, Build::AVERAGE),
        walker(3.4, yb, fb, fb - 10.0 * (t * 1.2).sin(), 2.0 * PI * yb / 1.3, SHORT),
    ]
}

/// A person 0.9-1.2 m away, the camera tilted up at their face: only the head and the
/// shoulders are in the picture. They turn their torso a little and their head a lot.
pub fn close_up(t: f32) -> Vec<Pose> {
    let x = 1.05 + 0.15 * (2.0 * PI * t / 5.0).sin();
    let torso = 180.0 + 25.0 * (2.0 * PI * t / 6.0).sin();
    let head = torso + 50.0 * (2.0 * PI * t / 3.5).sin();
    vec![walker(x, 0.1 * (t * 0.5).sin(), torso, head, 0.0, Build::AVERAGE)]
}

/// Standing at 2.5 m facing the robot, walking out of the view to the left (y = 2.6 m, beyond
/// the camera's 35 degree half-angle), gone for 3 s, back to the same spot; then out to the
/// right for 7 s and back.
pub fn leave_and_return(t: f32) -> Vec<Pose> {
    let out_left = ease(t, 1.0, 3.5) - ease(t, 6.5, 9.0);
    let out_right = ease(t, 9.5, 11.0) - ease(t, 16.0, 17.5);
    let y = 0.2 + 2.4 * out_left - 2.6 * out_right;
    let schedule = [
        (1.0, 90.0),
        (3.5, 180.0),
        (6.5, -90.0),
        (9.0, 180.0),
        (9.5, -90.0),
        (11.0, 180.0),
        (16.0, 90.0),
        (17.5, 180.0),
    ];
    let yaw = turning(t, 180.0, &schedule, 0.5);
    vec![walker(2.5, y, yaw, yaw, 2.0 * PI * y / 1.3, TALL)]
}
