//! The driver against `create-emu` over a real pseudo-terminal: watchdog, hazard stop,
//! safe shutdown, reconnecting, and a square driven by odometry.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

mod common;

use bridge_create::driver::{Driver, DriverConfig};
use bridge_create::odometry::Model;
use bridge_create::oi::command;
use bridge_create::oi::packet::id;
use common::{Emu, reader, reply, wait_for};
use std::io::Write;
use std::time::{Duration, Instant};

#[test]
fn the_watchdog_stops_the_wheels_within_250_ms_of_the_last_command() {
    let emu = Emu::start(&["--model", "create2"]);
    let path = emu.path.clone();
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
    let emu = Emu::start(&["--model", "create1"]);
    let path = emu.path.clone();
    let driver = Driver::connect(DriverConfig::new(path.clone(), Model::Create1)).unwrap();
    driver.command(0.3, 0.5).unwrap();
    driver.shutdown();
    let mut port = emu.open();
    let rx = reader(port.try_clone().unwrap());
    port.write_all(&command::query_list(&[id::OI_MODE, 41, 42]).unwrap().0)
        .unwrap();
    let reply = reply(&rx, 5);
    assert_eq!(
        reply.get(..5),
        Some(&[1u8, 0, 0, 0, 0][..]),
        "Passive, both wheels at 0: {reply:?}"
    );
}

