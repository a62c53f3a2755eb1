//! The robot as a ROS 2 participant on its own zenoh session, in rmw_zenoh's formats,
//! so `ros2 topic list` and `ros2 topic echo` on a machine running rmw_zenoh see it:
//! `/<ns>/odom` (`nav_msgs/msg/Odometry`), `/<ns>/pose` (`geometry_msgs/msg/PoseStamped`)
//! and `/tf` (`world` → `<ns>/base_link`), once a control tick.
//!
//! - **Data key** `<domain>/<topic without the leading slash>/<dds type>/<type hash>`, e.g.
//!   `0/r1/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc9…`.
//! - **Payload**: CDR with its encapsulation header ([`super::cdr`]).
//! - **Attachment**: the sequence number (`i64`), the source time stamp (`i64`, ns since
//!   the Unix epoch), then the publisher's GID as a length-prefixed byte array (16 bytes
//!   from Jazzy on, 24 in Humble), little-endian as zenoh-ext serialises them: 33 bytes.
//!   The GID is the first bytes of the SHA-256 of the publisher's liveliness key
//!   (rmw_zenoh takes an XXH3 of it; any GID unique to the publisher serves).
//! - **Liveliness tokens** `@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>`
//!   for the node (`NN`) and, with `/<topic>/<dds type>/<type hash>/<qos>` after it, for
//!   each publisher (`MP`); `/` in names becomes `%`. QoS: reliable, volatile, keep last
//!   10 (written as `::,10:,:,:,,`: only what differs from rmw_zenoh's defaults).
//! - **Humble** has no type hashes: [`Distro::Humble`] puts `TypeHashNotSupported`
//!   where the hash goes and a 24-byte GID.

use super::msgs::{self, MessageType, ODOMETRY, POSE_STAMPED, Stamp, TF_MESSAGE};
use super::{WORLD_FRAME, base_link_of, topics_of};
use crate::control::Pose;
use crate::mesh::MeshError;
use serde::{Deserialize, Serialize};

/// The node's name on the ROS 2 graph.
pub const NODE_NAME: &str = "mesh_node";
/// The history depth the publishers announce.
pub const DEPTH: u32 = 10;

/// Which ROS 2 release the face speaks to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Distro {
    /// Jazzy and later: type hashes, 16-byte GIDs.
    #[default]
    Jazzy,
    /// Humble: `TypeHashNotSupported`, 24-byte GIDs.
    Humble,
}

impl Distro {
    /// The type hash keys and tokens carry for `ty`.
    pub(crate) fn type_hash(self, ty: &MessageType) -> &'static str {
        match self {
            Distro::Jazzy => ty.type_hash,
            Distro::Humble => "TypeHashNotSupported",
        }
    }

    /// The length of a GID, bytes.
    pub(crate) fn gid_len(self) -> usize {
        match self {
            Distro::Jazzy => 16,
            Distro::Humble => 24,
        }
    }
}

/// The `[ros2]` table of `robot.toml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Config {
    /// Publish the ROS 2 topics.
    pub enabled: bool,
    /// `ROS_DOMAIN_ID`, 0–232 (rmw_zenoh's keys start with it).
    pub domain_id: u32,
    /// The robot's namespace (default: its id as a ROS 2 token, [`super::namespace_of`]).
    pub namespace: Option<String>,
    /// The ROS 2 release of the machines that listen.
    pub distro: Distro,
    /// `--base ros2`: the base's namespace (default: the robot's, as `namespace`).
    pub base_namespace: Option<String>,
    /// `--base ros2`: which keys the base's `cmd_vel` and `odom` are on.
    pub base_keys: super::base::BaseKeys,
    /// `--base ros2`: odometry older than this is stale, ms.
    pub odom_timeout_ms: u64,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            enabled: false,
            domain_id: 0,
            namespace: None,
            distro: Distro::default(),
            base_namespace: None,
            base_keys: super::base::BaseKeys::default(),
            odom_timeout_ms: 500,
        }
    }
}

impl Ros2Config {
    /// The namespace of robot `id`: `namespace`, or its id as a ROS 2 token.
    pub fn namespace_for(&self, id: &crate::RobotId) -> String {
        self.namespace.clone().unwrap_or_else(|| super::namespace_of(id))
    }

    /// The namespace of robot `id`'s base: `base_namespace`, or as `namespace`.
    pub fn base_namespace_for(&self, id: &crate::RobotId) -> String {
        self.base_namespace.clone().unwrap_or_else(|| self.namespace_for(id))
    }

