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
    let (emu, path) = path_of(args);
    let port = std::fs::OpenOptions::new().read(true).write(true).open(path).unwrap();
    (emu, port)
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

fn path_of(args: &[&str]) -> (Emu, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_create-emu"))
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    (Emu(child), line.trim().to_owned())
}

fn wait_for(timeout: Duration, mut condition: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if condition() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    condition()
}

#[test]
fn the_watchdog_stops_the_wheels_within_250_ms_of_the_last_command() {
    use bridge_create::driver::{Driver, DriverConfig};
    use bridge_create::odometry::Model;
    let (_emu, path) = path_of(&["--model", "create2"]);
    let driver = Driver::connect(DriverConfig::new(path, Model::Create2)).unwrap();
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(400) {
        driver.command(0.2, 0.0).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    let driving = |d: &Driver| {
        d.sensors()
            .is_some_and(|s| s.requested[2] == Some(200) && s.requested[3] == Some(200))
    };
    assert!(
        wait_for(Duration::from_millis(100), || driving(&driver)),
        "{:?}",
        driver.sensors()
    );
    let last_command = Instant::now();
    let stopped = |d: &Driver| {
        d.sensors()
            .is_some_and(|s| s.requested[2] == Some(0) && s.requested[3] == Some(0))
    };
    assert!(
        wait_for(Duration::from_millis(250), || stopped(&driver)),
        "{:?}",
        driver.sensors()
    );
    assert!(
        last_command.elapsed() >= Duration::from_millis(150),
        "it must not stop before the watchdog period"
    );
    assert_eq!(driver.counters().checksum_failures, 0);
    driver.shutdown();
}

#[test]
fn shutdown_leaves_the_robot_stopped_in_passive() {
    use bridge_create::driver::{Driver, DriverConfig};
    use bridge_create::odometry::Model;
    let (_emu, path) = path_of(&["--model", "create1"]);
    let driver = Driver::connect(DriverConfig::new(path.clone(), Model::Create1)).unwrap();
    driver.command(0.3, 0.5).unwrap();
    driver.shutdown();
    let mut port = std::fs::OpenOptions::new().read(true).write(true).open(&path).unwrap();
    let rx = reader(port.try_clone().unwrap());
    port.write_all(&command::query_list(&[id::OI_MODE, 41, 42]).unwrap().0)
        .unwrap();
    let mut reply = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(2);
    while reply.len() < 5 && Instant::now() < deadline {
        if let Ok(b) = rx.recv_timeout(Duration::from_millis(100)) {
            reply.extend(b);
        }
    }
    assert_eq!(
        reply.get(..5),
        Some(&[1u8, 0, 0, 0, 0][..]),
        "Passive, both wheels at 0: {reply:?}"
    );
}

#[test]
fn a_bump_stops_the_robot_and_it_stays_stopped() {
    use bridge_create::driver::{Driver, DriverConfig};
    use bridge_create::odometry::Model;
    let (_emu, path) = path_of(&["--model", "create2", "--bump-after-s", "0.6"]);
    let driver = Driver::connect(DriverConfig::new(path, Model::Create2)).unwrap();
    let moving = |d: &Driver| d.sensors().is_some_and(|s| s.requested[2] == Some(150));
    let mut went = false;
    let deadline = Instant::now() + Duration::from_secs(5);
    while driver.hazard().is_none() && Instant::now() < deadline {
        driver.command(0.15, 0.0).unwrap();
        went |= moving(&driver);
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(went, "it drove before the bump");
    assert_eq!(driver.hazard(), Some("bump"));
    // Commands keep coming, but the wheels stay at zero.
    for _ in 0..10 {
        driver.command(0.15, 0.0).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let stopped = |d: &Driver| {
        d.sensors()
            .is_some_and(|s| s.requested[2] == Some(0) && s.requested[3] == Some(0))
    };
    assert!(
        wait_for(Duration::from_millis(200), || stopped(&driver)),
        "{:?}",
        driver.sensors()
    );
    driver.shutdown();
}
