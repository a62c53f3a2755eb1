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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn namespaces_are_ros2_tokens() {
        let ns = |s: &str| namespace_of(&RobotId::new(s).unwrap_or_else(|e| panic!("{e}")));
        assert_eq!(ns("b12"), "b12");
        assert_eq!(ns("create-2"), "create_2");
        assert_eq!(ns("7"), "r7");
    }
}