    /// Checks the domain and the namespace.
    pub fn validate(&self) -> Result<(), String> {
        if self.domain_id > 232 {
            return Err(format!("ros2.domain_id must be 0–232, got {}", self.domain_id));
        }
        let token_ok = |t: &str| {
            t.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
                && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        };
        for (field, ns) in [("namespace", &self.namespace), ("base_namespace", &self.base_namespace)] {
            if let Some(ns) = ns
                && (ns.is_empty() || !ns.split('/').all(token_ok))
            {
                return Err(format!(
                    "ros2.{field} must be ROS 2 name tokens (letters, digits, `_`, not starting with a digit) separated by `/`, got {ns:?}"
                ));
            }
        }
        if !(20..=5000).contains(&self.odom_timeout_ms) {
            return Err(format!(
                "ros2.odom_timeout_ms must be 20..=5000, got {}",
                self.odom_timeout_ms
            ));
        }
        Ok(())
    }
}

fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// The key a topic's samples go on: `<domain>/<topic without its leading slash>/<dds
/// type>/<hash>` (`*` as the hash matches any).
pub(crate) fn data_key(domain_id: u32, topic: &str, ty: &MessageType, hash: &str) -> String {
    format!("{domain_id}/{}/{}/{hash}", topic.trim_start_matches('/'), ty.dds_name)
}

/// A node on the ROS 2 graph, as its liveliness tokens name it.
pub(crate) struct GraphNode<'a> {
    /// `ROS_DOMAIN_ID`.
    pub domain_id: u32,
    /// The session's zenoh id.
    pub zid: &'a str,
    /// The node's id within the session.
    pub node_id: u32,
    /// Its name.
    pub name: &'a str,
    /// Its namespace, without slashes at the ends.
    pub ns: &'a str,
}

impl GraphNode<'_> {
    fn prefix(&self, entity_id: u32, kind: &str) -> String {
        let Self {
            domain_id,
            zid,
            node_id,
            name,
            ns,
        } = self;
        format!(
            "@ros2_lv/{domain_id}/{zid}/{node_id}/{entity_id}/{kind}/%/%{}/{name}",
            mangle(ns)
        )
    }

    /// The node's own token (`NN`).
    pub(crate) fn node_token(&self) -> String {
        self.prefix(self.node_id, "NN")
    }

    /// The token of a publisher (`MP`) or subscriber (`MS`) of `topic`.
    pub(crate) fn endpoint_token(
        &self,
        entity_id: u32,
        kind: &str,
        topic: &str,
        ty: &MessageType,
        hash: &str,
    ) -> String {
        format!(
            "{}/{}/{}/{hash}/::,{DEPTH}:,:,:,,",
            self.prefix(entity_id, kind),
            mangle(topic),
            ty.dds_name
        )
    }
}

/// One publisher's names: the topic, its data key and its liveliness token.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicNames {
    /// The fully qualified topic, `/<ns>/odom`.
    pub topic: String,
    /// The key its samples are put on.
    pub data_key: String,
    /// Its liveliness token.
    pub token: String,
}

/// The names of a robot's node and publishers on the ROS 2 graph.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GraphNames {
    /// The node's liveliness token.
    pub node_token: String,
    /// Odometry, pose and transforms, in that order.
    pub topics: [TopicNames; 3],
    /// `<ns>/base_link`.
    pub base_link: String,
}

/// The three message types, in the order of [`GraphNames::topics`].
pub const TYPES: [MessageType; 3] = [ODOMETRY, POSE_STAMPED, TF_MESSAGE];

impl GraphNames {
    /// The names for a robot in namespace `ns` (without slashes) on the session `zid`.
    pub fn new(config: &Ros2Config, ns: &str, zid: &str) -> Self {
        let node = GraphNode {
            domain_id: config.domain_id,
            zid,
            node_id: 0,
            name: NODE_NAME,
            ns,
        };
        let topic_names = topics_of(ns);
        let topics = std::array::from_fn(|k| {
            let (topic, ty) = (&topic_names[k], &TYPES[k]);
            let hash = config.distro.type_hash(ty);
            TopicNames {
                topic: topic.clone(),
                data_key: data_key(config.domain_id, topic, ty, hash),
                token: node.endpoint_token(k as u32 + 1, "MP", topic, ty, hash),
            }
        });
        Self {
            node_token: node.node_token(),
            topics,
            base_link: base_link_of(ns),
        }
    }
}

/// A publisher's GID: the first `len` bytes of the SHA-256 of its liveliness token.
pub fn gid_of(token: &str, len: usize) -> Vec<u8> {
    ring::digest::digest(&ring::digest::SHA256, token.as_bytes()).as_ref()[..len].to_vec()
}

/// The attachment of one sample.
pub fn attachment(sequence: i64, source_timestamp_ns: i64, gid: &[u8]) -> Vec<u8> {
    let mut a = Vec::with_capacity(17 + gid.len());
    a.extend_from_slice(&sequence.to_le_bytes());
    a.extend_from_slice(&source_timestamp_ns.to_le_bytes());
    // A LEB128 length: one byte for any GID size ROS uses.
    a.push(gid.len() as u8);
    a.extend_from_slice(gid);
    a
}

struct Publisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    _token: zenoh::liveliness::LivelinessToken,
    gid: Vec<u8>,
    sequence: i64,
}

