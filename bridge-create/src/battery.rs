//! The battery as the robot reports it (packets 21-26), in SI units.

use crate::oi::packet::Sensors;

/// Charging state (packet 21).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChargingState {
    /// Not charging.
    NotCharging,
    /// Reconditioning charging.
    Reconditioning,
    /// Full charging.
    Full,
    /// Trickle charging.
    Trickle,
    /// Waiting.
    Waiting,
    /// Charging fault.
    Fault,
    /// A value the OI does not define.
    Unknown(u8),
}

impl ChargingState {
    /// From the packet's byte.
    pub fn from_byte(b: u8) -> Self {
        match b {
            0 => Self::NotCharging,
            1 => Self::Reconditioning,
            2 => Self::Full,
            3 => Self::Trickle,
            4 => Self::Waiting,
            5 => Self::Fault,
            other => Self::Unknown(other),
        }
    }

    /// A short name for displays.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::NotCharging => "not charging",
            Self::Reconditioning => "reconditioning",
            Self::Full => "full charging",
            Self::Trickle => "trickle charging",
            Self::Waiting => "waiting",
            Self::Fault => "charging fault",
            Self::Unknown(_) => "unknown",
        }
    }
}

/// The battery.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    /// Voltage, V.
    pub voltage_v: f64,
    /// Current, A; negative while discharging.
    pub current_a: f64,
    /// Charge, Ah.
    pub charge_ah: f64,
    /// Capacity, Ah.
    pub capacity_ah: f64,
    /// Charging state.
    pub charging: ChargingState,
}

impl Battery {
    /// From a frame that carries packets 21, 22, 23, 25 and 26; `None` if one is missing.
    pub fn from_sensors(s: &Sensors) -> Option<Self> {
        Some(Self {
            voltage_v: f64::from(s.voltage_mv?) / 1000.0,
            current_a: f64::from(s.current_ma?) / 1000.0,
            charge_ah: f64::from(s.charge_mah?) / 1000.0,
            capacity_ah: f64::from(s.capacity_mah?) / 1000.0,
            charging: ChargingState::from_byte(s.charging_state?),
        })
    }

    /// Charge over capacity, 0..=1; `None` when the capacity reads 0.
    pub fn fraction(&self) -> Option<f64> {
        (self.capacity_ah > 0.0).then(|| (self.charge_ah / self.capacity_ah).clamp(0.0, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_frame_gives_the_battery_in_si_units() {
        let s = Sensors {
            charging_state: Some(0),
            voltage_mv: Some(14_800),
            current_ma: Some(-450),
            charge_mah: Some(1_500),
            capacity_mah: Some(3_000),
            ..Sensors::default()
        };
        let b = Battery::from_sensors(&s).unwrap();
        assert_eq!(
            (b.voltage_v, b.current_a, b.charging),
            (14.8, -0.45, ChargingState::NotCharging)
        );
        assert_eq!(b.fraction(), Some(0.5));
        assert_eq!(
            Battery::from_sensors(&Sensors {
                capacity_mah: None,
                ..s
            }),
            None
        );
        assert_eq!(Battery { capacity_ah: 0.0, ..b }.fraction(), None);
    }
}
