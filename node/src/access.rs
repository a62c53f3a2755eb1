//! The fleet's access policy: which certificate common names have which role, turned
//! into zenoh's `access_control` configuration (default deny). `docs/security.md` has
//! the threat model and the rules.

use crate::RobotId;
use crate::keys::Fleet;
use crate::ros2::Ros2Keys;

/// `s` as a JSON string literal.
pub(crate) fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// `items` as JSON string literals, comma-separated.
fn json_list<S: AsRef<str>>(items: impl IntoIterator<Item = S>) -> String {
    items
        .into_iter()
        .map(|s| json_string(s.as_ref()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Who may do what on one fleet's keys, by certificate common name (zenoh access
/// control, default deny). Common names follow the id rule `[A-Za-z0-9_-]{1,32}`; a
/// robot's is its id. Each name has one role.
///
/// What each role's sessions may send to a robot (ingress; everything else is dropped
/// by the robot's zenoh before the node sees it):
///
/// | role | may |
/// | --- | --- |
/// | robot `<id>` | put `state/<id>`, `digest/<id>`, `relay/stop/<id>` and hold the token `alive/<id>` (its own only); subscribe to `state/*`, `digest/*`, `relay/stop/*`, `formation`, `stop`, `pose_in/*`; subscribe to `alive/*` tokens; declare a queryable on, query and reply on `formation` |
/// | operator | put `formation` and `stop`; what an observer may |
/// | observer | subscribe to `state/*`, `digest/*`, `relay/stop/*`, `formation`, `stop` and to `alive/*` tokens (also a one-off token query); query `formation` |
/// | localiser | put `pose_in/*` |
/// | ROS 2 participant | subscribe to the robot's ROS 2 topics (its face's and its base's `cmd_vel`); put the base's `odom`; subscribe to and query the `@ros2_lv` tokens of the robot's domain |
///
/// A robot sends (egress) its state, token, declarations, formation queries and
/// replies to every session with one of the fleet's roles, its ROS 2 samples, tokens
/// and subscriptions to the ROS 2 participants (an `rmw_zenohd` router, ROS 2 tools, a
/// base's bridge), and nothing to any other.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AccessPolicy {
    /// The fleet whose keys the rules name.
    pub fleet: Fleet,
    /// The fleet's robots (their certificates' common names are their ids).
    pub robots: Vec<RobotId>,
    /// Who may command a formation, a stop or a resume.
    pub operators: Vec<RobotId>,
    /// Who may watch (a viewer, `mesh-node list` with its own certificate).
    pub observers: Vec<RobotId>,
    /// Who may publish external poses (`pose_in`): a motion-capture bridge.
    pub localisers: Vec<RobotId>,
    /// The ROS 2 participants and the robot's ROS 2 keys, when it has any.
    pub ros2: Option<Ros2Access>,
}

/// The ROS 2 participants of a robot's access policy.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ros2Access {
    /// Their certificates' common names.
    pub participants: Vec<RobotId>,
    /// The keys they may use with this robot.
    pub keys: Ros2Keys,
}

impl AccessPolicy {
    /// The roles, in the order their names are checked.
    pub fn roles(&self) -> [(&'static str, &[RobotId]); 5] {
        [
            ("robots", &self.robots),
            ("operators", &self.operators),
            ("observers", &self.observers),
            ("localisers", &self.localisers),
            ("ros2", self.ros2.as_ref().map_or(&[], |r| &r.participants)),
        ]
    }

    /// At least one robot and one operator; no name twice, in one role or across roles.
    /// The error names the role's list, e.g. `operators: ...`.
    pub fn validate(&self) -> Result<(), String> {
        if self.robots.is_empty() {
            return Err("robots: at least one robot is needed".into());
        }
        if self.operators.is_empty() {
            return Err(
                "operators: at least one operator is needed, or no one can command a formation or a stop".into(),
            );
        }
        let mut seen: std::collections::BTreeMap<RobotId, &str> = Default::default();
        for (role, names) in self.roles() {
            for name in names {
                if let Some(first) = seen.insert(*name, role) {
                    return Err(if first == role {
                        format!("{role}: {:?} is listed twice", name.as_str())
                    } else {
                        format!("{role}: {:?} is also in {first} (a name has one role)", name.as_str())
                    });
                }
            }
        }
        Ok(())
    }

    /// The zenoh `access_control` section (JSON5) for these rules.
    pub fn zenoh_json5(&self) -> String {
        let f = format!("mesh/{}", self.fleet);
        let keys = |ks: &[&str]| json_list(ks.iter().map(|k| format!("{f}/{k}")));
        let names = |ns: &[RobotId]| json_list(ns.iter().map(RobotId::as_str));
        let mut rules = Vec::new();
        let mut rule = |id: &str, flow: &str, messages: &[&str], key_exprs: String| {
            let messages = messages
                .iter()
                .map(|m| format!("\"{m}\""))
                .collect::<Vec<_>>()
                .join(", ");
            rules.push(format!(
                "{{ id: \"{id}\", permission: \"allow\", flows: [\"{flow}\"], messages: [{messages}], key_exprs: [{key_exprs}] }}"
            ));
        };
        rule(
            "fleet-out",
            "egress",
            &[
                "put",
                "declare_subscriber",
                "declare_queryable",
                "query",
                "reply",
                "liveliness_token",
                "declare_liveliness_subscriber",
            ],
            keys(&["**"]),
        );
        rule(
            "robot-subscribe",
            "ingress",
            &["declare_subscriber"],
            keys(&["state/*", "digest/*", "relay/stop/*", "formation", "stop", "pose_in/*"]),
        );
        rule(
            "robot-formation",
            "ingress",
            &["declare_queryable", "query", "reply"],
            keys(&["formation"]),
        );
        rule(
            "robot-alive",
            "ingress",
            &["declare_liveliness_subscriber"],
            keys(&["alive/*"]),
        );
        rule("operator-command", "ingress", &["put"], keys(&["formation", "stop"]));
        rule(
            "observer-subscribe",
            "ingress",
            &["declare_subscriber"],
            keys(&["state/*", "digest/*", "relay/stop/*", "formation", "stop"]),
        );
        rule(
            "observer-alive",
            "ingress",
            &["declare_liveliness_subscriber", "liveliness_query"],
            keys(&["alive/*"]),
        );
        rule("observer-query", "ingress", &["query"], keys(&["formation"]));
        rule("localiser-pose", "ingress", &["put"], keys(&["pose_in/*"]));
        let mut subjects = vec![format!(
            "{{ id: \"robots\", cert_common_names: [{}] }}",
            names(&self.robots)
        )];
        let mut policies = vec![
            "{ id: \"robots\", subjects: [\"robots\"], rules: [\"fleet-out\", \"robot-subscribe\", \"robot-formation\", \"robot-alive\"] }".to_owned(),
        ];
        for id in &self.robots {
            rule(
                &format!("own-state-{id}"),
                "ingress",
                &["put"],
                keys(&[
                    &format!("state/{id}"),
                    &format!("digest/{id}"),
                    &format!("relay/stop/{id}"),
                ]),
            );
            rule(
                &format!("own-token-{id}"),
                "ingress",
                &["liveliness_token"],
                keys(&[&format!("alive/{id}")]),
            );
            subjects.push(format!("{{ id: \"member-{id}\", cert_common_names: [\"{id}\"] }}"));
            policies.push(format!(
                "{{ id: \"member-{id}\", subjects: [\"member-{id}\"], rules: [\"own-state-{id}\", \"own-token-{id}\"] }}"
            ));
        }
        let observe = "\"observer-subscribe\", \"observer-alive\", \"observer-query\"";
        let roles: [(&str, &[RobotId], String); 3] = [
            (
                "operators",
                &self.operators,
                format!("\"fleet-out\", \"operator-command\", {observe}"),
            ),
            ("observers", &self.observers, format!("\"fleet-out\", {observe}")),
            (
                "localisers",
                &self.localisers,
                "\"fleet-out\", \"localiser-pose\"".to_owned(),
            ),
        ];
        for (role, members, granted) in roles {
            if members.is_empty() {
                continue;
            }
            subjects.push(format!("{{ id: \"{role}\", cert_common_names: [{}] }}", names(members)));
            policies.push(format!(
                "{{ id: \"{role}\", subjects: [\"{role}\"], rules: [{granted}] }}"
            ));
        }
        if let Some(ros2) = self.ros2.as_ref().filter(|r| !r.participants.is_empty()) {
            let k = &ros2.keys;
            rule(
                "ros2-out",
                "egress",
                &["put", "declare_subscriber", "liveliness_token"],
                json_list(k.published.iter().chain(&k.subscribed).chain([&k.graph])),
            );
            rule(
                "ros2-subscribe",
                "ingress",
                &["declare_subscriber"],
                json_list(&k.published),
            );
            rule("ros2-odometry", "ingress", &["put"], json_list(&k.subscribed));
            rule(
                "ros2-graph",
                "ingress",
                &["declare_liveliness_subscriber", "liveliness_query"],
                json_list([&k.graph]),
            );
            subjects.push(format!(
                "{{ id: \"ros2\", cert_common_names: [{}] }}",
                names(&ros2.participants)
            ));
            policies.push(
                "{ id: \"ros2\", subjects: [\"ros2\"], rules: [\"ros2-out\", \"ros2-subscribe\", \"ros2-odometry\", \"ros2-graph\"] }"
                    .to_owned(),
            );
        }
        format!(
            "{{ enabled: true, default_permission: \"deny\", rules: [{}], subjects: [{}], policies: [{}] }}",
            rules.join(", "),
            subjects.join(", "),
            policies.join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy() -> AccessPolicy {
        let ids = |names: &[&str]| names.iter().map(|n| RobotId::new(n).unwrap()).collect::<Vec<_>>();
        AccessPolicy {
            fleet: Fleet::new("lab").unwrap(),
            robots: ids(&["r1", "r2"]),
            operators: ids(&["operator"]),
            observers: ids(&["viz"]),
            localisers: vec![],
            ros2: None,
        }
    }

    #[test]
    fn an_access_policy_gives_each_name_one_role() {
        let mut p = policy();
        p.validate().unwrap();
        p.observers.push(RobotId::new("r2").unwrap());
        assert_eq!(
            p.validate().unwrap_err(),
            "observers: \"r2\" is also in robots (a name has one role)"
        );
        p.observers.clear();
        p.operators.clear();
        assert!(p.validate().unwrap_err().starts_with("operators: at least one"));
    }

    #[test]
    fn json_strings_are_escaped() {
        assert_eq!(json_string("a\"b\\c\n"), "\"a\\\"b\\\\c\\u000a\"");
    }
}
