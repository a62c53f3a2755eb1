//! The control law of Jin & Gans (2017), "Collision-free formation and heading consensus
//! of nonholonomic robots as a pose regulation problem", as pure functions.
//!
//! Nothing here is async, reads a clock or does I/O: time comes in as an argument, and
//! the only state is the feed-forward speed's bump timer ([`FeedForward`]), which the
//! caller owns. Equation numbers in the docs are the paper's. Where the paper is
//! ambiguous or wrong, the decision taken is marked **Decision** where it is implemented:
//!
//! - [`consensus`]: the consensus target is the neighbour mean (which converges to the
//!   degree-weighted average, not the plain one).
//! - [`heading_reference`]: headings agree through linear consensus on a shared
//!   reference vector, not by averaging headings on the circle (which can twist).
//! - [`feed_forward`]: the feed-forward speed keeps its peak until the whole fleet is
//!   formed ([`spread`]), not only until speeds agree.
//! - [`smoothing`]: acceleration limits on the commands, braking left immediate.
//! - [`avoidance`]: the avoidance goal is a world pose, compared with the real pose.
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
pub mod orca;
pub mod regulation;
pub mod safety;
pub mod smoothing;
pub mod spread;
pub mod state;
pub mod types;
pub mod wheels;

pub use feed_forward::FeedForward;
pub use gains::{DriveLimits, Gains, GainsError};
pub use law::{LawInput, command};
pub use spread::Extent;
pub use state::LawState;
pub use types::{Command, Mode, Neighbour, Objective, Obstacle, ObstacleKind, Pose};
pub use wheels::WheelSpeeds;
