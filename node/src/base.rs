//! The robot base behind the node: something that takes `(v, w)` and reports a pose.
//! The simulator's unicycle ([`SimBase`]) and the iRobot Create bridge both implement
//! [`Base`], so the same node code runs on either.

use crate::clock::Clock;
use crate::control::Pose;
use crate::control::angle::wrap;
use nalgebra::Vector2;
use std::sync::{Arc, Mutex};

/// A drivable robot base.
pub trait Base: Send {
    /// Commands a linear and angular speed, held until the next command.
    fn command(&mut self, v_mps: f64, w_radps: f64);
    /// The base's own estimate of its pose (odometry), if it has one now.
    fn pose(&mut self) -> Option<Pose>;
}

/// Advances `pose` by `dt_s` under a constant `(v, w)`, integrating the unicycle (23)
/// exactly (an arc, or a straight line when `w` is zero).
pub fn integrate_unicycle(pose: &mut Pose, v_mps: f64, w_radps: f64, dt_s: f64) {
    let heading_unit = pose.heading_unit();
    integrate_unicycle_from(pose, heading_unit, v_mps, w_radps, dt_s);
}

/// [`integrate_unicycle`] for a pose whose heading's unit vector `(cos θ, sin θ)` is
/// known already (a peer's is worked out once, when its state is taken in or, in
/// lockstep, by its sender, `crate::core::TypedState`, and serves for the peer's body
/// as an obstacle too).
pub fn integrate_unicycle_from(pose: &mut Pose, heading_unit: Vector2<f64>, v_mps: f64, w_radps: f64, dt_s: f64) {
    let th = pose.heading_rad;
    let dth = w_radps * dt_s;
    let (cos_start, sin_start) = (heading_unit.x, heading_unit.y);
    if dth.abs() < 1e-9 {
        pose.position_m.x += v_mps * dt_s * cos_start;
        pose.position_m.y += v_mps * dt_s * sin_start;
    } else {
        let r = v_mps / w_radps;
        let (sin_end, cos_end) = (th + dth).sin_cos();
        pose.position_m.x += r * (sin_end - sin_start);
        pose.position_m.y -= r * (cos_end - cos_start);
    }
    pose.heading_rad = wrap(th + dth);
}

#[derive(Debug, Clone, Copy)]
struct Body {
    pose: Pose,
    v_mps: f64,
    w_radps: f64,
    at_s: f64,
}

/// A simulated unicycle that moves on a clock: its pose is integrated exactly from the
/// last command over the time that has passed. Clones share the same body, so a
/// simulator can watch the true pose of a robot whose node owns the base.
#[derive(Clone)]
pub struct SimBase<C: Clock> {
    clock: C,
    body: Arc<Mutex<Body>>,
}

impl<C: Clock> SimBase<C> {
    /// A unicycle standing at `start` now.
    pub fn new(clock: C, start: Pose) -> Self {
        let at_s = clock.now_s();
        Self {
            clock,
            body: Arc::new(Mutex::new(Body {
                pose: start,
                v_mps: 0.0,
                w_radps: 0.0,
                at_s,
            })),
        }
    }

    fn advance(&self) -> Body {
        let now_s = self.clock.now_s();
        let mut b = self.body.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        let dt_s = now_s - b.at_s;
        if dt_s > 0.0 {
            let (v, w) = (b.v_mps, b.w_radps);
            integrate_unicycle(&mut b.pose, v, w, dt_s);
            b.at_s = now_s;
        }
        *b
    }

    /// The true pose now.
    pub fn true_pose(&self) -> Pose {
        self.advance().pose
    }

    /// The command being held now: `(v_mps, w_radps)`.
    pub fn held_command(&self) -> (f64, f64) {
        let b = self.advance();
        (b.v_mps, b.w_radps)
    }
}

impl<C: Clock> Base for SimBase<C> {
    fn command(&mut self, v_mps: f64, w_radps: f64) {
        self.advance();
        let mut b = self.body.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        let finite = v_mps.is_finite() && w_radps.is_finite();
        b.v_mps = if finite { v_mps } else { 0.0 };
        b.w_radps = if finite { w_radps } else { 0.0 };
    }

    fn pose(&mut self) -> Option<Pose> {
        Some(self.true_pose())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;
    use std::f64::consts::PI;

    #[test]
    fn a_quarter_circle_ends_where_geometry_says() {
        let mut p = Pose::new(0.0, 0.0, 0.0);
        integrate_unicycle(&mut p, 1.0, 1.0, PI / 2.0);
        assert!((p.position_m.x - 1.0).abs() < 1e-12 && (p.position_m.y - 1.0).abs() < 1e-12);
        assert!((p.heading_rad - PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn straight_line_and_turn_in_place() {
        let mut p = Pose::new(0.0, 0.0, PI / 2.0);
        integrate_unicycle(&mut p, 2.0, 0.0, 0.5);
        assert!(p.position_m.x.abs() < 1e-12 && (p.position_m.y - 1.0).abs() < 1e-12);
        integrate_unicycle(&mut p, 0.0, PI, 1.0);
        assert!((p.heading_rad + PI / 2.0).abs() < 1e-12 && (p.position_m.y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn sim_base_moves_with_its_clock() {
        let clock = ManualClock::new();
        let mut base = SimBase::new(clock.clone(), Pose::new(0.0, 0.0, 0.0));
        base.command(0.5, 0.0);
        clock.advance(2.0);
        let p = base.pose().unwrap();
        assert!((p.position_m.x - 1.0).abs() < 1e-9);
        base.command(f64::NAN, 1.0);
        assert_eq!(base.held_command(), (0.0, 0.0), "a non-finite command stops the base");
    }
}
