//! What the law remembers between ticks.

use super::avoidance::AvoidanceState;
use super::feed_forward::FeedForward;
use super::formation_reference::FormationReference;
use super::spread::Extent;
use nalgebra::Vector2;

/// One robot's law state; start from `default()`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LawState {
    /// The feed-forward bump timer.
    pub feed_forward: FeedForward,
    /// The avoidance latch and deadlock clock ([`super::avoidance`]).
    pub avoidance: AvoidanceState,
    /// The heading reference `z_i` ([`super::heading_reference`]); `None` until the
    /// first tick, which starts it from the robot's heading.
    pub heading_reference: Option<Vector2<f64>>,
    /// The fleet's extent as of the last tick under the formation objective
    /// ([`super::spread`]), for the robot's state.
    pub extent: Option<Extent>,
    /// When the robot last had a neighbour under the formation it holds, s.
    pub last_neighbour_s: Option<f64>,
    /// The formation reference ([`super::formation_reference`]), if one has started.
    pub formation_reference: Option<FormationReference>,
}

impl LawState {
    /// The state a new formation (or a stop) starts from: the bump timer, the avoidance
    /// latch, the extent, the formation reference and the time alone start again; the
    /// heading reference is kept, since the agreement on a heading does not depend on
    /// the formation.
    pub fn restart(&mut self) {
        *self = Self {
            heading_reference: self.heading_reference,
            ..Self::default()
        };
    }
}
