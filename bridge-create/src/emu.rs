//! The byte-level behaviour of a Create 1 or 2, as a pure state machine: feed it the
//! bytes a host writes, step its clock, and it answers and streams as the robot would.
//! `create-emu` serves it on a pseudo-terminal; tests also use it directly.
//!
//! Modelled: the OI modes and their rules (Start to Passive; Safe and Full only after
//! Start; Passive does not drive; Safe stops and falls back to Passive on a wheel drop or
//! a cliff; Stop to Off), Drive and Drive Direct, Sensors, Query List, Stream every
//! 15 ms with Pause/Resume, and a unicycle body whose encoders (Create 2) and
//! distance/angle since the last read (Create 1) follow the wheels.

use crate::odometry::{Model, metres_per_count};
use crate::oi::command::opcode;
use crate::oi::packet::{self, OiMode, id};
use crate::oi::stream::encode_frame;

/// The stream period, s.
pub const STREAM_PERIOD_S: f64 = 0.015;

/// An emulated robot.
#[derive(Debug, Clone)]
pub struct Emulator {
    model: Model,
    mode: OiMode,
    pending: Vec<u8>,
    /// Wheel speeds, mm/s (left, right).
    wheels_mm_s: (i16, i16),
    requested: [i16; 4],
    /// Body pose: x, y (m), heading (rad).
    pub pose: (f64, f64, f64),
    encoder_m: (f64, f64),
    since_read: (f64, f64),
    /// Bumps and wheel drops (packet 7 bits), set by tests or fault injection.
    pub bumps_wheel_drops: u8,
    /// Cliff sensors: left, front left, front right, right.
    pub cliffs: [bool; 4],
    stream: Option<Vec<u8>>,
    stream_paused: bool,
    since_frame_s: f64,
    drive_commands: u64,
}

fn data_len(op: u8, rest: &[u8]) -> Option<usize> {
    Some(match op {
        opcode::START | opcode::SAFE | opcode::FULL | opcode::STOP => 0,
        opcode::BAUD | opcode::SENSORS | opcode::PAUSE_RESUME_STREAM => 1,
        opcode::LEDS => 3,
        opcode::DRIVE | opcode::DRIVE_DIRECT => 4,
        opcode::STREAM | opcode::QUERY_LIST => 1 + usize::from(*rest.first()?),
        _ => 0,
    })
}

impl Emulator {
    /// A robot of `model`, off, at the origin facing +x.
    pub fn new(model: Model) -> Self {
        Self {
            model,
            mode: OiMode::Off,
            pending: Vec::new(),
            wheels_mm_s: (0, 0),
            requested: [0; 4],
            pose: (0.0, 0.0, 0.0),
            encoder_m: (0.0, 0.0),
            since_read: (0.0, 0.0),
            bumps_wheel_drops: 0,
            cliffs: [false; 4],
            stream: None,
            stream_paused: false,
            since_frame_s: 0.0,
            drive_commands: 0,
        }
    }

    /// The OI mode.
    pub fn mode(&self) -> OiMode {
        self.mode
    }

    /// The wheel speeds being driven, mm/s: (left, right).
    pub fn wheels_mm_s(&self) -> (i16, i16) {
        self.wheels_mm_s
    }

    /// Drive and Drive Direct commands received so far, in any mode.
    pub fn drive_commands(&self) -> u64 {
        self.drive_commands
    }

    fn drives(&self) -> bool {
        matches!(self.mode, OiMode::Safe | OiMode::Full)
    }

    fn set_wheels(&mut self, left: i32, right: i32) {
        let clamp = |v: i32| v.clamp(-500, 500) as i16;
        self.wheels_mm_s = (clamp(left), clamp(right));
    }

    /// Takes bytes the host wrote; returns the bytes the robot answers (sensor queries).
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<u8> {
        self.pending.extend_from_slice(bytes);
        let mut out = Vec::new();
        while let Some(&op) = self.pending.first() {
            let Some(n) = data_len(op, &self.pending[1..]) else {
                break;
            };
            if self.pending.len() < 1 + n {
                break;
            }
            let cmd: Vec<u8> = self.pending.drain(..=n).collect();
            self.execute(&cmd, &mut out);
        }
        out
    }

