//! The passive observer: it joins a fleet as a zenoh peer that declares no liveliness
//! token and publishes nothing (so no robot counts it as a neighbour), listens to state,
//! formation, stop and liveliness, and turns what it heard into fleet views at a fixed
//! rate. Links between robots are not on the wire (a state carries only the neighbour
//! count), so the observer's views have none.

use mesh_node::RobotId;
use mesh_node::control::{Command, Objective, Pose};
use mesh_node::controller::Formation;
use mesh_node::inbox::Inbox;
use mesh_node::keys::Fleet;
use mesh_node::metrics::{formation_error_m, heading_spread_rad, min_separation_m};
use mesh_node::spatial::Grid;
use mesh_node::wire::StateMsg;
use nalgebra::Vector2;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};

/// Something the observer heard that belongs in the event log.
#[derive(Debug, Clone, PartialEq)]
pub enum Heard {
    /// A robot's token appeared.
    Joined(String),
    /// A robot's token went.
    Left(String),
    /// A formation was published.
    Formation(u64),
    /// Stop (true) or resume (false), with the reason.
    Stop(bool, String),
    /// A message that did not decode: sender and reason.
    Rejected(String, &'static str),
}

#[derive(Default)]
struct Shared {
    states: BTreeMap<RobotId, StateMsg>,
    alive: BTreeSet<RobotId>,
    formation: Option<Formation>,
    heard: Vec<Heard>,
    inbox: Inbox,
}

/// What the observer holds of a fleet.
pub struct Observer {
    fleet: Fleet,
    shared: Arc<Mutex<Shared>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    grid: Grid,
}

fn lock(shared: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    shared.lock().unwrap_or_else(|p| p.into_inner())
}

impl Observer {
    /// Starts listening to `fleet` on `session`.
    pub async fn join(session: &zenoh::Session, fleet: Fleet) -> Result<Self, zenoh::Error> {
        let shared: Arc<Mutex<Shared>> = Arc::default();
        let mut subscribers = Vec::new();
        let s = shared.clone();
        subscribers.push(
            session
                .declare_subscriber(fleet.state_all())
                .callback(move |sample| {
                    let Some(id) = fleet.id_in("state", sample.key_expr().as_str()) else {
                        return;
                    };
                    let bytes = sample.payload().to_bytes();
                    let mut sh = lock(&s);
                    match sh.inbox.state(id, &bytes, 0.0) {
                        Ok(m) => {
                            sh.states.insert(m.id, m);
                        }
                        Err(r) if r.log_now => sh.heard.push(Heard::Rejected(r.sender, r.reject.reason.as_str())),
                        Err(_) => {}
                    }
                })
                .await?,
        );
        let s = shared.clone();
        subscribers.push(
            session
                .declare_subscriber(fleet.formation())
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    let mut sh = lock(&s);
                    match sh.inbox.formation("formation", &bytes, 0.0) {
                        Ok(f) if sh.formation.as_ref().is_none_or(|held| f.rev > held.rev) => {
                            sh.heard.push(Heard::Formation(f.rev));
                            sh.formation = Some(f);
                        }
                        Ok(_) => {}
                        Err(r) => sh.heard.push(Heard::Rejected(r.sender, r.reject.reason.as_str())),
                    }
                })
                .await?,
        );
        let s = shared.clone();
        subscribers.push(
            session
                .declare_subscriber(fleet.stop())
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    let mut sh = lock(&s);
                    match sh.inbox.stop("stop", &bytes, 0.0) {
                        Ok(m) => sh.heard.push(Heard::Stop(m.stop, m.reason)),
                        Err(r) => sh.heard.push(Heard::Rejected(r.sender, r.reject.reason.as_str())),
                    }
                })
                .await?,
        );
        let s = shared.clone();
        subscribers.push(
            session
                .liveliness()
                .declare_subscriber(fleet.alive_all())
                .history(true)
                .callback(move |sample| {
                    let Some(id) = fleet.id_in("alive", sample.key_expr().as_str()) else {
                        return;
                    };
                    let Ok(robot) = RobotId::new(id) else { return };
                    let mut sh = lock(&s);
                    if sample.kind() == zenoh::sample::SampleKind::Put {
                        if sh.alive.insert(robot) {
                            sh.heard.push(Heard::Joined(id.to_owned()));
                        }
                    } else {
                        sh.alive.remove(&robot);
                        sh.states.remove(&robot);
                        sh.inbox.forget(&robot);
                        sh.heard.push(Heard::Left(id.to_owned()));
                    }
                })
                .await?,
        );
        Ok(Self {
            fleet,
            shared,
            _subscribers: subscribers,
            grid: Grid::default(),
        })
    }

    /// The fleet watched.
    pub fn fleet(&self) -> Fleet {
        self.fleet
    }

    /// Takes what was heard since the last call.
    pub fn take_heard(&self) -> Vec<Heard> {
        std::mem::take(&mut lock(&self.shared).heard)
    }

    /// Calls `f` with the fleet view at `step` and `t_s`: the robots heard now (alive,
    /// with a state) in id order, their last states, the formation heard (offsets only
    /// when it places every robot), and the metrics.
    pub fn with_view<R>(&mut self, step: u64, t_s: f64, f: impl FnOnce(&mesh_node::fleet::FleetView<'_>) -> R) -> R {
        let (ids, poses, commands, formation) = {
            let sh = lock(&self.shared);
            let robots: Vec<&StateMsg> = sh.states.values().filter(|m| sh.alive.contains(&m.id)).collect();
            let ids: Vec<RobotId> = robots.iter().map(|m| m.id).collect();
            let poses: Vec<Pose> = robots.iter().map(|m| m.pose).collect();
            let commands: Vec<Command> = robots
                .iter()
                .map(|m| Command {
                    v_mps: m.cmd_v_mps,
                    w_radps: m.cmd_w_radps,
                    mode: m.mode,
                })
                .collect();
            (ids, poses, commands, sh.formation.clone())
        };
        let (rev, objective) = formation
            .as_ref()
            .map_or((0, Objective::Formation), |f| (f.rev, f.objective));
        let offsets: Option<Vec<Vector2<f64>>> = match &formation {
            Some(f) if f.objective == Objective::Formation => {
                ids.iter().map(|id| f.offsets_m.get(id).copied()).collect()
            }
            _ => None,
        };
        let offsets_m = offsets.clone().unwrap_or_default();
        let formation_error = offsets.as_ref().and_then(|o| formation_error_m(&poses, o));
        let positions: Vec<Vector2<f64>> = poses.iter().map(|p| p.position_m).collect();
        self.grid.rebuild(&positions, 2.0);
        let view = mesh_node::fleet::FleetView {
            step,
            t_s,
            ids: &ids,
            poses: &poses,
            commands: &commands,
            links: &[],
            formation_rev: rev,
            objective,
            offsets_m: &offsets_m,
            formation_error_m: formation_error,
            heading_spread_rad: heading_spread_rad(&poses),
            min_separation_m: min_separation_m(&positions, &self.grid),
        };
        f(&view)
    }
}
