//! The driver: a Create on a real serial port. It starts the OI (Start, Safe, a 15 ms
//! stream of what it needs) and waits for the first valid frame; turns `(v, w)` into
//! wheel speeds with `mesh-node`'s curvature-preserving saturation at ±500 mm/s; stops
//! the wheels when no fresh command came within the watchdog period, and at once on a
//! bump, a wheel drop or a cliff (reporting which); on shutdown (and drop) sends zero
//! drive, then Start (back to Passive) and, on a Create 2, Stop.

use crate::odometry::Model;
use crate::oi::command;
use crate::oi::packet::{Sensors, id};
use crate::oi::stream::{StreamCounters, StreamParser};
use mesh_law::{DriveLimits, WheelSpeeds};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How to reach and guard the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverConfig {
    /// The serial port, e.g. `/dev/ttyUSB0`.
    pub port: String,
    /// Which robot.
    pub model: Model,
    /// Wheels stop when no command came for this long. Default 200 ms.
    pub watchdog: Duration,
    /// How long to wait for the first valid frame. Default 2 s.
    pub connect_timeout: Duration,
}

impl DriverConfig {
    /// Defaults for `port` and `model`.
    pub fn new(port: impl Into<String>, model: Model) -> Self {
        Self {
            port: port.into(),
            model,
            watchdog: Duration::from_millis(200),
            connect_timeout: Duration::from_secs(2),
        }
    }
}

/// Why the driver failed.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// The port could not be opened or written.
    #[error("serial port {port}: {message}")]
    Port {
        /// The port.
        port: String,
        /// What went wrong.
        message: String,
    },
    /// No valid stream frame arrived in time.
    #[error("no sensor stream from {0} (is it a Create, at the model's baud rate?)")]
    NoStream(String),
}

#[derive(Debug, Default)]
struct Shared {
    latest: Option<Sensors>,
    counters: StreamCounters,
    last_command: Option<Instant>,
    moving: bool,
    hazard: Option<&'static str>,
}

/// A connected robot.
pub struct Driver {
    config: DriverConfig,
    port: Arc<Mutex<Box<dyn serialport::SerialPort>>>,
    shared: Arc<Mutex<Shared>>,
    running: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    drive: DriveLimits,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn hazard_of(s: &Sensors) -> Option<&'static str> {
    let b = s.bumps_wheel_drops.unwrap_or(0);
    if b & 0x0c != 0 {
        Some("wheel drop")
    } else if b & 0x03 != 0 {
        Some("bump")
    } else if s.cliffs.contains(&Some(true)) {
        Some("cliff")
    } else {
        None
    }
}