/// The ROS 2 face of one robot.
pub struct Ros2Face {
    names: GraphNames,
    _node_token: zenoh::liveliness::LivelinessToken,
    publishers: Vec<Publisher>,
}

fn zerr(e: zenoh::Error) -> MeshError {
    MeshError::Zenoh(e.to_string())
}

impl Ros2Face {
    /// Declares the node and its publishers on `session` for the robot in namespace
    /// `ns`.
    pub async fn declare(session: &zenoh::Session, config: &Ros2Config, ns: &str) -> Result<Self, MeshError> {
        let names = GraphNames::new(config, ns, &session.zid().to_string());
        let node_token = session
            .liveliness()
            .declare_token(names.node_token.clone())
            .await
            .map_err(zerr)?;
        let mut publishers = Vec::new();
        for t in &names.topics {
            publishers.push(Publisher {
                publisher: session
                    .declare_publisher(t.data_key.clone())
                    .congestion_control(zenoh::qos::CongestionControl::Drop)
                    .await
                    .map_err(zerr)?,
                _token: session
                    .liveliness()
                    .declare_token(t.token.clone())
                    .await
                    .map_err(zerr)?,
                gid: gid_of(&t.token, config.distro.gid_len()),
                sequence: 0,
            });
        }
        Ok(Self {
            names,
            _node_token: node_token,
            publishers,
        })
    }

    /// The names declared.
    pub fn names(&self) -> &GraphNames {
        &self.names
    }

    /// Publishes the robot's `pose` (world frame) and command at `now_ns` (ns since the
    /// Unix epoch) on the three topics.
    pub async fn publish(&mut self, now_ns: u64, pose: &Pose, v_mps: f64, w_radps: f64) -> Result<(), MeshError> {
        let stamp = Stamp::from_ns(now_ns);
        let base_link = self.names.base_link.as_str();
        let payloads = [
            msgs::odometry(stamp, WORLD_FRAME, base_link, pose, v_mps, w_radps),
            msgs::pose_stamped(stamp, WORLD_FRAME, pose),
            msgs::tf_message(stamp, WORLD_FRAME, std::iter::once((base_link, *pose))),
        ];
        for (p, payload) in self.publishers.iter_mut().zip(payloads) {
            p.sequence += 1;
            let att = attachment(p.sequence, i64::try_from(now_ns).unwrap_or(i64::MAX), &p.gid);
            p.publisher.put(payload).attachment(att).await.map_err(zerr)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_rmw_zenoh() {
        let n = GraphNames::new(&Ros2Config::default(), "r1", "aabb");
        assert_eq!(n.node_token, "@ros2_lv/0/aabb/0/0/NN/%/%r1/mesh_node");
        assert_eq!(
            n.topics[0].data_key,
            "0/r1/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
        );
        assert_eq!(
            n.topics[2].token,
            "@ros2_lv/0/aabb/0/3/MP/%/%r1/mesh_node/%tf/tf2_msgs::msg::dds_::TFMessage_/RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087/::,10:,:,:,,"
        );
        let humble = Ros2Config {
            domain_id: 7,
            distro: Distro::Humble,
            ..Ros2Config::default()
        };
        let h = GraphNames::new(&humble, "a/b", "cc");
        assert_eq!(
            h.topics[1].data_key,
            "7/a/b/pose/geometry_msgs::msg::dds_::PoseStamped_/TypeHashNotSupported"
        );
        assert!(h.topics[1].token.contains("/%a%b/mesh_node/%a%b%pose/"));
    }

    #[test]
    fn the_attachment_is_33_bytes_from_jazzy_on() {
        let gid = gid_of("x", 16);
        let a = attachment(5, 1_000, &gid);
        assert_eq!(a.len(), 33);
        assert_eq!(&a[..8], &5i64.to_le_bytes());
        assert_eq!(&a[8..16], &1_000i64.to_le_bytes());
        assert_eq!((a[16], &a[17..]), (16, gid.as_slice()));
        assert_eq!(attachment(1, 1, &gid_of("x", 24)).len(), 41);
    }

    #[test]
    fn bad_domains_and_namespaces_are_refused() {
        let c = |domain_id, ns: Option<&str>| Ros2Config {
            domain_id,
            namespace: ns.map(str::to_owned),
            ..Ros2Config::default()
        };
        assert!(c(0, Some("lab/r_1")).validate().is_ok());
        assert!(c(233, None).validate().unwrap_err().contains("domain_id"));
        let slow = Ros2Config {
            odom_timeout_ms: 10,
            ..Ros2Config::default()
        };
        assert!(slow.validate().unwrap_err().contains("odom_timeout_ms"));
        for bad in ["", "/r1", "1r", "a-b", "a//b"] {
            assert!(c(0, Some(bad)).validate().unwrap_err().contains("namespace"), "{bad}");
        }
    }
}
