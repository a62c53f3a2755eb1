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
//! not before its last robot has settled. Copies of one start within
//! [`Gains::bump_sync_s`] of each other are taken as one (below), so a state's delay on
//! the way (which makes every start look that much later) cannot move the starts later
//! and later around a cycle of the graph. A neighbour that does not say where its bump is (a client of the wire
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
//! state's `bori` field). Copies of one origin's start arrive later by their delay on
//! the way, never earlier, so the earliest of them is the origin's own: within the
//! tolerance a robot takes an earlier copy of the start it holds (a min-consensus on
//! it, which cannot creep), and a later copy only beyond the tolerance (the origin set
//! its start anew). (Of one origin only the lower origin used to count, and a fleet of
//! 50 on a switching graph held one origin's start at two values 0.2 s apart: 7 cm
//! apart at the peak, it fell apart by `ε_reform` as its bump fell.) The fleet ends on
//! one start; that line converges at 12.9 s and rests at 28.4 s.
//!
//! **Decision (one order for every pair of starts, 2026-12-25):** a start of another
//! origin is taken when it is later at all ([`FeedForward::speed_mps`]): between
//! origins no delay is at stake, and the max is one order, the same at every robot. The
//! rule before took, within the tolerance, a start of a lower origin, later or
//! earlier; with three starts each within the tolerance of the next and the outer two
//! beyond it, of origins in the order of their starts, each was taken in place of
//! another (the latest in place of the earliest, beyond the tolerance; the middle one
//! in place of the latest and the earliest in place of the middle one, lower origins
//! within it), and on a ring of 100 robots the three went round the ring, chasing each
//! other, through the whole bump: each robot's `v_d` jumped by up to 0.04 m/s as a
//! start went by, neighbours came apart, the spread of some rose past `ε_reform`, they
//! went back to the peak and drove into the robots ahead (`radio-100-004` of seed 3,
//! formed at 270 s and apart again at 299 s).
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
//! **Decision (a robot alone waits the window, 2026-12-25):** the hops of the spread's
//! extremes say how old the news of four robots is, not how long a start takes to
//! reach the rest. On a switching graph whose robots are often alone (some 60 of 100
//! on a given tick in the sweep's switching fleets of 100), a robot whose extremes came
//! fresh set its start 3 s ahead, the start fell before the later start of a robot with
//! older news reached its robots, they slowed down while the rest drove on, and the
//! fleet came apart in its bump and went back to the peak, again and again for whole
//! runs. So a robot that had no neighbour within the spread's window takes its news as
//! old as the window ([`news_age_s`]): its start is set twice the window ahead (20 s at
//! the defaults), as a start taken from a neighbour may be. A robot that always hears
//! someone (a fixed graph, a radio) sets its start as before.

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

