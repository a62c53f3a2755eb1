//! Odometry for both models, as pure functions of successive sensor readings.
//!
//! - Create 1 (wheel base 0.258 m) reports distance (mm) and angle (degrees) since the
//!   last read (packets 19 and 20).
//! - Create 2 (wheel base 0.235 m) has wheel encoders (packets 43 and 44): 508.8 counts
//!   per wheel revolution, 72 mm wheels. Counts wrap at 16 bits; the difference of two
//!   readings is taken as a wrapping 16-bit difference, so a rollover is a small step.

/// Which robot: the `--model` value of the bridge's binaries and of `mesh-node run`, and
/// `[create] model` in robot.toml (`create1`, `create2`; default `create2`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Model {
    /// iRobot Create (57600 baud, wheel base 0.258 m, distance/angle odometry).
    Create1,
    /// iRobot Create 2 (115200 baud, wheel base 0.235 m, encoder odometry).
    #[default]
    Create2,
}

impl Model {
    /// Distance between the wheels, m.
    pub fn wheel_base_m(self) -> f64 {
        match self {
            Model::Create1 => 0.258,
            Model::Create2 => 0.235,
        }
    }

    /// The serial baud rate.
    pub fn baud(self) -> u32 {
        match self {
            Model::Create1 => 57_600,
            Model::Create2 => 115_200,
        }
    }
}

/// Encoder counts per wheel revolution (Create 2).
pub const COUNTS_PER_REV: f64 = 508.8;
/// Wheel diameter, m (Create 2).
pub const WHEEL_DIAMETER_M: f64 = 0.072;

/// Metres of wheel travel per encoder count.
pub fn metres_per_count() -> f64 {
    std::f64::consts::PI * WHEEL_DIAMETER_M / COUNTS_PER_REV
}

/// The signed change from `before` to `after` of a 16-bit counter that wraps.
pub fn wrapping_delta(before: u16, after: u16) -> i32 {
    i32::from(after.wrapping_sub(before) as i16)
}

/// A planar pose from odometry: x, y (m) and heading (rad) in the odometry frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OdomPose {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Heading, rad (unwrapped).
    pub theta_rad: f64,
}

impl OdomPose {
    /// Advances by a travelled distance and a turn, integrating along the mid-heading.
    pub fn advance(&mut self, distance_m: f64, turn_rad: f64) {
        let mid = self.theta_rad + 0.5 * turn_rad;
        self.x_m += distance_m * mid.cos();
        self.y_m += distance_m * mid.sin();
        self.theta_rad += turn_rad;
    }
}

/// The most a wheel can travel between two frames, m: 500 mm/s for 200 ms (13 frames
/// lost in a row). A frame saying more is a damaged frame whose checksum happened to
/// pass (an 8-bit sum lets 1 in 256 through); it is counted and not integrated.
pub const MAX_WHEEL_STEP_M: f64 = 0.1;

/// Odometry state for one robot.
#[derive(Debug, Clone, Default)]
pub struct Odometry {
    /// The integrated pose.
    pub pose: OdomPose,
    /// Frames refused for a step no wheel can make.
    pub implausible_frames: u64,
    last_encoders: Option<(u16, u16)>,
    refused_in_a_row: u32,
}

/// Encoder readings refused in a row before the newest becomes the reference.
pub const IMPLAUSIBLE_IN_A_ROW: u32 = 3;

impl Odometry {
    /// Takes one stream frame of `model`: distance and angle on a Create 1, encoder
    /// counts on a Create 2. A frame without them changes nothing.
    pub fn update(&mut self, model: Model, s: &crate::oi::packet::Sensors) {
        match (model, s.distance_mm, s.angle_deg, s.encoders) {
            (Model::Create1, Some(d), Some(a), _) => self.create1(d, a),
            (Model::Create2, _, _, [Some(l), Some(r)]) => self.create2(l, r),
            _ => {}
        }
    }

    /// Forgets the last encoder reading, so the next one only sets the reference: after
    /// a reconnect the robot may have restarted its counters.
    pub fn resync(&mut self) {
        self.last_encoders = None;
        self.refused_in_a_row = 0;
    }

    /// Integrates a step of the wheels' centre and a turn, unless a wheel would have
    /// moved more than [`MAX_WHEEL_STEP_M`].
    fn step(&mut self, distance_m: f64, turn_rad: f64, wheel_base_m: f64) -> bool {
        let wheel_m = distance_m.abs() + 0.5 * wheel_base_m * turn_rad.abs();
        if wheel_m > MAX_WHEEL_STEP_M {
            self.implausible_frames += 1;
            return false;
        }
        self.pose.advance(distance_m, turn_rad);
        true
    }

