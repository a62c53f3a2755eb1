//! The feed-forward speed `v_d` of (31)-(32).
//!
//! **Decision (the paper's (31) is ambiguous):** the bump starts only when the robot is
//! *settled*: every neighbour's last commanded linear speed is within `κ` of this
//! robot's, **and** the spread of the whole fleet's virtual positions, as the robot
//! estimates it with its neighbours ([`super::spread`]), is below `ε_tol`
//! ([`Gains::formed_tolerance_m`]). (Before, the robot's own position error
//! `‖p_id − p_i*‖` was compared with `ε_tol`; errors below it each add up along a line,
//! and a line of 30 robots came to rest 0.12 m from formed.)
//!
//! - Not settled: `v_d = k_0 e^{−τ}` (the bump's peak), so the group drives forward
//!   while it forms; while the fleet is spread out, slower ([`drift_mps`], below).
//! - Settled from `t_0` on: `v_d = k_0 σ(t)`, `σ(t) = exp(−τ / (1 − ((t − t_0)/n)²))`
//!   for `t_0 ≤ t < t_0 + n`, else 0: `v_d` falls smoothly from the peak to 0 in `n`
//!   seconds.
//! - Once the bump has started, a neighbour whose own bump started more than
//!   [`Gains::bump_sync_s`] later (one at the peak: `bump_delay_s` after its state was
//!   heard) moves this
//!   robot's start to its start; a spread of at least `ε_reform`
//!   ([`Gains::reform_tolerance_m`], above `ε_tol`) sends the robot back to the peak,
//!   and a later settling starts a new bump.
//! - No neighbours: the timer is left as it is, and before the bump the robot drives on
//!   at the drift of its last tick with neighbours (the peak if it never had one); see
//!   [`super::law`] for what the robot does alone.
//!
//! Why the tolerance: with `v_d = 0` the law cannot remove lateral error (no smooth
//! time-invariant feedback stabilises a unicycle to a point), so `v_d` must not die
//! before the formation has formed. Taken literally, (31) starts the bump as soon as
//! speeds agree and leaves the formation error at about 0.7 m.
//!
//! **Decision (a fleet that stops, beyond the design page, which compared speeds with
//! the robot's own speed now and cancelled the bump at `ε_tol`):** a neighbour's state
//! is up to a neighbour timeout old; compared with the robot's speed and position now,
//! its age read as disagreement while the bump fell. So a neighbour's speed is compared
//! with the robot's own speed when that state was heard
//! ([`super::types::Neighbour::own_speed_when_heard_mps`]), a robot without neighbours
//! keeps its timer (one that lost every neighbour for a moment otherwise came back to a
//! fresh bump, at the peak among formed neighbours), and a started bump is cancelled by
//! position only at `ε_reform` (0.1 m by default).
//!
//! **Decision (bumps fall together; beyond the design page, where speeds apart by `κ`
//! once the bump had started sent the robot back to the peak):** (31) needs one `v_d`
//! for the whole group, but each robot settles, and so starts its bump, on its own
//! tick. Starts some ticks apart are speeds `κ` apart where the bump falls fastest
//! (0.2 m/s per second with the defaults: 0.25 s apart is `κ`); the robot ahead went
//! back to the peak, its jump unsettled the others, and a formed fleet went through
//! stop after false stop: paper-fig12 on the zenoh mesh came to rest 19 to 35 s into
//! four runs, and paper-fig4 and paper-fig7 in lockstep never came to rest.
//! Nor can a neighbour's commanded speed say where its bump is: it carries the
//! neighbour's own feedback, and the bump is flat at both ends. So each robot says
//! where its bump is (the state's optional `bump` field, seconds since it started,
//! negative while the start is ahead; [`super::types::Neighbour::bump_started_s`]) and takes the latest start
//! among its neighbours, a max-consensus: a fleet falls from the peak together, and
//! not before its last robot has settled. Starts within [`Gains::bump_sync_s`] of each
//! other are left alone, so a state's delay on the way (which makes every start look
//! that much later) cannot move the starts later and later around a cycle of the
//! graph. A neighbour that does not say where its bump is (a client of the wire
//! contract without the field) does not hold this robot's bump. With this, fig4, fig7
//! and fig12 in lockstep come to rest 10, 11 and 5 s after they converge, and fig12 on
//! zenoh 6 to 9 s after.
//!
//! **Decision (one start, not a staircase of them):** left alone within the
//! tolerance, starts along a path could differ by up to `bump_sync_s` a hop, and
//! robots whose bumps fall apart come apart: once the fleet's references agreed
//! exactly (`super::lineage`), the robots of a line of 16 abreast found it formed within
//! a tick or two of each other, set starts a fraction of the tolerance apart, and the
//! line formed, fell apart by `ε_reform` and went back to the peak every 18 s for the
//! whole run. So each start carries the tag of the robot that set it (its origin, the
//! state's `bori` field), and within the tolerance a robot takes a neighbour's start of
//! a lower origin, or of its own origin and earlier ([`BumpStart::precedes`]): copies
//! of one origin's start arrive later by their delay on the way, never earlier, so the
//! earliest of them is the origin's own, and a min-consensus on it cannot creep. (Of
//! one origin only the lower origin used to count, and a fleet of 50 on a switching
//! graph held one origin's start at two values 0.2 s apart: 7 cm apart at the peak, it
//! fell apart by `ε_reform` as its bump fell.) The fleet ends on one start; that line
//! converges at 12.9 s and rests at 28.4 s.
//!
//! **Decision (the start waits for the news to go there and back):** the start is set
//! `max(bump_delay_s, 2 h T)` ahead, `h` the most hops any extreme of the robot's spread
//! ([`super::spread`]) came over and `T` the period. The news of the fleet's farthest
//! robots took `h T` to arrive, this start takes about as long to reach them, and a
//! start that one of them set meanwhile, before this one reached it, as long again to
//! come back: only then can the later start win everywhere before the first one falls.
//! `bump_delay_s` (3 s) covers 15 hops of a fixed graph; on a switching graph a hop can
//! wait seconds for its link, robots the start had not reached drove on at the peak
//! while the rest slowed, and the fleet fell apart and went back to the peak every 20
//! to 30 s (`switching-50-003` of the sweep; with `h T` only, which was tried first,
//! starts set at once across a fleet of 50 were still seconds apart when the first
//! ones fell). A start taken from a neighbour is kept whole up to twice the spread's
//! window ahead ([`Progress::window_age_s`]), not cut to the robot's own delay: robots
//! nearer the fleet's extremes have fresher news and shorter delays, and each one cut
//! the fleet's start to its own, a staircase of one origin's start.

