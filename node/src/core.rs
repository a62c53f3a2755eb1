//! The node core: everything one robot does on the mesh, without I/O (the shape of
//! `quinn-proto`). It owns the inbox, the controller with its neighbour table, the
//! formation and stop state and the sequence number. A driver feeds it what the mesh
//! delivers ([`NodeCore::handle`], [`NodeCore::handle_state`]) and the pose on each
//! control tick ([`NodeCore::tick`]), and carries out what it asks
//! ([`NodeCore::poll_output`]): publish a state, pass a stop on, command the base at
//! once, query the peers for a formation. Time is an argument, so the zenoh runtime
//! ([`crate::runtime::Node`]), the lockstep simulator and the soak drive the same code.
//!
//! Commands travel any number of hops. Every state announces the formation revision and
//! the stop epoch ([`Halt`]) the robot holds. A robot that hears a newer stop or resume,
//! from an operator or in a neighbour's state or relay, applies it on arrival and passes
//! it on at once ([`Output::RelayStop`]); one that hears of a newer formation revision
//! asks its peers for it ([`Output::QueryFormation`]) and then answers queries with it.
//!
//! With an [`Authority`] (a fleet under access control) a command counts only with an
//! operator's signature, and it travels as the bytes that arrived: a robot relays a
//! signed stop verbatim and answers queries with the signed formation. A newer halt
//! announced in a state is then not obeyed (a robot could forge it); instead a robot
//! that sees a neighbour announce an older epoch than its own puts its signed stop
//! again, at most once per [`STOP_REPEAT_S`].

use crate::RobotId;
use crate::authority::{Authority, CommandKind};
use crate::control::{Command, Facing, Mode, Obstacle, Pose};
use crate::controller::{Controller, ControllerConfig, Formation, SharedFormation};
use crate::digest::{DIGEST_PERIOD_S, FleetTable};
use crate::inbox::{Arrived, Counts, Inbox, Rejected};
use crate::keys::Fleet;
use crate::mesh::Incoming;
use crate::neighbours::{PeerState, Relayed, Standing};
use crate::wire::{self, DigestEntry, DigestMsg, Halt, StateMsg, StopMsg};
use nalgebra::Vector2;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

/// How many recent events a node keeps for inspection.
pub const EVENT_HISTORY: usize = 256;
/// Under an [`Authority`], a robot puts its signed stop again for a lagging neighbour at
/// most this often, s.
pub const STOP_REPEAT_S: f64 = 1.0;

/// How a node is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeOptions {
    /// The fleet.
    pub fleet: Fleet,
    /// This robot.
    pub id: RobotId,
    /// Law, drive, period, neighbour timeout, range (shared: a simulator's robots hold
    /// one).
    pub controller: Arc<ControllerConfig>,
    /// An external pose older than this is not used, s.
    pub external_pose_timeout_s: f64,
    /// While no formation is held, or a neighbour holds a newer one, the peers are asked
    /// for theirs at most this often (and each query waits this long for replies), s.
    pub formation_query_timeout_s: f64,
    /// Keep a fleet table and publish a digest every [`DIGEST_PERIOD_S`] (a lockstep
    /// simulation, with no one to read them, turns this off).
    pub digest: bool,
    /// Log events and keep this many of the latest for inspection (a lockstep
    /// simulation of a thousand robots, whose neighbours change all the time, keeps 0
    /// and logs nothing).
    pub event_history: usize,
    /// Accept formations, stops and resumes only signed by an operator (see the module
    /// docs); `None`: any well-formed command counts.
    pub authority: Option<Authority>,
}

