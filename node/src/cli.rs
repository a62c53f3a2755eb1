//! The mesh flags every binary of the workspace takes (`mesh-node`, `mesh-viz`, the
//! test harnesses' `fleet-watch`), parsed once: the fleet, endpoints, scouting, gossip
//! and the TLS identity, and the session settings they give a tool that reads no
//! `robot.toml`.

use crate::keys::Fleet;
use crate::mesh::MeshSettings;
use crate::tls::TlsArgs;
use anyhow::Context;

/// How a tool joins a fleet's mesh.
#[derive(clap::Args, Clone, Debug)]
pub struct MeshArgs {
    /// Fleet name ([A-Za-z0-9_-]{1,32}); all keys live under mesh/FLEET/.
    #[arg(long)]
    pub fleet: Option<String>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Endpoint to connect to (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Turn multicast scouting off (then only --connect and gossip find peers).
    #[arg(long)]
    pub no_multicast: bool,
    /// Turn gossip autoconnect off: with --no-multicast the session links exactly to
    /// the --connect endpoints (and whoever connects to it), as on a chain of radios.
    #[arg(long)]
    pub no_gossip: bool,
    /// The TLS identity (for `mesh-node run`, the --tls-* flags replace [mesh.tls]).
    #[command(flatten)]
    pub tls: TlsArgs,
}

impl MeshArgs {
    /// The fleet: `--fleet`, else `from_config`.
    pub fn fleet(&self, from_config: Option<&str>) -> anyhow::Result<Fleet> {
        let name = self
            .fleet
            .as_deref()
            .or(from_config)
            .context("--fleet is required (or `fleet` in the config)")?;
        Fleet::new(name).with_context(|| format!("--fleet {name:?}"))
    }

    /// A tool's session: a robot's defaults, the flags' endpoints, scouting and gossip,
    /// and the flags' TLS identity (checked first, so a bad file is named before zenoh
    /// starts).
    pub fn settings(&self) -> anyhow::Result<MeshSettings> {
        let tls = self.tls.checked_identity()?;
        Ok(MeshSettings {
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            multicast_scouting: !self.no_multicast,
            gossip_autoconnect: !self.no_gossip,
            tls,
            ..MeshSettings::robot()
        })
    }
}
