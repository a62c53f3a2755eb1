//! Fuzz target: any bytes into the Open Interface sensor-stream parser of `bridge-create`.
//!
//! The first input byte sets a chunk size (1 to 256 bytes); the rest is pushed into a
//! `StreamParser` in chunks of that size, draining frames after every push, and once more
//! in one piece. Checks: no panic; the counters never go down, `frames` counts exactly the
//! frames returned, checksum failures are resyncs too, and dropped bytes plus the smallest
//! possible frames never exceed the bytes pushed; chunking changes neither the frames nor
//! the checksum failures nor the dropped bytes; every frame's values re-encode to a frame
//! that parses to the same values and give finite battery figures and odometry steps no
//! larger than `MAX_WHEEL_STEP_M`. `parse_frame` is also called directly on the input,
//! and what it says is checked against the frame layout (header, length, checksum).

#![no_main]

use bridge_create::battery::Battery;
use bridge_create::odometry::{MAX_WHEEL_STEP_M, Model, Odometry};
use bridge_create::oi::packet::{OiMode, Sensors, id};
use bridge_create::oi::stream::{HEADER, Invalid, Parse, StreamCounters, StreamParser, encode_frame, parse_frame};
use libfuzzer_sys::fuzz_target;

/// The parser's buffer cap (`MAX_BUFFER` in `stream.rs`): below it, chunking cannot
/// change what is dropped.
const PARSER_BUFFER_BYTES: usize = 4096;
/// The smallest frame: header, length, one packet id, one data byte, checksum.
const MIN_FRAME_BYTES: u64 = 5;

fuzz_target!(|data: &[u8]| {
    check_parse_frame(data);
    let Some((&first, stream)) = data.split_first() else {
        return;
    };
    check_parse_frame(stream);
    let chunked = run(stream.chunks(usize::from(first) + 1));
    let whole = run(std::iter::once(stream));
    if stream.len() <= PARSER_BUFFER_BYTES {
        assert_eq!(chunked.frames, whole.frames, "chunking changed the frames");
        assert_eq!(chunked.counters.checksum_failures, whole.counters.checksum_failures);
        assert_eq!(chunked.counters.dropped_bytes, whole.counters.dropped_bytes);
    }
});

/// What one pass over the input gave.
struct Run {
    frames: Vec<Sensors>,
    counters: StreamCounters,
}

fn run<'a>(chunks: impl Iterator<Item = &'a [u8]>) -> Run {
    let mut parser = StreamParser::new();
    let mut frames = Vec::new();
    let mut last = parser.counters();
    let mut pushed = 0u64;
    let mut odometry = [
        (Model::Create1, Odometry::default()),
        (Model::Create2, Odometry::default()),
    ];
    for chunk in chunks {
        parser.push(chunk);
        pushed += chunk.len() as u64;
        last = check_counters(last, parser.counters(), frames.len(), pushed);
        while let Some(sensors) = parser.next_frame() {
            frames.push(sensors);
            last = check_counters(last, parser.counters(), frames.len(), pushed);
            check_sensors(&sensors);
            for (model, odo) in &mut odometry {
                check_odometry_step(odo, *model, &sensors);
            }
        }
        last = check_counters(last, parser.counters(), frames.len(), pushed);
    }
    Run { frames, counters: last }
}

fn check_counters(before: StreamCounters, now: StreamCounters, frames: usize, pushed: u64) -> StreamCounters {
    assert!(now.frames >= before.frames, "{before:?} -> {now:?}");
    assert!(
        now.checksum_failures >= before.checksum_failures,
        "{before:?} -> {now:?}"
    );
    assert!(now.resyncs >= before.resyncs, "{before:?} -> {now:?}");
    assert!(now.dropped_bytes >= before.dropped_bytes, "{before:?} -> {now:?}");
    assert_eq!(now.frames, frames as u64);
    assert!(now.checksum_failures <= now.resyncs, "{now:?}");
    assert!(
        now.dropped_bytes + MIN_FRAME_BYTES * now.frames <= pushed,
        "{now:?} after {pushed} bytes"
    );
    now
}

/// A frame's values are what the wire can carry: re-encoded as single packets they parse
/// back to the same values, and the battery reads as finite SI figures.
fn check_sensors(s: &Sensors) {
    let frame = encode_frame(&packets(s).iter().map(|(i, d)| (*i, d.as_slice())).collect::<Vec<_>>());
    if frame.len() > 3 {
        match parse_frame(&frame) {
            Parse::Frame { sensors, consumed } => {
                assert_eq!(consumed, frame.len());
                assert_eq!(sensors, *s);
            }
            other => panic!("re-encoded {s:?} as {frame:?}: {other:?}"),
        }
    } else {
        assert_eq!(*s, Sensors::default(), "values without packets");
    }
    if let Some(b) = Battery::from_sensors(s) {
        let figures = [b.voltage_v, b.current_a, b.charge_ah, b.capacity_ah];
        assert!(figures.iter().all(|x| x.is_finite() && x.abs() <= 65.536), "{b:?}");
        assert!(b.fraction().is_none_or(|f| (0.0..=1.0).contains(&f)), "{b:?}");
    }
}