impl NodeOptions {
    /// Defaults for robot `id` of `fleet` at a 10 Hz control rate.
    pub fn new(fleet: Fleet, id: RobotId) -> Self {
        Self {
            fleet,
            id,
            controller: Arc::new(ControllerConfig::with_period(0.1)),
            external_pose_timeout_s: 0.5,
            formation_query_timeout_s: 1.0,
            digest: true,
            event_history: EVENT_HISTORY,
            authority: None,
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

/// What a node last reported of itself, for tests, simulators and viewers in the same
/// process (updated on every tick).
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
    /// The stop or resume held.
    pub halt: Halt,
    /// Rejections by reason, over all senders (indexed by `RejectReason::index`).
    pub rejected: Counts,
    /// States the receive queue dropped.
    pub dropped_states: u64,
    /// Commands and liveliness changes the receive queue dropped (filled in by the zenoh
    /// driver).
    pub dropped_commands: u64,
    /// Payload bytes put on the mesh so far (filled in by the zenoh driver).
    pub sent_bytes: crate::mesh::SentBytes,
    /// Reachable peers whose last state was older than 1.5 control periods on this tick.
    pub late_peers: usize,
    /// Ticks run.
    pub ticks: u64,
}

/// Decides whether a received state gets through (the simulator's radio: range and
/// loss at the receiving node's boundary).
pub type StateFilter = Box<dyn FnMut(&StateMsg) -> bool + Send>;

/// A state as a simulated transport hands it to the cores that hear it
/// ([`NodeCore::handle_state`]): already decoded, with the unit vector of its heading
/// worked out once, by the sender, for all of them (every robot hearing it needs that
/// vector, for the peer's body and for carrying its pose forward).
#[derive(Debug, Clone, PartialEq)]
pub struct TypedState {
    msg: StateMsg,
    heading_unit: Vector2<f64>,
}

impl TypedState {
    /// The state `msg`, with its heading's unit vector.
    pub fn new(msg: StateMsg) -> Self {
        let heading_unit = msg.pose.heading_unit();
        Self { msg, heading_unit }
    }

    /// The state `msg` of a robot whose pose, the one `msg` carries, has its heading's
    /// unit vector worked out in `facing` already.
    fn sent(msg: StateMsg, facing: &Facing) -> Self {
        Self {
            msg,
            heading_unit: facing.heading_unit,
        }
    }

    /// The state itself.
    pub fn msg(&self) -> &StateMsg {
        &self.msg
    }
}

/// What the core asks its driver to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Command the base now, between ticks (a stop halts at once).
    Command(Command),
    /// Publish this state (once per tick with a pose), with its heading's unit vector
    /// worked out (a simulated transport hands it on so). Boxed: unboxed it made every
    /// output, and so every core's queue, four times the size of the next largest
    /// (about 1 kB more per robot, the most of any part at 100 000 robots), for one
    /// small allocation a tick.
    State(Box<TypedState>),
    /// Put these bytes on this robot's `relay/stop` key, at once: a newer stop or resume
    /// passed on to the neighbours (exactly as it arrived when it came signed).
    RelayStop(Vec<u8>),
    /// Publish this digest.
    Digest(DigestMsg),
    /// Ask the reachable peers for the formation they hold; the replies come back
    /// through [`NodeCore::handle`] as formations.
    QueryFormation,
    /// From now on answer formation queries with these bytes (the formation exactly as
    /// it arrived: re-encoding could take a compact payload over the size limit).
    FormationReply(Vec<u8>),
}

/// One robot's mesh logic, without I/O.
pub struct NodeCore {
    options: NodeOptions,
    session: u64,
    controller: Controller,
    inbox: Inbox,
    seq: u64,
    halt: Halt,
    /// The held stop or resume as it is relayed, and when it was last put again.
    held_stop: Option<(Vec<u8>, Option<f64>)>,
    newest_rev_heard: u64,
    last_query_s: Option<f64>,
    token_counts: BTreeMap<RobotId, u32>,
    fleet: FleetTable,
    last_digest_s: Option<f64>,
    external_pose: Option<(Pose, f64)>,
    neighbours: Vec<RobotId>,
    events: VecDeque<(f64, NodeEvent)>,
    filter: Option<StateFilter>,
    filtered: u64,
    dropped_states: u64,
    outputs: VecDeque<Output>,
    last_tick: Option<(f64, Pose)>,
    ticks: u64,
    scratch: Vec<RobotId>,
}

impl NodeCore {
    /// A core for `options.id` in session `session` (a number above every session this
    /// robot ran before: the start time in µs since the Unix epoch does).
    pub fn new(options: NodeOptions, session: u64) -> Self {
        Self {
            controller: Controller::new(options.id, Arc::clone(&options.controller)),
            options,
            session,
            inbox: Inbox::new(),
            seq: 0,
            halt: Halt::default(),
            held_stop: None,
            newest_rev_heard: 0,
            last_query_s: None,
            token_counts: BTreeMap::new(),
            fleet: FleetTable::new(),
            last_digest_s: None,
            external_pose: None,
            neighbours: Vec::new(),
            events: VecDeque::new(),
            filter: None,
            filtered: 0,
            dropped_states: 0,
            outputs: VecDeque::new(),
            last_tick: None,
            ticks: 0,
            scratch: Vec::new(),
        }
    }

