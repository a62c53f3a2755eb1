//! The safety layer, **beyond the paper**: the switching rule of (45) alone does not
//! keep bodies apart (in a reference implementation two robots came to 0.25 m centre to
//! centre, less than two Create bodies). After the law, the linear speed is limited so
//! that the robot never closes the gap to an obstacle faster than it could stop before
//! the clearance, and never closes more than the gap within one control period.
//!
//! - Clearance: `2 · body + margin` to another robot, `body + radius + margin` to a
//!   static circle.
//! - Another robot may be closing too, so each robot takes only half of the gap to it.
//! - The closing speed counts the heading's turn during the period: with `φ` the angle
//!   between the direction of travel and the obstacle, the worst case over the period is
//!   `|v| cos(max(0, φ − |w| T))` when the robot turns toward the obstacle, `|v| cos φ`
//!   when it turns away.
//! - Travel within [`TANGENT_DEADBAND_RAD`] of square to the obstacle does not count as
//!   closing: a straight line at `φ ≥ 85°` passes the centre at no less than
//!   `d · sin 85° ≈ 0.996 d` (1.5 mm at the Create clearance), which the margin absorbs.
//!   Without it, a robot stopped at the clearance and turning to pass tangentially
//!   approaches 90° only asymptotically and stays blocked.
//! - Allowed closing speed: `min(√(2 a g), g / T)` for a share `g` of the gap, 0 once
//!   the gap is gone. Turning in place is never limited, so a blocked robot can always
//!   turn away.

use super::gains::Gains;
use super::types::{Facing, Obstacle, ObstacleKind};
use nalgebra::Vector2;

/// How far from square to the obstacle travel may point and still not count as
/// closing, rad (5 degrees).
pub const TANGENT_DEADBAND_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// The fastest the robot may close a share `gap_m` of a gap and still stop in time,
/// m/s: `min(√(2 a g), g / T)`, 0 once the gap is gone.
pub fn allowed_closing_mps(gap_m: f64, gains: &Gains, period_s: f64) -> f64 {
    if gap_m <= 0.0 {
        0.0
    } else {
        (2.0 * gains.max_decel_mps2 * gap_m).sqrt().min(gap_m / period_s)
    }
}

/// The smallest angle between the direction of travel and `towards` over a period in
/// which the heading turns by `turn_rad`, rad in [0, π]: the angle now, less the turn
/// when the robot turns towards it.
pub fn worst_angle_rad(travel: Vector2<f64>, towards: Vector2<f64>, turn_rad: f64) -> f64 {
    let angle_now = travel.perp(&towards).atan2(travel.dot(&towards));
    if angle_now * turn_rad > 0.0 {
        (angle_now.abs() - turn_rad.abs()).max(0.0)
    } else {
        angle_now.abs()
    }
}