    /// Create 1: distance (mm) and angle (degrees) since the last read.
    pub fn create1(&mut self, distance_mm: i16, angle_deg: i16) {
        self.step(
            f64::from(distance_mm) / 1000.0,
            f64::from(angle_deg).to_radians(),
            Model::Create1.wheel_base_m(),
        );
    }

    /// Create 2: the current left and right encoder counts. The first reading only sets
    /// the reference. A reading no wheel can have reached is refused and the reference
    /// kept, so the next good reading loses no motion; after
    /// [`IMPLAUSIBLE_IN_A_ROW`] refusals in a row the newest reading becomes the
    /// reference (the robot's counters really moved on, e.g. after a long gap).
    pub fn create2(&mut self, left: u16, right: u16) {
        let Some((l0, r0)) = self.last_encoders else {
            self.last_encoders = Some((left, right));
            return;
        };
        let dl = f64::from(wrapping_delta(l0, left)) * metres_per_count();
        let dr = f64::from(wrapping_delta(r0, right)) * metres_per_count();
        let base = Model::Create2.wheel_base_m();
        if self.step(0.5 * (dl + dr), (dr - dl) / base, base) {
            self.refused_in_a_row = 0;
            self.last_encoders = Some((left, right));
        } else {
            self.refused_in_a_row += 1;
            if self.refused_in_a_row >= IMPLAUSIBLE_IN_A_ROW {
                self.refused_in_a_row = 0;
                self.last_encoders = Some((left, right));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rollover_is_a_small_step() {
        assert_eq!(wrapping_delta(65_530, 4), 10);
        assert_eq!(wrapping_delta(4, 65_530), -10);
        assert_eq!(wrapping_delta(100, 100), 0);
    }

    #[test]
    fn create2_straight_and_turn() {
        let mut o = Odometry::default();
        // About 1 m straight in 100 frames, across the 16-bit rollover.
        let step = (0.01 / metres_per_count()).round() as u16;
        let (mut l, mut r) = (65_000u16, 65_000u16);
        o.create2(l, r);
        for _ in 0..100 {
            (l, r) = (l.wrapping_add(step), r.wrapping_add(step));
            o.create2(l, r);
        }
        let expected_m = 100.0 * f64::from(step) * metres_per_count();
        assert!(
            (o.pose.x_m - expected_m).abs() < 1e-9 && (expected_m - 1.0).abs() < 0.03 && o.pose.y_m.abs() < 1e-9,
            "{:?}",
            o.pose
        );
        // Wheels opposite: turning in place counter-clockwise, a quarter turn in 10 frames.
        let tenth =
            (0.1 * std::f64::consts::FRAC_PI_4 * Model::Create2.wheel_base_m() / metres_per_count()).round() as u16;
        for _ in 0..10 {
            (l, r) = (l.wrapping_sub(tenth), r.wrapping_add(tenth));
            o.create2(l, r);
        }
        assert!(
            (o.pose.theta_rad - std::f64::consts::FRAC_PI_2).abs() < 0.03, // whole counts
            "{:?}",
            o.pose
        );
        assert_eq!(o.implausible_frames, 0);
    }

    #[test]
    fn impossible_steps_are_refused_and_counted() {
        let mut o = Odometry::default();
        o.create2(1000, 1000);
        o.create2(30_000, 30_000); // 13 m in one frame: a damaged frame
        o.create2(1010, 1010);
        assert_eq!(o.implausible_frames, 1);
        assert!(
            (o.pose.x_m - 10.0 * metres_per_count()).abs() < 1e-12,
            "no motion lost: {:?}",
            o.pose
        );
        // The counters really moved on: after three refusals the newest is the reference.
        for k in 0..3 {
            o.create2(40_000 + k, 40_000 + k);
        }
        o.create2(40_012, 40_012);
        assert_eq!(o.implausible_frames, 4);
        assert!((o.pose.x_m - 20.0 * metres_per_count()).abs() < 1e-12, "{:?}", o.pose);
        o.create1(2_000, 0);
        o.create1(0, 90);
        assert_eq!(o.implausible_frames, 6, "2 m or 90 deg in 15 ms cannot be");
    }

    #[test]
    fn create1_distance_and_angle() {
        let mut o = Odometry::default();
        for _ in 0..10 {
            o.create1(50, 0);
        }
        for _ in 0..9 {
            o.create1(0, 10);
        }
        for _ in 0..10 {
            o.create1(50, 0);
        }
        assert!(
            (o.pose.x_m - 0.5).abs() < 1e-9 && (o.pose.y_m - 0.5).abs() < 1e-9,
            "{:?}",
            o.pose
        );
    }
}
