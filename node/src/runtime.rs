//! The node runtime: one robot on the mesh. Every control period it reads the pose
//! (an external `pose_in` if one is fresh, else the base's own), builds the neighbour
//! set, runs the [`Controller`], commands the base and publishes its state. Between
//! ticks it takes what the mesh delivers: states of peers, liveliness, formations
//! (higher revision wins), stop and resume (a stop halts the base at once, not at the
//! next tick), external poses. Bad messages are rejected by the [`Inbox`], counted and
//! logged at most once a second per sender; they never reach the controller.

use crate::RobotId;
use crate::base::Base;
use crate::clock::Clock;
use crate::control::{Mode, Pose};
use crate::controller::{Controller, ControllerConfig};
use crate::inbox::{Inbox, Rejected};
use crate::keys::Fleet;
use crate::mesh::{Incoming, MeshError, MeshLink, MeshSettings};
use crate::neighbours::{PeerState, Standing};
use crate::wire::{self, StateMsg};
use std::collections::VecDeque;
use std::future::Future;
use std::time::Duration;
use tokio::sync::mpsc;

/// How many recent events a node keeps for inspection.
pub const EVENT_HISTORY: usize = 256;

/// How a node is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeOptions {
    /// The fleet.
    pub fleet: Fleet,
    /// This robot.
    pub id: RobotId,
    /// Law, drive, period, neighbour timeout, range.
    pub controller: ControllerConfig,
    /// An external pose older than this is not used, s.
    pub external_pose_timeout_s: f64,
    /// While no formation is held, the peers are asked for theirs this often (and each
    /// query waits this long for replies), s.
    pub formation_query_timeout_s: f64,
}

impl NodeOptions {
    /// Defaults for robot `id` of `fleet` at a 10 Hz control rate.
    pub fn new(fleet: Fleet, id: RobotId) -> Self {
        Self {
            fleet,
            id,
            controller: ControllerConfig::with_period(0.1),
            external_pose_timeout_s: 0.5,
            formation_query_timeout_s: 1.0,
        }
    }
}

/// Something that happened to a node.
#[derive(Debug, Clone, PartialEq)]
pub enum NodeEvent {
    /// A peer became a neighbour.
    NeighbourGained {
        /// Who.
        peer: RobotId,
    },
    /// A peer stopped being a neighbour.
    NeighbourLost {
        /// Who.
        peer: RobotId,
        /// Why.
        reason: Standing,
    },
    /// A formation was applied.
    FormationApplied {
        /// Its revision.
        rev: u64,
    },
    /// The robot was stopped.
    Stopped {
        /// The operator's reason.
        reason: String,
    },
    /// The robot resumed.
    Resumed,
    /// A message was rejected.
    Rejected {
        /// Who sent it.
        sender: String,
        /// Why.
        reason: &'static str,
    },
}

/// What a running node last reported of itself, for tests, simulators and viewers in
/// the same process (updated on every tick).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NodeStatus {
    /// Time of the last tick, s.
    pub at_s: f64,
    /// Pose used on the last tick.
    pub pose: Option<Pose>,
    /// Last command: linear m/s, angular rad/s.
    pub command: (f64, f64),
    /// Mode of the last command.
    pub mode: Option<Mode>,
    /// Neighbours used on the last tick, in id order.
    pub neighbours: Vec<RobotId>,
    /// Every peer heard with a fresh state, in id order.
    pub heard: Vec<RobotId>,
    /// Formation revision held.
    pub formation_rev: u64,
    /// Rejections by reason, over all senders (indexed by `RejectReason::index`).
    pub rejected: crate::inbox::Counts,
    /// Reachable peers whose last state was older than 1.5 control periods on this tick.
    pub late_peers: usize,
    /// Ticks run.
    pub ticks: u64,
}

/// A shared view of a node's [`NodeStatus`].
pub type StatusHandle = std::sync::Arc<std::sync::Mutex<NodeStatus>>;

/// A range sensor: the robots it sees around a pose (the simulator's stand-in for a
/// lidar). Called once per tick, before the law.
pub type RangeSensor = Box<dyn FnMut(&Pose) -> Vec<crate::control::Obstacle> + Send>;

