//! The plain values the law works on.

use super::lineage::Lineage;
use super::spread::Extent;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// A planar pose in the common world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position in the world frame, metres.
    pub position_m: Vector2<f64>,
    /// Heading in the world frame, radians in (-pi, pi].
    pub heading_rad: f64,
}

impl Pose {
    /// A pose from world coordinates; the heading is wrapped into (-pi, pi].
    pub fn new(x_m: f64, y_m: f64, heading_rad: f64) -> Self {
        Self {
            position_m: Vector2::new(x_m, y_m),
            heading_rad: super::angle::wrap(heading_rad),
        }
    }

    /// Unit vector along the heading, world frame.
    pub fn heading_unit(&self) -> Vector2<f64> {
        Vector2::new(self.heading_rad.cos(), self.heading_rad.sin())
    }

    /// True when every number is finite.
    pub fn is_finite(&self) -> bool {
        self.position_m.x.is_finite() && self.position_m.y.is_finite() && self.heading_rad.is_finite()
    }
}

/// A robot's own pose with the unit vector of its heading, worked out once for the
/// parts of a tick that need both: once in the law (avoidance, the regulation, the
/// speed limits) and once for the controller's second check of the speed limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facing {
    /// The pose.
    pub pose: Pose,
    /// `(cos θ, sin θ)` of its heading.
    pub heading_unit: Vector2<f64>,
}

impl Facing {
    /// `pose`, its heading's unit vector worked out.
    pub fn new(pose: Pose) -> Self {
        Self {
            pose,
            heading_unit: pose.heading_unit(),
        }
    }
}

/// What the group is asked to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Formation and heading consensus (the paper's main law).
    #[default]
    Formation,
    /// Heading consensus alone (Remark 3.3): robots turn in place to a common heading.
    Heading,
}

/// What a robot is doing on this tick; the wire's `mode` field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Regulating to the formation pose.
    Formation,
    /// Heading-only consensus.
    Heading,
    /// Tracking an avoidance velocity ([`super::avoidance`]).
    Avoid,
    /// No neighbours (or no place in the formation): holding still.
    Hold,
    /// Halted by a stop command.
    Stopped,
}

impl Mode {
    /// Every mode.
    pub const ALL: [Mode; 5] = [Mode::Formation, Mode::Heading, Mode::Avoid, Mode::Hold, Mode::Stopped];

    /// The wire name.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Formation => "formation",
            Mode::Heading => "heading",
            Mode::Avoid => "avoid",
            Mode::Hold => "hold",
            Mode::Stopped => "stopped",
        }
    }

    /// The mode of a wire name.
    pub fn from_name(name: &str) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| m.as_str() == name)
    }
}

impl Objective {
    /// The name on the wire and in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Objective::Formation => "formation",
            Objective::Heading => "heading",
        }
    }

    /// The objective of a name.
    pub fn from_name(name: &str) -> Option<Objective> {
        [Objective::Formation, Objective::Heading]
            .into_iter()
            .find(|o| o.as_str() == name)
    }
}

/// A unicycle command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Linear speed along the heading, m/s.
    pub v_mps: f64,
    /// Angular speed, rad/s, counter-clockwise positive.
    pub w_radps: f64,
    /// What produced it.
    pub mode: Mode,
}

impl Command {
    /// Standing still in `mode`.
    pub fn still(mode: Mode) -> Self {
        Self {
            v_mps: 0.0,
            w_radps: 0.0,
            mode,
        }
    }
}

