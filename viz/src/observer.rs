//! The passive observer: it joins a fleet as a zenoh peer that declares no liveliness
//! token and publishes nothing (so no robot counts it as a neighbour), watches states,
//! digests, formations, stops and liveliness ([`mesh_node::watch::Watch`]), and turns
//! what it heard into fleet views at a fixed rate. Robots it cannot hear come from the
//! digests the robots relay, so attached to any one robot it shows the whole connected
//! fleet. Links between robots are not on the wire (a state carries only the neighbour
//! count), so the observer's views have none.

use mesh_node::RobotId;
use mesh_node::control::{Command, Objective};
use mesh_node::controller::Formation;
use mesh_node::digest::FleetTable;
use mesh_node::fleet::{FleetView, FormationView, Measures};
use mesh_node::keys::Fleet;
use mesh_node::metrics::Separation;
use mesh_node::spatial::Grid;
use mesh_node::watch::{Watch, Watched};
use mesh_node::wire::StateMsg;
use nalgebra::Vector2;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A robot known only from digests is drawn while its news is younger than this, s.
pub const DIGEST_FRESH_S: f64 = 3.0;

/// Something the observer heard that belongs in the event log.
#[derive(Debug, Clone, PartialEq)]
pub enum Heard {
    /// A robot's token appeared.
    Joined(String),
    /// A robot's token went.
    Left(String),
    /// A formation was published, or learnt from the robots.
    Formation(u64),
    /// Stop (true) or resume (false), with the reason.
    Stop(bool, String),
    /// A message that did not decode: sender and reason.
    Rejected(String, &'static str),
}

#[derive(Default)]
struct Shared {
    states: BTreeMap<RobotId, StateMsg>,
    table: FleetTable,
    alive: BTreeSet<RobotId>,
    formation: Option<Formation>,
    stop_epoch: Option<u64>,
    heard: Vec<Heard>,
}

impl Shared {
    fn take(&mut self, w: Watched, now_s: f64) {
        match w {
            Watched::State(m) => {
                self.table.heard_state(&m, now_s);
                self.states.insert(m.id, m);
            }
            Watched::Digest(d) => self.table.heard_digest(&d, None, now_s),
            Watched::Alive { id, present: true } => {
                if self.alive.insert(id) {
                    self.heard.push(Heard::Joined(id.to_string()));
                }
            }
            Watched::Alive { id, present: false } => {
                self.alive.remove(&id);
                self.states.remove(&id);
                self.heard.push(Heard::Left(id.to_string()));
            }
            Watched::Formation(f) => {
                if self.formation.as_ref().is_none_or(|held| f.rev > held.rev) {
                    self.heard.push(Heard::Formation(f.rev));
                    self.formation = Some(f);
                }
            }
            // Each robot passes a stop on: log it once per epoch.
            Watched::Stop(m) => {
                if m.epoch.is_none() || m.epoch > self.stop_epoch {
                    self.stop_epoch = m.epoch.or(self.stop_epoch);
                    self.heard.push(Heard::Stop(m.stop, m.reason));
                }
            }
            Watched::Rejected {
                sender,
                reason,
                log_now,
            } => {
                if log_now {
                    self.heard.push(Heard::Rejected(sender, reason));
                }
            }
        }
    }
}

/// What the observer holds of a fleet.
pub struct Observer {
    fleet: Fleet,
    shared: Arc<Mutex<Shared>>,
    started: Instant,
    watch: Watch,
    grid: Grid,
    separation: Separation,
}

fn lock(shared: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    shared.lock().unwrap_or_else(|p| p.into_inner())
}

impl Observer {
    /// Starts listening to `fleet` on `session`.
    pub async fn join(session: &zenoh::Session, fleet: Fleet) -> Result<Self, mesh_node::mesh::MeshError> {
        let shared: Arc<Mutex<Shared>> = Arc::default();
        let started = Instant::now();
        let s = shared.clone();
        let watch = Watch::start(
            session,
            fleet,
            Arc::new(move |w| lock(&s).take(w, started.elapsed().as_secs_f64())),
        )
        .await?;
        Ok(Self {
            fleet,
            shared,
            started,
            watch,
            grid: Grid::default(),
            separation: Separation::default(),
        })
    }

    /// Asks the robots, in the background, for the formation they hold, every
    /// `every` until one answers (the session's links may take a moment to come up), so
    /// an observer started after the last formation command draws the slots and the
    /// formation error.
    pub fn learn_formation(&self, every: Duration) {
        let (querier, shared) = (self.watch.querier(), self.shared.clone());
        tokio::spawn(async move {
            while lock(&shared).formation.is_none() {
                match querier.query_formation(every).await {
                    Ok(Some(f)) => tracing::info!(rev = f.rev, "formation held by the fleet"),
                    Ok(None) => tokio::time::sleep(every).await,
                    Err(e) => {
                        tracing::warn!("formation query failed: {e}");
                        tokio::time::sleep(every).await;
                    }
                }
            }
        });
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
    pub fn with_view<R>(&mut self, step: u64, t_s: f64, f: impl FnOnce(&FleetView<'_>) -> R) -> R {
        let now_s = self.started.elapsed().as_secs_f64();
        let (ids, poses, commands, formation) = {
            let sh = lock(&self.shared);
            let (mut ids, mut poses, mut commands) = (Vec::new(), Vec::new(), Vec::new());
            for (id, k) in sh.table.robots() {
                // Heard directly: its own state, while its token stands. Otherwise: the
                // digests' news, while it is fresh (no speeds: they do not carry them).
                let (pose, command) = match sh.states.get(id) {
                    Some(m) if sh.alive.contains(id) => (
                        m.pose,
                        Command {
                            v_mps: m.cmd_v_mps,
                            w_radps: m.cmd_w_radps,
                            mode: m.mode,
                        },
                    ),
                    _ if k.hops > 1 && k.age_s(now_s) <= DIGEST_FRESH_S => (k.entry.pose, Command::still(k.entry.mode)),
                    _ => continue,
                };
                ids.push(*id);
                poses.push(pose);
                commands.push(command);
            }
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
        let offsets_m = offsets.unwrap_or_default();
        let positions: Vec<Vector2<f64>> = poses.iter().map(|p| p.position_m).collect();
        self.grid.rebuild(&positions, 2.0);
        let formation = FormationView {
            rev,
            objective,
            offsets_m: &offsets_m,
        };
        let view = FleetView {
            step,
            t_s,
            ids: &ids,
            poses: &poses,
            commands: &commands,
            links: &[],
            formation,
            measures: Measures::of(&poses, &formation, self.separation.min_m(&positions, &self.grid)),
        };
        f(&view)
    }
}
