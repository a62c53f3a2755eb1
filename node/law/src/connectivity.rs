//! Keeping the fleet connected on a radio of limited range, **beyond the paper**: the
//! law's neighbours are whoever a robot can hear, so a robot that drives out of a
//! neighbour's range can split the fleet into parts that never agree again (the
//! paper assumes a connected graph throughout).
//!
//! With a link range set ([`Gains::link_range_m`]), after the law the linear speed is
//! limited so that the robot never opens the distance to a neighbour it needs beyond
//! `range − margin` ([`Gains::link_margin_m`]), the way the [`super::safety`] layer
//! keeps it from closing on an obstacle: each of the two robots takes half of the
//! slack, the opening speed is held to `min(√(2 a g), g / T)` for that share `g`, and
//! the heading's turn over the period counts.
//!
//! The share is measured in the frame of the fleet's drift (the formation reference's
//! velocity, which every robot of a formed fleet shares), but only as far as the share
//! reaches: a robot may open the link by `g' + clamp(d · u, −g', g')` for the drift `d`,
//! the unit vector `u` from the neighbour to it and its share `g'` in m/s, and the
//! neighbour, whose `u` is the opposite, by `g' − clamp(d · u, −g', g')`. The two still
//! open it by at most `2 g'` together, and either keeps its bound by stopping, which a
//! unicycle can always do (the whole drift frame would ask a robot facing away to move
//! along `u`: 7 scenarios of the sweep split). Measured from the ground instead, a robot
//! whose neighbour drives on with the fleet fell back until its share matched the
//! drift, and could be held there short of the distance at which the link stops being
//! needed (below), 1 m from its slot for the whole run.
//!
//! Not every link is needed: keeping all of them would freeze the fleet in its start
//! graph, where a formation must be free to rearrange its links (a crowd that had to
//! string out into a line on a short radio stood still). Only the links of the
//! *relative neighbourhood graph* are kept: the link to `j` may open when some
//! neighbour `k` is closer than `j` to both ends (Toussaint 1980). Each robot decides
//! this from its neighbours' positions alone (such a `k` is within range of both), the
//! two ends of a link decide alike up to the age of a state, and the graph contains the
//! Euclidean minimum spanning tree, so it is connected whenever the links are. Its
//! links are all kept within `range − margin`, which two robots at the drive's top
//! speed cannot cross in one tick of 0.1 s, so the minimum spanning tree of one tick is
//! still linked on the next, and a fleet connected at the start stays connected (Ji &
//! Egerstedt 2007 keep every link; this keeps the fewest that still guarantee it).
//!
//! A link that is the longest of a cycle of taut links may open too: the ring joins its
//! ends some other way, which a robot learns by probes sent round it
//! ([`super::way_round`]); such a link is *released* and left out here. Nor is a link
//! bypassed by way of one that a way round has freed ([`Links::witnesses_not_freed`]):
//! the two could open together.
//!
//! **Decision (twenty-fifth session): a link is taut where it holds its end.** A robot
//! whose neighbour drives away along their link with the fleet's drift keeps pace only
//! while its share of the slack allows the drift, so it is held back short of
//! `range − margin`, by up to [`held_slack_m`] (3.9 cm at the default gains and a
//! period of 0.1 s). The way round probed only links within 2 cm of `range − margin`
//! ([`way_round::TAUT_BAND_M`]), so a link along the drift that held a robot 1 m from
//! its slot was never probed, though a cycle joined its ends: in `radio-10-009` of seed
//! 3 such a robot was held 3.3 cm short for the whole run. A link is now taut within
//! `TAUT_BAND_M` of that slack.
//!
//! A needed link's length is taken from the farther of where the neighbour would be
//! now, carried forward at its last commanded speeds, and where it would be had it
//! stopped when its next state was due ([`Neighbour::stopped_position_m`], for a
//! neighbour that said it was avoiding): a state lost may have said it braked, and a
//! robot that kept a link to where its neighbour would have driven drove off from one
//! that had stopped, and split its fleet.
//!
//! A link outlives its neighbour by [`Gains::link_memory_s`]: on a lossy radio a peer
//! whose last three states were lost is no neighbour (past the neighbour timeout), but
//! the link is still there, and a robot that forgot it drove off and split its fleet.
//! Such a peer, lost lately, counts for the links to keep, at its last pose carried
//! forward, and bypasses links as a neighbour does. A first version let it bypass
//! none, since it may no longer be where it was: on a radio losing a quarter of the
//! states, a robot whose link of 2.5 m (past `range − margin`) was bypassed by a
//! robot 2.1 m away braked to a stop every time that robot's states were missed for a
//! moment, and its fleet never came to rest (`radio-50-003` of the sweep).

