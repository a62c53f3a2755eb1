//! Pose regulation, (28)-(30): drive a unicycle to a goal pose.

use super::angle::{sinc, wrap};
use super::gains::Gains;
use super::types::Facing;
use nalgebra::Vector2;

/// The pose error in the robot's frame, (28): `ε = R(θ)(q_goal − q)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseError {
    /// Along the robot's heading, m.
    pub along_m: f64,
    /// To the robot's left, m.
    pub left_m: f64,
    /// `wrap(θ_goal − θ)`, rad.
    pub heading_rad: f64,
}

/// The error of `from` (position and heading) against a goal, in `from`'s frame.
pub fn pose_error(from: &Facing, goal_position_m: Vector2<f64>, goal_heading_rad: f64) -> PoseError {
    let (from, (c, s)) = (&from.pose, (from.heading_unit.x, from.heading_unit.y));
    let d = goal_position_m - from.position_m;
    PoseError {
        along_m: c * d.x + s * d.y,
        left_m: -s * d.x + c * d.y,
        heading_rad: wrap(goal_heading_rad - from.heading_rad),
    }
}

/// The control of (30):
///
/// ```text
/// v = v_d cos ε_θ + k_x ε_x
/// w = k_y v_d ε_y sinc(ε_θ) + k_θ ε_θ
/// ```
///
/// Returns `(v_mps, w_radps)`.
pub fn regulate(e: &PoseError, feed_forward_mps: f64, gains: &Gains) -> (f64, f64) {
    let (sin, cos) = e.heading_rad.sin_cos();
    let v = feed_forward_mps * cos + gains.k_x * e.along_m;
    let w = gains.k_y * feed_forward_mps * e.left_m * sinc(e.heading_rad, sin) + gains.k_theta * e.heading_rad;
    (v, w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Pose;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn error_is_in_the_robot_frame() {
        let me = Facing::new(Pose::new(1.0, 1.0, FRAC_PI_2));
        let e = pose_error(&me, Vector2::new(1.0, 3.0), 0.0);
        assert!((e.along_m - 2.0).abs() < 1e-12);
        assert!(e.left_m.abs() < 1e-12);
        assert!((e.heading_rad + FRAC_PI_2).abs() < 1e-12);
        let e = pose_error(&me, Vector2::new(0.0, 1.0), FRAC_PI_2);
        assert!(
            (e.left_m - 1.0).abs() < 1e-12,
            "a goal at -x is on the left of a robot facing +y"
        );
    }

    #[test]
    fn zero_error_and_zero_feed_forward_give_zero_command() {
        let e = PoseError {
            along_m: 0.0,
            left_m: 0.0,
            heading_rad: 0.0,
        };
        assert_eq!(regulate(&e, 0.0, &Gains::default()), (0.0, 0.0));
        let (v, w) = regulate(&e, 0.3, &Gains::default());
        assert!(
            (v - 0.3).abs() < 1e-12 && w == 0.0,
            "aligned: drive at the feed-forward speed"
        );
    }
}