/// How old the news is that a start is set by, s ([`Progress::news_age_s`]): the age of
/// the spread's extremes, `hops_age_s`, or, for a robot that had no neighbour
/// `alone_ago_s` ago, within the spread's window (`window_age_s`), the window's whole
/// age: on such a graph news waits for links, and the extremes' hops say nothing of
/// how long a start takes to reach the robots this one has not heard.
pub fn news_age_s(hops_age_s: f64, alone_ago_s: Option<f64>, window_age_s: f64) -> f64 {
    if alone_ago_s.is_some_and(|ago_s| ago_s <= window_age_s) {
        hops_age_s.max(window_age_s)
    } else {
        hops_age_s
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
    /// This robot's tag: the origin of a start it sets.
    pub tag: u32,
    /// How long the news of the fleet's farthest robots took to reach this one, s
    /// (their extremes' hops, a tick each; the spread's window for a robot alone within
    /// it: [`news_age_s`]).
    pub news_age_s: f64,
    /// How old the oldest news the spread keeps can be, s
    /// ([`Gains::formed_window_hops`] ticks): no start is taken from a neighbour
    /// further ahead than twice that, or than `bump_delay_s`.
    pub window_age_s: f64,
}

impl FeedForward {
    /// `v_d` at `t_s`, m/s, updating the timer with the robot's progress (`None`: no
    /// neighbours, the timer is kept) and its neighbours' bump starts (`starts`, on the
    /// law's clock; a neighbour at the peak: `bump_delay_s` after its state was heard,
    /// set by itself); `peak_mps` is [`Gains::peak_feed_forward_mps`].
    pub fn speed_mps(
        &mut self,
        progress: Option<Progress>,
        starts: impl Iterator<Item = BumpStart>,
        t_s: f64,
        peak_mps: f64,
        gains: &Gains,
    ) -> f64 {
        match (progress, self.bump_started_s) {
            (Some(p), Some(_)) if p.spread_m >= gains.reform_tolerance_m => self.bump_started_s = None,
            (Some(p), Some(_)) => {
                if let Some(b) = self.start_to_take(starts, gains) {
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

    /// Of the neighbours' bump starts `starts`, the one this timer takes in place of the
    /// start it holds, if it holds one: the latest of those
    /// later than it (of the start's own origin, only beyond [`Gains::bump_sync_s`],
    /// which its copies' delay on the way stays within), or else the earliest copy of
    /// its own origin within the tolerance. One order for every pair of starts, so a
    /// cycle of the graph cannot hold starts that chase each other round it.
    fn start_to_take(&self, starts: impl Iterator<Item = BumpStart>, gains: &Gains) -> Option<BumpStart> {
        let t0 = self.bump_started_s?;
        let (mut later, mut earlier) = (None::<BumpStart>, None::<BumpStart>);
        for b in starts.filter(|b| b.start_s.is_finite()) {
            let same = b.origin == self.origin;
            if b.start_s > t0 + if same { gains.bump_sync_s } else { 0.0 } {
                later = Some(later.map_or(b, |l| if b.start_s > l.start_s { b } else { l }));
            } else if same && b.start_s < t0 && t0 - b.start_s <= gains.bump_sync_s {
                earlier = Some(earlier.map_or(b, |e| if b.start_s < e.start_s { b } else { e }));
            }
        }
        later.or(earlier)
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
        ff.speed_mps(progress, std::iter::empty(), t_s, g.peak_feed_forward_mps(), g)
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
            tag: 5,
            news_age_s: 0.0,
            window_age_s: 10.0,
        })
    }

    /// `v_d` from `ff` at `t_s`, formed with speeds apart, hearing one neighbour whose
    /// bump starts at `start_s`, set by the robot of tag `origin`.
    fn hear(ff: &mut FeedForward, start_s: f64, origin: u32, t_s: f64, g: &Gains) -> f64 {
        let heard = BumpStart { start_s, origin };
        ff.speed_mps(
            progress(0.0, false),
            std::iter::once(heard),
            t_s,
            g.peak_feed_forward_mps(),
            g,
        )
    }

    #[test]
    fn a_later_start_of_another_origin_is_taken_and_of_its_own_only_beyond_the_tolerance() {
        let g = immediate();
        let mut ff = settled_at(1.0, &g);
        assert_eq!((ff.bump_started_s(), ff.origin(0)), (Some(1.0), 5), "its own start");
        let close = 1.0 + 0.5 * g.bump_sync_s;
        hear(&mut ff, close, 3, 1.1, &g);
        assert_eq!(
            (ff.bump_started_s(), ff.origin(0)),
            (Some(close), 3),
            "another origin's start, later by less than the tolerance, is taken"
        );
        hear(&mut ff, close + 0.5 * g.bump_sync_s, 3, 1.2, &g);
        assert_eq!(
            ff.bump_started_s(),
            Some(close),
            "not a copy of it that came later on the way"
        );
        hear(&mut ff, close - 0.1 * g.bump_sync_s, 1, 1.3, &g);
        assert_eq!(
            ff.bump_started_s(),
            Some(close),
            "nor an earlier start of another origin"
        );
        let earlier = close - 0.5 * g.bump_sync_s;
        hear(&mut ff, earlier, 3, 1.4, &g);
        assert_eq!(
            (ff.bump_started_s(), ff.origin(0)),
            (Some(earlier), 3),
            "an earlier copy of its own origin is taken: one origin, one start"
        );
        hear(&mut ff, earlier - 2.0 * g.bump_sync_s, 3, 1.5, &g);
        assert_eq!(ff.bump_started_s(), Some(earlier), "but not one beyond the tolerance");
        let moved = earlier + 2.0 * g.bump_sync_s;
        hear(&mut ff, moved, 3, 1.6, &g);
        assert_eq!(ff.bump_started_s(), Some(moved), "its origin's start moved on: taken");
    }

    #[test]
    fn starts_that_chased_each_other_round_a_ring_agree_on_the_latest() {
        // Three starts, each within the tolerance of the next, of origins in the
        // order of their starts: the earliest of the lowest. Under the rule that took
        // a lower origin's start within the tolerance, each was taken in place of
        // another (the latest in place of the earliest, the middle one in place of the
        // latest, the earliest in place of the middle one), and they went round a
        // ring of 100 robots for as long as it ran.
        let g = immediate();
        let starts = [(1.0, 1), (1.0 + 0.4 * g.bump_sync_s, 2), (1.0 + 1.2 * g.bump_sync_s, 3)];
        let n = 30;
        let mut ring: Vec<FeedForward> = (0..n)
            .map(|k| FeedForward {
                bump_started_s: Some(starts[k % 3].0),
                origin: starts[k % 3].1,
                last_drift_mps: None,
            })
            .collect();
        let mut t_s = 0.5;
        for _ in 0..n {
            let heard: Vec<[BumpStart; 2]> = (0..n)
                .map(|k| {
                    [ring[(k + n - 1) % n], ring[(k + 1) % n]].map(|f| BumpStart {
                        start_s: f.bump_started_s.expect("set"),
                        origin: f.origin,
                    })
                })
                .collect();
            for (ff, heard) in ring.iter_mut().zip(heard) {
                ff.speed_mps(
                    progress(0.0, true),
                    heard.into_iter(),
                    t_s,
                    g.peak_feed_forward_mps(),
                    &g,
                );
            }
            t_s += 0.01;
        }
        let latest = starts[2];
        assert!(
            ring.iter()
                .all(|ff| (ff.bump_started_s(), ff.origin(0)) == (Some(latest.0), latest.1)),
            "one start for the ring: {:?}",
            ring.iter().map(|ff| ff.bump_started_s()).collect::<Vec<_>>()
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
        assert_eq!(hear(&mut ff, later, 9, 3.0, &g), g.k_0_mps * bump(3.0 - later, &g));
        assert_eq!(ff.bump_started_s(), Some(later));
        hear(&mut ff, 0.5, 9, 3.1, &g);
        assert_eq!(ff.bump_started_s(), Some(later), "an earlier start changes nothing");
        hear(&mut ff, later + 0.9 * g.bump_sync_s, 9, 3.2, &g);
        assert_eq!(
            ff.bump_started_s(),
            Some(later),
            "a later copy of its own origin within bump_sync_s changes nothing"
        );
        let peak = g.peak_feed_forward_mps();
        assert_eq!(hear(&mut ff, 9.0, 9, 3.3, &g), peak, "one at the peak holds it there");
        assert_eq!(
            ff.bump_started_s(),
            Some(9.0),
            "a start ahead is taken, within twice the spread's window"
        );
        hear(&mut ff, f64::NAN, 9, 5.0, &g);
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
        assert_eq!(hear(&mut ff, 2.0 + g.bump_delay_s, 9, 2.0, &g), peak);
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
    fn a_robot_alone_within_the_window_takes_its_news_as_old_as_the_window() {
        assert_eq!(news_age_s(1.5, None, 10.0), 1.5, "never alone: the extremes' age");
        assert_eq!(news_age_s(1.5, Some(10.1), 10.0), 1.5, "alone before the window");
        assert_eq!(news_age_s(1.5, Some(10.0), 10.0), 10.0, "alone within it");
        assert_eq!(news_age_s(1.5, Some(0.0), 10.0), 10.0, "alone now");
    }

    #[test]
    fn a_start_farther_ahead_than_the_robots_own_is_taken_whole() {
        // A robot whose own news is fresh (no delay with `immediate`) takes a later start
        // 12 s ahead as it is: cut to its own delay, one origin's start would differ
        // robot to robot.
        let g = immediate();
        let mut ff = settled_at(1.0, &g);
        let far = 13.0;
        hear(&mut ff, far, 9, 1.1, &g);
        assert_eq!((ff.bump_started_s(), ff.origin(0)), (Some(far), 9));
        // Beyond twice the spread's window (10 s in `progress`) it is cut there.
        hear(&mut ff, 100.0, 9, 1.2, &g);
        assert_eq!(ff.bump_started_s(), Some(1.2 + 20.0));
    }
}
