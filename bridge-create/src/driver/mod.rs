//! The driver: a Create on a real serial port.
//!
//! A link thread owns the connection (module `link`): it opens the port, starts the OI (Start,
//! Safe, a 15 ms stream of what the driver needs), reads frames into odometry, battery
//! and hazard state, and when the port fails or the stream goes silent it stops the
//! wheels (if the port still takes bytes) and reconnects, retrying until it is back.
//! [`Driver::command`] turns `(v, w)` into wheel speeds with the law's
//! curvature-preserving saturation at ±500 mm/s. A watchdog thread sends zero wheel
//! speeds when no fresh command came within the watchdog period; a bump, a wheel drop or
//! a cliff stops the wheels at once and latches (commands then drive zero) until the
//! driver is restarted. On [`Driver::shutdown`] and on drop, which also runs while a
//! panic unwinds, the driver sends [`shutdown_bytes`]: zero drive, pause the stream,
//! Start (back to Passive) and, on a Create 2, Stop.

mod link;

use crate::battery::Battery;
use crate::odometry::{Model, OdomPose, Odometry};
use crate::oi::command;
use crate::oi::packet::{OiMode, Sensors, id};
use crate::oi::stream::StreamCounters;
use mesh_law::{DriveLimits, WheelSpeeds};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The wheel speed limit of both models, m/s.
pub const MAX_WHEEL_SPEED_MPS: f64 = 0.5;

/// How to reach and guard the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverConfig {
    /// The serial port, e.g. `/dev/ttyUSB0` (a `/dev/serial/by-id/` link survives a
    /// replug under another name).
    pub port: String,
    /// Which robot.
    pub model: Model,
    /// Wheels stop when no command came for this long. Default 200 ms.
    pub watchdog: Duration,
    /// How long [`Driver::connect`] keeps trying before it gives up. Default 5 s.
    pub connect_timeout: Duration,
    /// A link whose stream sends no valid frame for this long is lost. Default 300 ms
    /// (20 frames).
    pub silence_timeout: Duration,
    /// Pause between reconnect attempts. Default 250 ms.
    pub retry_interval: Duration,
}

impl DriverConfig {
    /// Defaults for `port` and `model`.
    pub fn new(port: impl Into<String>, model: Model) -> Self {
        Self {
            port: port.into(),
            model,
            watchdog: Duration::from_millis(200),
            connect_timeout: Duration::from_secs(5),
            silence_timeout: Duration::from_millis(300),
            retry_interval: Duration::from_millis(250),
        }
    }

    /// The packets the driver streams: hazards, mode, battery, requested wheel speeds,
    /// and the model's odometry packets.
    pub fn stream_packets(&self) -> Vec<u8> {
        let mut packets = vec![
            id::BUMPS_WHEEL_DROPS,
            id::CLIFF_LEFT,
            id::CLIFF_FRONT_LEFT,
            id::CLIFF_FRONT_RIGHT,
            id::CLIFF_RIGHT,
            id::OI_MODE,
            id::CHARGING_STATE,
            id::VOLTAGE,
            id::CURRENT,
            id::CHARGE,
            id::CAPACITY,
            id::REQUESTED_RIGHT_VELOCITY,
            id::REQUESTED_LEFT_VELOCITY,
        ];
        match self.model {
            Model::Create1 => packets.extend([id::DISTANCE, id::ANGLE]),
            Model::Create2 => packets.extend([id::LEFT_ENCODER, id::RIGHT_ENCODER]),
        }
        packets
    }
}

/// Why the driver failed.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// No link could be made in time.
    #[error("cannot connect to a Create on {port}: {reason}")]
    Connect {
        /// The port.
        port: String,
        /// The last attempt's failure.
        reason: String,
    },
    /// The link is down (the driver is reconnecting); nothing was sent.
    #[error("the link to {port} is down ({reason}); reconnecting")]
    Disconnected {
        /// The port.
        port: String,
        /// Why it went down.
        reason: String,
    },
}

/// What the driver knows now.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverStatus {
    /// A stream is flowing.
    pub link_up: bool,
    /// Why the link last went down or failed to come up.
    pub link_error: Option<String>,
    /// Times the link came back after it was lost.
    pub reconnects: u64,
    /// Stream counters over every connection.
    pub counters: StreamCounters,
    /// The hazard that stopped the robot, if any: `bump`, `wheel drop` or `cliff`.
    pub hazard: Option<&'static str>,
    /// The OI mode the robot reports.
    pub mode: Option<OiMode>,
    /// The battery, once a frame carried it.
    pub battery: Option<Battery>,
    /// The odometry pose, in the frame where the driver connected.
    pub odometry: OdomPose,
    /// Frames whose odometry step no wheel can make (damaged frames that passed the
    /// checksum), refused.
    pub implausible_frames: u64,
}

#[derive(Default)]
struct Shared {
    /// The port to write to, while the link is up.
    writer: Option<Box<dyn serialport::SerialPort>>,
    latest: Option<Sensors>,
    link_up: bool,
    link_error: Option<String>,
    reconnects: u64,
    counters: StreamCounters,
    odometry: Odometry,
    last_command: Option<Instant>,
    moving: bool,
    hazard: Option<&'static str>,
}

impl Shared {
    /// Writes `bytes` if a port is open; a failed write drops the port (the link
    /// thread reconnects).
    fn write(&mut self, bytes: &[u8]) -> bool {
        let Some(w) = self.writer.as_mut() else {
            return false;
        };
        match w.write_all(bytes).and_then(|()| w.flush()) {
            Ok(()) => true,
            Err(e) => {
                self.link_error = Some(format!("write: {e}"));
                self.link_up = false;
                self.writer = None;
                false
            }
        }
    }

