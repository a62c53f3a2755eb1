//! `robot.toml`: the configuration of one `mesh-node`, every field optional with a
//! documented default, unknown fields refused, values validated on load with an error
//! naming the field. The zenoh side can point at a zenoh JSON5 file, which is passed
//! through as it is.

use crate::control::{DriveLimits, Gains};
use crate::controller::ControllerConfig;
use crate::mesh::MeshSettings;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The file as written.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Fleet name; `--fleet` replaces it.
    pub fleet: Option<String>,
    /// Robot id; `--id` replaces it.
    pub id: Option<String>,
    /// Control period, s. Default 0.1.
    pub control_period_s: Option<f64>,
    /// A neighbour's state older than this is stale, s. Default 3 control periods.
    pub neighbour_timeout_s: Option<f64>,
    /// Peers farther than this are not neighbours, m. Default: no limit.
    pub max_range_m: Option<f64>,
    /// An external pose (`pose_in`) older than this is not used, s. Default 0.5.
    pub external_pose_timeout_s: Option<f64>,
    /// The law's gains and radii.
    pub gains: Gains,
    /// Wheel base and wheel limit.
    pub drive: DriveLimits,
    /// The zenoh session.
    pub mesh: MeshConfig,
    /// Where the robot starts: the simulated base's pose, or the Create's odometry
    /// origin.
    pub start: StartConfig,
    /// The iRobot Create (`--base create`).
    pub create: CreateConfig,
}

/// `[mesh]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshConfig {
    /// A zenoh JSON5 file used as it is (the keys below except listen/connect are then
    /// ignored). Relative to the config file.
    pub zenoh_config: Option<PathBuf>,
    /// Endpoints to listen on. Default: zenoh's (any interface, a free port).
    pub listen: Vec<String>,
    /// Endpoints to connect to. Default: none.
    pub connect: Vec<String>,
    /// Multicast scouting. Default true.
    pub multicast_scouting: bool,
    /// Gossip autoconnect. Default true.
    pub gossip_autoconnect: bool,
    /// Link lease, ms. Default 1000.
    pub lease_ms: u64,
}

impl Default for MeshConfig {
    fn default() -> Self {
        let r = MeshSettings::robot();
        Self {
            zenoh_config: None,
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: r.multicast_scouting,
            gossip_autoconnect: r.gossip_autoconnect,
            lease_ms: r.lease_ms,
        }
    }
}

/// `[start]`: where the robot starts, in the fleet's world frame. The simulated base
/// starts there; a Create's odometry takes it as the pose where the driver connected.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StartConfig {
    /// Start x, m. Default 0.
    pub x_m: f64,
    /// Start y, m. Default 0.
    pub y_m: f64,
    /// Start heading, degrees. Default 0.
    pub heading_deg: f64,
}

/// Which Create.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum CreateModel {
    /// iRobot Create (57600 baud, wheel base 0.258 m, distance/angle odometry).
    Create1,
    /// iRobot Create 2 (115200 baud, wheel base 0.235 m, encoder odometry).
    #[default]
    Create2,
}

impl CreateModel {
    /// The bridge's model.
    pub fn model(self) -> bridge_create::odometry::Model {
        match self {
            Self::Create1 => bridge_create::odometry::Model::Create1,
            Self::Create2 => bridge_create::odometry::Model::Create2,
        }
    }
}

/// `[create]`: the iRobot Create on a serial port; `--port` and `--model` replace them.
#[derive(Debug, Clone, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CreateConfig {
    /// Serial port. Default none: `--port` must say.
    pub port: Option<String>,
    /// Which robot. Default `create2`.
    pub model: CreateModel,
    /// Wheels stop when no command came for this long, ms. Default 200.
    pub watchdog_ms: u64,
}

impl Default for CreateConfig {
    fn default() -> Self {
        Self {
            port: None,
            model: CreateModel::default(),
            watchdog_ms: 200,
        }
    }
}

/// A configuration error naming the field.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not TOML, an unknown field or a wrong type.
    #[error("{0}")]
    Parse(#[from] toml::de::Error),
    /// A value out of range.
    #[error("{field}: {reason}")]
    Invalid {
        /// The field's path.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

fn invalid(field: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field: field.to_owned(),
        reason: reason.into(),
    }
}

fn positive(field: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("must be positive, got {v}")))
    }
}