/// Limits `v_mps` for the obstacles around `me`; returns the limited speed (same sign,
/// never larger in magnitude).
pub fn limit_speed(me: &Facing, v_mps: f64, w_radps: f64, obstacles: &[Obstacle], gains: &Gains, period_s: f64) -> f64 {
    let (heading, me) = (me.heading_unit, &me.pose);
    if v_mps == 0.0 || !v_mps.is_finite() {
        return 0.0;
    }
    let travel = heading * v_mps.signum();
    let turn_rad = w_radps * period_s;
    let mut speed = v_mps.abs();
    for o in obstacles {
        let to_obstacle = o.centre_m - me.position_m;
        let centre_distance = to_obstacle.norm();
        let (clearance, share) = match o.kind {
            ObstacleKind::Robot => (2.0 * gains.body_radius_m + gains.safety_margin_m, 0.5),
            ObstacleKind::Static => (gains.body_radius_m + o.radius_m + gains.safety_margin_m, 1.0),
        };
        let gap = (centre_distance - clearance) * share;
        if !gap.is_finite() {
            continue;
        }
        if centre_distance < 1e-12 {
            speed = 0.0;
            continue;
        }
        // Dividing by the cosine only raises the bound: a gap that allows the speed head
        // on allows it at any angle, and needs no angle.
        let allowed_mps = allowed_closing_mps(gap, gains, period_s);
        if allowed_mps >= speed {
            continue;
        }
        let worst_angle = worst_angle_rad(travel, to_obstacle, turn_rad);
        if worst_angle >= std::f64::consts::FRAC_PI_2 - TANGENT_DEADBAND_RAD {
            continue;
        }
        speed = speed.min(allowed_mps / worst_angle.cos());
    }
    speed * v_mps.signum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Pose;

    #[test]
    fn slows_down_in_front_of_a_robot_and_stops_at_the_clearance() {
        let g = Gains::default();
        let me = Facing::new(Pose::new(0.0, 0.0, 0.0));
        let far = [Obstacle::robot(Vector2::new(5.0, 0.0), Vector2::zeros())];
        assert_eq!(limit_speed(&me, 0.3, 0.0, &far, &g, 0.1), 0.3);
        let near = [Obstacle::robot(Vector2::new(0.45, 0.0), Vector2::zeros())];
        let v = limit_speed(&me, 0.3, 0.0, &near, &g, 0.1);
        assert!(v < 0.3 && v > 0.0, "{v}");
        let touching = [Obstacle::robot(Vector2::new(0.38, 0.0), Vector2::zeros())];
        assert_eq!(limit_speed(&me, 0.3, 0.0, &touching, &g, 0.1), 0.0);
        assert_eq!(
            limit_speed(&me, -0.3, 0.0, &touching, &g, 0.1),
            -0.3,
            "backing away is free"
        );
    }

    #[test]
    fn the_limit_bounds_the_closing_speed_at_any_angle() {
        let g = Gains::default();
        let me = Facing::new(Pose::new(0.0, 0.0, 0.0));
        for deg in [0.0f64, 30.0, 60.0, 80.0] {
            let a = deg.to_radians();
            let d = 0.4;
            let o = [Obstacle::robot(
                Vector2::new(d * a.cos(), d * a.sin()),
                Vector2::zeros(),
            )];
            let v = limit_speed(&me, 0.5, 0.0, &o, &g, 0.1);
            let share = (d - 0.39) / 2.0;
            let bound = (2.0 * g.max_decel_mps2 * share).sqrt().min(share / 0.1);
            assert!(
                v * a.cos() <= bound + 1e-12,
                "{deg} deg: closing {} over {bound}",
                v * a.cos()
            );
        }
    }

    #[test]
    fn never_limits_motion_away_or_turning() {
        let g = Gains::default();
        let me = Facing::new(Pose::new(0.0, 0.0, 0.0));
        let behind = [Obstacle::robot(Vector2::new(-0.36, 0.0), Vector2::zeros())];
        assert_eq!(limit_speed(&me, 0.4, 0.0, &behind, &g, 0.1), 0.4);
        assert_eq!(limit_speed(&me, 0.0, 2.0, &behind, &g, 0.1), 0.0);
    }

    #[test]
    fn a_turn_toward_the_obstacle_counts() {
        let g = Gains::default();
        let me = Facing::new(Pose::new(0.0, 0.0, 0.0));
        let side = [Obstacle::robot(Vector2::new(0.0, 0.38), Vector2::zeros())];
        assert_eq!(
            limit_speed(&me, 0.3, 0.0, &side, &g, 0.1),
            0.3,
            "square to it: not closing"
        );
        assert_eq!(
            limit_speed(&me, 0.3, 3.0, &side, &g, 0.1),
            0.0,
            "turning into it: closing"
        );
        assert_eq!(
            limit_speed(&me, 0.3, -3.0, &side, &g, 0.1),
            0.3,
            "turning away from it: free"
        );
        let nearly_square = [Obstacle::robot(Vector2::new(0.38 * 0.06, 0.38), Vector2::zeros())];
        assert_eq!(
            limit_speed(&me, 0.3, 0.0, &nearly_square, &g, 0.1),
            0.3,
            "within the tangent deadband"
        );
    }
}
