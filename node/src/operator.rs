//! What an operator's tool sees of a fleet from wherever it attaches: a [`Watch`] that
//! merges the states it hears directly and the digests robots relay into one
//! [`FleetTable`], so every robot of the connected fleet is listed, with its hop
//! distance and the age of the information; and the acknowledgement count of a command
//! (how many robots hold its revision or epoch).

use crate::RobotId;
use crate::digest::FleetTable;
use crate::keys::Fleet;
use crate::mesh::MeshError;
use crate::watch::{Watch, Watched};
use crate::wire::StateMsg;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::Instant;

#[derive(Default)]
struct Seen {
    table: FleetTable,
    alive: BTreeSet<RobotId>,
    direct: BTreeMap<RobotId, StateMsg>,
}

/// A fleet as an operator's tool sees it.
pub struct FleetWatch {
    seen: Arc<Mutex<Seen>>,
    started: Instant,
    _watch: Watch,
}

/// One robot of a listing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// The robot.
    pub id: String,
    /// Its liveliness token is seen (it is linked to this tool's session).
    pub alive: bool,
    /// Radio hops from this tool (1: heard directly).
    pub hops: u32,
    /// How old the information is, s.
    pub age_s: f64,
    /// Mode.
    pub mode: &'static str,
    /// Neighbours it used.
    pub neighbours: u32,
    /// Formation revision held.
    pub rev: u64,
    /// Stopped.
    pub stopped: bool,
    /// Epoch of the stop or resume held.
    pub stop_epoch: u64,
    /// States its receive queue dropped.
    pub dropped: u64,
    /// Messages it rejected (known only for robots heard directly).
    pub rejected: Option<u64>,
    /// How far into its feed-forward bump it is, s (known only for robots heard
    /// directly, while they regulate to the formation).
    pub bump_s: Option<f64>,
    /// Position, m, world frame.
    pub x_m: f64,
    /// Position, m, world frame.
    pub y_m: f64,
    /// Heading, degrees.
    pub heading_deg: f64,
}

impl FleetWatch {
    /// Starts watching `fleet` on `session`.
    pub async fn start(session: &zenoh::Session, fleet: Fleet) -> Result<Self, MeshError> {
        let seen: Arc<Mutex<Seen>> = Arc::default();
        let started = Instant::now();
        let s = seen.clone();
        let on = Arc::new(move |w: Watched| {
            let now_s = started.elapsed().as_secs_f64();
            let mut seen = s.lock().unwrap_or_else(|p| p.into_inner());
            match w {
                Watched::State(m) => {
                    seen.table.heard_state(&m, now_s);
                    seen.direct.insert(m.id, m);
                }
                Watched::Digest(d) => seen.table.heard_digest(&d, None, now_s),
                Watched::Alive { id, present: true } => {
                    seen.alive.insert(id);
                }
                Watched::Alive { id, present: false } => {
                    seen.alive.remove(&id);
                }
                _ => {}
            }
        });
        let watch = Watch::start(session, fleet, on).await?;
        Ok(Self {
            seen,
            started,
            _watch: watch,
        })
    }

    fn now_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Every robot known now, in id order.
    pub fn rows(&self) -> Vec<Row> {
        let now_s = self.now_s();
        let mut seen = self.seen.lock().unwrap_or_else(|p| p.into_inner());
        seen.table.prune(now_s);
        seen.table
            .robots()
            .map(|(id, k)| {
                let e = &k.entry;
                Row {
                    id: id.to_string(),
                    alive: seen.alive.contains(id),
                    hops: k.hops,
                    age_s: k.age_s(now_s),
                    mode: e.mode.as_str(),
                    neighbours: e.neighbours,
                    rev: e.rev,
                    stopped: e.halt.stopped,
                    stop_epoch: e.halt.epoch,
                    dropped: e.dropped,
                    rejected: seen.direct.get(id).and_then(|m| m.rejected),
                    bump_s: seen.direct.get(id).and_then(|m| m.bump_s),
                    x_m: e.pose.position_m.x,
                    y_m: e.pose.position_m.y,
                    heading_deg: e.pose.heading_rad.to_degrees(),
                }
            })
            .collect()
    }

    /// How many robots are known, and how many of them `holds` (with information newer
    /// than `since`, when the command went out).
    pub fn acknowledged(&self, since: Instant, holds: impl Fn(&Row) -> bool) -> (usize, usize) {
        let since_s = since.saturating_duration_since(self.started).as_secs_f64();
        let now_s = self.now_s();
        let rows = self.rows();
        let acked = rows.iter().filter(|r| now_s - r.age_s >= since_s && holds(r)).count();
        (acked, rows.len())
    }
}
