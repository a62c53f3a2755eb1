//! `create-emu` on a real pseudo-terminal: a host that opens the pty, starts the OI and
//! asks for a stream gets well-formed frames whose encoders follow the commanded wheels;
//! with faults injected, the parser counts them and stays in step.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use bridge_create::oi::command;
use bridge_create::oi::packet::{OiMode, Sensors, id};
use bridge_create::oi::stream::StreamParser;
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

struct Emu(Child);

impl Drop for Emu {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start(args: &[&str]) -> (Emu, std::fs::File) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_create-emu"))
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let port = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(line.trim())
        .unwrap();
    (Emu(child), port)
}

/// Reads the port on a thread into a channel, so every wait has a deadline.
fn reader(mut port: std::fs::File) -> mpsc::Receiver<Vec<u8>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        while let Ok(n) = port.read(&mut buf) {
            if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                break;
            }
        }
    });
    rx
}

fn frames_for(rx: &mpsc::Receiver<Vec<u8>>, parser: &mut StreamParser, window: Duration) -> Vec<Sensors> {
    let deadline = Instant::now() + window;
    let mut out = Vec::new();
    while let Some(left) = deadline.checked_duration_since(Instant::now()) {
        if let Ok(bytes) = rx.recv_timeout(left) {
            parser.push(&bytes);
            while let Some(s) = parser.next_frame() {
                out.push(s);
            }
        }
    }
    out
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
