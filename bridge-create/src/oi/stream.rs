//! The sensor stream (opcode 148): every 15 ms the robot sends
//! `[19][n][id₁][data₁…][id₂][data₂…]…[checksum]`, where `n` counts the bytes between
//! itself and the checksum, and the low byte of the sum of all bytes, header and
//! checksum included, is 0. Some Create 1 firmware leaves the header out of that sum;
//! both are accepted.
//!
//! [`parse_frame`] is pure: given the bytes received so far it says a frame is there (and
//! how many bytes it took), more bytes are needed, or the bytes at the front are not a
//! frame and how many to drop to reach the next header. It never panics and never loses
//! sync for good: [`StreamParser`] drops and counts whatever does not parse and carries on
//! at the next header.

use super::packet::{self, Sensors};

/// The stream's header byte.
pub const HEADER: u8 = 19;

/// Why bytes at the front of the buffer are not a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Invalid {
    /// The first byte is not the header.
    NoHeader,
    /// The checksum does not add up.
    Checksum,
    /// No packets, a packet id the Open Interface does not define, or packets that
    /// overrun `n`.
    BadPacket,
}

/// The outcome of [`parse_frame`].
#[derive(Debug, Clone, PartialEq)]
pub enum Parse {
    /// A frame, and the bytes it took.
    Frame {
        /// The values it carried.
        sensors: Sensors,
        /// Bytes consumed.
        consumed: usize,
    },
    /// More bytes are needed.
    Incomplete,
    /// Not a frame: drop `skip` bytes (up to the next header) and try again.
    Invalid {
        /// Why.
        reason: Invalid,
        /// Bytes to drop.
        skip: usize,
    },
}

fn next_header(buf: &[u8]) -> usize {
    buf.iter()
        .skip(1)
        .position(|b| *b == HEADER)
        .map_or(buf.len(), |p| p + 1)
}

/// Parses one frame from the front of `buf`.
pub fn parse_frame(buf: &[u8]) -> Parse {
    let invalid = |reason| Parse::Invalid {
        reason,
        skip: next_header(buf),
    };
    match buf.first() {
        None => return Parse::Incomplete,
        Some(&HEADER) => {}
        Some(_) => return invalid(Invalid::NoHeader),
    }
    let Some(&n) = buf.get(1) else { return Parse::Incomplete };
    if n == 0 {
        // A stream carries at least one packet; `19 0 0` is also what a distance packet
        // of 0 mm looks like, which the header-exclusive checksum would accept.
        return invalid(Invalid::BadPacket);
    }
    let total = usize::from(n) + 3;
    if buf.len() < total {
        return Parse::Incomplete;
    }
    let frame = &buf[..total];
    let with_header = frame.iter().fold(0u8, |s, b| s.wrapping_add(*b));
    let without_header = with_header.wrapping_sub(HEADER);
    if with_header != 0 && without_header != 0 {
        return invalid(Invalid::Checksum);
    }
    let body = &frame[2..total - 1];
    let mut sensors = Sensors::default();
    let mut at = 0;
    while at < body.len() {
        let id = body[at];
        let Some(size) = packet::size(id) else {
            return invalid(Invalid::BadPacket);
        };
        let Some(data) = body.get(at + 1..at + 1 + size) else {
            return invalid(Invalid::BadPacket);
        };
        sensors.take_group(id, data);
        at += 1 + size;
    }
    Parse::Frame {
        sensors,
        consumed: total,
    }
}

/// Counts of what the parser saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamCounters {
    /// Frames parsed.
    pub frames: u64,
    /// Frames whose checksum failed.
    pub checksum_failures: u64,
    /// Times bytes were dropped to find the next header.
    pub resyncs: u64,
    /// Bytes dropped.
    pub dropped_bytes: u64,
}

/// A buffering parser for bytes as they arrive from the serial port.
#[derive(Debug, Default)]
pub struct StreamParser {
    buf: Vec<u8>,
    counters: StreamCounters,
}

/// Most bytes kept waiting for a frame to complete (a frame is at most 258 bytes).
const MAX_BUFFER: usize = 4096;

impl StreamParser {
    /// An empty parser.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds bytes read from the port.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
        if self.buf.len() > MAX_BUFFER {
            let excess = self.buf.len() - MAX_BUFFER;
            self.buf.drain(..excess);
            self.counters.dropped_bytes += excess as u64;
            self.counters.resyncs += 1;
        }
    }

    /// The next complete frame's values, if one is buffered.
    pub fn next_frame(&mut self) -> Option<Sensors> {
        loop {
            match parse_frame(&self.buf) {
                Parse::Frame { sensors, consumed } => {
                    self.buf.drain(..consumed);
                    self.counters.frames += 1;
                    return Some(sensors);
                }
                Parse::Incomplete => return None,
                Parse::Invalid { reason, skip } => {
                    if reason == Invalid::Checksum {
                        self.counters.checksum_failures += 1;
                    }
                    self.counters.resyncs += 1;
                    self.counters.dropped_bytes += skip as u64;
                    self.buf.drain(..skip.max(1).min(self.buf.len()));
                }
            }
        }
    }

    /// What was counted so far.
    pub fn counters(&self) -> StreamCounters {
        self.counters
    }
}

