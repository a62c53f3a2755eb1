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
//! - Once the bump has started, a neighbour's speed apart by `κ` again, or a position
//!   error of at least `ε_reform` ([`Gains::reform_tolerance_m`], above `ε_tol`), sends
//!   the robot back to the peak; a later settling starts a new bump.
//! - No neighbours: the timer is left as it is (the robot holds; see [`super::law`]).
//!
//! Why the tolerance: with `v_d = 0` the law cannot remove lateral error (no smooth
//! time-invariant feedback stabilises a unicycle to a point), so `v_d` must not die
//! before the formation has formed. Taken literally, (31) starts the bump as soon as
//! speeds agree and leaves the formation error at about 0.7 m.
//!
//! **Decision (a fleet that stops, beyond the design page, which compared speeds with
//! the robot's own speed now and cancelled the bump at `ε_tol`):** a neighbour's state
//! is up to a neighbour timeout old. While the bump falls (up to 0.2 m/s per second
//! with the defaults) an old speed differs from the robot's speed now by more than `κ`,
//! and an old position moves the reference by more than `ε_tol`; either cancelled the
//! bump, the robot's jump back to the peak unsettled its neighbours, and the fleet never
//! stopped: 4 robots under 30 % state loss drove on at 0.37 m/s, formed, for the whole
//! of an 80 s lockstep run. A robot that lost every neighbour for a moment (a cut link)
//! also had its timer reset, so it came back to a fresh bump from the peak, at 0.37 m/s
//! among formed neighbours. So a neighbour's speed is compared with the robot's own
//! speed when that state was heard
//! ([`super::types::Neighbour::own_speed_when_heard_mps`]), a robot without neighbours
//! keeps its timer, and a started bump is cancelled by position only at `ε_reform`
//! (0.1 m by default). With these, the same run comes to rest about 13 s after it
//! converged, and the paper's scenarios still converge (fig4, fig7, fig12 at 35.2,
//! 28.2 and 10.7 s).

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

/// How far the robot is from formed on one tick, against its neighbours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// The robot's own position error `‖p_id − p_i*‖`, m.
    pub position_error_m: f64,
    /// The largest difference between a neighbour's last commanded linear speed and
    /// the robot's own when that state was heard, m/s.
    pub speed_gap_mps: f64,
}

impl FeedForward {
    /// `v_d` at `t_s`, m/s, updating the timer with the robot's progress (`None`: no
    /// neighbours, the timer is kept).
    pub fn speed_mps(&mut self, progress: Option<Progress>, t_s: f64, gains: &Gains) -> f64 {
        match (progress, self.bump_started_s) {
            (Some(p), Some(_))
                if p.speed_gap_mps >= gains.kappa_mps || p.position_error_m >= gains.reform_tolerance_m =>
            {
                self.bump_started_s = None
            }
            (Some(p), None) if p.speed_gap_mps < gains.kappa_mps && p.position_error_m < gains.formed_tolerance_m => {
                self.bump_started_s = Some(t_s)
            }
            _ => {}
        }
        match self.bump_started_s {
            Some(t0) => gains.k_0_mps * bump(t_s - t0, gains),
            None => gains.peak_feed_forward_mps(),
        }
    }

    /// When the current bump started, if one is running or has run out.
    pub fn bump_started_s(&self) -> Option<f64> {
        self.bump_started_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn progress(position_error_m: f64, speeds_agree: bool) -> Option<Progress> {
        Some(Progress {
            position_error_m,
            speed_gap_mps: if speeds_agree { 0.0 } else { 1.0 },
        })
    }

    #[test]
    fn peak_until_settled_then_smooth_decay_to_zero() {
        let g = Gains::default();
        let mut ff = FeedForward::default();
        let peak = g.peak_feed_forward_mps();
        assert_eq!(ff.speed_mps(progress(0.5, true), 0.0, &g), peak, "far: the peak");
        assert_eq!(
            ff.speed_mps(progress(0.01, false), 0.5, &g),
            peak,
            "speeds apart: the peak"
        );
        assert_eq!(ff.bump_started_s(), None);
        assert_eq!(
            ff.speed_mps(progress(0.01, true), 1.0, &g),
            peak,
            "the bump starts at its peak"
        );
        let mut last = peak;
        let mut t = 1.0;
        while t < 1.0 + g.bump_duration_s {
            let v = ff.speed_mps(progress(0.01, true), t, &g);
            assert!(v <= last + 1e-15 && v >= 0.0);
            last = v;
            t += 0.05;
        }
        assert_eq!(ff.speed_mps(progress(0.01, true), 1.0 + g.bump_duration_s, &g), 0.0);
        assert_eq!(ff.bump_started_s(), Some(1.0));
    }

    #[test]
    fn a_started_bump_survives_lost_neighbours_and_small_errors_but_not_a_disturbance() {
        let g = Gains::default();
        let mut ff = FeedForward::default();
        ff.speed_mps(progress(0.0, true), 0.0, &g);
        assert_eq!(ff.speed_mps(None, 2.5, &g), g.k_0_mps * bump(2.5, &g), "no neighbours");
        let within = 0.9 * g.reform_tolerance_m;
        assert!(within > g.formed_tolerance_m);
        assert_eq!(ff.speed_mps(progress(within, true), 9.0, &g), 0.0, "formed and stopped");
        assert_eq!(ff.bump_started_s(), Some(0.0));
        let peak = g.peak_feed_forward_mps();
        assert_eq!(
            ff.speed_mps(progress(g.reform_tolerance_m, true), 10.0, &g),
            peak,
            "disturbed"
        );
        assert_eq!(ff.bump_started_s(), None);
        assert_eq!(ff.speed_mps(progress(0.01, true), 11.0, &g), peak, "a new bump starts");
        assert_eq!(ff.bump_started_s(), Some(11.0));
        assert_eq!(ff.speed_mps(progress(0.0, false), 12.0, &g), peak, "speeds apart again");
        assert_eq!(ff.bump_started_s(), None);
    }

    #[test]
    fn without_neighbours_before_a_bump_the_peak_holds() {
        let g = Gains::default();
        let mut ff = FeedForward::default();
        assert_eq!(ff.speed_mps(None, 0.0, &g), g.peak_feed_forward_mps());
        assert_eq!(ff.bump_started_s(), None);
    }
}
