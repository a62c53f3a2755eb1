//! `create-emu` on a real pseudo-terminal: a host that opens the pty, starts the OI and
//! asks for a stream gets well-formed frames whose encoders follow the commanded wheels;
//! with faults injected, the parser counts them and stays in step.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

mod common;

use bridge_create::oi::command;
use bridge_create::oi::packet::{OiMode, id};
use bridge_create::oi::stream::StreamParser;
use common::{Emu, frames_for, reader};
use std::io::Write;
use std::time::Duration;

fn start(args: &[&str]) -> (Emu, std::fs::File) {
    let emu = Emu::start(args);
    let port = emu.open();
    (emu, port)
}

#[test]
fn a_host_gets_a_stream_whose_encoders_follow_the_wheels() {
    let (_emu, mut port) = start(&["--model", "create2"]);
    let rx = reader(port.try_clone().unwrap());
    for bytes in [
        command::start(),
        command::safe(),
        command::stream(&[id::BUMPS_WHEEL_DROPS, id::LEFT_ENCODER, id::RIGHT_ENCODER, id::OI_MODE]).unwrap(),
        command::drive_direct(200, 200).unwrap(),
    ] {
        port.write_all(&bytes.0).unwrap();
    }
    let mut parser = StreamParser::new();
    let frames = frames_for(&rx, &mut parser, Duration::from_millis(800));
    assert!(frames.len() >= 20, "a frame every 15 ms: got {}", frames.len());
    let (first, last) = (frames.first().unwrap(), frames.last().unwrap());
    assert_eq!(last.oi_mode, Some(OiMode::Safe));
    let advanced = last.encoders[0].unwrap().wrapping_sub(first.encoders[0].unwrap());
    assert!(advanced > 100, "the left encoder must count while driving: {advanced}");
    assert_eq!(parser.counters().checksum_failures, 0);
}

#[test]
fn injected_faults_are_counted_and_the_stream_recovers() {
    let (_emu, mut port) = start(&[
        "--model",
        "create1",
        "--corrupt-checksum-probability",
        "0.2",
        "--drop-byte-probability",
        "0.01",
        "--seed",
        "3",
    ]);
    let rx = reader(port.try_clone().unwrap());
    port.write_all(&command::start().0).unwrap();
    port.write_all(&command::stream(&[id::DISTANCE, id::ANGLE, id::OI_MODE]).unwrap().0)
        .unwrap();
    let mut parser = StreamParser::new();
    let frames = frames_for(&rx, &mut parser, Duration::from_millis(800));
    let c = parser.counters();
    assert!(c.checksum_failures > 0 && c.resyncs > 0, "{c:?}");
    assert!(frames.len() >= 10, "good frames keep coming: {} ({c:?})", frames.len());
    // An 8-bit checksum lets about 1 in 256 damaged frames through with wrong values; the
    // great majority must carry the robot's true mode.
    let right = frames.iter().filter(|f| f.oi_mode == Some(OiMode::Passive)).count();
    assert!(
        right * 10 >= frames.len() * 9,
        "{right} of {} frames in Passive",
        frames.len()
    );
}
