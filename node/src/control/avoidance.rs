//! Collision avoidance, (41)-(50): the temporary goal `q_ic` and the switch `γ`.
//!
//! Obstacles are every other robot this node hears of (not only graph neighbours) and
//! the static circles of the environment; the nearest one within the sensing radius `R`
//! counts. For a circle, `p_o` is the point of its boundary nearest the robot.
//!
//! ```text
//! p_io = p_i − p_o                              (41), from obstacle to robot
//! θ_io = atan2(−p_io.y, −p_io.x)                (42), bearing of the obstacle
//! θ̃_io = wrap(θ_i − θ_io)                       (43)
//! γ = 1  iff  |θ̃_io| < π/2  and  ‖p_io‖ ≤ min(R, r / sin|θ̃_io|)      (45)
//! ```
//!
//! `γ = 1` means the robot's straight path passes within `r` of the obstacle ahead.
//! The avoidance vector `p_io⊥` is perpendicular to `p_io` (46), on the side of the
//! attractive vector `p_ia` (47) (on the side of the heading when `p_ia` is square to
//! both), of length [`Gains::avoidance_vector_length_m`] `> r` (Assumption 3.2).
//!
//! **Decision (frames):** `q_ic = (p_i + p_io⊥, atan2(p_io⊥))` is a real-world pose,
//! so the error in avoidance mode is taken against the robot's real pose `q_i`, not the
//! virtual `q_i*` that (51) writes (that would offset the goal by `o_i`).

use super::angle::wrap;
use super::gains::Gains;
use super::types::{Obstacle, Pose};
use nalgebra::Vector2;

/// The temporary avoidance goal `q_ic` of (48), world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AvoidanceGoal {
    /// `p_ic`, m.
    pub position_m: Vector2<f64>,
    /// `θ_ic`, rad.
    pub heading_rad: f64,
}

/// `p_io` of (41) for the nearest obstacle within `R`, or `None` if none is that close.
/// Ties in distance go to the obstacle with the smaller centre `(x, y)`, so the choice
/// does not depend on the obstacles' order.
pub fn nearest_obstacle(me: &Pose, obstacles: &[Obstacle], sensing_radius_m: f64) -> Option<Vector2<f64>> {
    let mut best: Option<(f64, Vector2<f64>, Vector2<f64>)> = None;
    for o in obstacles {
        let from_centre = me.position_m - o.centre_m;
        let centre_distance = from_centre.norm();
        let distance = (centre_distance - o.radius_m).max(0.0);
        if !distance.is_finite() || distance > sensing_radius_m {
            continue;
        }
        let p_io = if centre_distance > 1e-9 {
            from_centre * (distance / centre_distance)
        } else {
            Vector2::zeros()
        };
        let better = match best {
            None => true,
            Some((d, _, c)) => {
                distance < d || (distance == d && (o.centre_m.x, o.centre_m.y) < (c.x, c.y))
            }
        };
        if better {
            best = Some((distance, p_io, o.centre_m));
        }
    }
    best.map(|(_, p_io, _)| p_io)
}

/// The avoidance goal when `γ = 1` for the nearest obstacle, else `None`.
///
/// `attractive_m` is `p_ia = p_id − p_i*` (44); zero when the robot has no neighbours.
pub fn avoidance_goal(
    me: &Pose,
    attractive_m: Vector2<f64>,
    obstacles: &[Obstacle],
    gains: &Gains,
) -> Option<AvoidanceGoal> {
    let p_io = nearest_obstacle(me, obstacles, gains.sensing_radius_m)?;
    let distance = p_io.norm();
    let heading = me.heading_unit();
    // A robot sitting on the obstacle's boundary (or centre) treats it as dead ahead.
    let p_io = if distance > 1e-9 { p_io } else { -heading * 1e-9 };
    let bearing_rad = (-p_io.y).atan2(-p_io.x);
    let relative_rad = wrap(me.heading_rad - bearing_rad).abs();
    let ahead = relative_rad < std::f64::consts::FRAC_PI_2;
    let passes_within_r = distance * relative_rad.sin() <= gains.avoidance_radius_m;
    if !(ahead && passes_within_r && distance <= gains.sensing_radius_m) {
        return None;
    }
    let mut perp = Vector2::new(-p_io.y, p_io.x).normalize();
    let side = attractive_m.dot(&perp);
    if side < 0.0 || (side.abs() < 1e-12 && heading.dot(&perp) < 0.0) {
        perp = -perp;
    }
    let p_perp = perp * gains.avoidance_vector_length_m;
    Some(AvoidanceGoal { position_m: me.position_m + p_perp, heading_rad: p_perp.y.atan2(p_perp.x) })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> Gains {
        Gains { sensing_radius_m: 2.0, avoidance_radius_m: 0.5, ..Gains::default() }
    }

    #[test]
    fn obstacle_dead_ahead_triggers_and_goal_is_on_the_attractive_side() {
        let me = Pose::new(0.0, 0.0, 0.0);
        let obstacles = [Obstacle::robot(Vector2::new(1.0, 0.0))];
        let goal = avoidance_goal(&me, Vector2::new(1.0, 0.2), &obstacles, &gains()).unwrap();
        assert!(goal.position_m.y > 0.0, "p_ia points left, so the detour goes left");
        assert!(goal.position_m.x.abs() < 1e-12, "perpendicular to p_io");
        assert!((goal.position_m.norm() - 0.75).abs() < 1e-12);
        let goal = avoidance_goal(&me, Vector2::new(1.0, -0.2), &obstacles, &gains()).unwrap();
        assert!(goal.position_m.y < 0.0);
    }

    #[test]
    fn obstacles_behind_beside_or_far_do_not_trigger() {
        let me = Pose::new(0.0, 0.0, 0.0);
        let g = gains();
        let behind = [Obstacle::robot(Vector2::new(-1.0, 0.0))];
        assert!(avoidance_goal(&me, Vector2::zeros(), &behind, &g).is_none());
        // Ahead-left but the straight path passes 0.6 m > r from it.
        let beside = [Obstacle::robot(Vector2::new(1.0, 0.6))];
        assert!(avoidance_goal(&me, Vector2::zeros(), &beside, &g).is_none());
        let far = [Obstacle::robot(Vector2::new(2.5, 0.0))];
        assert!(avoidance_goal(&me, Vector2::zeros(), &far, &g).is_none());
    }

    #[test]
    fn static_circles_count_from_their_boundary() {
        let me = Pose::new(0.0, 0.0, 0.0);
        let circle = [Obstacle::circle(Vector2::new(3.0, 0.0), 1.5)];
        let p_io = nearest_obstacle(&me, &circle, 2.0).unwrap();
        assert!((p_io - Vector2::new(-1.5, 0.0)).norm() < 1e-12);
        assert!(avoidance_goal(&me, Vector2::zeros(), &circle, &gains()).is_some());
    }

    #[test]
    fn nearest_obstacle_ignores_order() {
        let me = Pose::new(0.0, 0.0, 0.0);
        let a = Obstacle::robot(Vector2::new(1.0, 0.0));
        let b = Obstacle::robot(Vector2::new(0.0, 1.0));
        assert_eq!(nearest_obstacle(&me, &[a, b], 2.0), nearest_obstacle(&me, &[b, a], 2.0));
    }
}
