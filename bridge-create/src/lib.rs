//! # bridge-create: iRobot Create robots over the Open Interface
//!
//! This crate owns everything between a `mesh-node` and an iRobot Create 1 or 2 on a
//! serial cable. It must not know about zenoh or the control law beyond the wheel-speed
//! conversion it will reuse from `mesh-node`.
//!
//! Built so far: [`oi`], the pure Open Interface codec (commands to bytes, the sensor
//! packets and their sizes, and a stream-frame parser that says `Incomplete` or
//! `Invalid` and resynchronises on the next header), and [`odometry`] for both models
//! (Create 1 from distance and angle, Create 2 from wrapping encoder counts). Still to
//! come (the bridge issue): the serial driver with its watchdog, the `create-emu`
//! emulator on a pseudo-terminal, `create-ctl`, and the node on a Create.

pub mod odometry;
pub mod oi;
