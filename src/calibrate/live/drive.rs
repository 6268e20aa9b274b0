//! `calibrate --ros --drive`: the head commanded through the plan's poses on naoqi_driver's
//! `/joint_angles` (`naoqi_bridge_msgs/JointAnglesWithSpeed`, absolute angles: naoqi_driver
//! calls `ALMotion.setAngles(names, angles, speed)` with it).
//!
//! With fewer views needed than the plan has poses, an evenly spaced subset of the plan is
//! visited first (so that the views still mix yaw and pitch), then the rest while views are
//! missing. Each pose: the command (inside the joints' ranges, re-sent every second in case one was
//! lost), then a wait until `/joint_states` shows the head within the reach tolerance of it;
//! from then, the first image stamped a settling window after that moment whose window the
//! joint log covers and shows steady ([`crate::calibrate::views::settle`]) is measured. A pose
//! not reached, or without a settled image, within the timeout is skipped and said; a head that
//! does not move at all is an error (the robot asleep, or nobody executing the commands).

use std::time::{Duration, Instant};

use roslibrust::ros1::{NodeHandle, Publisher};

use super::{Collector, Event, near, pose_text};
use crate::error::{Error, Result};
use crate::perception::head::{
    HEAD_PITCH_JOINT, HEAD_PITCH_LIMITS_RAD, HEAD_YAW_JOINT, HEAD_YAW_LIMIT_RAD, HeadJoints,
};
use crate::ros::msgs::{naoqi_bridge_msgs::JointAnglesWithSpeed, std_msgs};

/// Targets stay this far inside the joints' stops, radians (1 degree).
pub const LIMIT_MARGIN_RAD: f64 = 0.01745;
/// A lost command is sent again after this long.
const RESEND: Duration = Duration::from_secs(1);
/// A head that moved less than this (radians, either joint) during a pose's timeout did not move.
const STILL_RAD: f64 = 0.0087;

pub async fn advertise(nh: &NodeHandle, topic: &str) -> Result<Publisher<JointAnglesWithSpeed>> {
    nh.advertise::<JointAnglesWithSpeed>(topic, 10, false)
        .await
        .map_err(|e| Error::runtime(format!("advertising {topic}"), e.to_string()))
}

/// `target` moved inside the joints' ranges (by [`LIMIT_MARGIN_RAD`]), and a note when it had to be.
pub fn clamp_to_limits(target: HeadJoints) -> (HeadJoints, Option<String>) {
    let (lo, hi) = HEAD_PITCH_LIMITS_RAD;
    let y = HEAD_YAW_LIMIT_RAD - LIMIT_MARGIN_RAD;
    let clamped = HeadJoints {
        yaw: target.yaw.clamp(-y, y),
        pitch: target.pitch.clamp(lo + LIMIT_MARGIN_RAD, hi - LIMIT_MARGIN_RAD),
    };
    let note = (clamped != target)
        .then(|| format!("{} is beyond the head's range: commanding {}", pose_text(target), pose_text(clamped)));
    (clamped, note)
}

/// The command of absolute head angles at `speed` (a fraction of the joints' top speed).
pub fn command(target: HeadJoints, speed: f64) -> JointAnglesWithSpeed {
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    JointAnglesWithSpeed {
        header: std_msgs::Header {
            seq: 0,
            stamp: roslibrust::codegen::integral_types::Time {
                secs: now.as_secs() as _,
                nsecs: now.subsec_nanos() as _,
            },
            frame_id: String::new(),
        },
        joint_names: vec![HEAD_YAW_JOINT.to_string(), HEAD_PITCH_JOINT.to_string()],
        joint_angles: vec![target.yaw as f32, target.pitch as f32],
        speed: speed.clamp(0.01, 1.0) as f32,
        relative: 0,
    }
}

/// The order the plan's `n` poses are visited in for `needed` views: every `n / needed`-th
/// pose first, then the others, each part in the plan's order.
pub fn visit_order(n: usize, needed: usize) -> Vec<usize> {
    if needed >= n {
        return (0..n).collect();
    }
    let mut first: Vec<usize> = (0..needed).map(|k| k * n / needed).collect();
    first.dedup();
    let rest = (0..n).filter(|i| !first.contains(i));
    first.clone().into_iter().chain(rest).collect()
}

enum Outcome {
    Done,
    Skipped(String),
    Stopped,
}