    fn execute(&mut self, cmd: &[u8], out: &mut Vec<u8>) {
        let i16_at = |i: usize| i16::from_be_bytes([cmd[i], cmd[i + 1]]);
        if matches!(cmd[0], opcode::DRIVE | opcode::DRIVE_DIRECT) {
            self.drive_commands += 1;
        }
        match cmd[0] {
            opcode::START => self.mode = OiMode::Passive,
            opcode::SAFE if self.mode != OiMode::Off => self.mode = OiMode::Safe,
            opcode::FULL if self.mode != OiMode::Off => self.mode = OiMode::Full,
            opcode::STOP if self.model == Model::Create2 => {
                self.mode = OiMode::Off;
                self.stream = None;
                self.set_wheels(0, 0);
            }
            opcode::DRIVE if self.drives() => {
                let (v, r) = (i32::from(i16_at(1)), i32::from(i16_at(3)));
                self.requested[0] = v as i16;
                self.requested[1] = r as i16;
                let half_base_mm = self.model.wheel_base_m() * 500.0;
                let (l, rr) = match r {
                    -32768 | 32767 => (v, v),
                    -1 => (v, -v),
                    1 => (-v, v),
                    0 => (v, v),
                    r => {
                        let r = f64::from(r);
                        let v = f64::from(v);
                        ((v * (r - half_base_mm) / r) as i32, (v * (r + half_base_mm) / r) as i32)
                    }
                };
                self.set_wheels(l, rr);
            }
            opcode::DRIVE_DIRECT if self.drives() => {
                let (right, left) = (i16_at(1), i16_at(3));
                self.requested[2] = right;
                self.requested[3] = left;
                self.set_wheels(i32::from(left), i32::from(right));
            }
            opcode::SENSORS if self.mode != OiMode::Off => out.extend(self.packet(cmd[1])),
            opcode::QUERY_LIST if self.mode != OiMode::Off => {
                for &pid in &cmd[2..] {
                    out.extend(self.packet(pid));
                }
            }
            opcode::STREAM if self.mode != OiMode::Off => {
                self.stream = Some(cmd[2..].to_vec());
                self.stream_paused = false;
            }
            opcode::PAUSE_RESUME_STREAM => self.stream_paused = cmd[1] == 0,
            _ => {}
        }
    }

    /// The bytes of packet or group `pid` now (reading 19 or 20 takes what it reports off its counter).
    pub fn packet(&mut self, pid: u8) -> Vec<u8> {
        let Some(members) = packet::members(pid) else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for m in members {
            let be16 = |v: i64| {
                (v.clamp(i64::from(i16::MIN), i64::from(u16::MAX)) as u16)
                    .to_be_bytes()
                    .to_vec()
            };
            let bytes = match m {
                id::BUMPS_WHEEL_DROPS => vec![self.bumps_wheel_drops],
                9..=12 => vec![u8::from(self.cliffs[usize::from(m - 9)])],
                id::DISTANCE => {
                    // The counter keeps what it could not report, as an integer count would.
                    let mm = (self.since_read.0 * 1000.0).round() as i64;
                    self.since_read.0 -= mm as f64 / 1000.0;
                    (mm.clamp(-32768, 32767) as i16).to_be_bytes().to_vec()
                }
                id::ANGLE => {
                    let deg = self.since_read.1.to_degrees().round() as i64;
                    self.since_read.1 -= (deg as f64).to_radians();
                    (deg.clamp(-32768, 32767) as i16).to_be_bytes().to_vec()
                }
                id::VOLTAGE => be16(15_000),
                id::CURRENT => (-300i16).to_be_bytes().to_vec(),
                id::CHARGE => be16(2_500),
                id::CAPACITY => be16(3_000),
                id::OI_MODE => vec![match self.mode {
                    OiMode::Off => 0,
                    OiMode::Passive => 1,
                    OiMode::Safe => 2,
                    OiMode::Full => 3,
                }],
                39..=42 => self.requested[usize::from(m - 39)].to_be_bytes().to_vec(),
                id::LEFT_ENCODER | id::RIGHT_ENCODER => {
                    let metres = if m == id::LEFT_ENCODER {
                        self.encoder_m.0
                    } else {
                        self.encoder_m.1
                    };
                    let counts = (metres / metres_per_count()).round() as i64;
                    (counts.rem_euclid(65_536) as u16).to_be_bytes().to_vec()
                }
                other => vec![0; packet::size(other).unwrap_or(0)],
            };
            out.extend(bytes);
        }
        out
    }