#[test]
fn a_bump_stops_the_robot_and_it_stays_stopped() {
    let emu = Emu::start(&["--model", "create2", "--bump-after-s", "0.6"]);
    let path = emu.path.clone();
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

fn scratch(label: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("bridge-create-{label}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("create")
}

/// Commands `(v, w)` every 20 ms until `done` holds or `timeout` passes; commands that
/// fail while the link is down are part of the test.
fn drive_until(driver: &Driver, v: f64, timeout: Duration, mut done: impl FnMut(&Driver) -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        let _ = driver.command(v, 0.0);
        if done(driver) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

fn wheels_at(d: &Driver, mm_s: i16) -> bool {
    d.sensors()
        .is_some_and(|s| s.requested[2] == Some(mm_s) && s.requested[3] == Some(mm_s))
}

#[test]
fn the_driver_reconnects_after_the_emulator_is_restarted() {
    let link = scratch("restart");
    let link_arg = link.to_str().unwrap().to_owned();
    let emu = Emu::start(&["--model", "create2", "--link", &link_arg]);
    let driver = Driver::connect(DriverConfig::new(link_arg.clone(), Model::Create2)).unwrap();
    assert!(drive_until(&driver, 0.2, Duration::from_secs(2), |d| wheels_at(d, 200)));
    std::thread::sleep(Duration::from_millis(300));
    drop(emu); // SIGKILL: the pty goes away with the process
    assert!(
        wait_for(Duration::from_secs(1), || !driver.status().link_up),
        "{:?}",
        driver.status()
    );
    let before = driver.odometry();
    assert!(before.x_m > 0.03, "it drove before the restart: {before:?}");
    assert!(
        driver.command(0.2, 0.0).is_err(),
        "a command while the link is down says so"
    );

    let emu = Emu::start(&["--model", "create2", "--link", &link_arg]);
    assert!(
        wait_for(Duration::from_secs(3), || driver.status().link_up),
        "{:?}",
        driver.status()
    );
    let status = driver.status();
    assert_eq!(status.reconnects, 1);
    // The restarted robot's encoders start again from 0; odometry must not jump.
    let after = driver.odometry();
    assert!(
        (after.x_m - before.x_m).abs() < 0.01 && (after.y_m - before.y_m).abs() < 0.01,
        "{before:?} -> {after:?}"
    );
    assert!(drive_until(&driver, 0.2, Duration::from_secs(2), |d| wheels_at(d, 200)));
    driver.shutdown();
    let end = emu.finish();
    assert_eq!(end["mode"], "Off", "shutdown leaves a Create 2 off: {end}");
    assert_eq!(end["wheels_mm_s"], serde_json::json!([0, 0]));
    let _ = std::fs::remove_dir_all(link.parent().unwrap());
}

#[test]
fn an_unplugged_cable_is_noticed_and_the_link_comes_back_when_replugged() {
    let link = scratch("unplug");
    let link_arg = link.to_str().unwrap().to_owned();
    let emu = Emu::start(&[
        "--model",
        "create1",
        "--link",
        &link_arg,
        "--disconnect-after-s",
        "1.0",
        "--reconnect-after-s",
        "0.6",
    ]);
    let driver = Driver::connect(DriverConfig::new(link_arg.clone(), Model::Create1)).unwrap();
    assert!(drive_until(&driver, 0.1, Duration::from_secs(2), |d| !d
        .status()
        .link_up));
    assert!(
        drive_until(&driver, 0.1, Duration::from_secs(3), |d| d.status().link_up),
        "{:?}",
        driver.status()
    );
    assert!(drive_until(&driver, 0.1, Duration::from_secs(2), |d| wheels_at(d, 100)));
    assert_eq!(driver.status().reconnects, 1);
    driver.shutdown();
    let end = emu.finish();
    assert_eq!(end["disconnects"], 1);
    assert_eq!(
        (end["mode"].as_str(), &end["wheels_mm_s"]),
        (Some("Passive"), &serde_json::json!([0, 0]))
    );
    let _ = std::fs::remove_dir_all(link.parent().unwrap());
}

#[test]
fn a_silent_robot_is_stopped_and_the_driver_keeps_trying() {
    let emu = Emu::start(&["--model", "create2", "--silent-after-s", "1.0"]);
    let driver = Driver::connect(DriverConfig::new(emu.path.clone(), Model::Create2)).unwrap();
    assert!(drive_until(&driver, 0.2, Duration::from_secs(1), |d| wheels_at(d, 200)));
    assert!(drive_until(&driver, 0.2, Duration::from_secs(3), |d| !d
        .status()
        .link_up));
    let status = driver.status();
    assert!(
        status
            .link_error
            .as_deref()
            .is_some_and(|e| e.contains("no valid frame")),
        "{status:?}"
    );
    // Commands are refused while it is down, so the robot's wheels stay stopped.
    for _ in 0..10 {
        assert!(driver.command(0.2, 0.0).is_err());
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(driver);
    let end = emu.finish();
    assert_eq!(end["wheels_mm_s"], serde_json::json!([0, 0]), "{end}");
}

/// Drives a 1 m square with `create-ctl square` on an emulator started with `faults`
/// and returns how far the emulated body ends from where it started (m, rad), how far
/// odometry is from the body (m), and create-ctl's stream line.
fn square(model: &str, faults: &[&str]) -> (f64, f64, f64, String) {
    let emu = Emu::start(&[&["--model", model], faults].concat());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_create-ctl"))
        .args(["--port", &emu.path, "--model", model, "square", "--side-m", "1"])
        .args(["--speed-mps", "0.4", "--turn-radps", "2"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    let line = text.lines().find(|l| l.starts_with("square done")).unwrap();
    let nums: Vec<f64> = line.split_whitespace().filter_map(|w| w.parse().ok()).collect();
    let stream = text.lines().find(|l| l.starts_with("stream")).unwrap().to_owned();
    let end = emu.finish();
    let p = &end["pose"];
    let (x, y, th) = (
        p["x_m"].as_f64().unwrap(),
        p["y_m"].as_f64().unwrap(),
        p["heading_rad"].as_f64().unwrap(),
    );
    let heading_err = (th + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let odometry_err = (nums[0] - x).hypot(nums[1] - y);
    eprintln!(
        "{model} square {faults:?}: body ends {:.4} m, {:.3} deg from the start; odometry {odometry_err:.4} m off the body; {stream}; {end}",
        x.hypot(y),
        heading_err.to_degrees()
    );
    (x.hypot(y), heading_err, odometry_err, stream)
}

/// The bound on the square: 2 cm and 2° from the start. The emulated wheels do not slip,
/// so what is left is encoder and 15 ms sampling error and the pilot's tolerances
/// (3 mm at a corner, 0.5° facing).
const SQUARE_END_M: f64 = 0.02;
const SQUARE_END_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

#[test]
fn a_create2_drives_a_1_m_square_by_encoder_odometry_and_ends_at_the_start() {
    let (end_m, end_rad, odo_m, _) = square("create2", &[]);
    assert!(
        end_m < SQUARE_END_M && end_rad.abs() < SQUARE_END_RAD,
        "{end_m} m, {end_rad} rad"
    );
    assert!(odo_m < 0.01, "odometry {odo_m} m off the body");
}

#[test]
fn a_create1_drives_a_1_m_square_by_distance_and_angle_and_ends_at_the_start() {
    let (end_m, end_rad, odo_m, _) = square("create1", &[]);
    assert!(
        end_m < SQUARE_END_M && end_rad.abs() < SQUARE_END_RAD,
        "{end_m} m, {end_rad} rad"
    );
    assert!(odo_m < 0.01, "odometry {odo_m} m off the body");
}

#[test]
fn under_corrupted_and_dropped_bytes_the_square_still_ends_at_the_start() {
    // Encoder counts are absolute, so a lost frame loses no motion on a Create 2.
    let faults = [
        "--corrupt-checksum-probability",
        "0.05",
        "--drop-byte-probability",
        "0.001",
        "--seed",
        "7",
    ];
    let (end_m, end_rad, odo_m, stream) = square("create2", &faults);
    let count = |what: &str| -> u64 {
        let at = stream.find(what).unwrap();
        stream[..at]
            .split_whitespace()
            .last()
            .unwrap()
            .trim_end_matches(',')
            .parse()
            .unwrap()
    };
    assert!(count("checksum failures") > 0 && count("resyncs") > 0, "{stream}");
    assert!(
        end_m < SQUARE_END_M && end_rad.abs() < SQUARE_END_RAD,
        "{end_m} m, {end_rad} rad"
    );
    assert!(odo_m < 0.01, "odometry {odo_m} m off the body");
}

#[test]
fn create_ctl_interrupted_mid_drive_leaves_the_robot_stopped_in_passive() {
    let emu = Emu::start(&["--model", "create1"]);
    let mut ctl = std::process::Command::new(env!("CARGO_BIN_EXE_create-ctl"))
        .args([
            "--port", &emu.path, "--model", "create1", "drive", "0.3", "0.2", "--for-s", "30",
        ])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let pid = nix::unistd::Pid::from_raw(ctl.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
    let deadline = Instant::now() + Duration::from_secs(3);
    let status = loop {
        if let Some(s) = ctl.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "create-ctl must end soon after SIGINT");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success());
    let end = emu.finish();
    assert!(end["pose"]["x_m"].as_f64().unwrap() > 0.05, "it drove: {end}");
    assert_eq!(
        (end["mode"].as_str(), &end["wheels_mm_s"]),
        (Some("Passive"), &serde_json::json!([0, 0]))
    );
}

#[test]
fn create_ctl_info_reports_and_stop_works_without_a_stream() {
    let emu = Emu::start(&["--model", "create1"]);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_create-ctl"))
        .args(["--port", &emu.path, "--model", "create1", "info"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("mode       Safe") && text.contains("15.00 V"), "{text}");
    // Another host drives the robot; `stop` halts it.
    let mut port = emu.open();
    for b in [
        command::start(),
        command::full(),
        command::drive_direct(250, 250).unwrap(),
    ] {
        port.write_all(&b.0).unwrap();
    }
    drop(port);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_create-ctl"))
        .args(["--port", &emu.path, "--model", "create1", "stop"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let end = emu.finish();
    assert_eq!(
        (end["mode"].as_str(), &end["wheels_mm_s"]),
        (Some("Passive"), &serde_json::json!([0, 0]))
    );
}

#[test]
fn a_panic_while_driving_leaves_the_robot_stopped_in_passive() {
    let emu = Emu::start(&["--model", "create1"]);
    let path = emu.path.clone();
    let outcome = std::thread::spawn(move || {
        let driver = Driver::connect(DriverConfig::new(path, Model::Create1)).unwrap();
        assert!(drive_until(&driver, 0.3, Duration::from_secs(2), |d| wheels_at(d, 300)));
        panic!("a bug in the code that owns the driver");
    })
    .join();
    assert!(outcome.is_err(), "the thread panicked");
    let end = emu.finish();
    assert!(end["pose"]["x_m"].as_f64().unwrap() > 0.0, "it drove: {end}");
    assert_eq!(
        (end["mode"].as_str(), &end["wheels_mm_s"]),
        (Some("Passive"), &serde_json::json!([0, 0])),
        "unwinding dropped the driver, which stopped the robot"
    );
}
