//! Commands to the robot, encoded with their ranges checked.

/// An opcode with its data bytes, ready to write to the serial port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Bytes(pub Vec<u8>);

/// A value outside the range the Open Interface accepts.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} = {value} is outside {min}..={max}")]
pub struct RangeError {
    /// Which argument.
    pub field: &'static str,
    /// What was given.
    pub value: i32,
    /// Smallest allowed.
    pub min: i32,
    /// Largest allowed.
    pub max: i32,
}

/// Opcodes.
pub mod opcode {
    /// Start the OI (Passive mode).
    pub const START: u8 = 128;
    /// Set the baud rate.
    pub const BAUD: u8 = 129;
    /// Safe mode.
    pub const SAFE: u8 = 131;
    /// Full mode.
    pub const FULL: u8 = 132;
    /// Drive with velocity and radius.
    pub const DRIVE: u8 = 137;
    /// Set the LEDs.
    pub const LEDS: u8 = 139;
    /// Ask for one sensor packet.
    pub const SENSORS: u8 = 142;
    /// Drive each wheel (right first).
    pub const DRIVE_DIRECT: u8 = 145;
    /// Start a sensor stream.
    pub const STREAM: u8 = 148;
    /// Ask for a list of sensor packets.
    pub const QUERY_LIST: u8 = 149;
    /// Pause (0) or resume (1) the stream.
    pub const PAUSE_RESUME_STREAM: u8 = 150;
    /// Stop the OI (Create 2 only): back to Off.
    pub const STOP: u8 = 173;
}

/// Fastest wheel or drive velocity, mm/s.
pub const MAX_VELOCITY_MM_S: i32 = 500;
/// Largest turn radius, mm.
pub const MAX_RADIUS_MM: i32 = 2000;
/// Drive's special radius for "straight".
pub const RADIUS_STRAIGHT: i16 = i16::MIN; // 0x8000
/// Drive's special radius for turning in place clockwise.
pub const RADIUS_TURN_CW: i16 = -1;
/// Drive's special radius for turning in place counter-clockwise.
pub const RADIUS_TURN_CCW: i16 = 1;

fn checked(field: &'static str, value: i32, min: i32, max: i32) -> Result<i16, RangeError> {
    if (min..=max).contains(&value) {
        Ok(value as i16)
    } else {
        Err(RangeError { field, value, min, max })
    }
}

fn be(v: i16) -> [u8; 2] {
    v.to_be_bytes()
}

/// Start (128).
pub fn start() -> Bytes {
    Bytes(vec![opcode::START])
}

/// Baud (129) with a baud code 0-11 (10 = 57600, Create 1's default; 11 = 115200,
/// Create 2's).
pub fn baud(code: u8) -> Result<Bytes, RangeError> {
    checked("baud code", i32::from(code), 0, 11)?;
    Ok(Bytes(vec![opcode::BAUD, code]))
}

/// Safe (131).
pub fn safe() -> Bytes {
    Bytes(vec![opcode::SAFE])
}

/// Full (132).
pub fn full() -> Bytes {
    Bytes(vec![opcode::FULL])
}

/// Drive (137): velocity -500..=500 mm/s and radius -2000..=2000 mm, or one of the
/// special radii ([`RADIUS_STRAIGHT`], [`RADIUS_TURN_CW`], [`RADIUS_TURN_CCW`]).
pub fn drive(velocity_mm_s: i32, radius_mm: i32) -> Result<Bytes, RangeError> {
    let v = checked("velocity_mm_s", velocity_mm_s, -MAX_VELOCITY_MM_S, MAX_VELOCITY_MM_S)?;
    let r = if radius_mm == i32::from(RADIUS_STRAIGHT) || radius_mm == 0x8000 || radius_mm == 0x7FFF {
        radius_mm as i16 // 0x8000 and 0x7FFF both mean straight; as i16 keeps their bits
    } else {
        checked("radius_mm", radius_mm, -MAX_RADIUS_MM, MAX_RADIUS_MM)?
    };
    let (v, r) = (be(v), be(r));
    Ok(Bytes(vec![opcode::DRIVE, v[0], v[1], r[0], r[1]]))
}

/// Drive Direct (145): right wheel first, each -500..=500 mm/s.
pub fn drive_direct(right_mm_s: i32, left_mm_s: i32) -> Result<Bytes, RangeError> {
    let r = be(checked(
        "right_mm_s",
        right_mm_s,
        -MAX_VELOCITY_MM_S,
        MAX_VELOCITY_MM_S,
    )?);
    let l = be(checked("left_mm_s", left_mm_s, -MAX_VELOCITY_MM_S, MAX_VELOCITY_MM_S)?);
    Ok(Bytes(vec![opcode::DRIVE_DIRECT, r[0], r[1], l[0], l[1]]))
}

/// LEDs (139): LED bits, power LED colour (0 green .. 255 red) and intensity.
pub fn leds(bits: u8, power_color: u8, power_intensity: u8) -> Bytes {
    Bytes(vec![opcode::LEDS, bits, power_color, power_intensity])
}

/// Sensors (142): one packet or group.
pub fn sensors(packet_id: u8) -> Bytes {
    Bytes(vec![opcode::SENSORS, packet_id])
}

fn list(op: u8, ids: &[u8]) -> Result<Bytes, RangeError> {
    checked("number of packets", ids.len() as i32, 1, 255)?;
    let mut b = Vec::with_capacity(ids.len() + 2);
    b.push(op);
    b.push(ids.len() as u8);
    b.extend_from_slice(ids);
    Ok(Bytes(b))
}

/// Stream (148): the robot then sends the packets every 15 ms.
pub fn stream(ids: &[u8]) -> Result<Bytes, RangeError> {
    list(opcode::STREAM, ids)
}

/// Query List (149): the packets once, back to back, no header or checksum.
pub fn query_list(ids: &[u8]) -> Result<Bytes, RangeError> {
    list(opcode::QUERY_LIST, ids)
}

/// Pause/Resume Stream (150).
pub fn pause_resume_stream(resume: bool) -> Bytes {
    Bytes(vec![opcode::PAUSE_RESUME_STREAM, u8::from(resume)])
}

/// Stop (173), Create 2 only.
pub fn stop() -> Bytes {
    Bytes(vec![opcode::STOP])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_specs_drive_example() {
        // "Drive at -200 mm/s with a radius of 500 mm": 137 255 56 1 244.
        assert_eq!(drive(-200, 500).unwrap(), Bytes(vec![137, 255, 56, 1, 244]));
    }

    #[test]
    fn specials_and_ranges() {
        assert_eq!(drive(100, 0x8000).unwrap().0[3..], [0x80, 0x00]);
        assert_eq!(drive(100, 0x7FFF).unwrap().0[3..], [0x7F, 0xFF]);
        assert_eq!(drive(100, -1).unwrap().0[3..], [0xFF, 0xFF]);
        assert_eq!(drive(501, 0).unwrap_err().field, "velocity_mm_s");
        assert_eq!(drive(0, 2001).unwrap_err().field, "radius_mm");
        assert_eq!(
            drive_direct(500, -500).unwrap(),
            Bytes(vec![145, 0x01, 0xF4, 0xFE, 0x0C])
        );
        assert!(drive_direct(0, -501).is_err());
        assert!(baud(12).is_err());
        assert_eq!(stream(&[7, 19, 20]).unwrap(), Bytes(vec![148, 3, 7, 19, 20]));
        assert!(stream(&[]).is_err());
        assert_eq!(pause_resume_stream(false), Bytes(vec![150, 0]));
        assert_eq!(stop(), Bytes(vec![173]));
    }
}
