//! Smooth commands, **beyond the paper**: the law's `(v, w)` may jump from one tick to
//! the next (a mode switch, a new avoidance goal, a neighbour appearing), and on a
//! differential drive a jump of `w` is both wheels reversing. After the law and the
//! wheel saturation, each component moves from the last command towards the new one by
//! at most its acceleration limit times the control period
//! ([`DriveLimits::max_accel_mps2`], [`DriveLimits::max_turn_accel_radps2`]).
//!
//! Braking stays immediate: the caller passes the linear speed the
//! [`super::safety`] layer allows for the smoothed command, and a smaller one wins over
//! the limit, so a robot never closes on an obstacle faster than the safety layer
//! allows because it was slow to brake.

use super::gains::DriveLimits;
use super::types::Command;

/// `target` reached from `last` within the drive's acceleration limits over
/// `period_s`; the mode is `target`'s.
pub fn limit_rate(last: &Command, target: &Command, drive: &DriveLimits, period_s: f64) -> Command {
    let step = |from: f64, to: f64, limit: f64| {
        let max_step = limit * period_s;
        from + (to - from).clamp(-max_step, max_step)
    };
    Command {
        v_mps: step(last.v_mps, target.v_mps, drive.max_accel_mps2),
        w_radps: step(last.w_radps, target.w_radps, drive.max_turn_accel_radps2),
        mode: target.mode,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Mode;

    fn cmd(v_mps: f64, w_radps: f64) -> Command {
        Command {
            v_mps,
            w_radps,
            mode: Mode::Formation,
        }
    }

    #[test]
    fn each_component_moves_by_at_most_its_limit() {
        let drive = DriveLimits::default();
        let c = limit_rate(&cmd(0.0, 2.0), &cmd(0.4, -3.0), &drive, 0.1);
        assert!((c.v_mps - drive.max_accel_mps2 * 0.1).abs() < 1e-12);
        assert!((c.w_radps - (2.0 - drive.max_turn_accel_radps2 * 0.1)).abs() < 1e-12);
        let near = limit_rate(&cmd(0.3, 0.0), &cmd(0.32, 0.1), &drive, 0.1);
        assert_eq!((near.v_mps, near.w_radps), (0.32, 0.1), "within the limits: as asked");
    }
}
