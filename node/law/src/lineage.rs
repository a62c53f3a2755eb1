//! Which robot's reference a robot's heading and formation references descend from,
//! so that the fleet agrees in as many ticks as it has hops, not in the thousands of
//! ticks linear consensus needs on a long graph.
//!
//! **Decision (beyond Scardovi, Sarlette & Sepulchre):** linear consensus on the
//! references ([`super::heading_reference`], [`super::formation_reference`]) agrees on
//! every connected graph, but slowly on a sparse one: on a ring of `n` robots the
//! disagreement shrinks by about `1 − 2π²μ/n²` a tick, so a ring of 100 robots had not
//! agreed on where the formation is after 300 s (formation error 33 m). Every
//! reference now carries a *lineage*: the tag of the robot whose reference it descends
//! from (its origin), and whether that lineage has settled. On each tick a robot
//! compares its lineage with its neighbours'; when a neighbour's is lower it takes that
//! neighbour's reference and lineage as its own, and it then mixes only with the
//! neighbours of its own origin, as before. The lowest lineage floods the fleet one hop
//! a tick, so the fleet holds one reference after as many ticks as its diameter in
//! hops, and mixing corrects what carrying the references forward leaves apart.
//!
//! ```text
//! lineage = origin's tag, + 2^32 while it has not settled,
//!           + 2^33 while a formation reference is not centred (lower wins)
//! a robot starts its own lineage, unsettled; it settles after reference_settle_s
//! with neighbours; a lineage taken from a neighbour keeps that neighbour's flag
//! ```
//!
//! - **A newcomer does not move a formed fleet:** its own lineage has not settled, so
//!   it takes the fleet's whatever its tag, and a robot alone never settles its own.
//!   Two settled fleets that meet take the lower origin's references, and the other
//!   one re-forms around them: they must agree on one.
//! - **A lineage outlives its origin:** every robot of it holds the reference, so a
//!   robot that leaves takes nothing with it.
//! - Only another origin, or the same origin centred, is taken over; of one origin,
//!   the settled flag is copied and the references mix. (Copying the reference from
//!   the neighbour nearest the origin on every tick, down a tree, was tried: on
//!   switching graphs, where the origin is now and then alone and its reference waits,
//!   every return of it moved the whole fleet's, and the sweep's switching class lost
//!   a third of its scenarios.)
//! - **Centred on the fleet** (formation references only): the lowest tag's reference
//!   starts at that robot's own virtual position, which may lie at one end of the
//!   fleet, and the robot whose slot is at the other end then has the fleet's whole
//!   extent to drive (a line of 100 robots started 54 m from its slot, crowds of 100
//!   among obstacles were still driving to their slots at the wheels' top speed after
//!   300 s). So the origin, once it has held its lineage settled for twice the age of
//!   its news of the fleet's farthest robots ([`super::spread`], a hop a tick; news of
//!   robots farther in hops than those may still be on its way), moves its reference
//!   to the centre of the box those robots span and clears the [`UNCENTRED`] flag; the
//!   centred lineage is lower than the one it came from and is taken over like another
//!   origin's, so it floods the fleet as the first one did and the fleet again holds
//!   one reference. It happens once: a new formation keeps
//!   the centred reference, as it keeps any, and a fleet whose origin left before it
//!   centred keeps the reference where it was.
//! - A neighbour that does not say its lineage (a client of the wire contract without
//!   `hlin` or `flin`, or one whose state has no formation reference) is mixed with
//!   every lineage, as every neighbour was before.

/// The bit that marks a lineage as not settled yet.
pub const UNSETTLED: u64 = 1 << 32;
/// The bit that marks a formation reference's lineage as not centred yet on the
/// fleet by its origin.
pub const UNCENTRED: u64 = 1 << 33;

/// A reference's lineage: the origin's tag in the low 32 bits, [`UNSETTLED`] while it
/// has not settled, and for a formation reference [`UNCENTRED`] until its origin has
/// centred it. Lower wins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Lineage(pub u64);

impl Lineage {
    /// A robot's own lineage as it starts: its tag, not settled.
    pub fn fresh(tag: u32) -> Self {
        Self(UNSETTLED | u64::from(tag))
    }