use super::gains::Gains;
use super::orca::Line;
use super::safety::allowed_closing_mps;
use super::types::{Facing, Neighbour};
use super::way_round::{self, Rank, WayRoundNews};
use nalgebra::Vector2;
use std::sync::Arc;

/// A robot's links on a radio of limited range, worked out once a tick: to its
/// neighbours and to the peers it lost lately (heard within [`Gains::link_memory_s`],
/// their states past the neighbour timeout), which of them a third robot bypasses, and
/// which the robot released ([`super::way_round`]). None without a link range.
#[derive(Debug, Clone, Default)]
pub struct Links<'a> {
    neighbours: &'a [Neighbour],
    lately: &'a [Neighbour],
    /// What each link is, the neighbours first, then the peers lost lately.
    linked: Vec<Link>,
    /// How far the robot is from its slot, m.
    own_error_m: f64,
    released: &'a [u32],
    /// A robot whose link is kept whatever the relative neighbourhood graph says.
    held: Option<u32>,
    /// The radio's range, m, and the length from which a link counts as taut.
    range_m: f64,
    taut_m: f64,
}

/// One link of [`Links`].
#[derive(Debug, Clone, Copy)]
struct Link {
    /// Where the linked robot is (its last pose carried forward).
    position_m: Vector2<f64>,
    tag: u32,
    /// How far the linked robot is from its slot by its state, m (`way_round::error_m`).
    error_m: f64,
    /// How far it is from this robot, m.
    distance_m: f64,
    /// The link's rank (`way_round::rank`).
    rank: Rank,
    /// Whether a third robot bypasses the link.
    bypassed: bool,
}

/// Whether a link other than `linked[j]`, in `range_m` of both its ends and not
/// `freed` (by its index), links to both ends of `linked[j]` with links of lower rank
/// (`way_round::rank`, the order the way round lets links open by: by length below
/// `taut_m`, where a link counts as taut): then `linked[j]` is not an edge of the
/// relative neighbourhood graph under that order, nor of its minimum spanning tree, and
/// may open.
fn bypassed(linked: &[Link], j: usize, range_m: f64, taut_m: f64, freed: impl Fn(usize) -> bool) -> bool {
    let l_j = &linked[j];
    linked.iter().enumerate().any(|(k, l_k)| {
        l_k.distance_m <= range_m && l_k.rank < l_j.rank && {
            let d_kj = (l_k.position_m - l_j.position_m).norm();
            d_kj <= range_m
                && way_round::rank(d_kj >= taut_m, d_kj, l_k.error_m + l_j.error_m, l_k.tag, l_j.tag) < l_j.rank
                && !freed(k)
        }
    })
}

impl<'a> Links<'a> {
    /// The links of robot `me`, at `me_m` and `own_error_m` from its slot, to its
    /// `neighbours` and the peers it lost `lately`, none released, for a control period
    /// of `period_s`.
    pub fn new(
        me: u32,
        me_m: Vector2<f64>,
        own_error_m: f64,
        neighbours: &'a [Neighbour],
        lately: &'a [Neighbour],
        gains: &Gains,
        period_s: f64,
    ) -> Self {
        let Some(range_m) = gains.link_range_m else {
            return Self::default();
        };
        let taut_m = range_m - gains.link_margin_m - held_slack_m(gains, period_s) - way_round::TAUT_BAND_M;
        let mut linked: Vec<Link> = (neighbours.iter().chain(lately))
            .map(|n| {
                let (error_m, distance_m) = (way_round::error_m(n), (n.pose.position_m - me_m).norm());
                Link {
                    position_m: n.pose.position_m,
                    tag: n.tag,
                    error_m,
                    distance_m,
                    rank: way_round::rank(distance_m >= taut_m, distance_m, own_error_m + error_m, me, n.tag),
                    bypassed: false,
                }
            })
            .collect();
        for j in 0..linked.len() {
            linked[j].bypassed = bypassed(&linked, j, range_m, taut_m, |_| false);
        }
        Self {
            neighbours,
            lately,
            linked,
            own_error_m,
            released: &[],
            held: None,
            range_m,
            taut_m,
        }
    }

