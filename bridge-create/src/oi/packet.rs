//! Sensor packets: ids, sizes, groups, and the values a driver needs.

/// The data size in bytes of a single packet or a group, `None` for an id the Open
/// Interface does not define. Sizes are Create 2's where the models differ in name only
/// (a Create 1 reports the same sizes for the packets both define).
pub fn size(id: u8) -> Option<usize> {
    Some(match id {
        0 => 26, // group: 7-26
        1 => 10, // group: 7-16
        2 => 6,  // group: 17-20
        3 => 10, // group: 21-26
        4 => 14, // group: 27-34
        5 => 12, // group: 35-42
        6 => 52, // group: 7-42
        7..=18 => 1,
        19 | 20 => 2,
        21 => 1,
        22 | 23 => 2,
        24 => 1,
        25..=31 => 2,
        32 => 1,
        33 => 2,
        34..=38 => 1,
        39..=44 => 2,
        45 => 1,
        46..=51 => 2,
        52 | 53 => 1,
        54..=57 => 2,
        58 => 1,
        100 => 80, // group: 7-58
        101 => 28, // group: 43-58
        106 => 12, // group: 46-51
        107 => 9,  // group: 54-58
        _ => return None,
    })
}

/// The single packets a group holds, in order; a single packet holds itself.
pub fn members(id: u8) -> Option<std::ops::RangeInclusive<u8>> {
    Some(match id {
        0 => 7..=26,
        1 => 7..=16,
        2 => 17..=20,
        3 => 21..=26,
        4 => 27..=34,
        5 => 35..=42,
        6 => 7..=42,
        100 => 7..=58,
        101 => 43..=58,
        106 => 46..=51,
        107 => 54..=58,
        7..=58 => id..=id,
        _ => return None,
    })
}

/// Packet ids a driver uses.
pub mod id {
    /// Bumps and wheel drops.
    pub const BUMPS_WHEEL_DROPS: u8 = 7;
    /// Cliff left.
    pub const CLIFF_LEFT: u8 = 9;
    /// Cliff front left.
    pub const CLIFF_FRONT_LEFT: u8 = 10;
    /// Cliff front right.
    pub const CLIFF_FRONT_RIGHT: u8 = 11;
    /// Cliff right.
    pub const CLIFF_RIGHT: u8 = 12;
    /// Distance since last read, mm.
    pub const DISTANCE: u8 = 19;
    /// Angle since last read, degrees.
    pub const ANGLE: u8 = 20;
    /// Charging state.
    pub const CHARGING_STATE: u8 = 21;
    /// Battery voltage, mV.
    pub const VOLTAGE: u8 = 22;
    /// Battery current, mA.
    pub const CURRENT: u8 = 23;
    /// Battery charge, mAh.
    pub const CHARGE: u8 = 25;
    /// Battery capacity, mAh.
    pub const CAPACITY: u8 = 26;
    /// OI mode.
    pub const OI_MODE: u8 = 35;
    /// Requested velocity, mm/s.
    pub const REQUESTED_VELOCITY: u8 = 39;
    /// Requested radius, mm.
    pub const REQUESTED_RADIUS: u8 = 40;
    /// Requested right wheel velocity, mm/s.
    pub const REQUESTED_RIGHT_VELOCITY: u8 = 41;
    /// Requested left wheel velocity, mm/s.
    pub const REQUESTED_LEFT_VELOCITY: u8 = 42;
    /// Left encoder counts (Create 2).
    pub const LEFT_ENCODER: u8 = 43;
    /// Right encoder counts (Create 2).
    pub const RIGHT_ENCODER: u8 = 44;
}

/// The OI's mode (packet 35).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OiMode {
    /// Off.
    Off,
    /// Passive: sensors only, no driving.
    Passive,
    /// Safe: driving, with the robot's own safety stops.
    Safe,
    /// Full: driving, no safety stops.
    Full,
}