    /// A robot's own lineage of a formation reference as it starts: its tag, not
    /// settled, not centred.
    pub fn fresh_formation(tag: u32) -> Self {
        Self(UNCENTRED | UNSETTLED | u64::from(tag))
    }

    /// Which reference the lineage names: its origin and whether it was centred, not
    /// whether it has settled.
    pub fn placement(self) -> u64 {
        self.0 & !UNSETTLED
    }

    /// Whether its origin has centred the reference on the fleet.
    pub fn is_centred(self) -> bool {
        self.0 & UNCENTRED == 0
    }

    /// The tag of the robot the reference descends from.
    pub fn origin(self) -> u32 {
        // The low 32 bits, by construction.
        (self.0 & u64::from(u32::MAX)) as u32
    }

    /// Whether the lineage has settled.
    pub fn is_settled(self) -> bool {
        self.0 & UNSETTLED == 0
    }

    /// A wire value as a heading reference's lineage, if it is one (an origin's tag
    /// and the [`UNSETTLED`] flag, no more).
    pub fn heading_from_wire(raw: u64) -> Option<Self> {
        (raw <= (UNSETTLED | u64::from(u32::MAX))).then_some(Self(raw))
    }

    /// A wire value as a formation reference's lineage, if it is one (an origin's tag,
    /// the [`UNSETTLED`] and the [`UNCENTRED`] flags, no more).
    pub fn formation_from_wire(raw: u64) -> Option<Self> {
        (raw <= (UNCENTRED | UNSETTLED | u64::from(u32::MAX))).then_some(Self(raw))
    }
}

/// Where a robot's reference comes from on this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// Its own, as it held it.
    Own,
    /// The reference of the neighbour at this index, taken over with its lineage.
    Neighbour(usize),
}

/// What a robot holds of one reference's lineage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Claim {
    /// The lineage of the reference the robot holds.
    pub lineage: Lineage,
    /// How long the robot has held it with a neighbour, s.
    pub held_s: f64,
}

impl Claim {
    /// A robot's own lineage as it starts.
    pub fn fresh(tag: u32) -> Self {
        Self::of(Lineage::fresh(tag))
    }

    /// A robot's own lineage of a formation reference as it starts.
    pub fn fresh_formation(tag: u32) -> Self {
        Self::of(Lineage::fresh_formation(tag))
    }

    fn of(lineage: Lineage) -> Self {
        Self { lineage, held_s: 0.0 }
    }

    /// Marks the robot's own reference as centred on the fleet ([`UNCENTRED`]).
    pub fn centre(&mut self) {
        self.lineage = Lineage(self.lineage.0 & !UNCENTRED);
    }

    /// One tick of `period_s` with the neighbours' lineages (`None`: not said): where
    /// the robot's reference comes from. It takes over the first neighbour of the
    /// lowest lineage when that is below its own and of another origin; of its own
    /// origin, a settled lineage settles the robot's too.
    pub fn step(&mut self, neighbours: impl Iterator<Item = Option<Lineage>>, period_s: f64, settle_s: f64) -> Source {
        let mut lowest: Option<(usize, Lineage)> = None;
        let mut heard = false;
        for (k, lineage) in neighbours.enumerate() {
            heard = true;
            if let Some(l) = lineage
                && lowest.is_none_or(|(_, best)| l < best)
            {
                lowest = Some((k, l));
            }
        }
        match lowest {
            Some((k, l)) if l < self.lineage && l.placement() != self.lineage.placement() => {
                *self = Self {
                    lineage: l,
                    held_s: 0.0,
                };
                Source::Neighbour(k)
            }
            Some((_, l)) if l < self.lineage => {
                self.lineage = l;
                Source::Own
            }
            _ => {
                if heard {
                    self.held_s += period_s;
                    if self.held_s >= settle_s {
                        self.lineage = Lineage(self.lineage.0 & !UNSETTLED);
                    }
                }
                Source::Own
            }
        }
    }