/// Decides whether a received state gets through (the simulator's radio: range and
/// loss at the receiving node's boundary).
pub type StateFilter = Box<dyn FnMut(&StateMsg) -> bool + Send>;

/// One robot on the mesh.
pub struct Node<B: Base, C: Clock> {
    options: NodeOptions,
    controller: Controller,
    inbox: Inbox,
    base: B,
    clock: C,
    link: MeshLink,
    rx: mpsc::Receiver<Incoming>,
    seq: u64,
    external_pose: Option<(Pose, f64)>,
    neighbours: Vec<RobotId>,
    events: VecDeque<(f64, NodeEvent)>,
    filter: Option<StateFilter>,
    filtered: u64,
    sensor: Option<RangeSensor>,
    status: StatusHandle,
}

impl<B: Base, C: Clock> Node<B, C> {
    /// Opens a session with `settings` and joins the fleet. Until it holds a formation,
    /// the running node asks its peers for theirs every
    /// [`NodeOptions::formation_query_timeout_s`] (a late joiner learns it that way).
    pub async fn start(options: NodeOptions, settings: &MeshSettings, base: B, clock: C) -> Result<Self, MeshError> {
        let session = crate::mesh::open(settings).await?;
        let (link, rx) = MeshLink::join(session, options.fleet, options.id).await?;
        Ok(Self {
            controller: Controller::new(options.id, options.controller),
            inbox: Inbox::new(),
            base,
            clock,
            link,
            rx,
            seq: 0,
            external_pose: None,
            neighbours: Vec::new(),
            events: VecDeque::new(),
            filter: None,
            filtered: 0,
            sensor: None,
            status: StatusHandle::default(),
            options,
        })
    }

    /// Installs a filter on received states (the simulator's radio model).
    pub fn set_state_filter(&mut self, filter: StateFilter) {
        self.filter = Some(filter);
    }

    /// Installs a range sensor whose robots count as obstacles.
    pub fn set_range_sensor(&mut self, sensor: RangeSensor) {
        self.sensor = Some(sensor);
    }

    /// The static obstacles this robot knows of.
    pub fn set_static_obstacles(&mut self, obstacles: Vec<crate::control::Obstacle>) {
        self.controller.set_static_obstacles(obstacles);
    }

    /// The controller (formation held, neighbour table, last command).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The inbox (rejection counters).
    pub fn inbox(&self) -> &Inbox {
        &self.inbox
    }

    /// Recent events with the time they happened, s.
    pub fn events(&self) -> impl Iterator<Item = &(f64, NodeEvent)> {
        self.events.iter()
    }

    /// The neighbours used on the last tick, in id order.
    pub fn neighbours(&self) -> &[RobotId] {
        &self.neighbours
    }

    /// A handle on the status this node updates every tick.
    pub fn status_handle(&self) -> StatusHandle {
        self.status.clone()
    }

    /// States dropped by the state filter.
    pub fn filtered_states(&self) -> u64 {
        self.filtered
    }

    /// The mesh link.
    pub fn link(&self) -> &MeshLink {
        &self.link
    }

    fn event(&mut self, at_s: f64, e: NodeEvent) {
        match &e {
            NodeEvent::NeighbourGained { peer } => tracing::info!(robot = %self.options.id, %peer, "neighbour gained"),
            NodeEvent::NeighbourLost { peer, reason } => {
                tracing::info!(robot = %self.options.id, %peer, reason = reason.as_str(), "neighbour lost")
            }
            NodeEvent::FormationApplied { rev } => tracing::info!(robot = %self.options.id, rev, "formation applied"),
            NodeEvent::Stopped { reason } => tracing::warn!(robot = %self.options.id, %reason, "stopped"),
            NodeEvent::Resumed => tracing::info!(robot = %self.options.id, "resumed"),
            NodeEvent::Rejected { .. } => {}
        }
        if self.events.len() == EVENT_HISTORY {
            self.events.pop_front();
        }
        self.events.push_back((at_s, e));
    }