    /// The same links, none bypassed by way of a link that a way round has freed: one
    /// whose two ends both said they are ready to let it open (`said`, the news of each
    /// of [`Self::neighbours`], in their order). Such a link may open while the link it
    /// bypasses is what is left of the way round, and the two opening together part the
    /// fleet.
    pub fn witnesses_not_freed(mut self, said: &[Option<Arc<WayRoundNews>>]) -> Self {
        let ready = |k: usize| said.get(k).and_then(|n| n.as_deref()).map_or(&[][..], |n| n.ready());
        for j in 0..self.linked.len() {
            // Only a link whose far end is ready to let a link to another of these
            // robots open can be left for a freed one.
            let ready_j = ready(j);
            if self.linked[j].bypassed && ready_j.iter().any(|t| self.linked.iter().any(|l| l.tag == *t)) {
                let tag_j = self.linked[j].tag;
                let freed = |k: usize| ready(k).contains(&tag_j) && ready_j.contains(&self.linked[k].tag);
                self.linked[j].bypassed = bypassed(&self.linked, j, self.range_m, self.taut_m, freed);
            }
        }
        self
    }

    /// The same links, those to the robots tagged `released` released.
    pub fn released(self, released: &'a [u32]) -> Self {
        Self { released, ..self }
    }

    /// The same links, the one to the robot tagged `held` (if any) kept whatever the
    /// relative neighbourhood graph and the way round say: the robot trading slots with
    /// this one (`mesh_node::slots`), which must stay in range until the trade is done.
    pub fn held(self, held: Option<u32>) -> Self {
        Self { held, ..self }
    }

    /// The neighbours linked to (none without a link range).
    pub fn neighbours(&self) -> &'a [Neighbour] {
        self.neighbours
    }

    /// The peers lost lately linked to.
    pub fn lately(&self) -> &'a [Neighbour] {
        self.lately
    }

    /// Whether the link to neighbour `k` (an index into [`Self::neighbours`]) is an edge
    /// of the relative neighbourhood graph: no third robot in range of both ends is
    /// linked to both by links of lower rank.
    pub fn kept(&self, k: usize) -> bool {
        self.linked.get(k).is_some_and(|l| !l.bypassed)
    }

    /// How far neighbour `k` (an index into [`Self::neighbours`]) is from the robot, m.
    pub fn distance_m(&self, k: usize) -> f64 {
        self.linked[k].distance_m
    }

    /// The weight of the link to neighbour `k` (an index into [`Self::neighbours`]):
    /// its two ends' summed distances from their slots, m.
    pub fn weight_m(&self, k: usize) -> f64 {
        self.own_error_m + self.linked[k].error_m
    }

    /// Whether the link to neighbour `k` (an index into [`Self::neighbours`]) is taut:
    /// within `TAUT_BAND_M` of where it holds its end, [`held_slack_m`] short of
    /// `range − margin`.
    pub fn taut(&self, k: usize) -> bool {
        self.linked[k].rank.taut()
    }

    /// The rank of the link to neighbour `k` (an index into [`Self::neighbours`]) in the
    /// order links are let open by (`way_round::rank`).
    pub fn rank(&self, k: usize) -> Rank {
        self.linked[k].rank
    }
}

/// The slack a needed link keeps while it holds its end back from a neighbour that
/// drives away along it at the fleet's peak drift, m: the end opens it by its share of
/// the slack plus the drift as far as the share reaches ([`needed_links`]), less what
/// avoidance plans inside ([`PLAN_MARGIN_MPS`]), so it keeps pace once its share is half
/// of the peak and that margin, and that share is the one [`allowed_closing_mps`] gives
/// half of this slack in a period of `period_s`.
pub fn held_slack_m(gains: &Gains, period_s: f64) -> f64 {
    let share_mps = 0.5 * (gains.peak_feed_forward_mps() + PLAN_MARGIN_MPS);
    // The least gap `g` with `min(√(2 a g), g / T)` at least the share, doubled.
    2.0 * (share_mps * period_s).max(share_mps * share_mps / (2.0 * gains.max_decel_mps2))
}

