//! What the fleet says in ROS 2's terms: the CDR encoding ([`cdr`]) and the message
//! types it uses, with their schemas ([`msgs`]): odometry, poses, transforms, twists and
//! scalar series, as rosbag2 (MCAP) files and ROS 2 tools read them.

pub mod base;
pub mod cdr;
pub mod face;
pub mod msgs;

use crate::RobotId;

/// The frame the poses are in.
pub const WORLD_FRAME: &str = "world";

/// A robot's body frame in namespace `ns`: `<ns>/base_link`.
pub fn base_link_of(ns: &str) -> String {
    format!("{ns}/base_link")
}

/// The fleet's transforms topic.
pub const TF_TOPIC: &str = "/tf";

/// The topics a robot in namespace `ns` publishes, in the order of [`face::TYPES`]:
/// `/<ns>/odom`, `/<ns>/pose` and `/tf` (shared by the fleet).
pub fn topics_of(ns: &str) -> [String; 3] {
    [format!("/{ns}/odom"), format!("/{ns}/pose"), TF_TOPIC.to_owned()]
}

/// A robot's name as a ROS 2 namespace token: its id with `-` as `_` (ROS 2 names hold
/// letters, digits and underscores), and `r` before an id that starts with a digit (a
/// token may not).
pub fn namespace_of(id: &RobotId) -> String {
    let text = id.as_str().replace('-', "_");
    if text.starts_with(|c: char| c.is_ascii_digit()) {
        format!("r{text}")
    } else {
        text
    }
}

/// The keys a robot's ROS 2 face and `--base ros2` use, which the access control opens
/// to the ROS 2 participants ([`crate::access::AccessPolicy`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ros2Keys {
    /// What the robot puts: its face's odometry, pose and transforms (of any type hash,
    /// so that a subscriber may leave the hash open) and its base's `cmd_vel`.
    pub published: Vec<String>,
    /// What it takes: its base's odometry.
    pub subscribed: Vec<String>,
    /// The liveliness tokens of the ROS 2 graph in its domain, `@ros2_lv/<domain>/**`.
    pub graph: String,
}

impl Ros2Keys {
    /// The keys of robot `id` with `config`.
    pub fn of(config: &face::Ros2Config, id: &RobotId) -> Self {
        let topics = topics_of(&config.namespace_for(id));
        let (cmd_vel, odom) = base::base_keys(config, config.base_keys, &config.base_namespace_for(id));
        let mut published: Vec<String> = topics
            .iter()
            .zip(&face::TYPES)
            .map(|(topic, ty)| face::data_key(config.domain_id, topic, ty, "*"))
            .collect();
        published.push(cmd_vel);
        Self {
            published,
            subscribed: vec![odom],
            graph: format!("@ros2_lv/{}/**", config.domain_id),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robots_keys_are_its_topics_and_its_bases() {
        let id = RobotId::new("r1").unwrap_or_else(|e| panic!("{e}"));
        let config = face::Ros2Config {
            domain_id: 7,
            base_namespace: Some("create3".into()),
            base_keys: base::BaseKeys::Bridge,
            ..face::Ros2Config::default()
        };
        let keys = Ros2Keys::of(&config, &id);
        assert_eq!(keys.published.len(), 4);
        assert_eq!(keys.published[0], "7/r1/odom/nav_msgs::msg::dds_::Odometry_/*");
        assert_eq!(keys.published[1], "7/r1/pose/geometry_msgs::msg::dds_::PoseStamped_/*");
        assert_eq!(keys.published[2], "7/tf/tf2_msgs::msg::dds_::TFMessage_/*");
        assert_eq!(keys.published[3], "create3/cmd_vel");
        assert_eq!(keys.subscribed, ["create3/odom"]);
        assert_eq!(keys.graph, "@ros2_lv/7/**");
    }

    #[test]
    fn namespaces_are_ros2_tokens() {
        let ns = |s: &str| namespace_of(&RobotId::new(s).unwrap_or_else(|e| panic!("{e}")));
        assert_eq!(ns("b12"), "b12");
        assert_eq!(ns("create-2"), "create_2");
        assert_eq!(ns("7"), "r7");
    }
}
