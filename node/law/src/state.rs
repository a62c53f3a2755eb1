//! What the law remembers between ticks.

use super::avoidance::AvoidanceState;
use super::feed_forward::FeedForward;
use super::formation_reference::FormationReference;
use super::lineage::Claim;
use super::spread::Estimate;
use super::way_round::WayRound;
use nalgebra::Vector2;

/// One robot's law state; start from `default()`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LawState {
    /// The feed-forward bump timer.
    pub feed_forward: FeedForward,
    /// The avoidance latch and deadlock clock ([`super::avoidance`]).
    pub avoidance: AvoidanceState,
    /// The heading reference `z_i` ([`super::heading_reference`]); `None` until the
    /// first tick, which starts it from the robot's heading.
    pub heading_reference: Option<Vector2<f64>>,
    /// The lineage of the heading reference ([`super::lineage`]); `None` until the
    /// first tick.
    pub heading_claim: Option<Claim>,
    /// The fleet's extent as of the last tick under the formation objective
    /// ([`super::spread`]), for the robot's state and its next tick.
    pub extent: Option<Estimate>,
    /// When the robot last had a neighbour under the formation it holds, s.
    pub last_neighbour_s: Option<f64>,
    /// When the robot last had no neighbour under the formation it holds, s.
    pub last_alone_s: Option<f64>,
    /// The formation reference ([`super::formation_reference`]), if one has started.
    pub formation_reference: Option<FormationReference>,
    /// The lineage of the formation reference ([`super::lineage`]), if one has started.
    pub formation_claim: Option<Claim>,
    /// The links it may let open, being the longest of a cycle, and what it tells its
    /// neighbours of theirs ([`super::way_round`]).
    pub way_round: WayRound,
    /// Whether the robot drives straight at its slot, being far from it
    /// ([`Gains::approach_m`](super::gains::Gains::approach_m)).
    pub approaching: bool,
}

impl LawState {
    /// The state a new formation (or a stop) starts from: the bump timer, the avoidance
    /// latch, the extent and the time alone start again. The heading and formation
    /// references and their lineages are kept: the fleet already agrees on them, and
    /// the new formation forms around the point the old one did, with nothing to agree
    /// on again. The formation reference stops drifting where the last tick left it,
    /// for as long as the robot holds: the drift was the old command's.
    pub fn restart(&mut self) {
        *self = Self {
            heading_reference: self.heading_reference,
            heading_claim: self.heading_claim,
            formation_reference: self.formation_reference.map(|r| FormationReference {
                drift_mps: Vector2::zeros(),
                ..r
            }),
            formation_claim: self.formation_claim,
            ..Self::default()
        };
    }

    /// The fleet's drift as this robot's formation reference moves, m/s (world frame):
    /// zero without one (a robot that holds keeps its last drift).
    pub fn drift_mps(&self) -> Vector2<f64> {
        self.formation_reference.map_or(Vector2::zeros(), |r| r.drift_mps)
    }
}
