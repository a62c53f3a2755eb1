//! The feed-forward speed `v_d` of (31)-(32).
//!
//! **Decision (the paper's (31) is ambiguous):** the bump starts only when the robot is
//! *settled*: every neighbour's last commanded linear speed is within `κ` of this
//! robot's, **and** the robot's own position error `‖p_id − p_i*‖` is below
//! `ε_tol` ([`Gains::formed_tolerance_m`]).
//!
//! - Not settled: `v_d = k_0 e^{−τ}` (the bump's peak), so the group drives forward
//!   while it forms.
//! - Settled from `t_0` on: `v_d = k_0 σ(t)`, `σ(t) = exp(−τ / (1 − ((t − t_0)/n)²))`
//!   for `t_0 ≤ t < t_0 + n`, else 0: `v_d` falls smoothly from the peak to 0 in `n`
//!   seconds.
//! - Unsettled again: back to the peak; a later settling starts a new bump.
//!
//! Why the tolerance: with `v_d = 0` the law cannot remove lateral error (no smooth
//! time-invariant feedback stabilises a unicycle to a point), so `v_d` must not die
//! before the formation has formed. Taken literally, (31) starts the bump as soon as
//! speeds agree and leaves the formation error at about 0.7 m.

use super::gains::Gains;

/// The bump timer: the one piece of state the law keeps between ticks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FeedForward {
    bump_started_s: Option<f64>,
}

/// The bump `σ` of (32) at `s = t − t_0` seconds after it started, for `k_0 = 1`.
pub fn bump(s: f64, gains: &Gains) -> f64 {
    let n = gains.bump_duration_s;
    if !(0.0..n).contains(&s) {
        return 0.0;
    }
    let u = s / n;
    (-gains.tau / (1.0 - u * u)).exp()
}

impl FeedForward {
    /// `v_d` at `t_s`, m/s, updating the timer with whether the robot is settled.
    pub fn speed_mps(&mut self, settled: bool, t_s: f64, gains: &Gains) -> f64 {
        if !settled {
            self.bump_started_s = None;
            return gains.peak_feed_forward_mps();
        }
        let t0 = *self.bump_started_s.get_or_insert(t_s);
        gains.k_0_mps * bump(t_s - t0, gains)
    }

    /// When the current bump started, if one is running or has run out.
    pub fn bump_started_s(&self) -> Option<f64> {
        self.bump_started_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_until_settled_then_smooth_decay_to_zero() {
        let g = Gains::default();
        let mut ff = FeedForward::default();
        let peak = g.peak_feed_forward_mps();
        assert_eq!(ff.speed_mps(false, 0.0, &g), peak);
        assert_eq!(ff.speed_mps(true, 1.0, &g), peak, "the bump starts at its peak");
        let mut last = peak;
        let mut t = 1.0;
        while t < 1.0 + g.bump_duration_s {
            let v = ff.speed_mps(true, t, &g);
            assert!(v <= last + 1e-15 && v >= 0.0);
            last = v;
            t += 0.05;
        }
        assert_eq!(ff.speed_mps(true, 1.0 + g.bump_duration_s, &g), 0.0);
        assert_eq!(ff.speed_mps(false, 9.0, &g), peak, "unsettled again: back to the peak");
        assert_eq!(ff.speed_mps(true, 10.0, &g), peak, "a new bump starts");
        assert_eq!(ff.bump_started_s(), Some(10.0));
    }
}