/// What the law needs of one graph neighbour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// The neighbour's pose, world frame.
    pub pose: Pose,
    /// Where it would stand now had it stopped when its next state was due, world
    /// frame: its pose carried forward over one control period at most, for a
    /// neighbour on a radio of limited range whose state said it was avoiding, which
    /// brakes and turns at once (a
    /// state not heard may have said it stopped, so it stands between this and
    /// `pose`); `pose`'s position otherwise, and while its state is no older than a
    /// period.
    pub stopped_position_m: Vector2<f64>,
    /// The neighbour's formation offset `o_j`, metres, world frame.
    pub offset_m: Vector2<f64>,
    /// The neighbour's last commanded linear speed, m/s.
    pub commanded_speed_mps: f64,
    /// This robot's own commanded linear speed when the neighbour's state was heard,
    /// m/s: what (31) compares the neighbour's speed with. Compared with the robot's
    /// speed now instead, a state's age alone reads as disagreement while speeds change.
    pub own_speed_when_heard_mps: f64,
    /// When the neighbour's feed-forward bump starts or started, s on this robot's law
    /// clock: when its state was heard less how far into its bump the state said it
    /// was (negative while its start is ahead; at the peak with no start set it says
    /// minus the delay it would wait). `None` when the state did not say.
    pub bump_started_s: Option<f64>,
    /// The tag of the robot that set that start (the neighbour's own when its state
    /// did not say).
    pub bump_origin: u32,
    /// The neighbour's tag ([`super::heading_reference::tag_of`] of its id).
    pub tag: u32,
    /// The neighbour's heading reference ([`super::heading_reference`]): what its state
    /// said, or its unit heading when it did not say.
    pub heading_reference: Vector2<f64>,
    /// The lineage of its heading reference ([`super::lineage`]), if it said.
    pub heading_lineage: Option<Lineage>,
    /// The fleet's extent as the neighbour saw it ([`super::spread`]), if it said.
    pub extent: Option<Extent>,
    /// The neighbour's formation reference ([`super::formation_reference`]) when its
    /// state was sent, if it said.
    pub formation_reference_m: Option<Vector2<f64>>,
    /// The lineage of its formation reference ([`super::lineage`]), if it said.
    pub formation_lineage: Option<Lineage>,
    /// How old the neighbour's state is, s (its pose is already carried forward to now).
    pub age_s: f64,
}

impl Neighbour {
    /// A neighbour at `pose` with offset `offset_m` that said nothing more: standing
    /// still, no bump, tag 0, its unit heading as its heading reference, no lineages,
    /// heard now.
    pub fn new(pose: Pose, offset_m: Vector2<f64>) -> Self {
        Self {
            pose,
            stopped_position_m: pose.position_m,
            offset_m,
            commanded_speed_mps: 0.0,
            own_speed_when_heard_mps: 0.0,
            bump_started_s: None,
            bump_origin: 0,
            tag: 0,
            heading_reference: pose.heading_unit(),
            heading_lineage: None,
            extent: None,
            formation_reference_m: None,
            formation_lineage: None,
            age_s: 0.0,
        }
    }
}

/// Where an obstacle comes from; it decides the clearance the safety layer keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleKind {
    /// Another robot (any robot heard, not only graph neighbours). It moves too, so the
    /// safety layer lets each robot close only half of the gap.
    Robot,
    /// A static circular obstacle of the environment.
    Static,
}

/// A circular obstacle in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Centre, metres, world frame.
    pub centre_m: Vector2<f64>,
    /// Radius of the obstacle's own body, metres: 0 for a robot (the avoidance radius
    /// `r` already allows for robot bodies; the safety layer adds them), the circle's
    /// radius for a static obstacle.
    pub radius_m: f64,
    /// The obstacle's velocity, m/s, world frame: a heard robot's last commanded
    /// velocity, a sensed robot's measured one, zero for a static circle.
    pub velocity_mps: Vector2<f64>,
    /// Robot or static.
    pub kind: ObstacleKind,
    /// Whether the robot said it was avoiding (its state's mode); false for a robot
    /// only sensed, whose mode is not known, and for a static circle.
    pub avoiding: bool,
}

impl Obstacle {
    /// Another robot at `centre_m` moving at `velocity_mps`.
    pub fn robot(centre_m: Vector2<f64>, velocity_mps: Vector2<f64>) -> Self {
        Self {
            centre_m,
            radius_m: 0.0,
            velocity_mps,
            kind: ObstacleKind::Robot,
            avoiding: false,
        }
    }

    /// This obstacle, marked as a robot that said it was `avoiding`.
    pub fn said_avoiding(self, avoiding: bool) -> Self {
        Self { avoiding, ..self }
    }

    /// Another robot at `pose` driving at `speed_mps` along its heading.
    pub fn robot_at(pose: &Pose, speed_mps: f64) -> Self {
        Self::robot(pose.position_m, pose.heading_unit() * speed_mps)
    }

    /// A static circle.
    pub fn circle(centre_m: Vector2<f64>, radius_m: f64) -> Self {
        Self {
            centre_m,
            radius_m,
            velocity_mps: Vector2::zeros(),
            kind: ObstacleKind::Static,
            avoiding: false,
        }
    }
}