impl RobotConfig {
    /// Reads a file; a relative `mesh.zenoh_config` is taken relative to it.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let mut c: Self = toml::from_str(&text)?;
        if let (Some(file), Some(dir)) = (&c.mesh.zenoh_config, path.parent())
            && file.is_relative()
        {
            c.mesh.zenoh_config = Some(dir.join(file));
        }
        Ok(c)
    }

    /// The controller configuration, validated.
    pub fn controller(&self) -> Result<ControllerConfig, ConfigError> {
        self.gains
            .validate()
            .map_err(|e| invalid(&format!("gains.{}", e.field), e.reason))?;
        self.drive
            .validate()
            .map_err(|e| invalid(&format!("drive.{}", e.field), e.reason))?;
        let period_s = positive("control_period_s", self.control_period_s.unwrap_or(0.1))?;
        let neighbour_timeout_s = positive(
            "neighbour_timeout_s",
            self.neighbour_timeout_s.unwrap_or(3.0 * period_s),
        )?;
        let max_range_m = self.max_range_m.map(|r| positive("max_range_m", r)).transpose()?;
        Ok(ControllerConfig {
            gains: self.gains,
            drive: self.drive,
            period_s,
            neighbour_timeout_s,
            max_range_m,
        })
    }

    /// The external pose timeout, validated.
    pub fn external_pose_timeout_s(&self) -> Result<f64, ConfigError> {
        positive("external_pose_timeout_s", self.external_pose_timeout_s.unwrap_or(0.5))
    }

    /// The driver configuration, with `--port` and `--model` from the command line
    /// replacing the file's; validated (a port is required; the watchdog must be
    /// within 20..=1000 ms).
    pub fn create_driver(
        &self,
        port: Option<&str>,
        model: Option<CreateModel>,
    ) -> Result<bridge_create::driver::DriverConfig, ConfigError> {
        let port = port
            .or(self.create.port.as_deref())
            .ok_or_else(|| invalid("create.port", "a serial port is needed for --base create (or --port)"))?;
        if !(20..=1000).contains(&self.create.watchdog_ms) {
            return Err(invalid(
                "create.watchdog_ms",
                format!("must be within 20..=1000, got {}", self.create.watchdog_ms),
            ));
        }
        let mut driver = bridge_create::driver::DriverConfig::new(port, model.unwrap_or(self.create.model).model());
        driver.watchdog = std::time::Duration::from_millis(self.create.watchdog_ms);
        Ok(driver)
    }

    /// The mesh settings, with endpoints given on the command line added.
    pub fn mesh_settings(&self, listen: &[String], connect: &[String]) -> Result<MeshSettings, ConfigError> {
        if self.mesh.lease_ms == 0 {
            return Err(invalid("mesh.lease_ms", "must be positive, got 0"));
        }
        let settings = MeshSettings {
            zenoh_config_file: self.mesh.zenoh_config.clone(),
            listen: self.mesh.listen.iter().chain(listen).cloned().collect(),
            connect: self.mesh.connect.iter().chain(connect).cloned().collect(),
            multicast_scouting: self.mesh.multicast_scouting,
            gossip_autoconnect: self.mesh.gossip_autoconnect,
            lease_ms: self.mesh.lease_ms,
        };
        settings.zenoh_config().map_err(|e| invalid("mesh", e.to_string()))?;
        Ok(settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_gives_documented_defaults() {
        let c: RobotConfig = toml::from_str("").unwrap();
        let ctl = c.controller().unwrap();
        assert_eq!(ctl.period_s, 0.1);
        assert!((ctl.neighbour_timeout_s - 0.3).abs() < 1e-12);
        assert_eq!(ctl.max_range_m, None);
        let m = c.mesh_settings(&[], &[]).unwrap();
        assert_eq!(m, MeshSettings::robot());
    }

    #[test]
    fn the_complete_example_in_the_docs_loads_and_validates() {
        let doc = include_str!("../../docs/mesh-node.md");
        let at = doc.find("### A complete example").unwrap();
        let block = doc[at..].split("```toml").nth(1).unwrap().split("```").next().unwrap();
        let c: RobotConfig = toml::from_str(block).unwrap();
        c.controller().unwrap();
        c.mesh_settings(&[], &[]).unwrap();
        let d = c.create_driver(None, None).unwrap();
        assert_eq!((d.port.as_str(), d.watchdog.as_millis()), ("/dev/ttyUSB0", 200));
    }

    #[test]
    fn bad_fields_are_named() {
        let e = toml::from_str::<RobotConfig>("speed = 1").unwrap_err().to_string();
        assert!(e.contains("speed"), "{e}");
        let c: RobotConfig = toml::from_str("control_period_s = -1").unwrap();
        assert!(c.controller().unwrap_err().to_string().starts_with("control_period_s:"));
        let c: RobotConfig = toml::from_str("[gains]\nk_x = 0").unwrap();
        assert!(c.controller().unwrap_err().to_string().starts_with("gains.k_x:"));
        let c: RobotConfig = toml::from_str("[create]\nwatchdog_ms = 5000").unwrap();
        assert!(
            c.create_driver(Some("/dev/x"), None)
                .unwrap_err()
                .to_string()
                .starts_with("create.watchdog_ms:")
        );
        assert!(
            c.create_driver(None, None)
                .unwrap_err()
                .to_string()
                .starts_with("create.port:")
        );
        let e = toml::from_str::<RobotConfig>("[create]\nmodel = \"roomba\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("create1"), "{e}");
        let c: RobotConfig = toml::from_str("[mesh]\nlisten = [\"bogus\"]").unwrap();
        assert!(c.mesh_settings(&[], &[]).unwrap_err().to_string().starts_with("mesh:"));
    }
}
