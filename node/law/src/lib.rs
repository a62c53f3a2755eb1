//! The control law of Jin & Gans (2017), "Collision-free formation and heading consensus
//! of nonholonomic robots as a pose regulation problem", as pure functions.
//!
//! Nothing here is async, reads a clock or does I/O: time comes in as an argument, and
//! the state kept between ticks ([`LawState`]: the bump timer, the avoidance latch, the
//! heading and formation references, the fleet's extent) is the caller's. Equation
//! numbers in the docs are the paper's. Where the paper is ambiguous or wrong, or fails
//! on graphs it did not try, the decision taken is marked **Decision** where it is
//! implemented:
//!
//! - [`heading_reference`]: headings agree through linear consensus on a shared
//!   reference vector, not by averaging headings on the circle (which can twist).
//! - [`formation_reference`]: robots regulate to their slots around a shared reference
//!   point the fleet runs consensus on, not to the neighbour mean of (18).
//! - [`lineage`]: the lowest lineage's references flood the fleet one hop a tick, so
//!   the fleet agrees in as many ticks as its diameter.
//! - [`feed_forward`]: the feed-forward speed keeps its peak until the whole fleet is
//!   formed ([`spread`]), and the fleet agrees on one start for its bump.
//! - [`avoidance`]: reciprocal velocity obstacles ([`orca`]) in place of (41)-(50).
//! - [`connectivity`]: a robot keeps the radio links the fleet needs to stay connected.
//! - [`smoothing`]: acceleration limits on the commands, braking left immediate.
//! - [`safety`]: a layer beyond the paper that keeps bodies apart.
//! - [`wheels`]: wheel saturation that keeps the commanded curvature.

pub mod angle;
pub mod avoidance;
pub mod connectivity;
pub mod consensus;
pub mod feed_forward;
pub mod formation_reference;
pub mod gains;
pub mod heading_reference;
pub mod law;
pub mod lineage;
pub mod orca;
pub mod regulation;
pub mod safety;
pub mod smoothing;
pub mod spread;
pub mod state;
pub mod types;
pub mod way_round;
pub mod wheels;

pub use feed_forward::FeedForward;
pub use gains::{DriveLimits, Gains, GainsError};
pub use law::{LawInput, command};
pub use spread::Extent;
pub use state::LawState;
pub use types::{Command, Facing, Mode, Neighbour, Objective, Obstacle, ObstacleKind, Pose};
pub use wheels::WheelSpeeds;
