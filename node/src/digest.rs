//! What a robot (or an operator tool, or a viewer) knows of the robots of its fleet it
//! cannot hear: a table fed by the states it hears directly (one hop) and by its
//! neighbours' digests (their entries one hop farther), and the digests it sends in
//! turn.
//!
//! A digest carries the sender and at most [`DIGEST_ROBOTS`] others, taken in turn
//! from the table, so a robot sends the same number of bytes per second whatever the
//! size of the fleet and receives in proportion to its neighbours; news of a robot `h`
//! hops away is about `h` digest periods old when the fleet is small, and older in a
//! large fleet. Entries older than [`DIGEST_TTL_S`] or farther than [`DIGEST_HOPS`]
//! are dropped. Nothing here makes a robot a neighbour: the control law's neighbours
//! stay the robots heard directly.

use crate::RobotId;
use crate::wire::{DigestEntry, DigestMsg, StateMsg};
use std::collections::BTreeMap;
use std::ops::Bound;

/// How many robots besides the sender one digest carries.
pub const DIGEST_ROBOTS: usize = 24;
/// A robot publishes its digest this often, s.
pub const DIGEST_PERIOD_S: f64 = 0.5;
/// Information older than this is forgotten, s.
pub const DIGEST_TTL_S: f64 = 20.0;
/// Robots farther than this many hops are not kept.
pub const DIGEST_HOPS: u32 = 32;

/// What is known of one robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Known {
    /// The robot's last known state (its `hops` and `age_s` as they arrived).
    pub entry: DigestEntry,
    /// When the information was current, on the local clock, s.
    pub at_s: f64,
    /// Fewest radio hops to it lately reported (1: heard directly).
    pub hops: u32,
    hops_at_s: f64,
}

impl Known {
    /// How old the information is at `now_s`, s.
    pub fn age_s(&self, now_s: f64) -> f64 {
        (now_s - self.at_s).max(0.0)
    }
}

/// The robots of the fleet known to one participant.
#[derive(Debug, Clone, Default)]
pub struct FleetTable {
    known: BTreeMap<RobotId, Known>,
    cursor: Option<RobotId>,
}

impl FleetTable {
    /// An empty table.
    pub fn new() -> Self {
        Self::default()
    }

    /// A state heard directly at `now_s`.
    pub fn heard_state(&mut self, m: &StateMsg, now_s: f64) {
        let entry = DigestEntry {
            id: m.id,
            hops: 0,
            age_s: 0.0,
            pose: m.pose,
            mode: m.mode,
            rev: m.rev,
            halt: m.halt.unwrap_or_default(),
            neighbours: m.neighbours.unwrap_or(0),
            dropped: m.dropped.unwrap_or(0),
        };
        self.learn(entry, now_s, 1, now_s);
    }

    /// A digest heard at `now_s`; entries about `own` (the listener itself) are skipped.
    pub fn heard_digest(&mut self, d: &DigestMsg, own: Option<RobotId>, now_s: f64) {
        for e in &d.robots {
            if Some(e.id) != own && e.hops < DIGEST_HOPS {
                self.learn(*e, now_s - e.age_s, e.hops + 1, now_s);
            }
        }
    }

    fn learn(&mut self, entry: DigestEntry, at_s: f64, hops: u32, now_s: f64) {
        match self.known.get_mut(&entry.id) {
            None => {
                self.known.insert(
                    entry.id,
                    Known {
                        entry,
                        at_s,
                        hops,
                        hops_at_s: now_s,
                    },
                );
            }
            Some(k) => {
                if at_s > k.at_s {
                    k.entry = entry;
                    k.at_s = at_s;
                }
                // The shortest path lately seen; a longer one counts once the short
                // one has gone unconfirmed for a few digest periods.
                if hops <= k.hops || now_s - k.hops_at_s > 4.0 * DIGEST_PERIOD_S {
                    k.hops = hops;
                    k.hops_at_s = now_s;
                }
            }
        }
    }

    /// Forgets what is older than [`DIGEST_TTL_S`].
    pub fn prune(&mut self, now_s: f64) {
        self.known.retain(|_, k| now_s - k.at_s <= DIGEST_TTL_S);
    }

    /// Every robot known, in id order.
    pub fn robots(&self) -> impl Iterator<Item = (&RobotId, &Known)> {
        self.known.iter()
    }

    /// What is known of `id`.
    pub fn get(&self, id: &RobotId) -> Option<&Known> {
        self.known.get(id)
    }

    /// How many robots are known.
    pub fn len(&self) -> usize {
        self.known.len()
    }

    /// True when no robot is known.
    pub fn is_empty(&self) -> bool {
        self.known.is_empty()
    }