    fn rejected(&mut self, at_s: f64, r: Rejected) {
        if r.log_now {
            let counts: u64 = self.inbox.rejects().get(&r.sender).map_or(0, |c| c.iter().sum());
            tracing::warn!(
                robot = %self.options.id,
                sender = %r.sender,
                reason = r.reject.reason.as_str(),
                detail = %r.reject.detail,
                rejected_from_sender = counts,
                "message rejected"
            );
        }
        self.event(
            at_s,
            NodeEvent::Rejected {
                sender: r.sender,
                reason: r.reject.reason.as_str(),
            },
        );
    }

    /// Applies a formation if it is newer; late joiners' queries are then answered with
    /// `bytes`, the payload exactly as it arrived. Re-encoding it would not do: a sender
    /// may write small numbers compactly (as integers or short floats) where this
    /// encoder writes 9-byte floats, and a formation accepted under the size limit
    /// could then be forwarded over it, refused by every late joiner.
    fn apply_formation(&mut self, f: crate::controller::Formation, bytes: Vec<u8>, at_s: f64) {
        let rev = f.rev;
        if self.controller.apply_formation(f) {
            self.link.set_formation_reply(bytes);
            self.event(at_s, NodeEvent::FormationApplied { rev });
        }
    }

    /// Takes one event from the mesh.
    pub fn handle(&mut self, incoming: Incoming) {
        let now_s = self.clock.now_s();
        match incoming {
            Incoming::State { key_id, bytes } => match self.inbox.state(&key_id, &bytes, now_s) {
                Ok(m) if m.id == self.options.id => {}
                Ok(m) => {
                    if let Some(filter) = self.filter.as_mut()
                        && !filter(&m)
                    {
                        self.filtered += 1;
                        return;
                    }
                    let state = PeerState {
                        pose: m.pose,
                        commanded_speed_mps: m.cmd_v_mps,
                        commanded_turn_radps: m.cmd_w_radps,
                        mode: m.mode,
                        formation_rev: m.rev,
                        bump_s: m.bump_s,
                        heading_reference: m.heading_reference,
                        extent: m.extent,
                        formation_reference_m: m.formation_reference_m,
                    };
                    self.controller.table_mut().record(m.id, state, now_s);
                }
                Err(r) => self.rejected(now_s, r),
            },
            Incoming::Alive { key_id, present } => {
                if let Ok(id) = RobotId::new(&key_id)
                    && id != self.options.id
                {
                    self.controller.table_mut().set_reachable(id, present);
                    if !present {
                        self.inbox.forget(&id);
                    }
                }
            }
            Incoming::Formation { bytes } => match self.inbox.formation("formation", &bytes, now_s) {
                Ok(f) => self.apply_formation(f, bytes, now_s),
                Err(r) => self.rejected(now_s, r),
            },
            Incoming::Stop { bytes } => match self.inbox.stop("stop", &bytes, now_s) {
                Ok(m) if m.stop => {
                    // Halt now, not at the next tick.
                    self.controller.set_stopped(true);
                    self.base.command(0.0, 0.0);
                    self.event(now_s, NodeEvent::Stopped { reason: m.reason });
                }
                Ok(_) => {
                    self.controller.set_stopped(false);
                    self.event(now_s, NodeEvent::Resumed);
                }
                Err(r) => self.rejected(now_s, r),
            },
            Incoming::PoseIn { bytes } => match self.inbox.pose_in("pose_in", &bytes, now_s) {
                Ok(m) => self.external_pose = Some((m.pose, now_s)),
                Err(r) => self.rejected(now_s, r),
            },
        }
    }