    /// A session epoch for a robot starting now: µs since the Unix epoch.
    pub fn session_now() -> u64 {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64)
    }

    /// The options.
    pub fn options(&self) -> &NodeOptions {
        &self.options
    }

    /// The controller (formation held, neighbour table, last command).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The inbox (rejection counters).
    pub fn inbox(&self) -> &Inbox {
        &self.inbox
    }

    /// The stop or resume held.
    pub fn halt(&self) -> Halt {
        self.halt
    }

    /// Recent events with the time they happened, s.
    pub fn events(&self) -> impl Iterator<Item = &(f64, NodeEvent)> {
        self.events.iter()
    }

    /// The neighbours used on the last tick, in id order.
    pub fn neighbours(&self) -> &[RobotId] {
        &self.neighbours
    }

    /// States dropped by the state filter.
    pub fn filtered_states(&self) -> u64 {
        self.filtered
    }

    /// Installs a filter on received states (the simulator's radio model).
    pub fn set_state_filter(&mut self, filter: StateFilter) {
        self.filter = Some(filter);
    }

    /// The static obstacles this robot knows of.
    pub fn set_static_obstacles(&mut self, obstacles: Vec<Obstacle>) {
        self.controller.set_static_obstacles(obstacles);
    }

    /// Robots the range sensor sees this tick (obstacles only).
    pub fn set_sensed_robots(&mut self, robots: impl IntoIterator<Item = Obstacle>) {
        self.controller.set_sensed_robots(robots);
    }

    /// Makes exactly `ids` reachable (a simulated graph in place of liveliness).
    pub fn set_reachable_exactly(&mut self, ids: &[RobotId]) {
        self.controller.table_mut().set_reachable_exactly(ids);
    }

    /// How many states the driver's receive queue has dropped so far (announced in the
    /// state and in `list`).
    pub fn set_dropped_states(&mut self, dropped: u64) {
        self.dropped_states = dropped;
    }

    /// The next thing to do, if any.
    pub fn poll_output(&mut self) -> Option<Output> {
        self.outputs.pop_front()
    }

