//! # bridge-create: iRobot Create robots over the Open Interface
//!
//! This crate owns everything between a `mesh-node` and an iRobot Create 1 or 2 on a
//! serial cable. It must not know about zenoh or the control law beyond the wheel-speed
//! conversion it will reuse from `mesh-node`.
//!
//! Built so far: [`oi`], the pure Open Interface codec (commands to bytes, the sensor
//! packets and their sizes, and a stream-frame parser that says `Incomplete` or
//! `Invalid` and resynchronises on the next header), and [`odometry`] for both models
//! (Create 1 from distance and angle, Create 2 from wrapping encoder counts), and
//! [`emu`], the robot's byte-level behaviour as a pure state machine, which the
//! `create-emu` binary serves on a pseudo-terminal (it prints the pty's path; faults:
//! dropped bytes, corrupted checksums, going silent), and [`driver`], the robot on a
//! real serial port (OI start, stream, `(v, w)` to wheel speeds with curvature-keeping
//! saturation, a watchdog, stop on bump / wheel drop / cliff, a safe shutdown). Still to
//! come (the bridge issue): reconnecting after a serial error, `create-ctl`, and the node
//! on a Create.

pub mod battery;
pub mod driver;
pub mod emu;
pub mod odometry;
pub mod oi;
pub mod square;