    fn stop_wheels(&mut self) {
        self.write(&ZERO_DRIVE);
        self.moving = false;
    }
}

/// Drive Direct (0, 0).
const ZERO_DRIVE: [u8; 5] = [145, 0, 0, 0, 0];

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The bytes that leave a robot safe: zero drive, pause the stream, Start (Passive)
/// and, on a Create 2, Stop (OI off). `create-ctl stop` sends the same.
pub fn shutdown_bytes(model: Model) -> Vec<u8> {
    let mut out = ZERO_DRIVE.to_vec();
    out.extend(command::pause_resume_stream(false).0);
    out.extend(command::start().0);
    if model == Model::Create2 {
        out.extend(command::stop().0);
    }
    out
}

/// A connected robot.
pub struct Driver {
    config: DriverConfig,
    shared: Arc<Mutex<Shared>>,
    running: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    drive: DriveLimits,
}

impl Driver {
    /// Starts the link and waits until a stream flows, retrying for
    /// `connect_timeout`; the link keeps reconnecting by itself afterwards.
    pub fn connect(config: DriverConfig) -> Result<Self, DriverError> {
        let shared: Arc<Mutex<Shared>> = Arc::default();
        let running = Arc::new(AtomicBool::new(true));
        let link = {
            let (config, shared, running) = (config.clone(), shared.clone(), running.clone());
            std::thread::spawn(move || link::run(&config, &shared, &running))
        };
        let watchdog = {
            let (shared, running, period) = (shared.clone(), running.clone(), config.watchdog);
            std::thread::spawn(move || {
                while running.load(Ordering::SeqCst) {
                    std::thread::sleep(Duration::from_millis(10));
                    let mut sh = lock(&shared);
                    if sh.moving && sh.last_command.is_none_or(|t| t.elapsed() > period) {
                        sh.stop_wheels();
                    }
                }
            })
        };
        let driver = Self {
            drive: DriveLimits {
                wheel_base_m: config.model.wheel_base_m(),
                max_wheel_speed_mps: MAX_WHEEL_SPEED_MPS,
                ..DriveLimits::default()
            },
            config,
            shared,
            running,
            threads: vec![link, watchdog],
        };
        let deadline = Instant::now() + driver.config.connect_timeout;
        while !lock(&driver.shared).link_up {
            if Instant::now() > deadline {
                let port = driver.config.port.clone();
                let reason = lock(&driver.shared)
                    .link_error
                    .clone()
                    .unwrap_or_else(|| "no sensor stream (is it a Create, at the model's baud rate?)".into());
                driver.shutdown();
                return Err(DriverError::Connect { port, reason });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(driver)
    }

    /// The configuration the driver runs with.
    pub fn config(&self) -> &DriverConfig {
        &self.config
    }

    /// Commands `(v, w)`, held until the next command or the watchdog. While a hazard
    /// is latched the wheels are driven at zero; while the link is down nothing is sent
    /// and the error says so.
    pub fn command(&self, v_mps: f64, w_radps: f64) -> Result<(), DriverError> {
        let mut sh = lock(&self.shared);
        let wheels = match sh.hazard {
            Some(_) => WheelSpeeds {
                left_mps: 0.0,
                right_mps: 0.0,
            },
            None => WheelSpeeds::saturated(v_mps, w_radps, &self.drive),
        };
        let mm = |v: f64| (v * 1000.0).round().clamp(-500.0, 500.0) as i32;
        let bytes = command::drive_direct(mm(wheels.right_mps), mm(wheels.left_mps))
            .map(|b| b.0)
            .unwrap_or_else(|_| ZERO_DRIVE.to_vec());
        if !sh.link_up || !sh.write(&bytes) {
            return Err(DriverError::Disconnected {
                port: self.config.port.clone(),
                reason: sh.link_error.clone().unwrap_or_else(|| "not connected".into()),
            });
        }
        sh.last_command = Some(Instant::now());
        sh.moving = wheels.left_mps != 0.0 || wheels.right_mps != 0.0;
        Ok(())
    }

    /// The latest sensor values.
    pub fn sensors(&self) -> Option<Sensors> {
        lock(&self.shared).latest
    }

    /// The hazard that stopped the robot, if any (`bump`, `wheel drop`, `cliff`).
    pub fn hazard(&self) -> Option<&'static str> {
        lock(&self.shared).hazard
    }

    /// Stream counters over every connection: frames, checksum failures, resyncs.
    pub fn counters(&self) -> StreamCounters {
        lock(&self.shared).counters
    }

    /// The odometry pose, in the frame where the driver connected (x forward, y left).
    pub fn odometry(&self) -> OdomPose {
        lock(&self.shared).odometry.pose
    }

    /// Link, counters, hazard, mode, battery and odometry at once.
    pub fn status(&self) -> DriverStatus {
        let sh = lock(&self.shared);
        DriverStatus {
            link_up: sh.link_up,
            link_error: sh.link_error.clone(),
            reconnects: sh.reconnects,
            counters: sh.counters,
            hazard: sh.hazard,
            mode: sh.latest.and_then(|s| s.oi_mode),
            battery: sh.latest.as_ref().and_then(Battery::from_sensors),
            odometry: sh.odometry.pose,
            implausible_frames: sh.odometry.implausible_frames,
        }
    }

    fn stop_robot(&mut self) {
        if !self.running.swap(false, Ordering::SeqCst) {
            return;
        }
        let mut sh = lock(&self.shared);
        sh.write(&shutdown_bytes(self.config.model));
        sh.moving = false;
        sh.writer = None;
        sh.link_up = false;
    }

    /// Stops the wheels, leaves the OI in Passive (Off on a Create 2) and closes.
    pub fn shutdown(mut self) {
        self.stop_robot();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        self.stop_robot();
    }
}