/// A link the robot must not open faster than `opening_max_mps`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeededLink {
    /// Unit vector from the neighbour to the robot: moving along it opens the link.
    pub away: Vector2<f64>,
    /// The fastest the robot may open it, m/s (its half of the slack, braked in time).
    pub opening_max_mps: f64,
}

/// The `links` of a robot at `me_m` that it must keep, with how fast each may open in
/// a fleet drifting at `drift_mps` (world frame): those neither bypassed nor released.
/// Worked out once a tick, for avoidance's half-planes ([`lines`]) and the speed limit
/// ([`limit_speed`]); none without a link range.
pub fn needed_links(
    me_m: Vector2<f64>,
    drift_mps: Vector2<f64>,
    links: &Links<'_>,
    gains: &Gains,
    period_s: f64,
) -> Vec<NeededLink> {
    if links.linked.is_empty() {
        return Vec::new();
    }
    let range_m = gains.link_range_m.unwrap_or(f64::INFINITY);
    let keep_m = range_m - gains.link_margin_m;
    let linked = links.neighbours.iter().chain(links.lately);
    (linked.zip(&links.linked).filter_map(|(n, l)| {
        if (l.bypassed || links.released.contains(&n.tag)) && links.held != Some(n.tag) {
            return None;
        }
        // From the farther of where the neighbour would be now and where it would be
        // had it braked on a state not heard.
        let (away_now, away_stopped) = (me_m - n.pose.position_m, me_m - n.stopped_position_m);
        let (now_m, stopped_m) = (away_now.norm(), away_stopped.norm());
        let (away, distance_m) = if stopped_m > now_m {
            (away_stopped, stopped_m)
        } else {
            (away_now, now_m)
        };
        if distance_m < 1e-9 {
            return None;
        }
        let away = away / distance_m;
        let share_mps = allowed_closing_mps(0.5 * (keep_m - distance_m), gains, period_s);
        Some(NeededLink {
            away,
            opening_max_mps: share_mps + drift_mps.dot(&away).clamp(-share_mps, share_mps),
        })
    }))
    .collect()
}

/// How far inside each needed link's half-plane avoidance plans, m/s. A unicycle drives
/// along its heading, not at the velocity planned, so a plan on the boundary itself
/// opens the link by the heading's error, and [`limit_speed`] stops it: a robot at
/// `range − margin` with its heading along the boundary (nothing left to turn it) stood
/// where it was for good, and a radio fleet of 10 froze that way for 240 s. A plan that
/// closes the link by this much leaves its heading that much of an error (1.5° at the
/// drive's 0.74 m/s).
pub const PLAN_MARGIN_MPS: f64 = 0.02;

/// The half-planes of velocities that keep every `needed` link ([`needed_links`]),
/// [`PLAN_MARGIN_MPS`] inside, in the form of [`super::orca::Line`], for avoidance to
/// choose within.
pub fn lines(needed: &[NeededLink]) -> impl Iterator<Item = Line> + '_ {
    needed.iter().map(|l| Line {
        point: l.away * (l.opening_max_mps - PLAN_MARGIN_MPS),
        direction: Vector2::new(-l.away.y, l.away.x),
    })
}

/// Limits `v_mps` so that no `needed` link ([`needed_links`]) opens beyond
/// `range − margin`; `v_mps` unchanged without a link range.
pub fn limit_speed(me: &Facing, v_mps: f64, w_radps: f64, needed: &[NeededLink], gains: &Gains, period_s: f64) -> f64 {
    if gains.link_range_m.is_none() {
        return v_mps;
    }
    if v_mps == 0.0 || !v_mps.is_finite() {
        return 0.0;
    }
    let travel = me.heading_unit * v_mps.signum();
    let turn_rad = w_radps * period_s;
    let mut turn = None;
    let mut speed = v_mps.abs();
    for link in needed {
        let turn = *turn.get_or_insert_with(|| Turn::of(turn_rad));
        // Square to the link, to within rounding, or driving nearer: it does not open.
        let cos_worst = turn.cos_worst_angle(travel, link.away);
        if cos_worst <= f64::EPSILON {
            continue;
        }
        speed = speed.min(link.opening_max_mps / cos_worst.max(1e-9));
    }
    speed * v_mps.signum()
}

