//! `create-ctl`: a terminal tool for a person at a robot. It talks to the robot through
//! the same driver `mesh-node --base create` uses, so it sends the same bytes: `info`
//! prints mode, battery, hazards and odometry counters; `drive` holds a speed for a
//! while; `square` drives a square by odometry (the classic odometry check); `stop`
//! sends the driver's shutdown bytes without waiting for a stream. Ctrl-C or SIGTERM
//! stop the wheels and leave the robot in Passive.

use anyhow::Context;
use bridge_create::driver::{Driver, DriverConfig, DriverStatus, shutdown_bytes};
use bridge_create::odometry::Model;
use bridge_create::square::SquarePilot;
use clap::{Parser, Subcommand};
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Drive and inspect one iRobot Create over its serial cable.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// The serial port, e.g. /dev/ttyUSB0.
    #[arg(long)]
    port: String,
    /// Which robot.
    #[arg(long, value_enum, default_value = "create2")]
    model: Model,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print mode, battery, bumps, wheel drops, cliffs, odometry and stream counters.
    Info,
    /// Drive at V_MPS and W_RADPS for --for-s seconds, then stop.
    Drive {
        /// Linear speed, m/s.
        #[arg(allow_hyphen_values = true)]
        v_mps: f64,
        /// Angular speed, rad/s (counter-clockwise positive).
        #[arg(allow_hyphen_values = true)]
        w_radps: f64,
        /// How long, s.
        #[arg(long, default_value_t = 1.0)]
        for_s: f64,
    },
    /// Drive a counter-clockwise square by odometry and print where odometry ends.
    Square {
        /// Side, m.
        #[arg(long, default_value_t = 1.0)]
        side_m: f64,
        /// Top linear speed, m/s.
        #[arg(long, default_value_t = 0.2)]
        speed_mps: f64,
        /// Top turn rate, rad/s.
        #[arg(long, default_value_t = 1.0)]
        turn_radps: f64,
    },
    /// Stop the wheels and leave the OI in Passive (Off on a Create 2).
    Stop,
}

/// Commands are repeated this often, well inside the driver's 200 ms watchdog.
const COMMAND_PERIOD: Duration = Duration::from_millis(20);

fn print_status(s: &DriverStatus) {
    println!("link       {}", if s.link_up { "up" } else { "down" });
    println!("mode       {}", s.mode.map_or("unknown".into(), |m| format!("{m:?}")));
    match s.battery {
        Some(b) => println!(
            "battery    {:.2} V, {:+.2} A, {:.2} / {:.2} Ah{}, {}",
            b.voltage_v,
            b.current_a,
            b.charge_ah,
            b.capacity_ah,
            b.fraction().map_or(String::new(), |f| format!(" ({:.0} %)", f * 100.0)),
            b.charging.as_str()
        ),
        None => println!("battery    unknown"),
    }
    println!("hazard     {}", s.hazard.unwrap_or("none"));
    println!(
        "odometry   x {:.3} m, y {:.3} m, heading {:.1} deg",
        s.odometry.x_m,
        s.odometry.y_m,
        s.odometry.theta_rad.to_degrees()
    );
    println!(
        "stream     {} frames, {} checksum failures, {} resyncs, {} implausible, {} reconnects",
        s.counters.frames, s.counters.checksum_failures, s.counters.resyncs, s.implausible_frames, s.reconnects
    );
}

/// Commands what `next` says every period until it says `None`, time runs out or a
/// signal comes; then stops the wheels.
fn drive_loop(
    driver: &Driver,
    quit: &AtomicBool,
    limit: Duration,
    mut next: impl FnMut(&Driver) -> Option<(f64, f64)>,
) -> anyhow::Result<()> {
    let start = Instant::now();
    while !quit.load(Ordering::SeqCst) && start.elapsed() < limit {
        let Some((v, w)) = next(driver) else { break };
        driver.command(v, w)?;
        if let Some(h) = driver.hazard() {
            anyhow::bail!("stopped: {h}");
        }
        std::thread::sleep(COMMAND_PERIOD);
    }
    driver.command(0.0, 0.0)?;
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let model = cli.model;
    if let Cmd::Stop = cli.command {
        let mut port = serialport::new(cli.port.as_str(), model.baud())
            .timeout(Duration::from_millis(200))
            .open()
            .with_context(|| format!("cannot open {}", cli.port))?;
        port.write_all(&shutdown_bytes(model))?;
        port.flush()?;
        println!("stopped; the OI is in Passive");
        return Ok(());
    }
    let quit = Arc::new(AtomicBool::new(false));
    let q = quit.clone();
    ctrlc::set_handler(move || q.store(true, Ordering::SeqCst)).context("cannot install the signal handler")?;
    // On every way out of here, including a panic, dropping the driver stops the robot.
    let driver = Driver::connect(DriverConfig::new(cli.port.clone(), model))?;
    let outcome = match cli.command {
        Cmd::Info => {
            // One full frame's worth of battery and mode values.
            std::thread::sleep(Duration::from_millis(100));
            print_status(&driver.status());
            Ok(())
        }
        Cmd::Drive { v_mps, w_radps, for_s } => {
            anyhow::ensure!(v_mps.is_finite() && w_radps.is_finite(), "speeds must be finite");
            anyhow::ensure!(for_s.is_finite() && for_s >= 0.0, "--for-s must be >= 0, got {for_s}");
            let r = drive_loop(&driver, &quit, Duration::from_secs_f64(for_s), |_| {
                Some((v_mps, w_radps))
            });
            print_status(&driver.status());
            r
        }
        Cmd::Square {
            side_m,
            speed_mps,
            turn_radps,
        } => {
            for (name, v) in [
                ("--side-m", side_m),
                ("--speed-mps", speed_mps),
                ("--turn-radps", turn_radps),
            ] {
                anyhow::ensure!(v.is_finite() && v > 0.0, "{name} must be positive, got {v}");
            }
            let mut pilot = SquarePilot::new(driver.odometry(), side_m, speed_mps, turn_radps);
            // Generous: four sides at a tenth of the top speed, plus the turns.
            let limit = Duration::from_secs_f64(40.0 * side_m / speed_mps + 60.0);
            let r = drive_loop(&driver, &quit, limit, |d| pilot.step(d.odometry()));
            print_status(&driver.status());
            let o = driver.odometry();
            println!(
                "square done: odometry ends at x {:.4} m, y {:.4} m, heading {:.2} deg",
                o.x_m,
                o.y_m,
                o.theta_rad.to_degrees()
            );
            r
        }
        Cmd::Stop => Ok(()),
    };
    driver.shutdown();
    if quit.load(Ordering::SeqCst) {
        println!("interrupted: wheels stopped, the OI is in Passive");
    }
    outcome
}
