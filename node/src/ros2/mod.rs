//! What the fleet says in ROS 2's terms: the CDR encoding ([`cdr`]) and the message
//! types it uses, with their schemas ([`msgs`]): odometry, poses, transforms, twists and
//! scalar series, as rosbag2 (MCAP) files and ROS 2 tools read them.

pub mod base;
pub mod cdr;
pub mod face;
pub mod msgs;

use crate::RobotId;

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
