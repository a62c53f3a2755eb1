//! The neighbour table: every peer this robot hears, and which of them are neighbours.
//!
//! A peer is a **neighbour** while it is *reachable* (on the mesh: its liveliness token
//! is alive; in the simulator: the graph source has an edge to it), its last state
//! arrived within the neighbour timeout, and, when a range is set, it is within range.
//! Every peer with a fresh state is **heard** and counts as an obstacle, neighbour or
//! not. Entries are kept sorted by id, so iteration order (and therefore the law's
//! floating-point sums) does not depend on the order messages arrived in.

use crate::control::lineage::Lineage;
use crate::control::way_round::WayRoundNews;
use crate::control::{Extent, Mode, Pose};
use crate::id::RobotId;
use crate::route::Hops;
use crate::slots::SlotNews;
use nalgebra::Vector2;
use std::sync::Arc;

/// What a robot last heard from a peer (the wire's state message, validated).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeerState {
    /// The peer's pose, world frame.
    pub pose: Pose,
    /// The unit vector of its heading, `(cos θ, sin θ)` of `pose`, worked out once:
    /// when the state was taken in off the wire, or by its sender in lockstep
    /// (`crate::core::TypedState`).
    pub heading_unit: Vector2<f64>,
    /// Its last commanded linear speed, m/s.
    pub commanded_speed_mps: f64,
    /// Its last commanded angular speed, rad/s.
    pub commanded_turn_radps: f64,
    /// What it was doing.
    pub mode: Mode,
    /// The formation revision it holds.
    pub formation_rev: u64,
    /// How far into its feed-forward bump it was, s (0: at the peak), if it said.
    pub bump_s: Option<f64>,
    /// The tag of the robot that set its bump start, if it said.
    pub bump_origin: Option<u32>,
    /// Its heading reference (`mesh_node::control::heading_reference`), if it said.
    pub heading_reference: Option<Vector2<f64>>,
    /// The lineage of its heading reference (`mesh_node::control::lineage`), if it said.
    pub heading_lineage: Option<Lineage>,
    /// The fleet's extent as it saw it (`mesh_node::control::spread`), if it said.
    pub extent: Option<Extent>,
    /// Its formation reference (`mesh_node::control::formation_reference`), if it said.
    pub formation_reference_m: Option<Vector2<f64>>,
    /// The lineage of its formation reference, if it said.
    pub formation_lineage: Option<Lineage>,
}

/// Where a peer stands with this robot now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Standing {
    /// A neighbour.
    Neighbour,
    /// Not reachable: its liveliness token is gone (or the graph has no edge to it).
    TokenGone,
    /// Reachable, but its last state is older than the neighbour timeout.
    Stale,
    /// Reachable and fresh, but beyond the range.
    OutOfRange,
}

impl Standing {
    /// A short name for logs and events.
    pub fn as_str(self) -> &'static str {
        match self {
            Standing::Neighbour => "neighbour",
            Standing::TokenGone => "token gone",
            Standing::Stale => "stale",
            Standing::OutOfRange => "out of range",
        }
    }
}

#[derive(Debug, Clone)]
struct Entry {
    id: RobotId,
    state: Option<PeerState>,
    /// What its last state said of the links a way round frees, apart from `state` so
    /// that a state stays a plain value.
    way_round: Option<Arc<WayRoundNews>>,
    /// What its last state said of its formation slot, when it said anything (boxed:
    /// most robots never trade, and it is about 150 bytes).
    slots: Option<Box<SlotNews>>,
    /// Its last state's hop counts to the holder of each slot (`crate::route`).
    hops: Option<Hops>,
    heard_at_s: f64,
    reachable: bool,
}

/// What a state says besides the peer's own state, which the table keeps beside it.
#[derive(Debug, Clone, Copy, Default)]
pub struct Relayed<'a> {
    /// The links a way round frees (`mesh_node::control::way_round`).
    pub way_round: Option<&'a Arc<WayRoundNews>>,
    /// Its formation slot and the trade it is in (`crate::slots`).
    pub slots: Option<&'a SlotNews>,
    /// Its hop counts to the holder of each slot (`crate::route`).
    pub hops: Option<&'a Hops>,
}