    /// The next digest: `own` first, then up to [`DIGEST_ROBOTS`] known robots, taking
    /// up where the last digest left off.
    pub fn next_digest(&mut self, own: DigestEntry, now_s: f64) -> DigestMsg {
        self.prune(now_s);
        let mut robots = Vec::with_capacity(DIGEST_ROBOTS.min(self.known.len()) + 1);
        robots.push(DigestEntry {
            hops: 0,
            age_s: 0.0,
            ..own
        });
        let after = match self.cursor {
            Some(c) => Bound::Excluded(c),
            None => Bound::Unbounded,
        };
        let (rest, wrapped) = (self.known.range((after, Bound::Unbounded)), self.known.range(..));
        let mut last = self.cursor;
        for (id, k) in rest.chain(wrapped).filter(|(id, _)| **id != own.id).take(DIGEST_ROBOTS) {
            if robots.iter().any(|e| e.id == *id) {
                break;
            }
            robots.push(DigestEntry {
                hops: k.hops,
                age_s: k.age_s(now_s),
                ..k.entry
            });
            last = Some(*id);
        }
        self.cursor = last;
        DigestMsg {
            id: own.id,
            t_s: now_s,
            robots,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Mode, Pose};
    use crate::wire::Halt;

    fn id(s: &str) -> RobotId {
        RobotId::new(s).unwrap()
    }

    fn entry(name: &str, x: f64) -> DigestEntry {
        DigestEntry {
            id: id(name),
            hops: 0,
            age_s: 0.0,
            pose: Pose::new(x, 0.0, 0.0),
            mode: Mode::Formation,
            rev: 1,
            halt: Halt::default(),
            neighbours: 1,
            dropped: 0,
        }
    }

    #[test]
    fn entries_travel_one_hop_per_digest_and_keep_their_age() {
        // a - b - c: c learns of a through b's digest.
        let (mut at_b, mut at_c) = (FleetTable::new(), FleetTable::new());
        at_b.heard_digest(
            &DigestMsg {
                id: id("a"),
                t_s: 0.0,
                robots: vec![entry("a", 1.0)],
            },
            Some(id("b")),
            10.0,
        );
        let d = at_b.next_digest(entry("b", 2.0), 10.5);
        assert_eq!(d.robots.len(), 2);
        assert_eq!((d.robots[1].id, d.robots[1].hops, d.robots[1].age_s), (id("a"), 1, 0.5));
        at_c.heard_digest(&d, Some(id("c")), 11.0);
        let a = at_c.get(&id("a")).unwrap();
        assert_eq!((a.hops, a.age_s(11.0)), (2, 0.5));
        assert_eq!(at_c.get(&id("b")).unwrap().hops, 1);
        at_c.heard_digest(&d, Some(id("a")), 11.0);
        assert!(
            at_c.get(&id("a")).is_some(),
            "news of the listener itself is skipped, not of others"
        );
    }

    #[test]
    fn fresher_news_wins_and_the_shortest_path_is_kept() {
        let mut t = FleetTable::new();
        let far = DigestEntry {
            hops: 3,
            age_s: 0.0,
            ..entry("x", 5.0)
        };
        t.heard_digest(
            &DigestMsg {
                id: id("p"),
                t_s: 0.0,
                robots: vec![entry("p", 0.0), far],
            },
            None,
            1.0,
        );
        let old = DigestEntry {
            hops: 0,
            age_s: 2.0,
            ..entry("x", 1.0)
        };
        t.heard_digest(
            &DigestMsg {
                id: id("q"),
                t_s: 0.0,
                robots: vec![old],
            },
            None,
            1.0,
        );
        let x = t.get(&id("x")).unwrap();
        assert_eq!(
            x.entry.pose.position_m.x, 5.0,
            "the older news does not replace the newer"
        );
        assert_eq!(x.hops, 1, "but its shorter path counts");
        t.prune(1.0 + DIGEST_TTL_S + 0.1);
        assert!(t.is_empty());
    }

    #[test]
    fn digests_take_turns_through_a_large_fleet() {
        let mut t = FleetTable::new();
        let robots: Vec<DigestEntry> = (0..60).map(|k| entry(&format!("r{k:02}"), f64::from(k))).collect();
        for chunk in robots.chunks(30) {
            t.heard_digest(
                &DigestMsg {
                    id: chunk[0].id,
                    t_s: 0.0,
                    robots: chunk.to_vec(),
                },
                None,
                0.0,
            );
        }
        let mut seen = std::collections::BTreeSet::new();
        for k in 0..3 {
            let d = t.next_digest(entry("me", 0.0), 0.1 * f64::from(k));
            assert_eq!(d.robots.len(), DIGEST_ROBOTS + 1);
            assert_eq!(d.robots[0].id, id("me"));
            seen.extend(d.robots[1..].iter().map(|e| e.id));
        }
        assert_eq!(seen.len(), 60, "three digests of 24 cover 60 robots");
        let mut small = FleetTable::new();
        small.heard_digest(
            &DigestMsg {
                id: id("a"),
                t_s: 0.0,
                robots: vec![entry("a", 0.0), entry("b", 0.0)],
            },
            None,
            0.0,
        );
        let d = small.next_digest(entry("me", 0.0), 0.0);
        assert_eq!(
            d.robots.iter().map(|e| e.id.to_string()).collect::<Vec<_>>(),
            ["me", "a", "b"],
            "each once"
        );
    }
}
