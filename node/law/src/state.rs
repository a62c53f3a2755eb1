//! What the law remembers between ticks.

use super::feed_forward::FeedForward;

/// One robot's law state; start from `default()`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LawState {
    /// The feed-forward bump timer.
    pub feed_forward: FeedForward,
    /// Whether the robot was avoiding on the last tick (the avoidance latch).
    pub avoiding: bool,
}