/// The values of one frame or query the driver uses; `None` for packets not present.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sensors {
    /// Bump right, bump left, wheel drop right, wheel drop left (packet 7 bits 0-3).
    pub bumps_wheel_drops: Option<u8>,
    /// Cliff left, front left, front right, right (9-12).
    pub cliffs: [Option<bool>; 4],
    /// Distance since the last read, mm (19).
    pub distance_mm: Option<i16>,
    /// Angle since the last read, degrees counter-clockwise (20).
    pub angle_deg: Option<i16>,
    /// Charging state 0-5 (21).
    pub charging_state: Option<u8>,
    /// Battery voltage, mV (22).
    pub voltage_mv: Option<u16>,
    /// Battery current, mA, negative when discharging (23).
    pub current_ma: Option<i16>,
    /// Battery charge, mAh (25).
    pub charge_mah: Option<u16>,
    /// Battery capacity, mAh (26).
    pub capacity_mah: Option<u16>,
    /// OI mode (35).
    pub oi_mode: Option<OiMode>,
    /// Requested velocity, radius, right and left wheel velocity (39-42).
    pub requested: [Option<i16>; 4],
    /// Left and right encoder counts, wrapping (43, 44).
    pub encoders: [Option<u16>; 2],
}

impl Sensors {
    /// True when a bump, a wheel drop or a cliff is reported.
    pub fn hazard(&self) -> bool {
        self.bumps_wheel_drops.is_some_and(|b| b & 0x0f != 0) || self.cliffs.contains(&Some(true))
    }

    /// Takes the data of single packet `id` (already cut to its size).
    pub fn take(&mut self, id: u8, data: &[u8]) {
        let u16v = || data.get(..2).map(|b| u16::from_be_bytes([b[0], b[1]]));
        let i16v = || data.get(..2).map(|b| i16::from_be_bytes([b[0], b[1]]));
        let byte = data.first().copied();
        match id {
            id::BUMPS_WHEEL_DROPS => self.bumps_wheel_drops = byte,
            9..=12 => self.cliffs[usize::from(id - 9)] = byte.map(|b| b != 0),
            id::DISTANCE => self.distance_mm = i16v(),
            id::ANGLE => self.angle_deg = i16v(),
            id::CHARGING_STATE => self.charging_state = byte,
            id::VOLTAGE => self.voltage_mv = u16v(),
            id::CURRENT => self.current_ma = i16v(),
            id::CHARGE => self.charge_mah = u16v(),
            id::CAPACITY => self.capacity_mah = u16v(),
            id::OI_MODE => {
                self.oi_mode = byte.and_then(|b| match b {
                    0 => Some(OiMode::Off),
                    1 => Some(OiMode::Passive),
                    2 => Some(OiMode::Safe),
                    3 => Some(OiMode::Full),
                    _ => None,
                })
            }
            39..=42 => self.requested[usize::from(id - 39)] = i16v(),
            43 | 44 => self.encoders[usize::from(id - 43)] = u16v(),
            _ => {}
        }
    }

    /// Takes the data of packet or group `id` (its members back to back).
    pub fn take_group(&mut self, id: u8, data: &[u8]) {
        let Some(ids) = members(id) else { return };
        let mut at = 0;
        for member in ids {
            let Some(n) = size(member) else { return };
            let Some(chunk) = data.get(at..at + n) else { return };
            self.take(member, chunk);
            at += n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn group_sizes_are_the_sums_of_their_members() {
        for g in [0u8, 1, 2, 3, 4, 5, 6, 100, 101, 106, 107] {
            let sum: usize = members(g).unwrap().map(|m| size(m).unwrap()).sum();
            assert_eq!(size(g), Some(sum), "group {g}");
        }
        assert_eq!(size(59), None);
        assert_eq!(size(19), Some(2));
    }

    #[test]
    fn values_decode_big_endian_twos_complement() {
        let mut s = Sensors::default();
        s.take(id::DISTANCE, &[0xFF, 0x38]);
        assert_eq!(s.distance_mm, Some(-200));
        s.take(id::VOLTAGE, &[0x3A, 0x98]);
        assert_eq!(s.voltage_mv, Some(15000));
        s.take(id::OI_MODE, &[2]);
        assert_eq!(s.oi_mode, Some(OiMode::Safe));
        s.take(id::BUMPS_WHEEL_DROPS, &[0b0001]);
        assert!(s.hazard());
    }

    #[test]
    fn a_group_fills_its_members() {
        let mut data = vec![0u8; 26];
        data[12..14].copy_from_slice(&(-150i16).to_be_bytes()); // 19 sits at offset 12 in group 0
        let mut s = Sensors::default();
        s.take_group(0, &data);
        assert_eq!(s.distance_mm, Some(-150));
        assert_eq!(s.cliffs, [Some(false); 4]);
    }
}
