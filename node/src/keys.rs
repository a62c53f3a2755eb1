//! Every zenoh key expression of the mesh, built in one place (`docs/wire.md`).
//!
//! All keys live under `mesh/<fleet>/`, so two fleets on one network never see each
//! other's data.

use crate::id::{IdError, RobotId};
use std::fmt;

/// A fleet name: `[A-Za-z0-9_-]{1,32}`, like a robot id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Fleet(RobotId);

impl Fleet {
    /// Validates a fleet name.
    pub fn new(name: &str) -> Result<Self, IdError> {
        RobotId::new(name).map(Self)
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        self.0.as_str()
    }

    /// `mesh/<fleet>/alive/<id>`: a robot's liveliness token.
    pub fn alive(&self, id: &RobotId) -> String {
        format!("mesh/{self}/alive/{id}")
    }

    /// `mesh/<fleet>/alive/*`: every robot's liveliness token.
    pub fn alive_all(&self) -> String {
        format!("mesh/{self}/alive/*")
    }

    /// `mesh/<fleet>/state/<id>`: a robot's state stream.
    pub fn state(&self, id: &RobotId) -> String {
        format!("mesh/{self}/state/{id}")
    }

    /// `mesh/<fleet>/state/*`: every robot's state.
    pub fn state_all(&self) -> String {
        format!("mesh/{self}/state/*")
    }

    /// `mesh/<fleet>/formation`: the formation to hold (put, and query).
    pub fn formation(&self) -> String {
        format!("mesh/{self}/formation")
    }

    /// `mesh/<fleet>/stop`: stop all, or resume.
    pub fn stop(&self) -> String {
        format!("mesh/{self}/stop")
    }

    /// `mesh/<fleet>/relay/stop/<id>`: the stops and resumes robot `<id>` passes on.
    pub fn relay_stop(&self, id: &RobotId) -> String {
        format!("mesh/{self}/relay/stop/{id}")
    }

    /// `mesh/<fleet>/relay/stop/*`: every robot's relayed stops and resumes.
    pub fn relay_stop_all(&self) -> String {
        format!("mesh/{self}/relay/stop/*")
    }

    /// `mesh/<fleet>/digest/<id>`: robot `<id>`'s digest of the fleet.
    pub fn digest(&self, id: &RobotId) -> String {
        format!("mesh/{self}/digest/{id}")
    }

    /// `mesh/<fleet>/digest/*`: every robot's digest.
    pub fn digest_all(&self) -> String {
        format!("mesh/{self}/digest/*")
    }

    /// `mesh/<fleet>/pose_in/<id>`: an external pose for a robot.
    pub fn pose_in(&self, id: &RobotId) -> String {
        format!("mesh/{self}/pose_in/{id}")
    }

    /// The last segment of a key under this fleet's `kind/` (e.g. the `<id>` of
    /// `mesh/<fleet>/state/<id>` for kind `state`), if the key has that shape.
    pub fn id_in<'k>(&self, kind: &str, key: &'k str) -> Option<&'k str> {
        let rest = key
            .strip_prefix("mesh/")?
            .strip_prefix(self.as_str())?
            .strip_prefix('/')?;
        let id = rest.strip_prefix(kind)?.strip_prefix('/')?;
        (!id.is_empty() && !id.contains('/')).then_some(id)
    }
}

impl fmt::Display for Fleet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Fleet {
    type Err = IdError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_the_contract() {
        let f = Fleet::new("lab").unwrap();
        let r = RobotId::new("r3").unwrap();
        assert_eq!(f.alive(&r), "mesh/lab/alive/r3");
        assert_eq!(f.state(&r), "mesh/lab/state/r3");
        assert_eq!(f.state_all(), "mesh/lab/state/*");
        assert_eq!(f.formation(), "mesh/lab/formation");
        assert_eq!(f.stop(), "mesh/lab/stop");
        assert_eq!(f.pose_in(&r), "mesh/lab/pose_in/r3");
        assert_eq!(f.relay_stop(&r), "mesh/lab/relay/stop/r3");
        assert_eq!(f.id_in("relay/stop", &f.relay_stop(&r)), Some("r3"));
        assert_eq!(f.id_in("state", "mesh/lab/state/r3"), Some("r3"));
        assert_eq!(f.id_in("state", "mesh/lab2/state/r3"), None);
        assert_eq!(f.id_in("state", "mesh/lab/alive/r3"), None);
        assert_eq!(f.id_in("state", "mesh/lab/state/r3/x"), None);
        assert!(Fleet::new("a/b").is_err());
    }
}