impl Driver {
    /// Opens the port, starts the OI in Safe mode and the stream, and waits for a frame.
    pub fn connect(config: DriverConfig) -> Result<Self, DriverError> {
        let err = |e: &dyn std::fmt::Display| DriverError::Port {
            port: config.port.clone(),
            message: e.to_string(),
        };
        let port = serialport::new(config.port.as_str(), config.model.baud())
            .timeout(Duration::from_millis(20))
            .open()
            .map_err(|e| err(&e))?;
        let mut packets = vec![
            id::BUMPS_WHEEL_DROPS,
            9,
            10,
            11,
            12,
            id::OI_MODE,
            id::VOLTAGE,
            id::CHARGE,
            41,
            42,
        ];
        match config.model {
            Model::Create1 => packets.extend([id::DISTANCE, id::ANGLE]),
            Model::Create2 => packets.extend([id::LEFT_ENCODER, id::RIGHT_ENCODER]),
        }
        let port = Arc::new(Mutex::new(port));
        {
            let mut p = lock(&port);
            for bytes in [
                command::start(),
                command::safe(),
                command::stream(&packets).map_err(|e| err(&e))?,
            ] {
                p.write_all(&bytes.0).map_err(|e| err(&e))?;
            }
        }
        let shared: Arc<Mutex<Shared>> = Arc::default();
        let running = Arc::new(AtomicBool::new(true));
        let mut threads = Vec::new();
        let (p, s, r) = (port.clone(), shared.clone(), running.clone());
        let mut reader = lock(&port).try_clone().map_err(|e| err(&e))?;
        threads.push(std::thread::spawn(move || {
            let mut parser = StreamParser::new();
            let mut buf = [0u8; 256];
            while r.load(Ordering::SeqCst) {
                let n = match reader.read(&mut buf) {
                    Ok(n) => n,
                    Err(e) if e.kind() == std::io::ErrorKind::TimedOut => 0,
                    Err(_) => {
                        std::thread::sleep(Duration::from_millis(20));
                        0
                    }
                };
                parser.push(&buf[..n]);
                while let Some(frame) = parser.next_frame() {
                    let mut sh = lock(&s);
                    if let Some(reason) = hazard_of(&frame) {
                        if sh.hazard.is_none() {
                            let _ = lock(&p).write_all(&command::drive_direct(0, 0).map(|b| b.0).unwrap_or_default());
                            sh.moving = false;
                        }
                        sh.hazard = Some(reason);
                    }
                    sh.latest = Some(frame);
                }
                lock(&s).counters = parser.counters();
            }
        }));
        let (p, s, r, watchdog) = (port.clone(), shared.clone(), running.clone(), config.watchdog);
        threads.push(std::thread::spawn(move || {
            while r.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(10));
                let mut sh = lock(&s);
                let stale = sh.last_command.is_none_or(|t| t.elapsed() > watchdog);
                if sh.moving && stale {
                    let _ = lock(&p).write_all(&command::drive_direct(0, 0).map(|b| b.0).unwrap_or_default());
                    sh.moving = false;
                }
            }
        }));
        let drive = DriveLimits {
            wheel_base_m: config.model.wheel_base_m(),
            max_wheel_speed_mps: 0.5,
        };
        let driver = Self {
            config,
            port,
            shared,
            running,
            threads,
            drive,
        };
        let deadline = Instant::now() + driver.config.connect_timeout;
        while lock(&driver.shared).latest.is_none() {
            if Instant::now() > deadline {
                return Err(DriverError::NoStream(driver.config.port.clone()));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(driver)
    }

    /// Commands `(v, w)`; held until the next command or the watchdog. Refused (zero)
    /// while a hazard is reported.
    pub fn command(&self, v_mps: f64, w_radps: f64) -> Result<(), DriverError> {
        let mut sh = lock(&self.shared);
        let wheels = if sh.hazard.is_some() {
            WheelSpeeds {
                left_mps: 0.0,
                right_mps: 0.0,
            }
        } else {
            WheelSpeeds::saturated(v_mps, w_radps, &self.drive)
        };
        let mm = |v: f64| (v * 1000.0).round().clamp(-500.0, 500.0) as i32;
        let bytes =
            command::drive_direct(mm(wheels.right_mps), mm(wheels.left_mps)).map_err(|e| DriverError::Port {
                port: self.config.port.clone(),
                message: e.to_string(),
            })?;
        lock(&self.port).write_all(&bytes.0).map_err(|e| DriverError::Port {
            port: self.config.port.clone(),
            message: e.to_string(),
        })?;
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

    /// Stream counters: frames, checksum failures, resyncs.
    pub fn counters(&self) -> StreamCounters {
        lock(&self.shared).counters
    }

    fn stop_robot(&mut self) {
        if !self.running.swap(false, Ordering::SeqCst) {
            return;
        }
        let mut p = lock(&self.port);
        let _ = p.write_all(&command::drive_direct(0, 0).map(|b| b.0).unwrap_or_default());
        let _ = p.write_all(&command::pause_resume_stream(false).0);
        let _ = p.write_all(&command::start().0); // back to Passive
        if self.config.model == Model::Create2 {
            let _ = p.write_all(&command::stop().0);
        }
        let _ = p.flush();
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