    /// Advances the emulated time by `dt_s`: moves the body, applies Safe mode's stops,
    /// and returns the stream frames due.
    pub fn step(&mut self, dt_s: f64) -> Vec<Vec<u8>> {
        let hazard = self.bumps_wheel_drops & 0x0c != 0 || self.cliffs.iter().any(|c| *c);
        if self.mode == OiMode::Safe && hazard {
            self.set_wheels(0, 0);
            self.mode = OiMode::Passive;
        }
        if !self.drives() {
            self.set_wheels(0, 0);
        }
        let (l, r) = (
            f64::from(self.wheels_mm_s.0) / 1000.0,
            f64::from(self.wheels_mm_s.1) / 1000.0,
        );
        let (dl, dr) = (l * dt_s, r * dt_s);
        let d = 0.5 * (dl + dr);
        let dth = (dr - dl) / self.model.wheel_base_m();
        let mid = self.pose.2 + 0.5 * dth;
        self.pose.0 += d * mid.cos();
        self.pose.1 += d * mid.sin();
        self.pose.2 += dth;
        self.encoder_m.0 += dl;
        self.encoder_m.1 += dr;
        self.since_read.0 += d;
        self.since_read.1 += dth;

        let mut frames = Vec::new();
        self.since_frame_s += dt_s;
        while self.since_frame_s >= STREAM_PERIOD_S {
            self.since_frame_s -= STREAM_PERIOD_S;
            if let (Some(ids), false) = (self.stream.clone(), self.stream_paused) {
                let data: Vec<(u8, Vec<u8>)> = ids.iter().map(|&pid| (pid, self.packet(pid))).collect();
                let parts: Vec<(u8, &[u8])> = data.iter().map(|(pid, d)| (*pid, d.as_slice())).collect();
                frames.push(encode_frame(&parts));
            }
        }
        frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::oi::command;
    use crate::oi::stream::StreamParser;

    fn started(model: Model) -> Emulator {
        let mut e = Emulator::new(model);
        e.feed(&command::start().0);
        e.feed(&command::safe().0);
        e
    }

    #[test]
    fn passive_does_not_drive_and_safe_does() {
        let mut e = Emulator::new(Model::Create2);
        e.feed(&command::start().0);
        e.feed(&command::drive_direct(200, 200).unwrap().0);
        assert_eq!(e.wheels_mm_s(), (0, 0), "Passive ignores Drive Direct");
        e.feed(&command::safe().0);
        e.feed(&command::drive_direct(200, 100).unwrap().0);
        assert_eq!(e.wheels_mm_s(), (100, 200), "right wheel first on the wire");
    }

    #[test]
    fn commands_split_across_writes_are_assembled() {
        let mut e = started(Model::Create2);
        let bytes = command::drive(300, command::RADIUS_STRAIGHT.into()).unwrap().0;
        e.feed(&bytes[..2]);
        assert_eq!(e.wheels_mm_s(), (0, 0));
        e.feed(&bytes[2..]);
        assert_eq!(e.wheels_mm_s(), (300, 300));
    }

    #[test]
    fn encoders_follow_the_wheels_and_the_stream_carries_them() {
        let mut e = started(Model::Create2);
        e.feed(
            &command::stream(&[id::LEFT_ENCODER, id::RIGHT_ENCODER, id::OI_MODE])
                .unwrap()
                .0,
        );
        e.feed(&command::drive_direct(250, 250).unwrap().0);
        let mut parser = StreamParser::new();
        let mut last = None;
        for _ in 0..200 {
            for f in e.step(0.005) {
                parser.push(&f);
            }
            while let Some(s) = parser.next_frame() {
                last = Some(s);
            }
        }
        let s = last.expect("frames every 15 ms");
        assert_eq!(s.oi_mode, Some(OiMode::Safe));
        let expected = (0.25 / metres_per_count()).round() as u16; // 1 s at 250 mm/s
        let left = s.encoders[0].unwrap();
        assert!(left.abs_diff(expected) <= 20, "{left} vs {expected}");
        assert!((e.pose.0 - 0.25).abs() < 1e-6);
        assert!(parser.counters().frames >= 60);
    }

    #[test]
    fn a_wheel_drop_in_safe_mode_stops_and_falls_back_to_passive() {
        let mut e = started(Model::Create1);
        e.feed(&command::drive(200, command::RADIUS_STRAIGHT.into()).unwrap().0);
        e.step(0.1);
        e.bumps_wheel_drops = 0b0100;
        e.step(0.015);
        assert_eq!(e.wheels_mm_s(), (0, 0));
        assert_eq!(e.mode(), OiMode::Passive);
    }

    #[test]
    fn create1_distance_resets_on_read() {
        let mut e = started(Model::Create1);
        e.feed(&command::drive(100, command::RADIUS_STRAIGHT.into()).unwrap().0);
        e.step(1.0);
        let reply = e.feed(&command::sensors(id::DISTANCE).0);
        assert_eq!(i16::from_be_bytes([reply[0], reply[1]]), 100);
        let again = e.feed(&command::sensors(id::DISTANCE).0);
        assert_eq!(i16::from_be_bytes([again[0], again[1]]), 0);
        let group = e.feed(&command::sensors(6).0);
        assert_eq!(group.len(), 52);
    }
}
