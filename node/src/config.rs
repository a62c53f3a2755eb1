//! `robot.toml`: the configuration of one `mesh-node`, every field optional with a
//! documented default, unknown fields refused, values validated on load with an error
//! naming the field. The zenoh side can point at a zenoh JSON5 file, which is passed
//! through as it is; `[mesh.tls]` and `[mesh.acl]` add mutual TLS and access control.

use crate::RobotId;
use crate::access::{AccessPolicy, Ros2Access};
use crate::control::{DriveLimits, Gains};
use crate::controller::ControllerConfig;
use crate::keys::Fleet;
use crate::mesh::MeshSettings;
use crate::ros2::Ros2Keys;
use crate::tls::{TLS_PREFIX, TlsFile, TlsIdentity};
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
    /// The ROS 2 face (`mesh_node::ros2::face`): topics for ROS 2 tools over rmw_zenoh.
    pub ros2: crate::ros2::face::Ros2Config,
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
    /// `[mesh.tls]`: mutual TLS against the fleet CA. Default none: plain TCP.
    pub tls: Option<TlsConfig>,
    /// `[mesh.acl]`: who may do what, by certificate common name. Required with TLS.
    pub acl: Option<AclConfig>,
}

/// `[mesh.tls]`: this robot's TLS identity, PEM files relative to the config file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsConfig {
    /// The fleet CA's certificate.
    pub ca_file: PathBuf,
    /// This robot's certificate; its common name must be the robot's id.
    pub cert_file: PathBuf,
    /// This robot's private key.
    pub key_file: PathBuf,
}

/// `[mesh.acl]`: certificate common names by role (`docs/security.md`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AclConfig {
    /// The fleet's robots (common name = robot id); this robot among them. Required.
    pub robots: Vec<String>,
    /// Who may command formation, stop and resume. At least one.
    pub operators: Vec<String>,
    /// Who may only watch. Default none.
    pub observers: Vec<String>,
    /// Who may publish external poses (`pose_in`). Default none.
    pub localisers: Vec<String>,
    /// The ROS 2 participants that may see the robot's ROS 2 face and drive its
    /// `--base ros2`: an `rmw_zenohd` router, ROS 2 tools, a base's bridge. Default none;
    /// `[ros2] enabled` and `--base ros2` need at least one.
    pub ros2: Vec<String>,
}