pub async fn run(c: &mut Collector<'_>, p: &Publisher<JointAnglesWithSpeed>, speed: f64) -> Result<()> {
    let topic = c.opts.topics.joint_angles.clone();
    let start = Instant::now();
    while !p.has_connected_clients() {
        if c.stopped() {
            return Ok(());
        }
        if start.elapsed().as_secs_f64() > c.opts.timeout_s {
            return Err(Error::input(
                &topic,
                format!("nobody subscribes to the head's joint-angle commands within {:.0} s", c.opts.timeout_s),
            )
            .with_hint("start naoqi_driver (it executes /joint_angles), or move the head by hand with --manual"));
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let home = c.inbox().newest_joints().map(|j| j.joints);
    let plan = c.opts.plan.clone();
    for k in visit_order(plan.len(), c.opts.views_needed) {
        if c.done() || c.stopped() {
            break;
        }
        let (target, note) = clamp_to_limits(plan[k]);
        let label = format!("pose {} ({})", k + 1, pose_text(target));
        if let Some(n) = note {
            tracing::warn!("{n}");
        }
        c.event(Event::Pose {
            index: k + 1,
            of: plan.len(),
            yaw_deg: target.yaw.to_degrees(),
            pitch_deg: target.pitch.to_degrees(),
        });
        match pose(c, p, &label, target, speed).await? {
            Outcome::Done => {}
            Outcome::Stopped => break,
            Outcome::Skipped(reason) => {
                c.out.rejected.push((label, reason.clone()));
                c.event(Event::PoseSkipped {
                    index: k + 1,
                    yaw_deg: target.yaw.to_degrees(),
                    pitch_deg: target.pitch.to_degrees(),
                    reason,
                });
            }
        }
    }
    // Back to where the head was (not waited for).
    if let Some(h) = home {
        let _ = p.publish(&command(h, speed)).await;
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    Ok(())
}

/// One pose: command, reach, settle, measure.
async fn pose(
    c: &mut Collector<'_>,
    p: &Publisher<JointAnglesWithSpeed>,
    label: &str,
    target: HeadJoints,
    speed: f64,
) -> Result<Outcome> {
    let (reach, settling) = (c.opts.reach_rad, c.opts.settling);
    let limit = Duration::from_secs_f64(c.opts.timeout_s);
    let begun = Instant::now();
    let from = c.inbox().newest_joints().map(|j| j.joints).unwrap_or_default();
    let mut sent: Option<Instant> = None;
    let mut moved = 0.0f64;
    let mut reached_at: Option<f64> = None;
    let mut why_not: Option<String> = None;
    let mut now_at = from;
    loop {
        if c.stopped() {
            return Ok(Outcome::Stopped);
        }
        c.check_inputs()?;
        if sent.is_none_or(|s| s.elapsed() > RESEND) {
            p.publish(&command(target, speed))
                .await
                .map_err(|e| Error::runtime(format!("publishing on {}", c.opts.topics.joint_angles), e.to_string()))?;
            sent = Some(Instant::now());
        }
        if let Some(newest) = c.inbox().newest_joints() {
            now_at = newest.joints;
            moved = moved.max((now_at.yaw - from.yaw).abs()).max((now_at.pitch - from.pitch).abs());
            if near(now_at, target, reach) {
                reached_at.get_or_insert(newest.stamp);
            } else {
                reached_at = None;
            }
        }
        if let Some(at) = reached_at {
            let w = settling.window_s;
            let taken = c.inbox().take_image(at + w, w);
            if let Some((stamp, msg)) = taken {
                let settled = c.inbox().settled_at(stamp, settling);
                match settled {
                    Ok(j) if near(j, target, reach) => {
                        c.try_view(label, stamp, &msg, j)?;
                        return Ok(Outcome::Done);
                    }
                    Ok(j) => why_not = Some(format!("the head settled at {}, off the command", pose_text(j))),
                    Err(why) => why_not = Some(why),
                }
            }
        }
        if begun.elapsed() > limit {
            let t = c.opts.timeout_s;
            let topic = &c.opts.topics.joint_angles;
            if moved < STILL_RAD && !near(from, target, reach) {
                return Err(Error::runtime(
                    "calibrate --ros --drive",
                    format!(
                        "the head did not move: commanded {} on {topic}, {} still shows {} after {t:.0} s",
                        pose_text(target),
                        c.opts.topics.joint_states,
                        pose_text(now_at)
                    ),
                )
                .with_hint("wake the robot (stiffness on; ALMotion.wakeUp), turn autonomous life off, and check that naoqi_driver runs and subscribes to /joint_angles; or move the head by hand with --manual"));
            }
            let reason = match reached_at {
                None => format!(
                    "not reached within {t:.0} s: the head is at {} (moved {:.1} deg)",
                    pose_text(now_at),
                    moved.to_degrees()
                ),
                Some(_) => format!(
                    "reached, but no settled image within {t:.0} s: {}",
                    why_not.unwrap_or_else(|| {
                        "no image stamped after the head settled (are the camera's and the robot's clocks in step?)"
                            .to_string()
                    })
                ),
            };
            return Ok(Outcome::Skipped(reason));
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_stay_inside_the_head_s_range() {
        let (ok, note) = clamp_to_limits(HeadJoints { yaw: 0.4, pitch: -0.2 });
        assert_eq!((ok, note), (HeadJoints { yaw: 0.4, pitch: -0.2 }, None));
        let (c, note) = clamp_to_limits(HeadJoints { yaw: -3.0, pitch: 1.0 });
        assert!(c.within_limits(0.0) && c.yaw < -2.0 && c.pitch > 0.6, "{c:?}");
        assert!(note.unwrap().contains("beyond the head's range"));
    }

    #[test]
    fn a_partial_plan_is_spread_over_the_whole_plan() {
        assert_eq!(visit_order(5, 9), [0, 1, 2, 3, 4]);
        assert_eq!(
            visit_order(25, 6),
            [0, 4, 8, 12, 16, 20, 1, 2, 3, 5, 6, 7, 9, 10, 11, 13, 14, 15, 17, 18, 19, 21, 22, 23, 24]
        );
        let o = visit_order(25, 24);
        let mut sorted = o.clone();
        sorted.sort();
        assert_eq!(sorted, (0..25).collect::<Vec<_>>());
    }

    #[test]
    fn the_command_names_the_head_joints_in_absolute_angles() {
        let m = command(HeadJoints { yaw: 0.2, pitch: -0.1 }, 3.0);
        assert_eq!(m.joint_names, ["HeadYaw", "HeadPitch"]);
        assert_eq!(m.joint_angles, [0.2f32, -0.1]);
        assert_eq!((m.speed, m.relative), (1.0, 0));
        assert!(m.header.stamp.secs > 0);
    }
}
