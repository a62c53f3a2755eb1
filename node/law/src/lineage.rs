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
//! lineage = origin's tag, + 2^32 while it has not settled (lower wins)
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
//! - Only another origin is taken over; of one origin, the settled flag is copied and
//!   the references mix. (Copying the reference from the neighbour nearest the origin
//!   on every tick, down a tree, was tried: on switching graphs, where the origin is
//!   now and then alone and its reference waits, every return of it moved the whole
//!   fleet's, and the sweep's switching class lost a third of its scenarios.)
//! - A neighbour that does not say its lineage (a client of the wire contract without
//!   `hlin` or `flin`, or one whose state has no formation reference) is mixed with
//!   every lineage, as every neighbour was before.

/// The bit that marks a lineage as not settled yet.
pub const UNSETTLED: u64 = 1 << 32;

/// A reference's lineage: the origin's tag in the low 32 bits, [`UNSETTLED`] while it
/// has not settled. Lower wins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Lineage(pub u64);

impl Lineage {
    /// A robot's own lineage as it starts: its tag, not settled.
    pub fn fresh(tag: u32) -> Self {
        Self(UNSETTLED | u64::from(tag))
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

    /// A wire value as a lineage, if it is one (an origin's tag and the flag, no more).
    pub fn from_wire(raw: u64) -> Option<Self> {
        (raw <= (UNSETTLED | u64::from(u32::MAX))).then_some(Self(raw))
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
    /// How long the robot has held it with a neighbour while it was not settled, s.
    pub held_s: f64,
}

impl Claim {
    /// A robot's own lineage as it starts.
    pub fn fresh(tag: u32) -> Self {
        Self {
            lineage: Lineage::fresh(tag),
            held_s: 0.0,
        }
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
            Some((k, l)) if l < self.lineage && l.origin() != self.lineage.origin() => {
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
                if heard && !self.lineage.is_settled() {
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
        lineage.is_none_or(|l| l.origin() == self.lineage.origin())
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
    fn wire_values_beyond_a_tag_and_the_flag_are_not_lineages() {
        assert_eq!(Lineage::from_wire(UNSETTLED | 5), Some(Lineage::fresh(5)));
        assert_eq!(
            Lineage::from_wire(u64::from(u32::MAX)).map(Lineage::origin),
            Some(u32::MAX)
        );
        assert_eq!(Lineage::from_wire(UNSETTLED << 1), None);
    }
}