/// Builds a stream frame (for emulators and tests): header, length, packets, checksum.
pub fn encode_frame(packets: &[(u8, &[u8])]) -> Vec<u8> {
    let mut body = Vec::new();
    for (id, data) in packets {
        body.push(*id);
        body.extend_from_slice(data);
    }
    let mut frame = vec![HEADER, body.len() as u8];
    frame.extend_from_slice(&body);
    let sum = frame.iter().fold(0u8, |s, b| s.wrapping_add(*b));
    frame.push(0u8.wrapping_sub(sum));
    frame
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn frame() -> Vec<u8> {
        encode_frame(&[(19, &(-12i16).to_be_bytes()), (20, &5i16.to_be_bytes()), (7, &[0])])
    }

    #[test]
    fn a_frame_parses_and_reports_its_length() {
        let f = frame();
        match parse_frame(&f) {
            Parse::Frame { sensors, consumed } => {
                assert_eq!(consumed, f.len());
                assert_eq!(sensors.distance_mm, Some(-12));
                assert_eq!(sensors.angle_deg, Some(5));
                assert_eq!(sensors.bumps_wheel_drops, Some(0));
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(parse_frame(&f[..f.len() - 1]), Parse::Incomplete);
        assert_eq!(parse_frame(&[]), Parse::Incomplete);
    }

    #[test]
    fn the_header_exclusive_checksum_is_accepted() {
        let mut f = frame();
        let last = f.len() - 1;
        f[last] = f[last].wrapping_add(HEADER); // sum without the header is now 0
        assert!(matches!(parse_frame(&f), Parse::Frame { .. }));
    }

    #[test]
    fn a_bad_checksum_is_invalid_and_skips_to_the_next_header() {
        let mut f = frame();
        let last = f.len() - 1;
        f[last] ^= 0x55;
        assert!(matches!(
            parse_frame(&f),
            Parse::Invalid {
                reason: Invalid::Checksum,
                ..
            }
        ));
    }

    #[test]
    fn an_empty_frame_is_not_a_frame() {
        // 19 0 0: a distance packet of 0 mm seen from the middle of a frame.
        assert!(matches!(
            parse_frame(&[HEADER, 0, 0]),
            Parse::Invalid {
                reason: Invalid::BadPacket,
                ..
            }
        ));
    }

    #[test]
    fn the_parser_resynchronises_after_garbage() {
        let mut p = StreamParser::new();
        p.push(&[1, 2, 3, HEADER, 200, 9]); // garbage, then a false header
        p.push(&frame());
        let mut corrupted = frame();
        corrupted[3] ^= 0xff;
        p.push(&corrupted);
        p.push(&frame());
        let mut got = 0;
        while p.next_frame().is_some() {
            got += 1;
        }
        // The false header claims 200 bytes and waits for them; feed more frames until it
        // is judged and dropped.
        for _ in 0..20 {
            p.push(&frame());
            while p.next_frame().is_some() {
                got += 1;
            }
        }
        assert!(got >= 20, "got {got}");
        let c = p.counters();
        assert!(c.checksum_failures >= 1 && c.resyncs >= 2, "{c:?}");
    }

    /// A packet or group the Open Interface defines, with random data of its size.
    fn any_packet() -> impl Strategy<Value = (u8, Vec<u8>)> {
        let ids: Vec<u8> = (0..=u8::MAX).filter(|id| packet::size(*id).is_some()).collect();
        prop::sample::select(ids).prop_flat_map(|id| {
            (
                Just(id),
                prop::collection::vec(any::<u8>(), packet::size(id).unwrap_or(0)),
            )
        })
    }

    /// A valid frame of one to three packets (at most 3 x 81 bytes, under the 255 of `n`).
    fn any_frame() -> impl Strategy<Value = Vec<u8>> {
        prop::collection::vec(any_packet(), 1..4).prop_map(|packets| {
            let parts: Vec<(u8, &[u8])> = packets.iter().map(|(id, d)| (*id, d.as_slice())).collect();
            encode_frame(&parts)
        })
    }

    /// What a serial line carries: frames, damaged frames, cut frames, noise, stray headers
    /// (at most 16 pieces of at most 248 bytes: under [`MAX_BUFFER`]).
    fn line_bytes() -> impl Strategy<Value = Vec<u8>> {
        let piece = prop_oneof![
            4 => any_frame(),
            1 => (any_frame(), any::<usize>(), 1..=u8::MAX).prop_map(|(mut f, at, x)| {
                let n = f.len();
                f[at % n] ^= x;
                f
            }),
            1 => (any_frame(), any::<usize>()).prop_map(|(mut f, cut)| {
                f.truncate(cut % f.len());
                f
            }),
            1 => prop::collection::vec(any::<u8>(), 0..24),
            1 => Just(vec![HEADER]),
        ];
        prop::collection::vec(piece, 0..16).prop_map(|pieces| pieces.concat())
    }

    /// The frames and counters of `bytes` pushed in chunks of the given sizes (cycled),
    /// checking after every push and every frame that the counters only go up, count
    /// exactly the frames returned, and account for no more bytes than were pushed.
    fn run(bytes: &[u8], chunk_sizes: &[usize]) -> (Vec<Sensors>, StreamCounters) {
        let mut p = StreamParser::new();
        let mut frames = Vec::new();
        let mut last = p.counters();
        let mut pushed = 0u64;
        let mut check = |now: StreamCounters, frames: usize, pushed: u64| {
            assert!(now.frames >= last.frames && now.checksum_failures >= last.checksum_failures);
            assert!(now.resyncs >= last.resyncs && now.dropped_bytes >= last.dropped_bytes);
            assert_eq!(now.frames, frames as u64);
            assert!(now.checksum_failures <= now.resyncs, "{now:?}");
            // The smallest frame is 5 bytes: header, n, an id, a data byte, the checksum.
            assert!(
                now.dropped_bytes + 5 * now.frames <= pushed,
                "{now:?} after {pushed} bytes"
            );
            last = now;
        };
        let mut rest = bytes;
        for &size in chunk_sizes.iter().cycle() {
            if rest.is_empty() {
                break;
            }
            let (chunk, tail) = rest.split_at(size.clamp(1, rest.len()));
            rest = tail;
            p.push(chunk);
            pushed += chunk.len() as u64;
            check(p.counters(), frames.len(), pushed);
            while let Some(s) = p.next_frame() {
                frames.push(s);
                check(p.counters(), frames.len(), pushed);
            }
        }
        (frames, p.counters())
    }

    /// What `parse_frame` says about `buf` agrees with the frame layout.
    fn check_parse_frame(buf: &[u8]) {
        let sum = |b: &[u8]| b.iter().fold(0u8, |s, x| s.wrapping_add(*x));
        match parse_frame(buf) {
            Parse::Frame { sensors, consumed } => {
                assert_eq!(buf[0], HEADER);
                assert_eq!(consumed, usize::from(buf[1]) + 3);
                assert!(consumed >= 5 && consumed <= buf.len());
                let frame = &buf[..consumed];
                assert!(sum(frame) == 0 || sum(&frame[1..]) == 0);
                assert_eq!(parse_frame(frame), Parse::Frame { sensors, consumed });
                assert_eq!(parse_frame(&frame[..consumed - 1]), Parse::Incomplete);
            }
            Parse::Incomplete => {
                if let Some(&first) = buf.first() {
                    assert_eq!(first, HEADER);
                    assert!(buf.get(1).is_none_or(|&n| n > 0 && buf.len() < usize::from(n) + 3));
                }
            }
            Parse::Invalid { reason, skip } => {
                assert!(skip >= 1 && skip <= buf.len());
                assert!(skip == buf.len() || buf[skip] == HEADER);
                assert!(!buf[1..skip].contains(&HEADER));
                assert_eq!(reason == Invalid::NoHeader, buf[0] != HEADER);
            }
        }
    }

    proptest! {
        // The proptest equivalent of the `oi_stream` fuzz target (`fuzz/`).
        #[test]
        fn random_bytes_in_random_chunks_never_panic_and_the_counters_add_up(
            bytes in prop_oneof![line_bytes(), prop::collection::vec(any::<u8>(), 0..1200)],
            chunk_sizes in prop::collection::vec(1..300usize, 1..8),
        ) {
            check_parse_frame(&bytes);
            let (frames, counters) = run(&bytes, &chunk_sizes);
            let (whole_frames, whole) = run(&bytes, &[bytes.len()]);
            prop_assert!(bytes.len() <= MAX_BUFFER);
            // Below the buffer cap, how the bytes arrive changes neither the frames nor
            // what is dropped (only how many resyncs it took).
            prop_assert_eq!(frames, whole_frames);
            prop_assert_eq!(counters.checksum_failures, whole.checksum_failures);
            prop_assert_eq!(counters.dropped_bytes, whole.dropped_bytes);
        }

        #[test]
        fn random_bytes_never_panic_and_valid_frames_after_them_are_found(
            garbage in prop::collection::vec(any::<u8>(), 0..600),
        ) {
            let mut p = StreamParser::new();
            p.push(&garbage);
            while p.next_frame().is_some() {}
            // A run of valid frames longer than the longest frame (258 bytes: a false
            // header can make the parser wait that long) brings it back in step.
            let mut found = 0;
            for _ in 0..30 {
                p.push(&frame());
                while p.next_frame().is_some() {
                    found += 1;
                }
            }
            prop_assert!(found >= 1);
            let _ = parse_frame(&garbage);
        }
    }
}
