//! The link thread: one connection at a time to the robot, and a new one when it fails.
//!
//! A connection opens the port, starts the OI and the stream, then reads frames until
//! the port errs, a write fails, or no valid frame came within the silence timeout (the
//! first frame may take `max(silence_timeout, 500 ms)`). Then it stops the wheels if the
//! port still takes bytes, drops the port, and after the retry interval tries again.
//! Every decision is taken under the shared lock, so a shutdown never races a
//! reconnect into driving again.

use super::{DriverConfig, Shared, lock};
use crate::oi::command;
use crate::oi::packet::Sensors;
use crate::oi::stream::{StreamCounters, StreamParser};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long a fresh connection may take to send its first frame at least.
const FIRST_FRAME_MIN: Duration = Duration::from_millis(500);

/// The hazard a frame reports, if any.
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

fn plus(a: StreamCounters, b: StreamCounters) -> StreamCounters {
    StreamCounters {
        frames: a.frames + b.frames,
        checksum_failures: a.checksum_failures + b.checksum_failures,
        resyncs: a.resyncs + b.resyncs,
        dropped_bytes: a.dropped_bytes + b.dropped_bytes,
    }
}

/// Runs connections until `running` is cleared.
pub(super) fn run(config: &DriverConfig, shared: &Mutex<Shared>, running: &AtomicBool) {
    let mut was_up = false;
    while running.load(Ordering::SeqCst) {
        let reason = connection(config, shared, running, &mut was_up);
        {
            let mut sh = lock(shared);
            if sh.link_up {
                tracing::warn!(port = %config.port, %reason, "link to the robot lost; reconnecting");
            }
            sh.stop_wheels();
            sh.writer = None;
            sh.link_up = false;
            sh.link_error = Some(reason);
        }
        let until = Instant::now() + config.retry_interval;
        while running.load(Ordering::SeqCst) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// One connection; returns why it ended.
fn connection(config: &DriverConfig, shared: &Mutex<Shared>, running: &AtomicBool, was_up: &mut bool) -> String {
    let port = match serialport::new(config.port.as_str(), config.model.baud())
        .timeout(Duration::from_millis(20))
        .open()
    {
        Ok(p) => p,
        Err(e) => return format!("open: {e}"),
    };
    let mut reader = match port.try_clone() {
        Ok(r) => r,
        Err(e) => return format!("open: {e}"),
    };
    let counted_before = {
        let mut sh = lock(shared);
        if !running.load(Ordering::SeqCst) {
            return "shut down".into();
        }
        sh.writer = Some(port);
        let stream = command::stream(&config.stream_packets())
            .map(|b| b.0)
            .unwrap_or_default();
        for bytes in [command::start().0, command::safe().0, stream] {
            if !sh.write(&bytes) {
                return sh.link_error.clone().unwrap_or_default();
            }
        }
        // Motion while disconnected is lost to odometry (a restarted robot may have reset
        // its encoders); an external pose corrects it.
        sh.odometry.resync();
        sh.counters
    };
    let mut parser = StreamParser::new();
    let opened = Instant::now();
    let mut last_frame: Option<Instant> = None;
    let mut buf = [0u8; 256];
    while running.load(Ordering::SeqCst) {
        let n = match reader.read(&mut buf) {
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => 0,
            Err(e) => return format!("read: {e}"),
        };
        parser.push(&buf[..n]);
        let mut sh = lock(shared);
        if sh.writer.is_none() {
            return sh.link_error.clone().unwrap_or_else(|| "write failed".into());
        }
        while let Some(frame) = parser.next_frame() {
            last_frame = Some(Instant::now());
            if !sh.link_up {
                if *was_up {
                    sh.reconnects += 1;
                    tracing::info!(port = %config.port, "link to the robot back");
                }
                *was_up = true;
                sh.link_up = true;
                sh.link_error = None;
            }
            if let Some(reason) = hazard_of(&frame) {
                if sh.hazard.is_none() {
                    sh.stop_wheels();
                    tracing::warn!(port = %config.port, reason, "hazard: wheels stopped");
                }
                sh.hazard = Some(reason);
            }
            sh.odometry.update(config.model, &frame);
            sh.latest = Some(frame);
        }
        sh.counters = plus(counted_before, parser.counters());
        let (silent_for, limit) = match last_frame {
            Some(t) => (t.elapsed(), config.silence_timeout),
            None => (opened.elapsed(), config.silence_timeout.max(FIRST_FRAME_MIN)),
        };
        if silent_for > limit {
            return match last_frame {
                Some(_) => format!("no valid frame for {} ms", silent_for.as_millis()),
                None => "no sensor stream (is it a Create, at the model's baud rate?)".into(),
            };
        }
    }
    "shut down".into()
}