//!
//! **Decision (a spread-out fleet drifts slowly; beyond the paper):** at the peak the
//! fleet drives at 0.37 m/s with the default gains, and a robot whose slot is ahead of
//! it along the heading catches up at what its wheels have left, 0.13 m/s of a
//! Create's 0.5: 100 robots starting on a circle 40 m across were still 4 m from formed
//! on average after 280 s, most of them chasing their slots in avoidance. The drift
//! exists to let a unicycle close its cross-track error near its slot, and a robot
//! metres away drives straight at its slot anyway (the `k_x ε_x` term). So while the
//! fleet's spread ([`super::spread`]) is above [`Gains::full_drift_spread_m`] (3 m)
//! the drift falls as `full_drift_spread_m / spread`, to no less than
//! [`Gains::min_drift_fraction`] (0.2) of the peak; the robots' spreads are estimates
//! of one figure, so they drift at nearly one speed. Against the fixed peak, on the
//! sweep of 210 scenarios: 75.2 % → 81.0 % formed; a lower peak instead (`k_0` 0.7)
//! also formed more of the sweep, but paper-fig7 no longer formed its pentagon before
//! the formation changed, since the last centimetres of cross-track error close at the
//! drift's pace.

use super::gains::Gains;

/// The bump timer: when the robot's bump starts or started.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FeedForward {
    bump_started_s: Option<f64>,
    /// The tag of the robot that set the start held (meaningful with a start).
    origin: u32,
    /// The drift of the last tick with neighbours, m/s: what a robot alone drives on at.
    last_drift_mps: Option<f64>,
}

/// A neighbour's bump start as this robot reads it, and the tag of the robot that set
/// it (its origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BumpStart {
    /// When the bump starts or started, s on this robot's law clock.
    pub start_s: f64,
    /// The tag of the robot that set it.
    pub origin: u32,
}

