//! `calibrate --ros --manual`: the technician moves the head by hand (its stiffness off) and
//! lets go at each pose. Images are looked at oldest first once the joint log covers their
//! settling window; one where the head was settled, at a pose at least `min_step_deg` (the
//! head's rotation) from every pose tried so far, is measured. The next plan pose not yet
//! covered is suggested as views come in. Nothing is published: the robot is never commanded.

use std::time::Duration;

use super::{Collector, Event, pose_text};
use crate::error::Result;
use crate::perception::head::{HeadJoints, head_in_base};

/// The angle between the head's orientations at two poses, degrees.
pub fn step_deg(a: HeadJoints, b: HeadJoints) -> f64 {
    head_in_base(a).rotation.angle_to(&head_in_base(b).rotation).to_degrees()
}

/// Whether `j` is at least `min_step_deg` from every pose in `tried`.
pub fn is_new(j: HeadJoints, tried: &[HeadJoints], min_step_deg: f64) -> bool {
    tried.iter().all(|t| step_deg(*t, j) >= min_step_deg)
}

/// The first plan pose that no tried pose covers.
pub fn next_uncovered(plan: &[HeadJoints], tried: &[HeadJoints], min_step_deg: f64) -> Option<usize> {
    plan.iter().position(|p| is_new(*p, tried, min_step_deg))
}

fn instructions(c: &Collector<'_>) -> String {
    let o = c.opts;
    let poses: Vec<String> =
        o.plan.iter().enumerate().map(|(k, j)| format!("  {:>2}. {}", k + 1, pose_text(*j))).collect();
    format!(
        "Move Pepper's head by hand (stiffness off: `ALMotion.setStiffnesses(\"Head\", 0)`, autonomous life off) \
         through poses like these, keeping the tag in view, and let go at each until the head is still (about a second). \
         A view is taken whenever the head has settled at least {:.0} deg from the poses tried so far; {} views are needed.\n{}",
        o.min_step_deg,
        o.views_needed,
        poses.join("\n")
    )
}

pub async fn run(c: &mut Collector<'_>) -> Result<()> {
    let text = instructions(c);
    c.event(Event::Instructions { text });
    let (settling, min_step) = (c.opts.settling, c.opts.min_step_deg);
    let plan = c.opts.plan.clone();
    let mut tried: Vec<HeadJoints> = Vec::new();
    let mut suggested = None;
    let start = std::time::Instant::now();
    while !c.done() {
        if start.elapsed().as_secs_f64() > c.opts.manual_limit_s {
            c.out.timed_out = true;
            let (good, needed) = (c.good(), c.opts.views_needed);
            c.event(Event::TimedOut { minutes: c.opts.manual_limit_s / 60.0, good, needed });
            return Ok(());
        }
        let next = next_uncovered(&plan, &tried, min_step);
        if next != suggested {
            suggested = next;
            if let Some(k) = next {
                c.event(Event::Suggest { yaw_deg: plan[k].yaw.to_degrees(), pitch_deg: plan[k].pitch.to_degrees() });
            }
        }
        if c.stopped() {
            return Ok(());
        }
        c.check_inputs()?;
        let taken = c.inbox().take_image(f64::MIN, settling.window_s);
        let Some((stamp, msg)) = taken else {
            tokio::time::sleep(Duration::from_millis(20)).await;
            continue;
        };
        let settled = c.inbox().settled_at(stamp, settling);
        let Ok(j) = settled else { continue };
        if !j.within_limits(0.02) || !is_new(j, &tried, min_step) {
            continue;
        }
        tried.push(j);
        let label = format!("image at {stamp:.3} s ({})", pose_text(j));
        c.try_view(&label, stamp, &msg, j)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn j(y: f64, p: f64) -> HeadJoints {
        HeadJoints { yaw: y.to_radians(), pitch: p.to_radians() }
    }

    #[test]
    fn a_pose_is_new_when_the_head_turned_far_enough() {
        assert!((step_deg(j(0.0, 0.0), j(12.0, 0.0)) - 12.0).abs() < 1e-9);
        assert!((step_deg(j(10.0, 0.0), j(10.0, -7.0)) - 7.0).abs() < 1e-9);
        let tried = [j(0.0, 0.0), j(12.0, 7.0)];
        assert!(!is_new(j(2.0, 2.0), &tried, 5.0));
        assert!(is_new(j(6.0, 3.0), &tried, 5.0));
        let plan = [j(0.0, 0.0), j(12.0, 6.0), j(24.0, -14.0)];
        assert_eq!(next_uncovered(&plan, &tried, 5.0), Some(2));
        assert_eq!(next_uncovered(&plan[..2], &tried, 5.0), None);
    }
}
