//! # bridge-create: iRobot Create robots over the Open Interface
//!
//! This crate owns everything between a `mesh-node` and an iRobot Create 1 or 2 on a
//! serial cable. It knows nothing of zenoh or the mesh; of the control law it uses only
//! the curvature-preserving wheel saturation (`mesh-law`).
//!
//! - [`oi`]: the pure Open Interface codec: commands to bytes, the sensor packets and
//!   their sizes, and a stream-frame parser that says `Incomplete` or `Invalid` and
//!   resynchronises on the next header.
//! - [`odometry`]: both models (Create 1 from distance and angle, Create 2 from wrapping
//!   encoder counts), refusing steps no wheel can make; [`battery`]: packets 21-26 in SI
//!   units.
//! - [`driver`]: the robot on a real serial port: OI start, a 15 ms stream, `(v, w)` to
//!   wheel speeds, a watchdog, stop on bump / wheel drop / cliff, reconnecting after a
//!   serial error, an unplug or silence, and a safe shutdown.
//! - [`square`]: a square driven by odometry, the classic odometry check.
//! - [`emu`]: the robot's byte-level behaviour as a pure state machine.
//!
//! Binaries: `create-ctl` (a person at a robot: `info`, `drive`, `square`, `stop`) and
//! `create-emu` (the emulator served on a pseudo-terminal, with faults). `mesh-node run
//! --base create` runs a node on the driver. `docs/hardware.md` is the user's guide.

pub mod battery;
pub mod driver;
pub mod emu;
pub mod odometry;
pub mod oi;
pub mod square;
