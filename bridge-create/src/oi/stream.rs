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

    proptest! {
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