/// The single packets that carry the values present in `s`.
fn packets(s: &Sensors) -> Vec<(u8, Vec<u8>)> {
    let mut out = Vec::new();
    let byte = |i: u8, v: Option<u8>| v.map(|v| (i, vec![v]));
    let word = |i: u8, v: Option<[u8; 2]>| v.map(|v| (i, v.to_vec()));
    out.extend(byte(id::BUMPS_WHEEL_DROPS, s.bumps_wheel_drops));
    for (k, cliff) in s.cliffs.iter().enumerate() {
        out.extend(byte(id::CLIFF_LEFT + k as u8, cliff.map(u8::from)));
    }
    out.extend(byte(id::CHARGING_STATE, s.charging_state));
    let mode = s.oi_mode.map(|m| match m {
        OiMode::Off => 0,
        OiMode::Passive => 1,
        OiMode::Safe => 2,
        OiMode::Full => 3,
    });
    out.extend(byte(id::OI_MODE, mode));
    out.extend(word(id::DISTANCE, s.distance_mm.map(i16::to_be_bytes)));
    out.extend(word(id::ANGLE, s.angle_deg.map(i16::to_be_bytes)));
    out.extend(word(id::VOLTAGE, s.voltage_mv.map(u16::to_be_bytes)));
    out.extend(word(id::CURRENT, s.current_ma.map(i16::to_be_bytes)));
    out.extend(word(id::CHARGE, s.charge_mah.map(u16::to_be_bytes)));
    out.extend(word(id::CAPACITY, s.capacity_mah.map(u16::to_be_bytes)));
    for (k, r) in s.requested.iter().enumerate() {
        out.extend(word(id::REQUESTED_VELOCITY + k as u8, r.map(i16::to_be_bytes)));
    }
    for (k, e) in s.encoders.iter().enumerate() {
        out.extend(word(id::LEFT_ENCODER + k as u8, e.map(u16::to_be_bytes)));
    }
    out
}

/// Odometry of either model stays finite and never moves further than a wheel can.
fn check_odometry_step(odo: &mut Odometry, model: Model, s: &Sensors) {
    let before = odo.pose;
    odo.update(model, s);
    let after = odo.pose;
    assert!(after.x_m.is_finite() && after.y_m.is_finite() && after.theta_rad.is_finite());
    let moved_m = (after.x_m - before.x_m).hypot(after.y_m - before.y_m);
    assert!(
        moved_m <= MAX_WHEEL_STEP_M + 1e-9,
        "{model:?} moved {moved_m} m on {s:?}"
    );
    let turn_rad = (after.theta_rad - before.theta_rad).abs();
    assert!(
        turn_rad <= MAX_WHEEL_STEP_M / (0.5 * model.wheel_base_m()) + 1e-9,
        "{model:?} turned {turn_rad} rad"
    );
}

/// `parse_frame` on `buf` agrees with the frame layout.
fn check_parse_frame(buf: &[u8]) {
    let sum = |b: &[u8]| b.iter().fold(0u8, |s, x| s.wrapping_add(*x));
    match parse_frame(buf) {
        Parse::Frame { sensors, consumed } => {
            assert_eq!(buf[0], HEADER);
            assert!(consumed as u64 >= MIN_FRAME_BYTES && consumed <= buf.len());
            assert_eq!(consumed, usize::from(buf[1]) + 3);
            let frame = &buf[..consumed];
            assert!(sum(frame) == 0 || sum(&frame[1..]) == 0, "checksum of {frame:?}");
            assert_eq!(
                parse_frame(frame),
                Parse::Frame { sensors, consumed },
                "bytes after the frame matter"
            );
            assert_eq!(parse_frame(&frame[..consumed - 1]), Parse::Incomplete);
        }
        Parse::Incomplete => {
            if let Some(&first) = buf.first() {
                assert_eq!(first, HEADER);
                assert!(
                    buf.get(1).is_none_or(|&n| n > 0 && buf.len() < usize::from(n) + 3),
                    "{buf:?}"
                );
            }
        }
        Parse::Invalid { reason, skip } => {
            assert!(skip >= 1 && skip <= buf.len(), "skip {skip} of {}", buf.len());
            assert!(
                skip == buf.len() || buf[skip] == HEADER,
                "skip {skip} lands off a header"
            );
            assert!(!buf[1..skip].contains(&HEADER), "skip {skip} jumps over a header");
            assert_eq!(reason == Invalid::NoHeader, buf[0] != HEADER, "{reason:?}");
        }
    }
}