/// A peer's last state as the table gives it out.
#[derive(Debug, Clone, Copy)]
pub struct Heard<'a> {
    /// The peer.
    pub id: RobotId,
    /// Its last state.
    pub state: &'a PeerState,
    /// What else that state said.
    pub relayed: Relayed<'a>,
    /// When it was heard, s.
    pub heard_at_s: f64,
}

impl Entry {
    /// Its last state, if it has one.
    fn heard(&self) -> Option<Heard<'_>> {
        Some(Heard {
            id: self.id,
            state: self.state.as_ref()?,
            relayed: Relayed {
                way_round: self.way_round.as_ref(),
                slots: self.slots.as_deref(),
                hops: self.hops.as_ref(),
            },
            heard_at_s: self.heard_at_s,
        })
    }
}

/// The peers one robot knows of.
#[derive(Debug, Clone)]
pub struct NeighbourTable {
    entries: Vec<Entry>,
    /// Where the next lookup looks first: after the entry found last. Peers' states
    /// tend to come in the same order tick after tick (in lockstep, in id order), so a
    /// lookup mostly finds its peer there without a search.
    next_at: usize,
    timeout_s: f64,
    max_range_m: Option<f64>,
}

impl NeighbourTable {
    /// An empty table: states older than `timeout_s` are stale; with `max_range_m`,
    /// farther peers are not neighbours.
    pub fn new(timeout_s: f64, max_range_m: Option<f64>) -> Self {
        Self {
            entries: Vec::new(),
            next_at: 0,
            timeout_s,
            max_range_m,
        }
    }

    fn slot(&mut self, id: RobotId) -> &mut Entry {
        // Past the last entry, the order starts again at the first.
        let hint = if self.next_at < self.entries.len() {
            self.next_at
        } else {
            0
        };
        let found = match self.entries.get(hint) {
            Some(e) if e.id == id => Ok(hint),
            _ => self.entries.binary_search_by(|e| e.id.cmp(&id)),
        };
        let at = match found {
            Ok(at) => at,
            Err(at) => {
                self.entries.insert(
                    at,
                    Entry {
                        id,
                        state: None,
                        way_round: None,
                        slots: None,
                        hops: None,
                        heard_at_s: f64::NEG_INFINITY,
                        reachable: false,
                    },
                );
                at
            }
        };
        self.next_at = at + 1;
        &mut self.entries[at]
    }

    /// Records a state heard at `heard_at_s`, with what else it said (`relayed`). A
    /// state with a non-finite number is refused (returns false) and never reaches the
    /// law.
    #[inline]
    pub fn record(&mut self, id: RobotId, state: PeerState, relayed: Relayed<'_>, heard_at_s: f64) -> bool {
        let finite = state.pose.is_finite()
            && state.commanded_speed_mps.is_finite()
            && state.commanded_turn_radps.is_finite()
            && heard_at_s.is_finite();
        if finite {
            let e = self.slot(id);
            e.state = Some(state);
            e.way_round = relayed.way_round.cloned();
            e.hops = relayed.hops.cloned();
            match (&mut e.slots, relayed.slots) {
                (held, None) => *held = None,
                (Some(held), Some(news)) => **held = *news,
                (held @ None, Some(news)) => *held = Some(Box::new(*news)),
            }
            e.heard_at_s = heard_at_s;
        }
        finite
    }

    /// Marks one peer reachable or not (a liveliness token appearing or going).
    pub fn set_reachable(&mut self, id: RobotId, reachable: bool) {
        if reachable {
            self.slot(id).reachable = true;
        } else if let Ok(at) = self.entries.binary_search_by(|e| e.id.cmp(&id)) {
            self.entries[at].reachable = false;
        }
    }

    /// Makes exactly `ids` reachable and every other peer unreachable (a graph source's
    /// edges for this tick).
    pub fn set_reachable_exactly(&mut self, ids: &[RobotId]) {
        for e in &mut self.entries {
            e.reachable = false;
        }
        for id in ids {
            self.slot(*id).reachable = true;
        }
    }

    fn fresh(&self, e: &Entry, now_s: f64) -> bool {
        e.state.is_some() && now_s - e.heard_at_s <= self.timeout_s
    }

