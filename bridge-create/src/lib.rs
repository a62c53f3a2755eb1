//! # bridge-create: iRobot Create robots over the Open Interface
//!
//! This crate will own everything between a `mesh-node` and an iRobot Create 1 or 2 on
//! a serial cable: the Open Interface codec (bytes in, bytes out, a stream parser that
//! resynchronises), the serial driver with its watchdog, odometry for both models, and
//! an emulator for tests. It must not know about zenoh or the control law beyond the
//! wheel-speed conversion it reuses from `mesh-node`.
//!
//! Status: not built yet (the bridge issue); the workspace member exists so the layout
//! is fixed from the start.
