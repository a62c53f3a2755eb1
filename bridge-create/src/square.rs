//! A square by odometry: the classic check of a robot's odometry (drive a square, see
//! how far from the start it ends). [`SquarePilot`] turns an odometry pose into
//! `(v, w)`: for each corner in turn it turns in place to face it, then drives to it
//! steering at it; at the last corner it turns back to the start heading.

use crate::odometry::OdomPose;
use std::f64::consts::PI;

/// Counter-clockwise square of side `side_m`, starting at the pose where it is built.
#[derive(Debug, Clone)]
pub struct SquarePilot {
    corners: [(f64, f64); 4],
    start_heading_rad: f64,
    speed_mps: f64,
    turn_radps: f64,
    leg: usize,
    driving: bool,
}

/// Facing within this, rad, ends a turn (0.5°).
const FACING_RAD: f64 = 0.5 * PI / 180.0;
/// Within this of a corner, m, the leg ends.
const ARRIVED_M: f64 = 0.003;

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

impl SquarePilot {
    /// A square of `side_m` from `start`, driven at up to `speed_mps` and turned at up
    /// to `turn_radps`.
    pub fn new(start: OdomPose, side_m: f64, speed_mps: f64, turn_radps: f64) -> Self {
        let (c, s) = (start.theta_rad.cos(), start.theta_rad.sin());
        let at = |f: f64, l: f64| (start.x_m + f * c - l * s, start.y_m + f * s + l * c);
        Self {
            corners: [at(side_m, 0.0), at(side_m, side_m), at(0.0, side_m), at(0.0, 0.0)],
            start_heading_rad: start.theta_rad,
            speed_mps,
            turn_radps,
            leg: 0,
            driving: false,
        }
    }

    fn turn_to(&self, heading_err_rad: f64) -> (f64, f64) {
        let w = (3.0 * heading_err_rad).clamp(-self.turn_radps, self.turn_radps);
        // A floor on the turn rate, so the last fraction of a degree does not take long.
        (0.0, w.signum() * w.abs().max(0.05))
    }

    /// The command for pose `p`, or `None` when the square is done.
    pub fn step(&mut self, p: OdomPose) -> Option<(f64, f64)> {
        loop {
            let Some(&(gx, gy)) = self.corners.get(self.leg) else {
                let err = wrap(self.start_heading_rad - p.theta_rad);
                return (err.abs() > FACING_RAD).then(|| self.turn_to(err));
            };
            let (dx, dy) = (gx - p.x_m, gy - p.y_m);
            let dist = dx.hypot(dy);
            let err = wrap(dy.atan2(dx) - p.theta_rad);
            if !self.driving {
                if dist < ARRIVED_M {
                    self.leg += 1;
                    continue;
                }
                if err.abs() > FACING_RAD {
                    return Some(self.turn_to(err));
                }
                self.driving = true;
            }
            // Arrived, or passed the corner (it is behind).
            if dist < ARRIVED_M || err.abs() > 0.5 * PI {
                self.driving = false;
                self.leg += 1;
                continue;
            }
            let v = self.speed_mps.min(1.5 * dist + 0.02);
            return Some((v, (2.0 * err).clamp(-self.turn_radps, self.turn_radps)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ideal_unicycle_ends_where_it_started() {
        let start = OdomPose {
            x_m: 0.3,
            y_m: -0.2,
            theta_rad: 0.4,
        };
        let mut p = start;
        let mut pilot = SquarePilot::new(start, 1.0, 0.2, 1.0);
        let (dt, mut t, mut max_x) = (0.015, 0.0, f64::MIN);
        while let Some((v, w)) = pilot.step(p) {
            p.advance(v * dt, w * dt);
            max_x = max_x.max(p.x_m);
            t += dt;
            assert!(t < 120.0, "the square must end");
        }
        assert!((p.x_m - start.x_m).hypot(p.y_m - start.y_m) < 0.01, "{p:?}");
        assert!(wrap(p.theta_rad - start.theta_rad).abs() < 0.01, "{p:?}");
        assert!(max_x > start.x_m + 0.8, "it drove a square, not on the spot: {max_x}");
    }
}
