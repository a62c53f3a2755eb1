//! The iRobot Create Open Interface, as pure functions over bytes: [`command`] encodes
//! what the host sends, [`packet`] knows every sensor packet's id, size and meaning,
//! [`stream`] parses the 15 ms sensor stream.
//!
//! All 16-bit values are big-endian two's complement, as the spec says.

pub mod command;
pub mod packet;
pub mod stream;