impl BumpStart {
    /// Whether this start goes before the start `start_s` of origin `origin` within the
    /// tolerance: of a lower origin, or of the same origin and earlier.
    pub fn precedes(&self, origin: u32, start_s: f64) -> bool {
        self.origin < origin || (self.origin == origin && self.start_s < start_s)
    }
}

/// How far ahead a start is set for news of the fleet `age_s` old, s: long enough for
/// the news to go there and back, and at least `bump_delay_s`.
fn ahead_s(age_s: f64, gains: &Gains) -> f64 {
    gains.bump_delay_s.max(2.0 * age_s)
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

/// The speed the fleet drives at while it forms, for a fleet spread over `spread_m`:
/// the peak `k_0 e^{−τ}` within [`Gains::full_drift_spread_m`], falling as
/// `full_drift_spread_m / spread_m` beyond, to no less than
/// [`Gains::min_drift_fraction`] of the peak (`peak_mps`, [`Gains::peak_feed_forward_mps`],
/// worked out by the caller, once for the speed cap and the drift: it takes an `exp`; on a
/// radio of limited range the links work it out again for their slack,
/// `connectivity::held_slack_m`).
pub fn drift_mps(spread_m: f64, peak_mps: f64, gains: &Gains) -> f64 {
    let fraction = if spread_m > gains.full_drift_spread_m {
        (gains.full_drift_spread_m / spread_m).max(gains.min_drift_fraction)
    } else {
        1.0
    };
    peak_mps * fraction
}

/// How far the robot is from formed on one tick, against its neighbours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// The spread of the fleet's virtual positions as far as the robot knows
    /// ([`super::spread`]), m.
    pub spread_m: f64,
    /// The largest difference between a neighbour's last commanded linear speed and
    /// the robot's own when that state was heard, m/s.
    pub speed_gap_mps: f64,
    /// The latest bump start among the neighbours that say where their bump is, on
    /// the law's clock (a neighbour at the peak: `bump_delay_s` after its state was
    /// heard, set by itself).
    pub latest_neighbour_start: Option<BumpStart>,
    /// The neighbours' bump start of the lowest origin, the earliest of that origin's
    /// ([`BumpStart::precedes`]).
    pub lowest_origin_start: Option<BumpStart>,
    /// This robot's tag: the origin of a start it sets.
    pub tag: u32,
    /// How long the news of the fleet's farthest robots took to reach this one, s
    /// (their extremes' hops, a tick each).
    pub news_age_s: f64,
    /// How old the oldest news the spread keeps can be, s
    /// ([`Gains::formed_window_hops`] ticks): no start is taken from a neighbour
    /// further ahead than twice that, or than `bump_delay_s`.
    pub window_age_s: f64,
}

impl FeedForward {
    /// `v_d` at `t_s`, m/s, updating the timer with the robot's progress (`None`: no
    /// neighbours, the timer is kept); `peak_mps` is [`Gains::peak_feed_forward_mps`].
    pub fn speed_mps(&mut self, progress: Option<Progress>, t_s: f64, peak_mps: f64, gains: &Gains) -> f64 {
        match (progress, self.bump_started_s) {
            (Some(p), Some(_)) if p.spread_m >= gains.reform_tolerance_m => self.bump_started_s = None,
            (Some(p), Some(t0)) => {
                let finite = |b: &BumpStart| b.start_s.is_finite();
                let later = p
                    .latest_neighbour_start
                    .filter(|b| finite(b) && b.start_s > t0 + gains.bump_sync_s);
                let lower = p.lowest_origin_start.filter(|b| {
                    finite(b) && b.precedes(self.origin, t0) && (b.start_s - t0).abs() <= gains.bump_sync_s
                });
                if let Some(b) = later.or(lower) {
                    self.bump_started_s = Some(b.start_s.min(t_s + ahead_s(p.window_age_s, gains)));
                    self.origin = b.origin;
                }
            }
            (Some(p), None) if p.speed_gap_mps < gains.kappa_mps && p.spread_m < gains.formed_tolerance_m => {
                self.bump_started_s = Some(t_s + ahead_s(p.news_age_s, gains));
                self.origin = p.tag;
            }
            _ => {}
        }
        match self.bump_started_s {
            Some(t0) if t_s >= t0 => gains.k_0_mps * bump(t_s - t0, gains),
            _ => match progress {
                Some(p) => *self.last_drift_mps.insert(drift_mps(p.spread_m, peak_mps, gains)),
                None => self.last_drift_mps.unwrap_or(peak_mps),
            },
        }
    }

