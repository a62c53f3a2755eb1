//! Every gain, radius and limit of the law in one validated struct, with the defaults
//! documented where they are defined.

use serde::{Deserialize, Serialize};

/// The law's gains and radii. Deserialises from a TOML table in which every field is
/// optional (the default applies) and unknown fields are an error; call
/// [`Gains::validate`] before use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Gains {
    /// `k_x` of (30): gain on the along-track error, 1/s. Paper: 1.
    pub k_x: f64,
    /// `k_y` of (30): gain on the cross-track error, rad/m². Paper: 1.5.
    pub k_y: f64,
    /// `k_θ` of (30): gain on the heading error, 1/s. Paper: 1.
    pub k_theta: f64,
    /// `k_0` of (31), m/s: the feed-forward speed's peak is `k_0 e^{-τ}`. The paper does
    /// not give it; default 1, a peak of 0.37 m/s, inside a Create's 0.5 m/s. Keep the
    /// peak below the drive's wheel limit: a fleet that saturates cannot catch up.
    pub k_0_mps: f64,
    /// The fleet's spread within which it drifts at the full feed-forward peak while it
    /// forms, m ([`super::feed_forward::drift_mps`]); beyond it the drift falls as this
    /// over the spread. Default 3 m.
    pub full_drift_spread_m: f64,
    /// The least fraction of the peak a spread-out fleet drifts at, in (0, 1]: the
    /// cross-track error of a robot far from its slot still closes. Default 0.2.
    pub min_drift_fraction: f64,
    /// `τ` of (31)-(32), the bump's shape, dimensionless. Default 1.
    pub tau: f64,
    /// Beyond this distance from its slot a robot drives straight at it (it tracks the
    /// velocity the formation wishes it, as in avoidance), m; within half of it (30)
    /// regulates again. (30) is a regulator about the slot: far to one side of it, its
    /// heading term holds the robot at a fixed heading error that balances the
    /// cross-track term, creeping at the drift. Default 1 m.
    pub approach_m: f64,
    /// `κ` of (31), m/s: neighbours' commanded speeds closer than this count as agreeing.
    /// Default 0.05 m/s.
    pub kappa_mps: f64,
    /// `n` of (32), s: how long the bump takes to bring the feed-forward speed from its
    /// peak to zero. Default 4 s.
    pub bump_duration_s: f64,
    /// `ε_tol`, m: the spread of the fleet's virtual positions (as far as the robot
    /// knows, [`super::spread`]) below which it may start the bump (see
    /// [`super::feed_forward`]). Default 0.05 m: every robot within 5 cm of its
    /// place, the figure a fleet counts as converged at.
    pub formed_tolerance_m: f64,
    /// `ε_reform`, m: once the bump has started, a fleet spread at least this large
    /// sends the robot back to the feed-forward peak to form again (see
    /// [`super::feed_forward`]). Default 0.1 m; not below `formed_tolerance_m`.
    pub reform_tolerance_m: f64,
    /// How much later, s, a neighbour's copy of the start this robot holds (one of the
    /// same origin) must be for this robot to move its own start to it, and how much
    /// earlier it may be to be taken as the origin's own (see [`super::feed_forward`];
    /// a start of another origin is taken however little later it is). Default 0.25 s,
    /// about the time in which the bump can fall by `κ`. It must exceed twice the delay
    /// from a state's send to its receipt, or copies of one start keep moving each other
    /// later round a cycle and the bump never ends.
    pub bump_sync_s: f64,
    /// How long after a robot finds the fleet formed its bump starts, s: the robots
    /// find it on different ticks, and agree on the latest start (the max-consensus of
    /// [`super::feed_forward`]) before any of them slows down. Default 3 s, what news
    /// takes to go 15 hops and back at 10 Hz; longer when the news of the fleet's
    /// farthest robots took longer to arrive (a hop a tick, [`super::spread`]), and twice
    /// the spread's window for a robot alone within it ([`super::feed_forward::news_age_s`]).
    pub bump_delay_s: f64,
    /// Over how many hops the fleet's spread is relayed ([`super::spread`]): it must
    /// exceed the fleet's diameter in hops, and a robot that is no longer the farthest
    /// one can still count for this many control ticks. Default 100, above the diameter
    /// of any fleet of up to 100 robots (a path of 100 has 99 hops).
    pub formed_window_hops: u32,
    /// `μ`, how far a robot's heading reference moves towards its neighbours' mean on
    /// each tick ([`super::heading_reference`], [`super::formation_reference`]), in
    /// (0, 1). Default 0.5.
    pub reference_mix: f64,
    /// How long a robot holds a lineage of its own with neighbours before it settles,
    /// s ([`super::lineage`]): a newcomer's unsettled lineage gives way to the fleet's
    /// whatever its tag. It must exceed the time a newcomer takes to hear its first
    /// neighbour. Default 2 s.
    pub reference_settle_s: f64,
    /// How long a robot that has lost its last neighbour drives on with the fleet's
    /// feed-forward speed and heading reference (the consensus with no neighbour term,
    /// as on a switching graph) before it holds still, s. Default 3 s.
    pub alone_drift_s: f64,
    /// `R`, m: sensing radius; only obstacles this close are avoided. Paper: 2.0 m in
    /// simulation, 0.95 m in the experiment.
    pub sensing_radius_m: f64,
    /// How far ahead in time avoidance keeps clear of obstacles, s ([`super::avoidance`]):
    /// a velocity that would touch one within this time is avoided. Default 2 s.
    pub avoidance_horizon_s: f64,
    /// Radius of a robot's body, m; two bodies closer than twice this have collided.
    /// Default 0.17 m (an iRobot Create).
    pub body_radius_m: f64,
    /// Clearance the safety layer keeps beyond touching bodies, m. Default 0.05 m.
    pub safety_margin_m: f64,
    /// Deceleration the safety layer assumes the robot can brake with, m/s². Default 1.
    pub max_decel_mps2: f64,
    /// The radio's link range, m: a robot never drives so that a link to a neighbour
    /// it needs opens beyond `link_range_m − link_margin_m` ([`super::connectivity`]).
    /// Default none (no limit); a scenario with a radio graph defaults to its range.
    pub link_range_m: Option<f64>,
    /// How far inside the link range a needed link is kept, m. Default 0.1 m, what two
    /// robots at 0.5 m/s open in one tick of 0.1 s.
    pub link_margin_m: f64,
    /// How long a robot keeps a link to a peer whose states have stopped coming, s
    /// ([`super::connectivity`]): past the neighbour timeout the peer is no neighbour,
    /// but a lossy radio loses three states in a row now and then, and the link is still
    /// there. Default 1 s.
    pub link_memory_s: f64,
    /// Whether neighbours may trade their formation slots (`mesh_node::slots`): for
    /// robots that are interchangeable, so that one whose slot lies across the fleet need
    /// not pass every robot in between. Default false (each robot keeps its own slot).
    pub trade_slots: bool,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            k_x: 1.0,
            k_y: 1.5,
            k_theta: 1.0,
            k_0_mps: 1.0,
            full_drift_spread_m: 3.0,
            min_drift_fraction: 0.2,
            tau: 1.0,
            approach_m: 1.0,
            kappa_mps: 0.05,
            bump_duration_s: 4.0,
            formed_tolerance_m: 0.05,
            reform_tolerance_m: 0.1,
            bump_sync_s: 0.25,
            bump_delay_s: 3.0,
            formed_window_hops: 100,
            reference_mix: 0.5,
            reference_settle_s: 2.0,
            alone_drift_s: 3.0,
            sensing_radius_m: 2.0,
            avoidance_horizon_s: 2.0,
            body_radius_m: 0.17,
            safety_margin_m: 0.05,
            max_decel_mps2: 1.0,
            link_range_m: None,
            link_margin_m: 0.1,
            link_memory_s: 1.0,
            trade_slots: false,
        }
    }
}