    fn event(&mut self, at_s: f64, e: NodeEvent) {
        if self.options.event_history == 0 {
            return;
        }
        let id = self.options.id;
        match &e {
            NodeEvent::NeighbourGained { peer } => tracing::info!(robot = %id, %peer, "neighbour gained"),
            NodeEvent::NeighbourLost { peer, reason } => {
                tracing::info!(robot = %id, %peer, reason = reason.as_str(), "neighbour lost")
            }
            NodeEvent::FormationApplied { rev } => tracing::info!(robot = %id, rev, "formation applied"),
            NodeEvent::Stopped { reason } => tracing::warn!(robot = %id, %reason, "stopped"),
            NodeEvent::Resumed => tracing::info!(robot = %id, "resumed"),
            NodeEvent::Rejected { .. } => {}
        }
        while self.events.len() >= self.options.event_history {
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

    /// Takes one message as the mesh delivered it (still encoded).
    pub fn handle(&mut self, now_s: f64, incoming: Incoming) {
        match incoming {
            Incoming::State { key_id, bytes } => match self.inbox.state(&key_id, &bytes, now_s) {
                Ok(m) => self.take_state(now_s, &m, m.pose.heading_unit()),
                Err(r) => self.rejected(now_s, r),
            },
            Incoming::Alive { key_id, present } => {
                if let Ok(id) = RobotId::new(&key_id)
                    && id != self.options.id
                {
                    self.token(id, present);
                }
            }
            Incoming::Formation { bytes } => match self.inbox.formation("formation", &bytes, now_s) {
                Ok(a) => self.take_formation(now_s, a, bytes),
                Err(r) => self.rejected(now_s, r),
            },
            Incoming::Stop { bytes } => match self.inbox.stop("stop", &bytes, now_s) {
                Ok(a) => self.take_stop(now_s, "stop", a, bytes),
                Err(r) => self.rejected(now_s, r),
            },
            Incoming::RelayStop { key_id, bytes } => match self.inbox.stop(&key_id, &bytes, now_s) {
                // Only a stop with an epoch travels: one without is the operator's to one hop.
                Ok(a) if a.command.epoch.is_some() => self.take_stop(now_s, &key_id, a, bytes),
                Ok(_) => {}
                Err(r) => self.rejected(now_s, r),
            },
            Incoming::Digest { key_id, bytes } => match self.inbox.digest(&key_id, &bytes, now_s) {
                Ok(d) if self.options.digest && d.id != self.options.id => {
                    self.fleet.heard_digest(&d, Some(self.options.id), now_s)
                }
                Ok(_) => {}
                Err(r) => self.rejected(now_s, r),
            },
            Incoming::PoseIn { bytes } => match self.inbox.pose_in("pose_in", &bytes, now_s) {
                Ok(m) => self.external_pose = Some((m.pose, now_s)),
                Err(r) => self.rejected(now_s, r),
            },
        }
    }

    /// Takes a state already decoded and in order: from a simulated transport that
    /// passes typed messages and cannot replay or reorder them. (What comes off the wire
    /// goes through [`NodeCore::handle`], whose inbox decodes it and checks its session
    /// and sequence number.)
    pub fn handle_state(&mut self, now_s: f64, m: &TypedState) {
        self.take_state(now_s, &m.msg, m.heading_unit);
    }

    /// A liveliness token of `id` appeared or went. Tokens are counted per id: the
    /// late delete of a restarted robot's old token leaves its new one standing.
    fn token(&mut self, id: RobotId, present: bool) {
        let count = self.token_counts.entry(id).or_insert(0);
        if present {
            *count += 1;
        } else {
            *count = count.saturating_sub(1);
        }
        let reachable = *count > 0;
        if !reachable {
            self.token_counts.remove(&id);
            // A client that sends no session epoch counts from 0 again when it returns.
            self.inbox.forget(&id);
        }
        self.controller.table_mut().set_reachable(id, reachable);
    }

    /// Takes `m`, whose heading's unit vector is `heading_unit`.
    fn take_state(&mut self, now_s: f64, m: &StateMsg, heading_unit: Vector2<f64>) {
        if m.id == self.options.id {
            return;
        }
        if let Some(filter) = self.filter.as_mut()
            && !filter(m)
        {
            self.filtered += 1;
            return;
        }
        let state = PeerState {
            pose: m.pose,
            heading_unit,
            commanded_speed_mps: m.cmd_v_mps,
            commanded_turn_radps: m.cmd_w_radps,
            mode: m.mode,
            formation_rev: m.rev,
            bump_s: m.bump_s,
            bump_origin: m.bump_origin,
            heading_reference: m.heading_reference,
            heading_lineage: m.heading_lineage,
            extent: m.extent,
            formation_reference_m: m.formation_reference_m,
            formation_lineage: m.formation_lineage,
        };
        // Slots change hands only where trades are on.
        let slots = m
            .slots
            .as_deref()
            .filter(|_| self.controller.config().gains.trade_slots);
        let relayed = Relayed {
            way_round: m.way_round.as_ref(),
            slots,
            hops: m.hops.as_ref(),
        };
        self.controller.table_mut().record(m.id, state, relayed, now_s);
        if self.options.digest {
            self.fleet.heard_state(m, now_s);
        }
        if let Some(h) = m.halt {
            if self.options.authority.is_some() {
                if h.epoch < self.halt.epoch {
                    self.repeat_stop_if_due(now_s);
                }
            } else if h.epoch > self.halt.epoch {
                let reason = format!("passed on by {}", m.id);
                let relay = wire::encode_stop(&StopMsg {
                    stop: h.stopped,
                    reason: reason.clone(),
                    epoch: Some(h.epoch),
                });
                self.take_halt(now_s, h, reason, relay);
            }
        }
        if m.rev > self.controller.formation().rev {
            if m.rev > self.newest_rev_heard {
                // News of a newer formation: ask at once, whenever the last query was.
                self.last_query_s = None;
            }
            self.newest_rev_heard = self.newest_rev_heard.max(m.rev);
            self.query_if_due(now_s);
        }
    }

    fn query_if_due(&mut self, now_s: f64) {
        let due = self
            .last_query_s
            .is_none_or(|t| now_s - t >= self.options.formation_query_timeout_s || now_s < t);
        if due {
            self.last_query_s = Some(now_s);
            self.outputs.push_back(Output::QueryFormation);
        }
    }

    /// Whether a command that would be taken carries the authority it needs (always,
    /// without an [`Authority`]); a failed check is counted and logged.
    fn authorized<T>(&mut self, now_s: f64, sender: &str, kind: CommandKind, arrived: &Arrived<T>) -> bool {
        let Some(authority) = &self.options.authority else {
            return true;
        };
        match self.inbox.authorize(sender, authority, kind, arrived, now_s) {
            Ok(_) => true,
            Err(r) => {
                self.rejected(now_s, r);
                false
            }
        }
    }

    fn take_formation(&mut self, now_s: f64, arrived: Arrived<Formation>, bytes: Vec<u8>) {
        // An old revision is ignored before its signature costs a check.
        if arrived.command.rev <= self.controller.formation().rev
            || !self.authorized(now_s, "formation", CommandKind::Formation, &arrived)
        {
            return;
        }
        self.apply_formation(now_s, arrived.command.into(), Some(bytes));
    }

    /// A stop or resume from `sender`, `bytes` as it arrived.
    fn take_stop(&mut self, now_s: f64, sender: &str, arrived: Arrived<StopMsg>, bytes: Vec<u8>) {
        let newer = arrived.command.epoch.is_none_or(|epoch| epoch > self.halt.epoch);
        if !newer || !self.authorized(now_s, sender, CommandKind::Stop, &arrived) {
            return;
        }
        let m = arrived.command;
        match m.epoch {
            Some(epoch) => self.take_halt(now_s, Halt { epoch, stopped: m.stop }, m.reason, bytes),
            // An operator's stop without an epoch: obeyed here, not passed on.
            None => self.set_stopped(now_s, m.stop, m.reason),
        }
    }

    /// Takes a newer stop or resume and passes it on at once as `relay`.
    fn take_halt(&mut self, now_s: f64, halt: Halt, reason: String, relay: Vec<u8>) {
        self.halt = halt;
        self.outputs.push_back(Output::RelayStop(relay.clone()));
        self.held_stop = Some((relay, Some(now_s)));
        self.set_stopped(now_s, halt.stopped, reason);
    }

    /// Puts the held stop again for a neighbour that announces an older one.
    fn repeat_stop_if_due(&mut self, now_s: f64) {
        if let Some((relay, last_s)) = &mut self.held_stop
            && last_s.is_none_or(|t| now_s - t >= STOP_REPEAT_S || now_s < t)
        {
            *last_s = Some(now_s);
            self.outputs.push_back(Output::RelayStop(relay.clone()));
        }
    }

    fn set_stopped(&mut self, now_s: f64, stopped: bool, reason: String) {
        self.halt.stopped = stopped;
        self.controller.set_stopped(stopped);
        if stopped {
            // Halt now, not at the next tick.
            self.outputs.push_front(Output::Command(Command::still(Mode::Stopped)));
            self.event(now_s, NodeEvent::Stopped { reason });
        } else {
            self.event(now_s, NodeEvent::Resumed);
        }
    }

    /// Applies a formation if it is newer; `bytes`, the payload exactly as it arrived,
    /// then answers the peers' queries (a simulator passing typed formations has none).
    pub fn apply_formation(&mut self, now_s: f64, formation: SharedFormation, bytes: Option<Vec<u8>>) {
        let rev = formation.formation().rev;
        if self.controller.apply_formation(formation) {
            if let Some(bytes) = bytes {
                self.outputs.push_back(Output::FormationReply(bytes));
            }
            self.event(now_s, NodeEvent::FormationApplied { rev });
        }
    }

    /// One control tick at `now_s` with the base's pose (if it has one): chooses the
    /// pose (a fresh external one first), runs the controller, and queues the state.
    /// Returns the command for the base; without a pose it is zero and no state goes
    /// out: a robot that does not know where it is does not move.
    pub fn tick(&mut self, now_s: f64, base_pose: Option<Pose>) -> Command {
        let held = self.controller.formation().rev;
        if held == 0 || self.newest_rev_heard > held {
            self.query_if_due(now_s);
        }
        let external = self
            .external_pose
            .filter(|(_, at)| now_s - at <= self.options.external_pose_timeout_s)
            .map(|(p, _)| p);
        let Some(pose) = external.or(base_pose) else {
            return Command::still(self.controller.last_command().mode);
        };
        let facing = Facing::new(pose);
        let cmd = self.controller.step_facing(now_s, facing);
        self.track_neighbours(now_s, pose);
        self.seq += 1;
        self.last_tick = Some((now_s, pose));
        self.ticks += 1;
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
            rejected: Some(self.inbox.rejected()),
            bump_s: self.controller.bump_s(now_s),
            bump_origin: self.controller.bump_origin(),
            heading_reference: self.controller.heading_reference(),
            heading_lineage: self.controller.heading_lineage(),
            extent: self.controller.extent(),
            formation_reference_m: self.controller.formation_reference_m(now_s),
            formation_lineage: self.controller.formation_lineage(),
            way_round: self.controller.way_round_news(),
            hops: self.controller.hops(),
            slots: self.controller.slot_news(),
            session: Some(self.session),
            halt: Some(self.halt),
            dropped: Some(self.dropped_states),
        };
        if self.options.digest
            && self
                .last_digest_s
                .is_none_or(|t| now_s - t >= DIGEST_PERIOD_S || now_s < t)
        {
            self.last_digest_s = Some(now_s);
            let own = DigestEntry {
                id: state.id,
                hops: 0,
                age_s: 0.0,
                pose,
                mode: cmd.mode,
                rev: state.rev,
                halt: self.halt,
                neighbours: self.neighbours.len() as u32,
                dropped: self.dropped_states,
            };
            self.outputs
                .push_back(Output::Digest(self.fleet.next_digest(own, now_s)));
        }
        self.outputs
            .push_back(Output::State(Box::new(TypedState::sent(state, &facing))));
        cmd
    }

    /// What the last tick saw and did.
    pub fn status(&self) -> NodeStatus {
        let Some((at_s, pose)) = self.last_tick else {
            return NodeStatus {
                halt: self.halt,
                formation_rev: self.controller.formation().rev,
                ..NodeStatus::default()
            };
        };
        let cmd = self.controller.last_command();
        let table = self.controller.table();
        NodeStatus {
            at_s,
            pose: Some(pose),
            command: (cmd.v_mps, cmd.w_radps),
            mode: Some(cmd.mode),
            neighbours: self.neighbours.clone(),
            heard: table.heard(at_s).map(|h| h.id).collect(),
            formation_rev: self.controller.formation().rev,
            halt: self.halt,
            rejected: self.inbox.rejected_by_reason(),
            dropped_states: self.dropped_states,
            dropped_commands: 0,
            sent_bytes: Default::default(),
            late_peers: table.late_reachable(at_s, 1.5 * self.options.controller.period_s),
            ticks: self.ticks,
        }
    }

    /// Finds who became or stopped being a neighbour (both lists in id order, so one
    /// merge; nothing is allocated unless something changed).
    fn track_neighbours(&mut self, now_s: f64, pose: Pose) {
        self.scratch.clear();
        self.scratch
            .extend(self.controller.table().neighbours(now_s, pose.position_m).map(|h| h.id));
        if self.scratch == self.neighbours {
            return;
        }
        if self.options.event_history == 0 {
            std::mem::swap(&mut self.scratch, &mut self.neighbours);
            return;
        }
        let (now, before) = (std::mem::take(&mut self.scratch), std::mem::take(&mut self.neighbours));
        for peer in now.iter().filter(|id| before.binary_search(id).is_err()) {
            self.event(now_s, NodeEvent::NeighbourGained { peer: *peer });
        }
        for peer in before.iter().filter(|id| now.binary_search(id).is_err()) {
            let reason = self.controller.table().standing(peer, now_s, pose.position_m);
            self.event(now_s, NodeEvent::NeighbourLost { peer: *peer, reason });
        }
        self.neighbours = now;
        self.scratch = before;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::Formation;
    use crate::wire;
    use nalgebra::Vector2;

    fn id(k: usize) -> RobotId {
        RobotId::new(&format!("r{k}")).unwrap()
    }

    /// `n` cores on a chain r0 - r1 - ... , with a transport that delivers what each
    /// publishes to its chain neighbours at once and answers formation queries from
    /// them; `ticks` control ticks of 0.1 s.
    struct Chain {
        cores: Vec<NodeCore>,
        replies: Vec<Option<Vec<u8>>>,
        t_s: f64,
        commanded: Vec<Vec<Command>>,
    }

    impl Chain {
        fn new(n: usize) -> Self {
            let fleet = Fleet::new("t").unwrap();
            let mut cores: Vec<NodeCore> = (0..n)
                .map(|k| NodeCore::new(NodeOptions::new(fleet, id(k)), 1))
                .collect();
            for (k, c) in cores.iter_mut().enumerate() {
                for j in [k.wrapping_sub(1), k + 1] {
                    if j < n {
                        c.handle(
                            0.0,
                            Incoming::Alive {
                                key_id: id(j).to_string(),
                                present: true,
                            },
                        );
                    }
                }
            }
            Self {
                cores,
                replies: vec![None; n],
                t_s: 0.0,
                commanded: vec![Vec::new(); n],
            }
        }

        fn links(&self, k: usize) -> impl Iterator<Item = usize> + use<> {
            let n = self.cores.len();
            [k.wrapping_sub(1), k + 1].into_iter().filter(move |j| *j < n)
        }

        /// Carries out every output until none is left.
        fn settle(&mut self) {
            loop {
                let mut any = false;
                for k in 0..self.cores.len() {
                    while let Some(out) = self.cores[k].poll_output() {
                        any = true;
                        match out {
                            Output::Command(c) => self.commanded[k].push(c),
                            Output::State(m) => {
                                let bytes = wire::encode_state(m.msg());
                                for j in self.links(k) {
                                    let key_id = m.msg().id.to_string();
                                    self.cores[j].handle(
                                        self.t_s,
                                        Incoming::State {
                                            key_id,
                                            bytes: bytes.clone(),
                                        },
                                    );
                                }
                            }
                            Output::RelayStop(bytes) => {
                                for j in self.links(k) {
                                    let (key_id, bytes) = (id(k).to_string(), bytes.clone());
                                    self.cores[j].handle(self.t_s, Incoming::RelayStop { key_id, bytes });
                                }
                            }
                            Output::QueryFormation => {
                                for j in self.links(k) {
                                    if let Some(bytes) = self.replies[j].clone() {
                                        self.cores[k].handle(self.t_s, Incoming::Formation { bytes });
                                    }
                                }
                            }
                            Output::FormationReply(bytes) => self.replies[k] = Some(bytes),
                            Output::Digest(_) => {}
                        }
                    }
                }
                if !any {
                    return;
                }
            }
        }

        fn tick(&mut self) {
            self.t_s += 0.1;
            for (k, c) in self.cores.iter_mut().enumerate() {
                let cmd = c.tick(self.t_s, Some(Pose::new(k as f64, 0.0, 0.0)));
                self.commanded[k].push(cmd);
            }
            self.settle();
        }
    }

    fn formation(rev: u64, n: usize) -> Vec<u8> {
        wire::encode_formation(&Formation {
            rev,
            objective: crate::control::Objective::Formation,
            offsets_m: (0..n).map(|k| (id(k), Vector2::new(k as f64, 0.0))).collect(),
        })
    }

    fn stop(stop: bool, epoch: Option<u64>) -> Incoming {
        let m = StopMsg {
            stop,
            reason: "test".into(),
            epoch,
        };
        Incoming::Stop {
            bytes: wire::encode_stop(&m),
        }
    }

    #[test]
    fn an_output_is_small_beside_the_state_it_boxes() {
        // Every core keeps a queue of outputs; the state (one a tick) must not size it.
        let (output, state) = (std::mem::size_of::<Output>(), std::mem::size_of::<StateMsg>());
        assert!(3 * output <= state, "output {output} B, state {state} B");
    }

    #[test]
    fn a_stop_heard_at_one_end_stops_the_far_end_at_once_and_a_resume_follows() {
        let mut chain = Chain::new(6);
        chain.tick();
        chain.cores[0].handle(chain.t_s, stop(true, Some(10)));
        chain.settle();
        for (k, c) in chain.cores.iter().enumerate() {
            assert_eq!(
                c.halt(),
                Halt {
                    epoch: 10,
                    stopped: true
                },
                "r{k}"
            );
            assert_eq!(
                chain.commanded[k].last(),
                Some(&Command::still(Mode::Stopped)),
                "r{k} halted before any tick"
            );
        }
        chain.cores[5].handle(chain.t_s, stop(false, Some(11)));
        chain.settle();
        assert!(chain.cores.iter().all(|c| c.halt()
            == Halt {
                epoch: 11,
                stopped: false
            }));
        chain.cores[2].handle(chain.t_s, stop(true, Some(9)));
        chain.settle();
        assert!(
            chain.cores.iter().all(|c| !c.halt().stopped),
            "an older stop is ignored"
        );
        chain.cores[2].handle(chain.t_s, stop(true, None));
        chain.settle();
        let stopped: Vec<bool> = chain.cores.iter().map(|c| c.halt().stopped).collect();
        assert_eq!(
            stopped,
            [false, false, true, false, false, false],
            "a stop without an epoch goes one hop"
        );
    }

    #[test]
    fn a_robot_joining_a_stopped_fleet_learns_the_stop_from_a_state() {
        let mut chain = Chain::new(3);
        chain.cores[0].handle(0.0, stop(true, Some(4)));
        // r1 and r2 miss the relays (say, they were out of range): the states carry it.
        while chain.cores[0].poll_output().is_some() {}
        assert!(!chain.cores[2].halt().stopped);
        chain.tick();
        chain.tick();
        assert!(chain.cores.iter().all(|c| c.halt().stopped));
    }

    #[test]
    fn successive_formations_travel_the_whole_chain() {
        let mut chain = Chain::new(6);
        for rev in [1, 2] {
            chain.cores[0].handle(
                chain.t_s,
                Incoming::Formation {
                    bytes: formation(rev, 6),
                },
            );
            let mut ticks = 0;
            while chain.cores.iter().any(|c| c.controller().formation().rev != rev) {
                chain.tick();
                ticks += 1;
                assert!(
                    ticks <= 6,
                    "rev {rev} after {ticks} ticks: {:?}",
                    chain
                        .cores
                        .iter()
                        .map(|c| c.controller().formation().rev)
                        .collect::<Vec<_>>()
                );
            }
        }
    }

    #[test]
    fn a_late_delete_of_an_old_token_leaves_the_restarted_robot_reachable() {
        let mut chain = Chain::new(2);
        let r1 = id(1).to_string();
        let core = &mut chain.cores[0];
        core.handle(
            0.0,
            Incoming::Alive {
                key_id: r1.clone(),
                present: true,
            },
        );
        core.handle(
            0.0,
            Incoming::Alive {
                key_id: r1.clone(),
                present: false,
            },
        );
        let state = |seq, session| {
            let mut m = wire::decode_state(
                &wire::encode_state(&StateMsg::new(id(1), seq, 0.0, Pose::new(1.0, 0.0, 0.0), Mode::Hold)),
                "r1",
            )
            .unwrap();
            m.session = Some(session);
            m
        };
        let bytes = |m: StateMsg| Incoming::State {
            key_id: "r1".into(),
            bytes: wire::encode_state(&m),
        };
        core.handle(0.1, bytes(state(400, 1)));
        core.handle(0.2, bytes(state(1, 2)));
        assert_eq!(
            core.inbox().total(crate::wire::RejectReason::Replay),
            0,
            "the new session is heard at once"
        );
        core.tick(0.2, Some(Pose::new(0.0, 0.0, 0.0)));
        assert_eq!(core.neighbours(), [id(1)], "one of its two tokens is left");
        core.handle(
            0.3,
            Incoming::Alive {
                key_id: r1,
                present: false,
            },
        );
        core.tick(0.3, Some(Pose::new(0.0, 0.0, 0.0)));
        assert!(core.neighbours().is_empty());
    }
}