    /// When the current bump starts or started, if one is scheduled, running or has
    /// run out.
    pub fn bump_started_s(&self) -> Option<f64> {
        self.bump_started_s
    }

    /// The tag of the robot that set the start held, for the state's `bori` field;
    /// `tag` (this robot's own) at the peak with no start set.
    pub fn origin(&self, tag: u32) -> u32 {
        if self.bump_started_s.is_some() {
            self.origin
        } else {
            tag
        }
    }

    /// How far into its bump the robot is at `t_s`, s (what the state's `bump` field
    /// says): negative while the start is still ahead, and `−bump_delay_s` while the
    /// robot drives at the peak with no start set, the earliest it could start.
    pub fn bump_s(&self, t_s: f64, gains: &Gains) -> f64 {
        self.bump_started_s.map_or(-gains.bump_delay_s, |t0| t_s - t0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gains with bumps that start as soon as the robot is settled.
    fn immediate() -> Gains {
        Gains {
            bump_delay_s: 0.0,
            ..Gains::default()
        }
    }

    /// `v_d` from `ff` at `t_s`, with the peak of `g` as the law works it out.
    fn speed(ff: &mut FeedForward, progress: Option<Progress>, t_s: f64, g: &Gains) -> f64 {
        ff.speed_mps(progress, t_s, g.peak_feed_forward_mps(), g)
    }

    /// A timer that found its robot settled (formed, speeds agreeing) at `t_s`.
    fn settled_at(t_s: f64, g: &Gains) -> FeedForward {
        let mut ff = FeedForward::default();
        speed(&mut ff, progress(0.0, true), t_s, g);
        ff
    }

    fn progress(spread_m: f64, speeds_agree: bool) -> Option<Progress> {
        Some(Progress {
            spread_m,
            speed_gap_mps: if speeds_agree { 0.0 } else { 1.0 },
            latest_neighbour_start: None,
            lowest_origin_start: None,
            tag: 5,
            news_age_s: 0.0,
            window_age_s: 10.0,
        })
    }

    /// Formed, with speeds apart, and the latest neighbour bump started at `start_s`
    /// by a robot of a higher tag than this one's.
    fn neighbour_started(start_s: f64) -> Option<Progress> {
        started_by(start_s, 9)
    }

    fn started_by(start_s: f64, origin: u32) -> Option<Progress> {
        let b = Some(BumpStart { start_s, origin });
        progress(0.0, false).map(|p| Progress {
            latest_neighbour_start: b,
            lowest_origin_start: b,
            ..p
        })
    }

    #[test]
    fn a_start_within_the_tolerance_follows_the_lowest_origin() {
        let g = immediate();
        let mut ff = settled_at(1.0, &g);
        assert_eq!((ff.bump_started_s(), ff.origin(0)), (Some(1.0), 5), "its own start");
        let close = 1.0 + 0.5 * g.bump_sync_s;
        speed(&mut ff, started_by(close, 9), 1.1, &g);
        assert_eq!(
            ff.bump_started_s(),
            Some(1.0),
            "a higher origin within the tolerance changes nothing"
        );
        speed(&mut ff, started_by(close, 3), 1.2, &g);
        assert_eq!(
            (ff.bump_started_s(), ff.origin(0)),
            (Some(close), 3),
            "a lower one is taken"
        );
        speed(&mut ff, started_by(close + 0.5 * g.bump_sync_s, 3), 1.3, &g);
        assert_eq!(
            ff.bump_started_s(),
            Some(close),
            "nor copies of it that came later on the way"
        );
        speed(&mut ff, started_by(close - 2.0 * g.bump_sync_s, 1), 1.4, &g);
        assert_eq!(
            ff.bump_started_s(),
            Some(close),
            "nor a lower origin outside the tolerance"
        );
        let earlier = close - 0.5 * g.bump_sync_s;
        speed(&mut ff, started_by(earlier, 3), 1.5, &g);
        assert_eq!(
            (ff.bump_started_s(), ff.origin(0)),
            (Some(earlier), 3),
            "an earlier start of the same origin is taken: one origin, one start"
        );
    }

    #[test]
    fn a_spread_out_fleet_drifts_slower_down_to_its_floor() {
        let g = Gains::default();
        let peak = g.peak_feed_forward_mps();
        assert_eq!(drift_mps(g.full_drift_spread_m, peak, &g), peak);
        assert!((drift_mps(2.0 * g.full_drift_spread_m, peak, &g) - peak / 2.0).abs() < 1e-15);
        assert_eq!(drift_mps(1e6, peak, &g), peak * g.min_drift_fraction);
        let mut ff = FeedForward::default();
        assert!((speed(&mut ff, progress(6.0, false), 0.0, &g) - peak / 2.0).abs() < 1e-15);
        assert!(
            (speed(&mut ff, None, 0.1, &g) - peak / 2.0).abs() < 1e-15,
            "no neighbours: the drift of the last tick with them"
        );
        assert_eq!(
            speed(&mut FeedForward::default(), None, 0.0, &g),
            peak,
            "never a neighbour: the peak"
        );
    }

    #[test]
    fn peak_until_settled_then_smooth_decay_to_zero() {
        let g = immediate();
        let mut ff = FeedForward::default();
        let peak = g.peak_feed_forward_mps();
        assert_eq!(speed(&mut ff, progress(0.5, true), 0.0, &g), peak, "far: the peak");
        assert_eq!(
            speed(&mut ff, progress(0.01, false), 0.5, &g),
            peak,
            "speeds apart: the peak"
        );
        assert_eq!(ff.bump_started_s(), None);
        assert_eq!(
            speed(&mut ff, progress(0.01, true), 1.0, &g),
            peak,
            "the bump starts at its peak"
        );
        let mut last = peak;
        let mut t = 1.0;
        while t < 1.0 + g.bump_duration_s {
            let v = speed(&mut ff, progress(0.01, true), t, &g);
            assert!(v <= last + 1e-15 && v >= 0.0);
            last = v;
            t += 0.05;
        }
        assert_eq!(speed(&mut ff, progress(0.01, true), 1.0 + g.bump_duration_s, &g), 0.0);
        assert_eq!(ff.bump_started_s(), Some(1.0));
    }

    #[test]
    fn a_started_bump_survives_lost_neighbours_and_small_errors_but_not_a_disturbance() {
        let g = immediate();
        let mut ff = settled_at(0.0, &g);
        assert_eq!(
            speed(&mut ff, None, 2.5, &g),
            g.k_0_mps * bump(2.5, &g),
            "no neighbours"
        );
        let within = 0.9 * g.reform_tolerance_m;
        assert!(within > g.formed_tolerance_m);
        assert_eq!(
            speed(&mut ff, progress(within, true), 9.0, &g),
            0.0,
            "formed and stopped"
        );
        assert_eq!(ff.bump_started_s(), Some(0.0));
        let peak = g.peak_feed_forward_mps();
        assert_eq!(
            speed(&mut ff, progress(g.reform_tolerance_m, true), 10.0, &g),
            peak,
            "disturbed"
        );
        assert_eq!(ff.bump_started_s(), None);
        assert_eq!(
            speed(&mut ff, progress(0.01, false), 10.5, &g),
            peak,
            "speeds apart: no start"
        );
        assert_eq!(ff.bump_started_s(), None);
        assert_eq!(
            speed(&mut ff, progress(0.01, true), 11.0, &g),
            peak,
            "a new bump starts"
        );
        assert_eq!(ff.bump_started_s(), Some(11.0));
        assert_eq!(
            speed(&mut ff, progress(0.0, false), 12.0, &g),
            g.k_0_mps * bump(1.0, &g),
            "speeds apart once it has started: it goes on"
        );
    }

    #[test]
    fn a_later_neighbour_start_moves_the_bump_but_not_earlier_or_close_ones() {
        let g = immediate();
        let mut ff = settled_at(0.0, &g);
        assert_eq!(ff.bump_s(2.0, &g), 2.0);
        let later = 1.5;
        assert_eq!(
            speed(&mut ff, neighbour_started(later), 3.0, &g),
            g.k_0_mps * bump(3.0 - later, &g)
        );
        assert_eq!(ff.bump_started_s(), Some(later));
        speed(&mut ff, neighbour_started(0.5), 3.1, &g);
        assert_eq!(ff.bump_started_s(), Some(later), "an earlier start changes nothing");
        speed(&mut ff, neighbour_started(later + 0.9 * g.bump_sync_s), 3.2, &g);
        assert_eq!(
            ff.bump_started_s(),
            Some(later),
            "a start within bump_sync_s changes nothing"
        );
        let peak = g.peak_feed_forward_mps();
        assert_eq!(
            speed(&mut ff, neighbour_started(9.0), 3.3, &g),
            peak,
            "one at the peak holds it there"
        );
        assert_eq!(
            ff.bump_started_s(),
            Some(9.0),
            "a start ahead is taken, within twice the spread's window"
        );
        speed(&mut ff, neighbour_started(f64::NAN), 5.0, &g);
        assert_eq!(
            ff.bump_started_s(),
            Some(9.0),
            "a start that is not a number is ignored"
        );
        assert_eq!(ff.bump_s(5.0, &g), 5.0 - 9.0);
        assert_eq!(FeedForward::default().bump_s(5.0, &g), 0.0, "at the peak, no delay");
    }

    #[test]
    fn without_neighbours_before_a_bump_the_peak_holds() {
        let g = immediate();
        let mut ff = FeedForward::default();
        assert_eq!(speed(&mut ff, None, 0.0, &g), g.peak_feed_forward_mps());
        assert_eq!(ff.bump_started_s(), None);
    }

    #[test]
    fn a_settled_robot_waits_the_delay_and_a_robot_at_the_peak_holds_it_later() {
        let g = Gains::default();
        let peak = g.peak_feed_forward_mps();
        let mut ff = FeedForward::default();
        assert_eq!(ff.bump_s(0.0, &g), -g.bump_delay_s, "no start yet: the delay ahead");
        assert_eq!(speed(&mut ff, progress(0.0, true), 1.0, &g), peak);
        assert_eq!(ff.bump_started_s(), Some(1.0 + g.bump_delay_s));
        assert!(ff.bump_s(2.0, &g) < 0.0, "the start is ahead");
        // A neighbour still at the peak with no start, heard at 2 s, says it could
        // start at the earliest a delay later.
        assert_eq!(speed(&mut ff, neighbour_started(2.0 + g.bump_delay_s), 2.0, &g), peak);
        assert_eq!(ff.bump_started_s(), Some(2.0 + g.bump_delay_s));
        let start = 2.0 + g.bump_delay_s;
        assert_eq!(speed(&mut ff, progress(0.0, true), start - 0.1, &g), peak, "not yet");
        assert_eq!(
            speed(&mut ff, progress(0.0, true), start + 1.0, &g),
            g.k_0_mps * bump(1.0, &g)
        );
    }

    #[test]
    fn the_start_waits_for_news_to_go_to_the_farthest_robots_and_back() {
        let g = Gains::default();
        let settled_with_news_of_age = |age_s: f64| {
            let mut ff = FeedForward::default();
            let p = progress(0.0, true).map(|p| Progress { news_age_s: age_s, ..p });
            speed(&mut ff, p, 1.0, &g);
            ff.bump_started_s().expect("settled: a start is set") - 1.0
        };
        assert_eq!(settled_with_news_of_age(0.5), g.bump_delay_s, "fresh news: the delay");
        assert_eq!(
            settled_with_news_of_age(7.5),
            15.0,
            "old news: twice as long as it took"
        );
    }

    #[test]
    fn a_start_farther_ahead_than_the_robots_own_is_taken_whole() {
        // A robot whose own news is fresh (no delay with `immediate`) takes a later start
        // 12 s ahead as it is: cut to its own delay, one origin's start would differ
        // robot to robot.
        let g = immediate();
        let mut ff = settled_at(1.0, &g);
        let far = 13.0;
        speed(&mut ff, started_by(far, 9), 1.1, &g);
        assert_eq!((ff.bump_started_s(), ff.origin(0)), (Some(far), 9));
        // Beyond twice the spread's window (10 s in `progress`) it is cut there.
        speed(&mut ff, started_by(100.0, 9), 1.2, &g);
        assert_eq!(ff.bump_started_s(), Some(1.2 + 20.0));
    }
}
