//! The human field of view: is the robot inside a person's 120 degree horizontal cone, has the
//! person turned their back to it, and who is the most engaged person.
//!
//! `robot_in_fov` is true when the horizontal angle between the person's gaze direction and
//! the direction from their head to the camera is at most half the field of view (60 degrees).
//! `turned_away` is true when the angle between the torso direction and the direction to the
//! robot exceeds `turned_away_deg` (the robot is behind the person's shoulders). The engaged
//! person is the closest with the robot in their field of view, and stays engaged while the
//! robot stays in their view and no one else is `engaged_margin_m` closer: two people at
//! similar distances do not take turns.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// `[fov]` settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FovParams {
    /// Full horizontal field of view of a person, degrees.
    pub fov_deg: f32,
    /// Torso-to-robot angle above which the person has turned away, degrees.
    pub turned_away_deg: f32,
    /// Someone else must be this much closer to take over as the engaged person, metres.
    pub engaged_margin_m: f32,
}

impl Default for FovParams {
    fn default() -> Self {
        FovParams { fov_deg: 120.0, turned_away_deg: 110.0, engaged_margin_m: 0.5 }
    }
}

impl FovParams {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.fov_deg > 0.0 && self.fov_deg <= 360.0) {
            return Err(format!("fov.fov_deg = {} must be in (0, 360]", self.fov_deg));
        }
        if !(0.0..=180.0).contains(&self.turned_away_deg) {
            return Err(format!("fov.turned_away_deg = {} must be in [0, 180]", self.turned_away_deg));
        }
        if !(self.engaged_margin_m >= 0.0 && self.engaged_margin_m.is_finite()) {
            return Err(format!("fov.engaged_margin_m = {} must not be negative", self.engaged_margin_m));
        }
        Ok(())
    }
}

/// Horizontal angle in degrees (0..=180) between a direction and the vector from `from` to `to`.
pub fn angle_to(dir: Vector2<f32>, from: &Vector3<f32>, to: &Vector3<f32>) -> Option<f32> {
    let v = Vector2::new(to.x - from.x, to.y - from.y);
    if v.norm() < 1e-6 || dir.norm() < 1e-6 {
        return None;
    }
    let cos = (dir.dot(&v) / (dir.norm() * v.norm())).clamp(-1.0, 1.0);
    Some(cos.acos().to_degrees())
}

/// Whether the robot, `view_angle_deg` off the direction a person looks (the [`angle_to`] it
/// from their head), is inside their field of view.
pub fn within_fov(view_angle_deg: f32, params: &FovParams) -> bool {
    view_angle_deg <= params.fov_deg / 2.0
}

/// Whether a torso at `position` facing `torso` has its back to the robot.
pub fn turned_away(
    position: &Vector3<f32>,
    torso: Vector2<f32>,
    robot: &Vector3<f32>,
    params: &FovParams,
) -> Option<bool> {
    angle_to(torso, position, robot).map(|a| a > params.turned_away_deg)
}

/// The engaged person's ID from `(id, robot in their view, distance)` of each person: the
/// current one while the robot stays in their view and no one else is `margin` closer,
/// otherwise the closest with the robot in view.
pub fn engaged_with_hysteresis(
    people: impl Iterator<Item = (u32, bool, f32)>,
    current: Option<u32>,
    margin: f32,
) -> Option<u32> {
    let in_view: Vec<(u32, f32)> = people.filter(|p| p.1).map(|p| (p.0, p.2)).collect();
    let closest = in_view.iter().min_by(|a, b| a.1.total_cmp(&b.1)).copied();
    match (current.and_then(|id| in_view.iter().find(|p| p.0 == id)), closest) {
        (Some(&(id, d)), Some((_, best))) if d <= best + margin => Some(id),
        (_, closest) => closest.map(|p| p.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cone_is_sixty_degrees_each_side() {
        let head = Vector3::new(2.0, 0.0, 1.6);
        let robot = Vector3::zeros();
        let p = FovParams::default();
        let look = |deg: f32| Vector2::new((180.0 - deg).to_radians().cos(), (180.0 - deg).to_radians().sin());
        let robot_in_fov = |head: &Vector3<f32>, gaze, robot: &Vector3<f32>, p: &FovParams| {
            angle_to(gaze, head, robot).map(|a| within_fov(a, p))
        };
        assert_eq!(robot_in_fov(&head, look(0.0), &robot, &p), Some(true));
        assert_eq!(robot_in_fov(&head, look(59.0), &robot, &p), Some(true));
        assert_eq!(robot_in_fov(&head, look(-59.0), &robot, &p), Some(true));
        assert_eq!(robot_in_fov(&head, look(61.0), &robot, &p), Some(false));
        assert_eq!(robot_in_fov(&head, look(180.0), &robot, &p), Some(false));
        // The head height does not matter: the test is horizontal.
        assert_eq!(robot_in_fov(&Vector3::new(2.0, 0.0, 5.0), look(50.0), &robot, &p), Some(true));
    }

    #[test]
    fn back_to_the_robot_is_turned_away() {
        let pos = Vector3::new(2.0, 0.0, 1.0);
        let robot = Vector3::zeros();
        let p = FovParams::default();
        assert_eq!(turned_away(&pos, Vector2::new(1.0, 0.0), &robot, &p), Some(true));
        assert_eq!(turned_away(&pos, Vector2::new(0.0, 1.0), &robot, &p), Some(false)); // profile
        assert_eq!(turned_away(&pos, Vector2::new(-1.0, 0.0), &robot, &p), Some(false));
    }

    #[test]
    fn the_closest_person_looking_at_the_robot_is_engaged_and_stays_so() {
        let people = [(1, false, 1.0), (2, true, 3.0), (3, true, 2.06)];
        assert_eq!(engaged_with_hysteresis(people.into_iter(), None, 0.5), Some(3));
        assert_eq!(engaged_with_hysteresis([(1, false, 1.0)].into_iter(), Some(1), 0.5), None);
        // Two people at similar distances: the engaged one keeps it...
        let similar = [(2, true, 2.3), (3, true, 2.0)];
        assert_eq!(engaged_with_hysteresis(similar.into_iter(), Some(2), 0.5), Some(2));
        // ...until someone is clearly closer, or the engaged one looks away or leaves.
        let closer = [(2, true, 2.6), (3, true, 2.0)];
        assert_eq!(engaged_with_hysteresis(closer.into_iter(), Some(2), 0.5), Some(3));
        let away = [(2, false, 2.0), (3, true, 2.4)];
        assert_eq!(engaged_with_hysteresis(away.into_iter(), Some(2), 0.5), Some(3));
        assert_eq!(engaged_with_hysteresis([(3, true, 2.4)].into_iter(), Some(2), 0.5), Some(3));
    }
}