    /// The reachable peers within range of `own_position_m` whose last state is of an
    /// age `aged` accepts at `now_s`, in id order.
    fn reachable_aged(
        &self,
        now_s: f64,
        own_position_m: Vector2<f64>,
        aged: impl Fn(f64) -> bool,
    ) -> impl Iterator<Item = Heard<'_>> {
        self.entries.iter().filter_map(move |e| {
            let heard = e.heard()?;
            (self.linked(e, &heard, own_position_m) && aged(now_s - e.heard_at_s)).then_some(heard)
        })
    }

    /// Whether `e`, whose last state is `heard`, is reachable and within range of a
    /// robot at `own_position_m`: a neighbour, if its state is fresh.
    fn linked(&self, e: &Entry, heard: &Heard<'_>, own_position_m: Vector2<f64>) -> bool {
        e.reachable
            && self
                .max_range_m
                .is_none_or(|range| (heard.state.pose.position_m - own_position_m).norm() <= range)
    }

    /// The neighbours at `now_s` for a robot at `own_position_m`, in id order.
    pub fn neighbours(&self, now_s: f64, own_position_m: Vector2<f64>) -> impl Iterator<Item = Heard<'_>> {
        let timeout_s = self.timeout_s;
        self.reachable_aged(now_s, own_position_m, move |age_s| age_s <= timeout_s)
    }

    /// The peers at `now_s` that would be neighbours but for the age of their last
    /// state, older than the timeout and at most `memory_s` old: on a lossy radio,
    /// links that are still there. In id order.
    pub fn lately_lost(
        &self,
        now_s: f64,
        memory_s: f64,
        own_position_m: Vector2<f64>,
    ) -> impl Iterator<Item = Heard<'_>> {
        let timeout_s = self.timeout_s;
        self.reachable_aged(now_s, own_position_m, move |age_s| {
            age_s > timeout_s && age_s <= memory_s
        })
    }

    /// Where `id` stands at `now_s` for a robot at `own_position_m`; a peer the table
    /// does not hold counts as [`Standing::TokenGone`].
    pub fn standing(&self, id: &RobotId, now_s: f64, own_position_m: Vector2<f64>) -> Standing {
        let Ok(at) = self.entries.binary_search_by(|e| e.id.cmp(id)) else {
            return Standing::TokenGone;
        };
        let e = &self.entries[at];
        match e.state {
            _ if !e.reachable => Standing::TokenGone,
            None => Standing::Stale,
            Some(_) if !self.fresh(e, now_s) => Standing::Stale,
            Some(s)
                if self
                    .max_range_m
                    .is_some_and(|r| (s.pose.position_m - own_position_m).norm() > r) =>
            {
                Standing::OutOfRange
            }
            Some(_) => Standing::Neighbour,
        }
    }

    /// How many reachable peers' last state (or none at all) is older than `age_s` at
    /// `now_s`: neighbours whose data the law is using late, or not at all.
    pub fn late_reachable(&self, now_s: f64, age_s: f64) -> usize {
        self.entries
            .iter()
            .filter(|e| e.reachable && (e.state.is_none() || now_s - e.heard_at_s > age_s))
            .count()
    }

    /// The entries with a fresh state at `now_s`, in id order, with what was heard.
    fn fresh_entries(&self, now_s: f64) -> impl Iterator<Item = (&Entry, Heard<'_>)> {
        self.entries
            .iter()
            .filter(move |e| self.fresh(e, now_s))
            .filter_map(|e| Some((e, e.heard()?)))
    }

    /// Every peer with a fresh state at `now_s`, in id order.
    pub fn heard(&self, now_s: f64) -> impl Iterator<Item = Heard<'_>> {
        self.fresh_entries(now_s).map(|(_, heard)| heard)
    }

    /// Every peer with a fresh state at `now_s`, in id order, each with whether it is a
    /// neighbour of a robot at `own_position_m` (the peers of [`Self::neighbours`]): one
    /// pass for a tick that needs both.
    pub fn heard_and_whether_neighbour(
        &self,
        now_s: f64,
        own_position_m: Vector2<f64>,
    ) -> impl Iterator<Item = (Heard<'_>, bool)> {
        self.fresh_entries(now_s).map(move |(e, heard)| {
            let neighbour = self.linked(e, &heard, own_position_m);
            (heard, neighbour)
        })
    }

    /// Forgets peers that are neither reachable nor fresh.
    pub fn prune(&mut self, now_s: f64) {
        let timeout_s = self.timeout_s;
        self.entries
            .retain(|e| e.reachable || (e.state.is_some() && now_s - e.heard_at_s <= timeout_s));
    }

    /// How many peers the table holds (heard or reachable).
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when the table holds no peer.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
impl PeerState {
    /// A peer standing at `x_m` on the x axis, heading along it, in formation 1, that
    /// says none of the optional fields.
    pub(crate) fn standing_at(x_m: f64) -> Self {
        Self {
            pose: Pose::new(x_m, 0.0, 0.0),
            heading_unit: Vector2::x(),
            commanded_speed_mps: 0.0,
            commanded_turn_radps: 0.0,
            mode: Mode::Formation,
            formation_rev: 1,
            bump_s: None,
            bump_origin: None,
            heading_reference: None,
            heading_lineage: None,
            extent: None,
            formation_reference_m: None,
            formation_lineage: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(s: &str) -> RobotId {
        RobotId::new(s).unwrap()
    }

    #[test]
    fn neighbour_needs_reachable_fresh_and_in_range() {
        let mut t = NeighbourTable::new(0.3, Some(5.0));
        t.record(id("b"), PeerState::standing_at(1.0), Relayed::default(), 0.0);
        assert_eq!(
            t.neighbours(0.0, Vector2::zeros()).count(),
            0,
            "heard but not reachable"
        );
        assert_eq!(t.heard(0.0).count(), 1);
        t.set_reachable(id("b"), true);
        assert_eq!(t.neighbours(0.1, Vector2::zeros()).count(), 1);
        assert_eq!(t.neighbours(0.5, Vector2::zeros()).count(), 0, "stale");
        t.record(id("b"), PeerState::standing_at(9.0), Relayed::default(), 0.5);
        assert_eq!(t.neighbours(0.5, Vector2::zeros()).count(), 0, "out of range");
        assert_eq!(t.standing(&id("b"), 0.5, Vector2::zeros()), Standing::OutOfRange);
        t.record(id("b"), PeerState::standing_at(1.0), Relayed::default(), 0.6);
        assert_eq!(t.standing(&id("b"), 0.6, Vector2::zeros()), Standing::Neighbour);
        assert_eq!(t.standing(&id("b"), 1.0, Vector2::zeros()), Standing::Stale);
        t.set_reachable(id("b"), false);
        assert_eq!(t.neighbours(0.6, Vector2::zeros()).count(), 0, "token gone");
        assert_eq!(t.standing(&id("b"), 0.6, Vector2::zeros()), Standing::TokenGone);
        assert_eq!(t.standing(&id("zz"), 0.6, Vector2::zeros()), Standing::TokenGone);
    }

    #[test]
    fn a_reachable_peer_past_the_timeout_is_lately_lost_for_the_memory() {
        let mut t = NeighbourTable::new(0.3, Some(5.0));
        t.record(id("b"), PeerState::standing_at(1.0), Relayed::default(), 0.0);
        t.set_reachable(id("b"), true);
        let lost = |t: &NeighbourTable, now_s| t.lately_lost(now_s, 1.0, Vector2::zeros()).count();
        assert_eq!((t.neighbours(0.2, Vector2::zeros()).count(), lost(&t, 0.2)), (1, 0));
        assert_eq!((t.neighbours(0.5, Vector2::zeros()).count(), lost(&t, 0.5)), (0, 1));
        assert_eq!(lost(&t, 1.5), 0, "past the memory");
        t.set_reachable(id("b"), false);
        assert_eq!(lost(&t, 0.5), 0, "token gone");
    }

    #[test]
    fn iterates_in_id_order_whatever_the_arrival_order() {
        let mut t = NeighbourTable::new(1.0, None);
        for name in ["r3", "r1", "r2"] {
            t.record(id(name), PeerState::standing_at(0.0), Relayed::default(), 0.0);
        }
        t.set_reachable_exactly(&[id("r2"), id("r1"), id("r3")]);
        let order: Vec<String> = t.neighbours(0.0, Vector2::zeros()).map(|h| h.id.to_string()).collect();
        assert_eq!(order, ["r1", "r2", "r3"]);
        t.set_reachable_exactly(&[id("r2")]);
        assert_eq!(t.neighbours(0.0, Vector2::zeros()).count(), 1);
    }

    #[test]
    fn a_state_lands_on_its_own_peer_in_any_order_repeated_or_after_a_prune() {
        // Lookups start where the last one ended (`NeighbourTable::next_at`): in order,
        // out of order, with new peers among known ones and entries pruned between.
        let mut t = NeighbourTable::new(0.3, None);
        // Each peer's position says who it is and when it was heard.
        let place_m = |name: &str, now_s: f64| name.len() as f64 * 100.0 + f64::from(name.as_bytes()[0]) + 0.1 * now_s;
        let orders: [&[&str]; 6] = [
            &["a", "b", "c", "d"],
            &["a", "b", "c", "d"],
            &["d", "c", "b", "a"],
            &["b", "d", "aa", "e"],
            &["c", "a", "e", "bb"],
            &["e", "e", "a", "d"],
        ];
        for (k, order) in orders.iter().enumerate() {
            let now_s = k as f64;
            for name in *order {
                t.record(
                    id(name),
                    PeerState::standing_at(place_m(name, now_s)),
                    Relayed::default(),
                    now_s,
                );
            }
            t.set_reachable_exactly(&order.iter().map(|n| id(n)).collect::<Vec<_>>());
            let mut expected: Vec<&str> = order.to_vec();
            expected.sort_unstable();
            expected.dedup();
            let heard: Vec<(String, f64)> = t
                .neighbours(now_s, Vector2::zeros())
                .map(|h| (h.id.to_string(), h.state.pose.position_m.x))
                .collect();
            let want: Vec<(String, f64)> = expected.iter().map(|n| ((*n).to_owned(), place_m(n, now_s))).collect();
            assert_eq!(heard, want, "tick {k}");
            t.prune(now_s + 0.5);
            assert_eq!(t.len(), expected.len(), "only this tick's peers outlive the prune");
        }
    }

    #[test]
    fn one_pass_gives_the_heard_and_which_of_them_are_neighbours() {
        let mut t = NeighbourTable::new(0.3, Some(5.0));
        t.record(id("near"), PeerState::standing_at(1.0), Relayed::default(), 0.0);
        t.record(id("far"), PeerState::standing_at(9.0), Relayed::default(), 0.0);
        t.record(id("gone"), PeerState::standing_at(1.0), Relayed::default(), 0.0);
        t.record(id("stale"), PeerState::standing_at(1.0), Relayed::default(), -1.0);
        t.set_reachable_exactly(&[id("near"), id("far"), id("stale")]);
        let both: Vec<(String, bool)> = t
            .heard_and_whether_neighbour(0.1, Vector2::zeros())
            .map(|(h, n)| (h.id.to_string(), n))
            .collect();
        let expected = [("far", false), ("gone", false), ("near", true)].map(|(i, n)| (i.to_owned(), n));
        assert_eq!(both, expected);
        let heard: Vec<RobotId> = t.heard(0.1).map(|h| h.id).collect();
        let neighbours: Vec<RobotId> = t.neighbours(0.1, Vector2::zeros()).map(|h| h.id).collect();
        assert_eq!(heard, both.iter().map(|(i, _)| id(i)).collect::<Vec<_>>());
        assert_eq!(neighbours, [id("near")]);
    }

    #[test]
    fn refuses_non_finite_states_and_prunes_the_stale() {
        let mut t = NeighbourTable::new(0.3, None);
        let mut bad = PeerState::standing_at(0.0);
        bad.pose.position_m.x = f64::NAN;
        assert!(!t.record(id("x"), bad, Relayed::default(), 0.0));
        assert!(t.is_empty());
        t.record(id("y"), PeerState::standing_at(0.0), Relayed::default(), 0.0);
        t.prune(1.0);
        assert!(t.is_empty());
    }
}