/// A gain or limit out of its range; `field` is the struct field's name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct GainsError {
    /// The offending field.
    pub field: &'static str,
    /// What is wrong with it.
    pub reason: String,
}

fn positive(field: &'static str, value: f64) -> Result<(), GainsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GainsError {
            field,
            reason: format!("must be a positive finite number, got {value}"),
        })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<(), GainsError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(GainsError {
            field,
            reason: format!("must be a finite number >= 0, got {value}"),
        })
    }
}

impl Gains {
    /// Checks every field's range and the relations between radii.
    pub fn validate(&self) -> Result<(), GainsError> {
        positive("k_x", self.k_x)?;
        positive("k_y", self.k_y)?;
        positive("k_theta", self.k_theta)?;
        non_negative("k_0_mps", self.k_0_mps)?;
        positive("full_drift_spread_m", self.full_drift_spread_m)?;
        positive("min_drift_fraction", self.min_drift_fraction)?;
        if self.min_drift_fraction > 1.0 {
            return Err(GainsError {
                field: "min_drift_fraction",
                reason: format!("must not exceed 1, got {}", self.min_drift_fraction),
            });
        }
        positive("tau", self.tau)?;
        positive("approach_m", self.approach_m)?;
        positive("kappa_mps", self.kappa_mps)?;
        positive("bump_duration_s", self.bump_duration_s)?;
        positive("formed_tolerance_m", self.formed_tolerance_m)?;
        positive("reform_tolerance_m", self.reform_tolerance_m)?;
        positive("bump_sync_s", self.bump_sync_s)?;
        non_negative("bump_delay_s", self.bump_delay_s)?;
        if self.formed_window_hops == 0 {
            return Err(GainsError {
                field: "formed_window_hops",
                reason: "must be at least 1, got 0".to_owned(),
            });
        }
        positive("reference_mix", self.reference_mix)?;
        non_negative("reference_settle_s", self.reference_settle_s)?;
        non_negative("alone_drift_s", self.alone_drift_s)?;
        if self.reference_mix >= 1.0 {
            // At 1 a robot keeps nothing of its own reference, and on a graph with two
            // sides (a path, a tree, an even ring) the sides swap references for ever.
            return Err(GainsError {
                field: "reference_mix",
                reason: format!("must be below 1, got {}", self.reference_mix),
            });
        }
        positive("sensing_radius_m", self.sensing_radius_m)?;
        positive("avoidance_horizon_s", self.avoidance_horizon_s)?;
        non_negative("body_radius_m", self.body_radius_m)?;
        non_negative("safety_margin_m", self.safety_margin_m)?;
        positive("max_decel_mps2", self.max_decel_mps2)?;
        positive("link_margin_m", self.link_margin_m)?;
        positive("link_memory_s", self.link_memory_s)?;
        if let Some(range_m) = self.link_range_m {
            positive("link_range_m", range_m)?;
            if range_m <= self.link_margin_m {
                return Err(GainsError {
                    field: "link_range_m",
                    reason: format!("must exceed link_margin_m ({} m), got {range_m}", self.link_margin_m),
                });
            }
        }
        if self.reform_tolerance_m < self.formed_tolerance_m {
            return Err(GainsError {
                field: "reform_tolerance_m",
                reason: format!(
                    "must not be below formed_tolerance_m ({}), got {}",
                    self.formed_tolerance_m, self.reform_tolerance_m
                ),
            });
        }
        Ok(())
    }

