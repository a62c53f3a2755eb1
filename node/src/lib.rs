//! # mesh-node: the robot
//!
//! This crate owns everything one robot runs: the Jin & Gans (2017) control law as pure
//! functions ([`control`]), the table of peers the robot hears ([`neighbours`]), the
//! [`controller::Controller`] that ties them into one control tick, the sans-I/O node
//! core ([`core::NodeCore`]: inbox, controller, formation and stop state, digests; what
//! the zenoh driver [`runtime::Node`], the lockstep simulator and the soak all run), the
//! fleet digest ([`digest`]), the passive watcher ([`watch`], [`operator`]), the fleet
//! metrics every tool reports ([`metrics`]), and the uniform grid used to find nearby
//! robots ([`spatial`]).
//!
//! It must not know about the simulator or the viewer: those feed it poses and neighbour
//! states and take its commands. Its robot bases are a simulated unicycle
//! ([`base::SimBase`]) and the iRobot Create ([`create_base::CreateBase`], over the
//! `bridge-create` driver).

pub mod access;
pub mod authority;
pub mod base;
pub mod cli;
pub mod clock;
pub mod config;
pub mod controller;
pub mod core;
pub mod create_base;
pub mod digest;
pub mod fleet;
pub mod id;
pub mod inbox;
pub mod keys;
pub mod mesh;
pub mod metrics;
pub mod neighbours;
pub mod operator;
pub mod process;
pub mod ros2;
pub mod route;
pub mod runtime;
pub mod slots;
pub mod spatial;
pub mod tls;
pub mod watch;
pub mod wire;

/// The control law, from its own crate ([`mesh_law`]), so a robot bridge can use its
/// wheel saturation without the mesh.
pub use mesh_law as control;

pub use control::{Command, Gains, Mode, Objective, Pose};
pub use controller::Controller;
pub use id::RobotId;