    /// One control tick: pose, law, base, state.
    pub async fn tick(&mut self) -> Result<(), MeshError> {
        let now_s = self.clock.now_s();
        let external = self
            .external_pose
            .filter(|(_, at)| now_s - at <= self.options.external_pose_timeout_s)
            .map(|(p, _)| p);
        let pose = external.or_else(|| self.base.pose());
        let Some(pose) = pose else {
            // No pose: a robot that does not know where it is does not move.
            self.base.command(0.0, 0.0);
            return Ok(());
        };
        if let Some(sensor) = self.sensor.as_mut() {
            let seen = sensor(&pose);
            self.controller.set_sensed_robots(seen);
        }
        let cmd = self.controller.step(now_s, pose);
        self.base.command(cmd.v_mps, cmd.w_radps);
        self.track_neighbours(now_s, pose);

        self.seq += 1;
        let mut by_reason: crate::inbox::Counts = Default::default();
        for counts in self.inbox.rejects().values() {
            for (total, n) in by_reason.iter_mut().zip(counts) {
                *total += n;
            }
        }
        let rejected: u64 = by_reason.iter().sum();
        {
            let heard = self.controller.table().heard(now_s).map(|(id, _)| id).collect();
            let mut st = self.status.lock().unwrap_or_else(|p| p.into_inner());
            *st = NodeStatus {
                at_s: now_s,
                pose: Some(pose),
                command: (cmd.v_mps, cmd.w_radps),
                mode: Some(cmd.mode),
                neighbours: self.neighbours.clone(),
                heard,
                formation_rev: self.controller.formation().rev,
                rejected: by_reason,
                late_peers: self
                    .controller
                    .table()
                    .late_reachable(now_s, 1.5 * self.options.controller.period_s),
                ticks: st.ticks + 1,
            };
        }
        let state = StateMsg {
            id: self.options.id,
            seq: self.seq,
            t_s: now_s,
            pose,
            cmd_v_mps: cmd.v_mps,
            cmd_w_radps: cmd.w_radps,
            mode: cmd.mode,
            rev: self.controller.formation().rev,
            neighbours: Some(self.neighbours.len() as u32),
            rejected: Some(rejected),
            bump_s: self.controller.bump_s(now_s),
            heading_reference: self.controller.heading_reference(),
            extent: self.controller.extent(),
            formation_reference_m: self.controller.formation_reference_m(now_s),
        };
        self.link.publish_state(wire::encode_state(&state)).await
    }

    fn track_neighbours(&mut self, now_s: f64, pose: Pose) {
        let now: Vec<RobotId> = self
            .controller
            .table()
            .neighbours(now_s, pose.position_m)
            .map(|(id, _, _)| id)
            .collect();
        let gained: Vec<RobotId> = now
            .iter()
            .filter(|id| self.neighbours.binary_search(id).is_err())
            .copied()
            .collect();
        let lost: Vec<RobotId> = self
            .neighbours
            .iter()
            .filter(|id| now.binary_search(id).is_err())
            .copied()
            .collect();
        for peer in gained {
            self.event(now_s, NodeEvent::NeighbourGained { peer });
        }
        for peer in lost {
            let reason = self.controller.table().standing(&peer, now_s, pose.position_m);
            self.event(now_s, NodeEvent::NeighbourLost { peer, reason });
        }
        self.neighbours = now;
    }

    /// Runs until `shutdown` completes: ticks every control period and handles the
    /// mesh in between. On the way out the base is commanded to stop and the session
    /// says goodbye.
    pub async fn run_until(mut self, shutdown: impl Future<Output = ()>) -> Result<(), MeshError> {
        let period = Duration::from_secs_f64(self.options.controller.period_s);
        let mut interval = tokio::time::interval(period);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let query_every = Duration::from_secs_f64(self.options.formation_query_timeout_s.max(0.05));
        let mut query = tokio::time::interval(query_every);
        query.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        tokio::pin!(shutdown);
        let result = loop {
            tokio::select! {
                _ = &mut shutdown => break Ok(()),
                _ = query.tick() => {
                    if self.controller.formation().rev == 0 {
                        self.link.spawn_formation_query(query_every);
                    }
                }
                _ = interval.tick() => {
                    if let Err(e) = self.tick().await {
                        break Err(e);
                    }
                }
                incoming = self.rx.recv() => match incoming {
                    Some(event) => self.handle(event),
                    None => break Ok(()),
                },
            }
        };
        self.base.command(0.0, 0.0);
        let closed = self.link.close().await;
        result.and(closed)
    }

    /// The mode of the last command.
    pub fn mode(&self) -> Mode {
        self.controller.last_command().mode
    }
}