    /// Within this distance of its slot (half of `approach_m`) a robot regulates by (30)
    /// again, having driven straight at its slot; m.
    pub fn regulation_radius_m(&self) -> f64 {
        0.5 * self.approach_m
    }

    /// The feed-forward speed's peak, `k_0 e^{-τ}`, m/s.
    pub fn peak_feed_forward_mps(&self) -> f64 {
        self.k_0_mps * (-self.tau).exp()
    }
}

/// A differential drive's geometry and wheel limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveLimits {
    /// Distance between the wheels' contact points, m. Default 0.235 m (Create 2).
    pub wheel_base_m: f64,
    /// Fastest either wheel may turn, m/s at the rim. Default 0.5 m/s (Create).
    pub max_wheel_speed_mps: f64,
    /// Largest change of the linear speed per second, m/s² ([`super::smoothing`]);
    /// braking for an obstacle is not limited. Default 1 m/s², what velocity smoothers
    /// for Create-class bases use.
    pub max_accel_mps2: f64,
    /// Largest change of the turn rate per second, rad/s². Default 6 rad/s² (0.7 m/s²
    /// at a Create 2's wheels), so the turn rate never reverses by more than 0.6 rad/s
    /// between two ticks of 0.1 s.
    pub max_turn_accel_radps2: f64,
}

impl Default for DriveLimits {
    fn default() -> Self {
        Self {
            wheel_base_m: 0.235,
            max_wheel_speed_mps: 0.5,
            max_accel_mps2: 1.0,
            max_turn_accel_radps2: 6.0,
        }
    }
}

impl DriveLimits {
    /// Checks every field is positive and finite.
    pub fn validate(&self) -> Result<(), GainsError> {
        positive("wheel_base_m", self.wheel_base_m)?;
        positive("max_wheel_speed_mps", self.max_wheel_speed_mps)?;
        positive("max_accel_mps2", self.max_accel_mps2)?;
        positive("max_turn_accel_radps2", self.max_turn_accel_radps2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        Gains::default().validate().unwrap();
        DriveLimits::default().validate().unwrap();
    }

    #[test]
    fn errors_name_the_field() {
        let g = Gains {
            k_y: -1.0,
            ..Gains::default()
        };
        assert_eq!(g.validate().unwrap_err().field, "k_y");
        let g = Gains {
            sensing_radius_m: f64::NAN,
            ..Gains::default()
        };
        assert_eq!(g.validate().unwrap_err().field, "sensing_radius_m");
        let g = Gains {
            avoidance_horizon_s: 0.0,
            ..Gains::default()
        };
        assert_eq!(g.validate().unwrap_err().field, "avoidance_horizon_s");
        let g = Gains {
            reform_tolerance_m: 0.01,
            ..Gains::default()
        };
        assert_eq!(g.validate().unwrap_err().field, "reform_tolerance_m");
        let d = DriveLimits {
            wheel_base_m: 0.0,
            ..DriveLimits::default()
        };
        assert_eq!(d.validate().unwrap_err().field, "wheel_base_m");
    }
}
