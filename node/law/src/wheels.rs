//! `(v, w)` to differential-drive wheel speeds, with saturation that keeps the path.
//!
//! `left = v − w·b/2`, `right = v + w·b/2` (b the wheel base). When a wheel would exceed
//! its limit, both wheels are scaled by the same factor, which keeps the curvature
//! `w / v` (libcreate clamps each wheel on its own, which bends the path).

use super::gains::DriveLimits;
use super::types::Command;

/// Rim speeds of the two wheels, m/s, forward positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelSpeeds {
    /// Left wheel, m/s.
    pub left_mps: f64,
    /// Right wheel, m/s.
    pub right_mps: f64,
}

impl WheelSpeeds {
    /// The wheel speeds that realise `(v, w)` exactly, with no limit applied.
    pub fn from_unicycle(v_mps: f64, w_radps: f64, drive: &DriveLimits) -> Self {
        let half = 0.5 * w_radps * drive.wheel_base_m;
        Self {
            left_mps: v_mps - half,
            right_mps: v_mps + half,
        }
    }

    /// The wheel speeds for `(v, w)`, scaled down together so neither exceeds
    /// `drive.max_wheel_speed_mps`. A non-finite input gives zero speeds.
    pub fn saturated(v_mps: f64, w_radps: f64, drive: &DriveLimits) -> Self {
        if !(v_mps.is_finite() && w_radps.is_finite()) {
            return Self {
                left_mps: 0.0,
                right_mps: 0.0,
            };
        }
        let raw = Self::from_unicycle(v_mps, w_radps, drive);
        let largest = raw.left_mps.abs().max(raw.right_mps.abs());
        if largest <= drive.max_wheel_speed_mps {
            return raw;
        }
        let scale = drive.max_wheel_speed_mps / largest;
        Self {
            left_mps: raw.left_mps * scale,
            right_mps: raw.right_mps * scale,
        }
    }

    /// The unicycle command these wheel speeds realise: `(v_mps, w_radps)`.
    pub fn to_unicycle(&self, drive: &DriveLimits) -> (f64, f64) {
        (
            0.5 * (self.left_mps + self.right_mps),
            (self.right_mps - self.left_mps) / drive.wheel_base_m,
        )
    }
}

/// `command` as the drive can realise it: saturated with the curvature kept.
pub fn saturate(command: Command, drive: &DriveLimits) -> Command {
    let (v_mps, w_radps) = WheelSpeeds::saturated(command.v_mps, command.w_radps, drive).to_unicycle(drive);
    Command {
        v_mps,
        w_radps,
        ..command
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Mode;

    #[test]
    fn within_limits_is_exact() {
        let d = DriveLimits {
            wheel_base_m: 0.2,
            max_wheel_speed_mps: 0.5,
            ..DriveLimits::default()
        };
        let w = WheelSpeeds::saturated(0.2, 1.0, &d);
        assert!((w.left_mps - 0.1).abs() < 1e-12 && (w.right_mps - 0.3).abs() < 1e-12);
        let (v, om) = w.to_unicycle(&d);
        assert!((v - 0.2).abs() < 1e-12 && (om - 1.0).abs() < 1e-12);
    }

    #[test]
    fn over_the_limit_scales_both_wheels() {
        let d = DriveLimits {
            wheel_base_m: 0.2,
            max_wheel_speed_mps: 0.5,
            ..DriveLimits::default()
        };
        let c = saturate(
            Command {
                v_mps: 1.0,
                w_radps: 2.0,
                mode: Mode::Formation,
            },
            &d,
        );
        assert!((c.w_radps / c.v_mps - 2.0).abs() < 1e-12, "curvature kept");
        let w = WheelSpeeds::saturated(1.0, 2.0, &d);
        assert!((w.right_mps - 0.5).abs() < 1e-12);
        assert_eq!(
            WheelSpeeds::saturated(f64::NAN, 0.0, &d),
            WheelSpeeds {
                left_mps: 0.0,
                right_mps: 0.0
            }
        );
    }
}