/// What the command line adds to `[mesh]`.
#[derive(Debug, Clone, Default)]
pub struct MeshOverrides {
    /// `--listen`: added to `listen`.
    pub listen: Vec<String>,
    /// `--connect`: added to `connect`.
    pub connect: Vec<String>,
    /// `--no-multicast`: multicast scouting off whatever the file says.
    pub no_multicast: bool,
    /// `--no-gossip`: gossip autoconnect off whatever the file says.
    pub no_gossip: bool,
    /// `--tls-ca`, `--tls-cert`, `--tls-key`: replace `[mesh.tls]`.
    pub tls: Option<TlsIdentity>,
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
            tls: None,
            acl: None,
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
pub use bridge_create::odometry::Model as CreateModel;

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
        if let Some(dir) = path.parent() {
            let relative_to_file = |file: &mut PathBuf| {
                if file.is_relative() {
                    *file = dir.join(&*file);
                }
            };
            if let Some(file) = c.mesh.zenoh_config.as_mut() {
                relative_to_file(file);
            }
            if let Some(tls) = c.mesh.tls.as_mut() {
                relative_to_file(&mut tls.ca_file);
                relative_to_file(&mut tls.cert_file);
                relative_to_file(&mut tls.key_file);
            }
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

    /// The `[ros2]` table, validated; `base` says whether a ROS 2 base is to run
    /// (`--base ros2`). Under `[mesh.acl]` the face (`enabled`) and the base need the
    /// ROS 2 participants listed (`ros2 = [...]`): no one else may reach their keys.
    pub fn ros2(&self, base: bool) -> Result<crate::ros2::face::Ros2Config, ConfigError> {
        self.ros2.validate().map_err(|reason| invalid("ros2", reason))?;
        if (self.ros2.enabled || base) && self.mesh.acl.as_ref().is_some_and(|a| a.ros2.is_empty()) {
            return Err(invalid(
                "mesh.acl.ros2",
                "the ROS 2 face and --base ros2 need the certificate common names of the ROS 2 \
                 participants (a router, ROS 2 tools, the base's bridge): ros2 = [...]"
                    .to_owned(),
            ));
        }
        Ok(self.ros2.clone())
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
        let mut driver = bridge_create::driver::DriverConfig::new(port, model.unwrap_or(self.create.model));
        driver.watchdog = std::time::Duration::from_millis(self.create.watchdog_ms);
        Ok(driver)
    }

    /// Robot `id`'s mesh settings for `fleet`, with the command line's additions;
    /// validated. With TLS (`[mesh.tls]` or the flags) the robot needs `[mesh.acl]`
    /// listing it among the robots, every endpoint must be `tls/...`, and the TLS files
    /// are checked: readable, the certificate issued by the CA, valid now, its common
    /// name the robot's id.
    pub fn mesh_settings(&self, fleet: Fleet, id: RobotId, cli: &MeshOverrides) -> Result<MeshSettings, ConfigError> {
        if self.mesh.lease_ms == 0 {
            return Err(invalid("mesh.lease_ms", "must be positive, got 0"));
        }
        let (tls, from_flags) = match (&cli.tls, &self.mesh.tls) {
            (Some(t), _) => (Some(t.clone()), true),
            (None, Some(t)) => (
                Some(TlsIdentity {
                    ca_file: t.ca_file.clone(),
                    cert_file: t.cert_file.clone(),
                    key_file: t.key_file.clone(),
                }),
                false,
            ),
            (None, None) => (None, false),
        };
        let access = match (&self.mesh.acl, &tls) {
            (None, None) => None,
            (Some(_), None) => {
                return Err(invalid(
                    "mesh.acl",
                    "names certificate common names, so it needs TLS: [mesh.tls] or --tls-ca/--tls-cert/--tls-key",
                ));
            }
            (None, Some(_)) => {
                return Err(invalid(
                    "mesh.acl",
                    "a robot with TLS needs an access policy: [mesh.acl] robots = [...], operators = [...] (docs/security.md)",
                ));
            }
            (Some(acl), Some(_)) => Some(access_policy(acl, &self.ros2, fleet, id)?),
        };
        let settings = MeshSettings {
            zenoh_config_file: self.mesh.zenoh_config.clone(),
            listen: self.mesh.listen.iter().chain(&cli.listen).cloned().collect(),
            connect: self.mesh.connect.iter().chain(&cli.connect).cloned().collect(),
            multicast_scouting: self.mesh.multicast_scouting && !cli.no_multicast,
            gossip_autoconnect: self.mesh.gossip_autoconnect && !cli.no_gossip,
            lease_ms: self.mesh.lease_ms,
            tls,
            access,
            wait_for_peers: true,
        };
        if let Some(tls) = &settings.tls {
            for (field, endpoints) in [("mesh.listen", &settings.listen), ("mesh.connect", &settings.connect)] {
                if let Some(e) = endpoints.iter().find(|e| !e.starts_with(TLS_PREFIX)) {
                    return Err(invalid(
                        field,
                        format!("with TLS every endpoint is {TLS_PREFIX}HOST:PORT, got {e:?}"),
                    ));
                }
            }
            let name = |file: TlsFile| if from_flags { file.flag() } else { file.field() };
            let info = tls.check().map_err(|e| invalid(name(e.file), e.to_string()))?;
            if info.common_name != id.as_str() {
                return Err(invalid(
                    name(TlsFile::Cert),
                    format!(
                        "{}: the certificate's common name is {:?}, not this robot's id {:?}",
                        tls.cert_file.display(),
                        info.common_name,
                        id.as_str()
                    ),
                ));
            }
        }
        settings.zenoh_config().map_err(|e| invalid("mesh", e.to_string()))?;
        Ok(settings)
    }
}

/// `[mesh.acl]` validated into the policy for robot `id` of `fleet` with `ros2`; `id`
/// must be one of the robots.
fn access_policy(
    acl: &AclConfig,
    ros2: &crate::ros2::face::Ros2Config,
    fleet: Fleet,
    id: RobotId,
) -> Result<AccessPolicy, ConfigError> {
    let names = |role: &str, list: &[String]| -> Result<Vec<RobotId>, ConfigError> {
        list.iter()
            .map(|n| RobotId::new(n).map_err(|e| invalid(&format!("mesh.acl.{role}"), e.to_string())))
            .collect()
    };
    let policy = AccessPolicy {
        fleet,
        robots: names("robots", &acl.robots)?,
        operators: names("operators", &acl.operators)?,
        observers: names("observers", &acl.observers)?,
        localisers: names("localisers", &acl.localisers)?,
        ros2: if acl.ros2.is_empty() {
            None
        } else {
            ros2.validate().map_err(|reason| invalid("ros2", reason))?;
            Some(Ros2Access {
                participants: names("ros2", &acl.ros2)?,
                keys: Ros2Keys::of(ros2, &id),
            })
        },
    };
    policy.validate().map_err(|e| {
        let (role, reason) = e.split_once(": ").unwrap_or(("", e.as_str()));
        invalid(&format!("mesh.acl.{role}"), reason)
    })?;
    if !policy.robots.contains(&id) {
        return Err(invalid(
            "mesh.acl.robots",
            format!("this robot's id {:?} is not listed", id.as_str()),
        ));
    }
    Ok(policy)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lab() -> (Fleet, RobotId) {
        (Fleet::new("lab").unwrap(), RobotId::new("r1").unwrap())
    }

    fn settings(c: &RobotConfig) -> Result<MeshSettings, ConfigError> {
        let (fleet, id) = lab();
        c.mesh_settings(fleet, id, &MeshOverrides::default())
    }

    #[test]
    fn empty_file_gives_documented_defaults() {
        let c: RobotConfig = toml::from_str("").unwrap();
        let ctl = c.controller().unwrap();
        assert_eq!(ctl.period_s, 0.1);
        assert!((ctl.neighbour_timeout_s - 0.3).abs() < 1e-12);
        assert_eq!(ctl.max_range_m, None);
        let m = settings(&c).unwrap();
        assert_eq!(m, MeshSettings::robot());
    }

    #[test]
    fn the_complete_example_in_the_docs_loads_and_validates() {
        let doc = include_str!("../../docs/mesh-node.md");
        let at = doc.find("### A complete example").unwrap();
        let block = doc[at..].split("```toml").nth(1).unwrap().split("```").next().unwrap();
        let c: RobotConfig = toml::from_str(block).unwrap();
        c.controller().unwrap();
        settings(&c).unwrap();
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
        assert!(settings(&c).unwrap_err().to_string().starts_with("mesh:"));
    }

    #[test]
    fn no_multicast_on_the_command_line_wins() {
        let (fleet, id) = lab();
        let c = RobotConfig::default();
        let cli = MeshOverrides {
            no_multicast: true,
            no_gossip: true,
            listen: vec!["tcp/127.0.0.1:7447".into()],
            ..MeshOverrides::default()
        };
        let m = c.mesh_settings(fleet, id, &cli).unwrap();
        assert!(!m.multicast_scouting && !m.gossip_autoconnect);
        assert_eq!(m.listen, ["tcp/127.0.0.1:7447"]);
    }

    const TLS: &str =
        "[mesh.tls]\nca_file = \"certs/ca.crt\"\ncert_file = \"certs/r1.crt\"\nkey_file = \"certs/r1.key\"\n";
    const ACL: &str = "[mesh.acl]\nrobots = [\"r1\", \"r2\"]\noperators = [\"operator\"]\n";

    fn error(text: &str) -> String {
        let c: RobotConfig = toml::from_str(text).unwrap();
        settings(&c).unwrap_err().to_string()
    }

    #[test]
    fn tls_and_acl_errors_name_the_field() {
        let e = toml::from_str::<RobotConfig>("[mesh.tls]\nca_file = \"ca.crt\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("cert_file"), "{e}");
        let e = toml::from_str::<RobotConfig>("[mesh.acl]\nadmins = []")
            .unwrap_err()
            .to_string();
        assert!(e.contains("admins"), "{e}");
        assert!(
            error(TLS).starts_with("mesh.acl: a robot with TLS needs"),
            "{}",
            error(TLS)
        );
        assert!(error(ACL).starts_with("mesh.acl: names certificate"), "{}", error(ACL));
        let e = error(&format!("{TLS}[mesh.acl]\noperators = [\"op\"]"));
        assert!(e.starts_with("mesh.acl.robots: at least one"), "{e}");
        let e = error(&format!("{TLS}[mesh.acl]\nrobots = [\"r1\"]"));
        assert!(e.starts_with("mesh.acl.operators: at least one"), "{e}");
        let e = error(&format!("{TLS}[mesh.acl]\nrobots = [\"r1\"]\noperators = [\"r1\"]"));
        assert!(e.starts_with("mesh.acl.operators: \"r1\" is also in robots"), "{e}");
        let e = error(&format!(
            "{TLS}[mesh.acl]\nrobots = [\"r1\", \"r1\"]\noperators = [\"op\"]"
        ));
        assert!(e.starts_with("mesh.acl.robots: \"r1\" is listed twice"), "{e}");
        let e = error(&format!(
            "{TLS}[mesh.acl]\nrobots = [\"r1\"]\noperators = [\"op.example.com\"]"
        ));
        assert!(e.starts_with("mesh.acl.operators: an id uses only"), "{e}");
        let e = error(&format!("{TLS}[mesh.acl]\nrobots = [\"r2\"]\noperators = [\"op\"]"));
        assert!(
            e.starts_with("mesh.acl.robots: this robot's id \"r1\" is not listed"),
            "{e}"
        );
        let e = error(&format!("[mesh]\nlisten = [\"tcp/0.0.0.0:7447\"]\n{TLS}{ACL}"));
        assert!(e.starts_with("mesh.listen: with TLS every endpoint is tls/"), "{e}");
        let e = error(&format!("{TLS}{ACL}"));
        assert!(e.starts_with("mesh.tls.ca_file: certs/ca.crt: cannot read"), "{e}");
        let e = error(&format!("{TLS}{ACL}ros2 = [\"r2\"]\n"));
        assert!(e.starts_with("mesh.acl.ros2: \"r2\" is also in robots"), "{e}");
        let e = error(&format!("{TLS}{ACL}ros2 = [\"rviz\"]\n[ros2]\nnamespace = \"2x\"\n"));
        assert!(e.starts_with("ros2: ros2.namespace must be ROS 2 name tokens"), "{e}");
    }

    #[test]
    fn under_an_acl_the_ros2_face_and_base_need_their_participants() {
        let face =
            |acl: &str| toml::from_str::<RobotConfig>(&format!("{TLS}{ACL}{acl}[ros2]\nenabled = true\n")).unwrap();
        let e = face("").ros2(false).unwrap_err().to_string();
        assert!(
            e.starts_with("mesh.acl.ros2: the ROS 2 face and --base ros2 need"),
            "{e}"
        );
        let base = toml::from_str::<RobotConfig>(&format!("{TLS}{ACL}")).unwrap();
        assert!(base.ros2(false).is_ok(), "no face, no base: nothing to open");
        assert!(base.ros2(true).is_err(), "a ROS 2 base needs its participants too");
        assert!(face("ros2 = [\"rviz\"]\n").ros2(true).is_ok());
    }

    #[test]
    fn tls_paths_are_relative_to_the_file() {
        let dir = std::env::temp_dir().join(format!("mesh-config-tls-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("robot.toml");
        std::fs::write(&path, format!("{TLS}{ACL}")).unwrap();
        let c = RobotConfig::load(&path).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        let tls = c.mesh.tls.unwrap();
        assert_eq!(tls.ca_file, dir.join("certs/ca.crt"));
        assert_eq!(tls.key_file, dir.join("certs/r1.key"));
    }
}
