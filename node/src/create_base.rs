//! The iRobot Create as a [`Base`]: commands go to the `bridge-create` driver (its
//! watchdog, hazard stop and reconnecting stay active underneath), and the pose is the
//! driver's odometry placed in the world frame at the configured start pose. While the
//! serial link is down the base has no pose, so the node commands zero and, with no
//! external pose, the robot does not move on stale data.

use crate::base::Base;
use crate::control::Pose;
use crate::control::angle::wrap;
use bridge_create::driver::{Driver, DriverConfig, DriverError};

/// A Create driven by the node.
pub struct CreateBase {
    driver: Driver,
    origin: Pose,
    failing: bool,
    hazard_reported: bool,
}

impl CreateBase {
    /// Connects (retrying for the driver's connect timeout); the odometry frame's
    /// origin is put at `origin` in the world frame.
    pub fn connect(config: DriverConfig, origin: Pose) -> Result<Self, DriverError> {
        Ok(Self {
            driver: Driver::connect(config)?,
            origin,
            failing: false,
            hazard_reported: false,
        })
    }

    /// The driver underneath: status, counters, battery.
    pub fn driver(&self) -> &Driver {
        &self.driver
    }
}

impl Base for CreateBase {
    fn command(&mut self, v_mps: f64, w_radps: f64) {
        let (v, w) = if v_mps.is_finite() && w_radps.is_finite() {
            (v_mps, w_radps)
        } else {
            (0.0, 0.0)
        };
        match self.driver.command(v, w) {
            Ok(()) if self.failing => {
                self.failing = false;
                tracing::info!("commands reach the robot again");
            }
            Ok(()) => {}
            Err(e) if !self.failing => {
                self.failing = true;
                tracing::warn!(error = %e, "command not sent");
            }
            Err(_) => {}
        }
        if let (Some(hazard), false) = (self.driver.hazard(), self.hazard_reported) {
            self.hazard_reported = true;
            tracing::error!(hazard, "the robot stopped itself; restart the node once it is clear");
        }
    }

    fn pose(&mut self) -> Option<Pose> {
        let status = self.driver.status();
        if !status.link_up {
            return None;
        }
        let o = status.odometry;
        let (c, s) = (self.origin.heading_rad.cos(), self.origin.heading_rad.sin());
        Some(Pose::new(
            self.origin.position_m.x + c * o.x_m - s * o.y_m,
            self.origin.position_m.y + s * o.x_m + c * o.y_m,
            wrap(self.origin.heading_rad + o.theta_rad),
        ))
    }
}