/// A heading's turn over a period, for the cosine of [`super::safety::worst_angle_rad`]
/// without its `atan2` and `cos` per link.
#[derive(Debug, Clone, Copy)]
struct Turn {
    /// The turn, rad (positive counterclockwise).
    rad: f64,
    /// The cosine and sine of its magnitude, at most π.
    cos: f64,
    sin: f64,
}

impl Turn {
    fn of(rad: f64) -> Self {
        let (sin, cos) = rad.abs().min(std::f64::consts::PI).sin_cos();
        Self { rad, cos, sin }
    }

    /// The cosine of the smallest angle between the unit vectors `travel` (the direction
    /// of travel) and `towards` over the turn: of the angle now, or of the angle less
    /// the turn when the robot turns towards `towards` (1 if it turns that far).
    fn cos_worst_angle(&self, travel: Vector2<f64>, towards: Vector2<f64>) -> f64 {
        let (along, across) = (travel.dot(&towards), travel.perp(&towards));
        if across * self.rad <= 0.0 {
            along
        } else if along >= self.cos {
            1.0
        } else {
            along * self.cos + across.abs() * self.sin
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Pose;

    fn at(x: f64, y: f64) -> Neighbour {
        Neighbour::new(Pose::new(x, y, 0.0), Vector2::zeros())
    }

    /// [`limit_speed`] for the links of a robot at `me` to `neighbours` and to `lately`,
    /// those to `released` released, at a period of 0.1 s.
    #[allow(clippy::too_many_arguments)]
    fn limit(
        me: &Pose,
        v_mps: f64,
        w_radps: f64,
        drift_mps: Vector2<f64>,
        neighbours: &[Neighbour],
        lately: &[Neighbour],
        released: &[u32],
        gains: &Gains,
    ) -> f64 {
        let links = Links::new(99, me.position_m, 0.0, neighbours, lately, gains, 0.1).released(released);
        let needed = needed_links(me.position_m, drift_mps, &links, gains, 0.1);
        limit_speed(&Facing::new(*me), v_mps, w_radps, &needed, gains, 0.1)
    }

    fn ranged() -> Gains {
        Gains {
            link_range_m: Some(3.0),
            ..Gains::default()
        }
    }

    #[test]
    fn a_link_bypassed_only_by_way_of_a_link_that_a_way_round_freed_is_kept() {
        // Robot 99 at the origin, robot 1 close by, robot 2 taut at 2.8 m and 2.3 m from
        // robot 1: the link to 2 is bypassed by way of 1 (a triangle's longest side).
        let g = ranged();
        let n = |tag: u32, x: f64, y: f64| Neighbour {
            tag,
            ..Neighbour::new(Pose::new(x, y, 0.0), Vector2::zeros())
        };
        let ns = [n(1, 0.5, 0.3), n(2, 2.8, 0.0)];
        let ready = |of: &[u32]| Some(Arc::new(WayRoundNews::new(&[], &[], of)));
        let links = |said: &[Option<Arc<WayRoundNews>>]| {
            Links::new(99, Vector2::zeros(), 0.0, &ns, &[], &g, 0.1).witnesses_not_freed(said)
        };
        assert!(!links(&[]).kept(1), "bypassed by way of robot 1");
        // Both ends of the link 1-2 ready to let it open: it is freed, and the link to 2
        // is what is left of the way between them.
        assert!(links(&[ready(&[2]), ready(&[1])]).kept(1));
        // One end alone ready: the link 1-2 stays, and bypasses the link to 2.
        assert!(!links(&[ready(&[2]), ready(&[])]).kept(1));
        assert!(!links(&[None, ready(&[1])]).kept(1));
        // The link to 1, bypassed by nothing, is kept throughout.
        assert!(links(&[ready(&[2]), ready(&[1])]).kept(0));
    }

    #[test]
    fn the_worst_angle_s_cosine_is_that_of_the_safety_layer_s_worst_angle() {
        use crate::safety::worst_angle_rad;
        let unit = |a: f64| Vector2::new(a.cos(), a.sin());
        for i in 0..72 {
            for j in 0..72 {
                for turn_rad in [-3.5, -0.3, -0.01, 0.0, 0.01, 0.3, 1.2, 3.5] {
                    let (travel, towards) = (unit(0.3 + f64::from(i) * 0.0873), unit(f64::from(j) * 0.0873));
                    let expected = worst_angle_rad(travel, towards, turn_rad).cos();
                    let got = Turn::of(turn_rad).cos_worst_angle(travel, towards);
                    assert!(
                        (got - expected).abs() < 1e-12,
                        "{i} {j} {turn_rad}: {got} against {expected}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_link_that_holds_its_end_back_from_the_drift_is_taut() {
        let g = ranged();
        let keep_m = 3.0 - g.link_margin_m;
        let peak_mps = g.peak_feed_forward_mps();
        // The fleet drifts at its peak from the neighbour (behind, at the origin)
        // towards the robot: held `held_slack_m` short of `range − margin`, the robot's
        // plan opens the link exactly as fast as the drift carries the neighbour on.
        let slack_m = held_slack_m(&g, 0.1);
        assert!(slack_m > way_round::TAUT_BAND_M, "{slack_m}");
        let me_m = Vector2::new(keep_m - slack_m, 0.0);
        let link = [at(0.0, 0.0)];
        let links = Links::new(99, me_m, 0.0, &link, &[], &g, 0.1);
        let needed = needed_links(me_m, Vector2::new(peak_mps, 0.0), &links, &g, 0.1);
        assert!((needed[0].opening_max_mps - PLAN_MARGIN_MPS - peak_mps).abs() < 1e-12);
        // There, and anywhere nearer `range − margin`, the link is taut, so the way
        // round probes it; a little short of it, where the robot is not held, it is not.
        assert!(links.taut(0));
        let short_m = Vector2::new(keep_m - slack_m - way_round::TAUT_BAND_M - 0.01, 0.0);
        assert!(!Links::new(99, short_m, 0.0, &link, &[], &g, 0.1).taut(0));
    }

    #[test]
    fn without_a_range_nothing_is_limited() {
        let me = Pose::new(0.0, 0.0, 0.0);
        assert_eq!(
            limit(
                &me,
                0.4,
                0.0,
                Vector2::zeros(),
                &[at(-2.95, 0.0)],
                &[],
                &[],
                &Gains::default()
            ),
            0.4
        );
    }

    #[test]
    fn a_link_is_kept_from_where_a_neighbour_would_be_had_it_braked_unheard() {
        let g = ranged();
        let away = Pose::new(0.0, 0.0, 0.0);
        // Carried forward on its last heard command, it is 1 m away; had it braked on
        // a state that was lost, it would be at the margin.
        let mut coming = at(-1.0, 0.0);
        coming.stopped_position_m = Vector2::new(-(3.0 - g.link_margin_m), 0.0);
        let released: &[u32] = &[];
        assert_eq!(
            limit(&away, 0.4, 0.0, Vector2::zeros(), &[coming], &[], released, &g),
            0.0
        );
        // Released, the link is not kept at all.
        assert_eq!(limit(&away, 0.4, 0.0, Vector2::zeros(), &[coming], &[], &[0], &g), 0.4);
    }

    #[test]
    fn a_needed_link_stops_opening_at_the_margin_but_may_close() {
        let g = ranged();
        let behind = [at(-(3.0 - g.link_margin_m), 0.0)];
        let away = Pose::new(0.0, 0.0, 0.0);
        assert_eq!(limit(&away, 0.4, 0.0, Vector2::zeros(), &behind, &[], &[], &g), 0.0);
        assert_eq!(
            limit(&away, -0.4, 0.0, Vector2::zeros(), &behind, &[], &[], &g),
            -0.4,
            "closing is free"
        );
        let near = [at(-1.0, 0.0)];
        assert_eq!(
            limit(&away, 0.4, 0.0, Vector2::zeros(), &near, &[], &[], &g),
            0.4,
            "slack enough"
        );
        let v = limit(&away, 0.4, 0.0, Vector2::zeros(), &[at(-2.85, 0.0)], &[], &[], &g);
        assert!(v > 0.0 && v < 0.4, "{v}");
        let square = Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert_eq!(
            limit(&square, 0.4, 0.0, Vector2::zeros(), &behind, &[], &[], &g),
            0.4,
            "square to it"
        );
    }

    #[test]
    fn the_drift_lends_each_end_at_most_its_share_and_the_two_together_nothing() {
        let g = ranged();
        let (a, b) = (Vector2::new(0.0, 0.0), Vector2::new(-2.85, 0.0));
        let opening = |me: Vector2<f64>, other: Vector2<f64>, drift: Vector2<f64>| {
            let link = [Neighbour::new(Pose::new(other.x, other.y, 0.0), Vector2::zeros())];
            let links = Links::new(99, me, 0.0, &link, &[], &g, 0.1);
            let links = needed_links(me, drift, &links, &g, 0.1);
            links[0].opening_max_mps
        };
        let share = opening(a, b, Vector2::zeros());
        assert!(share > 0.0 && share < 0.4, "{share}");
        for drift in [(0.37, 0.0), (-0.37, 0.0), (0.1, 0.3), (0.05, -0.5), (2.0, 0.0)] {
            let drift = Vector2::new(drift.0, drift.1);
            let (mine, theirs) = (opening(a, b, drift), opening(b, a, drift));
            assert!((0.0..=2.0 * share + 1e-12).contains(&mine), "{drift:?}: {mine}");
            assert!(
                (mine + theirs - 2.0 * share).abs() < 1e-12,
                "{drift:?}: {mine} + {theirs}"
            );
        }
        // Driving on with a fleet drifting away from the neighbour at 0.37 m/s: the robot
        // keeps up with it (twice its share), the neighbour behind may not fall back.
        let drift = Vector2::new(0.37, 0.0);
        let ahead = Pose::new(a.x, a.y, 0.0);
        let behind = [Neighbour::new(Pose::new(b.x, b.y, 0.0), Vector2::zeros())];
        assert_eq!(limit(&ahead, 0.6, 0.0, drift, &behind, &[], &[], &g), 2.0 * share);
        let back = Pose::new(b.x, b.y, std::f64::consts::PI);
        let front = [Neighbour::new(ahead, Vector2::zeros())];
        assert_eq!(limit(&back, 0.3, 0.0, drift, &front, &[], &[], &g), 0.0);
    }

    #[test]
    fn a_link_to_a_peer_lost_lately_is_kept_and_such_a_peer_bypasses_like_a_neighbour() {
        // Its last states were lost on the radio: it is no neighbour, the link is there.
        let g = ranged();
        let me = Pose::new(0.0, 0.0, 0.0);
        let lost = [at(-(3.0 - g.link_margin_m), 0.0)];
        assert_eq!(limit(&me, 0.4, 0.0, Vector2::zeros(), &[], &lost, &[], &g), 0.0);
        // A link past `range − margin`, bypassed by a peer whose states were missed
        // for a moment: the robot drives on.
        let far = at(-2.95, 0.0);
        let between = at(-1.45, 0.5);
        assert_eq!(limit(&me, 0.4, 0.0, Vector2::zeros(), &[far], &[between], &[], &g), 0.4);
        assert_eq!(
            limit(&me, 0.4, 0.0, Vector2::zeros(), &[far], &[], &[], &g),
            0.0,
            "without it, the link is kept"
        );
    }

    #[test]
    fn a_link_with_a_neighbour_closer_to_both_ends_may_open() {
        let g = ranged();
        let me = Pose::new(0.0, 0.0, 0.0);
        let far = at(-2.9, 0.0);
        let between = at(-1.45, 0.5);
        assert_eq!(
            limit(&me, 0.4, 0.0, Vector2::zeros(), &[far, between], &[], &[], &g),
            0.4
        );
        let aside = at(-1.45, 2.6);
        assert_eq!(
            limit(&me, 0.4, 0.0, Vector2::zeros(), &[far, aside], &[], &[], &g),
            0.0,
            "farther from the far end than the link is long"
        );
    }
}