    /// Whether a neighbour's reference of lineage `lineage` mixes with the robot's:
    /// of the same origin, or not said.
    pub fn mixes_with(&self, lineage: Option<Lineage>) -> bool {
        lineage.is_none_or(|l| l.placement() == self.lineage.placement())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SETTLE_S: f64 = 2.0;

    #[test]
    fn the_lowest_lineage_floods_a_path_one_hop_a_tick() {
        let n = 30;
        let mut claims: Vec<Claim> = (0..n).map(|i| Claim::fresh(1000 - i as u32)).collect();
        for tick in 1..=n {
            let said: Vec<Lineage> = claims.iter().map(|c| c.lineage).collect();
            for (i, claim) in claims.iter_mut().enumerate() {
                let ns = [i.wrapping_sub(1), i + 1]
                    .into_iter()
                    .filter(|&j| j < n)
                    .map(|j| Some(said[j]));
                claim.step(ns, 0.1, SETTLE_S);
            }
            // The last robot's tag is the lowest; after `tick` ticks it has gone `tick` hops.
            let reached = claims
                .iter()
                .filter(|c| c.lineage.origin() == 1000 - (n as u32 - 1))
                .count();
            assert_eq!(reached, (tick + 1).min(n), "tick {tick}");
        }
    }

    #[test]
    fn a_newcomer_takes_the_settled_lineage_whatever_its_tag() {
        let mut fleet = Claim::fresh(500);
        for _ in 0..20 {
            fleet.step([None].into_iter(), 0.1, SETTLE_S);
        }
        assert!(fleet.lineage.is_settled());
        let mut newcomer = Claim::fresh(1);
        assert_eq!(
            newcomer.step([Some(fleet.lineage)].into_iter(), 0.1, SETTLE_S),
            Source::Neighbour(0)
        );
        assert_eq!(newcomer.lineage, fleet.lineage);
        assert_eq!(
            fleet.step([Some(Lineage::fresh(1))].into_iter(), 0.1, SETTLE_S),
            Source::Own
        );
        assert_eq!(fleet.lineage.origin(), 500);
    }

    #[test]
    fn alone_a_lineage_never_settles_and_one_origin_is_never_taken_over() {
        let mut alone = Claim::fresh(7);
        for _ in 0..100 {
            assert_eq!(alone.step(std::iter::empty(), 0.1, SETTLE_S), Source::Own);
        }
        assert!(!alone.lineage.is_settled());
        let settled = Lineage(7);
        assert_eq!(alone.step([Some(settled)].into_iter(), 0.1, SETTLE_S), Source::Own);
        assert_eq!(alone.lineage, settled);
        assert!(alone.mixes_with(Some(Lineage::fresh(7))) && alone.mixes_with(None));
        assert!(!alone.mixes_with(Some(Lineage(8))));
    }

    #[test]
    fn a_centred_reference_takes_over_its_own_origins_and_mixes_only_with_its_own() {
        let mut origin = Claim::fresh_formation(5);
        for _ in 0..30 {
            origin.step([Some(Lineage::fresh_formation(9))].into_iter(), 0.1, SETTLE_S);
        }
        assert!(origin.lineage.is_settled() && !origin.lineage.is_centred());
        let uncentred = origin.lineage;
        origin.centre();
        assert!(origin.lineage.is_centred() && origin.lineage < uncentred);
        // A robot of the same origin, not centred yet, takes the centred reference over
        // instead of mixing it with its own.
        let mut follower = Claim::of(uncentred);
        assert_eq!(
            follower.step([Some(uncentred), Some(origin.lineage)].into_iter(), 0.1, SETTLE_S),
            Source::Neighbour(1)
        );
        assert_eq!(follower.lineage, origin.lineage);
        assert!(!follower.mixes_with(Some(uncentred)) && follower.mixes_with(Some(origin.lineage)));
    }

    #[test]
    fn wire_values_beyond_a_tag_and_the_flags_are_not_lineages() {
        assert_eq!(Lineage::heading_from_wire(UNSETTLED | 5), Some(Lineage::fresh(5)));
        assert_eq!(Lineage::heading_from_wire(UNCENTRED | UNSETTLED | 5), None);
        assert_eq!(
            Lineage::formation_from_wire(UNCENTRED | UNSETTLED | 5),
            Some(Lineage::fresh_formation(5))
        );
        assert_eq!(
            Lineage::formation_from_wire(u64::from(u32::MAX)).map(Lineage::origin),
            Some(u32::MAX)
        );
        assert_eq!(Lineage::formation_from_wire(UNCENTRED << 1), None);
    }
}
