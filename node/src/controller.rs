//! The node-side control tick, the same code in the simulator and on a robot: take the
//! neighbour table and the formation, build the law's inputs, run the law, saturate
//! for the drive, remember the command.

use crate::base::integrate_unicycle_from;
use crate::control::lineage::Lineage;
use crate::control::way_round::{self, WayRoundNews};
use crate::control::{
    Command, DriveLimits, Extent, Facing, Gains, LawInput, LawState, Mode, Neighbour, Objective, Obstacle, Pose,
    command, connectivity, consensus, heading_reference, safety, smoothing, wheels,
};
use crate::id::RobotId;
use crate::neighbours::NeighbourTable;
#[cfg(test)]
use crate::neighbours::Relayed;
use crate::route::{self, Hops};
use crate::slots::{Me, Peer, SlotNews, Slots};
use foldhash::HashMap as FastMap;
use nalgebra::Vector2;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::sync::Arc;

/// A formation to hold: revision, objective and every robot's offset.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Formation {
    /// Revision: a higher one replaces a lower one; an equal or lower one is ignored.
    pub rev: u64,
    /// Formation or heading-only consensus.
    pub objective: Objective,
    /// Offset `o_i` of each robot from the formation's reference point, m, world frame.
    pub offsets_m: BTreeMap<RobotId, Vector2<f64>>,
}

/// A formation with its offsets indexed for lookup and checked once, cheap to clone and
/// share: a simulator hands one to every robot instead of a copy each.
#[derive(Debug, Clone, Default)]
pub struct SharedFormation(Arc<Indexed>);

#[derive(Debug, Default)]
struct Indexed {
    formation: Formation,
    offsets_m: FastMap<RobotId, Vector2<f64>>,
    any_non_finite: bool,
}

impl SharedFormation {
    /// Indexes `formation`.
    pub fn new(formation: Formation) -> Self {
        let offsets_m = formation.offsets_m.iter().map(|(id, o)| (*id, *o)).collect();
        let any_non_finite = formation
            .offsets_m
            .values()
            .any(|o| !(o.x.is_finite() && o.y.is_finite()));
        Self(Arc::new(Indexed {
            formation,
            offsets_m,
            any_non_finite,
        }))
    }

    /// The formation.
    pub fn formation(&self) -> &Formation {
        &self.0.formation
    }

    /// A robot's offset.
    pub fn offset_m(&self, id: &RobotId) -> Option<Vector2<f64>> {
        self.0.offsets_m.get(id).copied()
    }

    /// Whether every offset is finite (a formation with one that is not is refused).
    pub fn is_finite(&self) -> bool {
        !self.0.any_non_finite
    }
}

impl From<Formation> for SharedFormation {
    fn from(formation: Formation) -> Self {
        Self::new(formation)
    }
}

/// How a controller is set up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    /// The law's gains and radii.
    pub gains: Gains,
    /// The drive's wheel base and limit.
    pub drive: DriveLimits,
    /// Control period, s.
    pub period_s: f64,
    /// A neighbour's state older than this is stale, s (default: 3 control periods).
    pub neighbour_timeout_s: f64,
    /// When set, peers farther than this are not neighbours, m.
    pub max_range_m: Option<f64>,
}

impl ControllerConfig {
    /// Defaults for a control period: default gains and drive, timeout of 3 periods.
    pub fn with_period(period_s: f64) -> Self {
        Self {
            gains: Gains::default(),
            drive: DriveLimits::default(),
            period_s,
            neighbour_timeout_s: 3.0 * period_s,
            max_range_m: None,
        }
    }
}

/// How a tick has a peer: heard now and a neighbour, heard now only (a body to avoid),
/// or a neighbour lost lately (a link to keep).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Seen {
    Neighbour,
    Heard,
    LatelyLost,
}

/// One robot's controller.
#[derive(Debug, Clone)]
pub struct Controller {
    id: RobotId,
    tag: u32,
    config: Arc<ControllerConfig>,
    formation: SharedFormation,
    /// This robot's own offset in `formation` (`None`: not in it), kept from when the
    /// formation was applied: a lookup every tick in the fleet's map of offsets was a
    /// cache miss at every step of a large lockstep fleet.
    own_offset_m: Option<Vector2<f64>>,
    /// The formation slot this robot holds and the trade it is in (`crate::slots`),
    /// boxed once it has traded: most robots never do, and it is about 170 bytes.
    slots: Option<Box<Slots>>,
    /// This robot's routes along the fleet (`crate::route`), while its formation is
    /// routed (boxed: most formations are not).
    routes: Option<Box<Routes>>,
    table: NeighbourTable,
    law_state: LawState,
    last: Command,
    own_speeds: SpeedHistory,
    stopped: bool,
    static_obstacles: Vec<Obstacle>,
    sensed_robots: Vec<Obstacle>,
    rejected_obstacles: u64,
    neighbour_count: usize,
    known: Vec<Known>,
}

/// A robot's routes along the fleet for the slot it holds (`crate::route`).
#[derive(Debug, Clone)]
struct Routes {
    /// The formation's revision and the slot they are for.
    rev: u64,
    held: RobotId,
    /// The slot's place in the formation's order.
    index: usize,
    /// The places of the two slots nearest it.
    targets: Vec<usize>,
    /// This robot's hop counts, from its last tick: one a slot.
    hops: Hops,
    /// Whether the robot makes way to its slot while routed.
    headway: route::Headway,
}

impl Routes {
    /// The routes for slot `held` of `formation` (`None`: not one of its slots), before
    /// any count is heard.
    fn new(formation: &Formation, held: RobotId) -> Option<Self> {
        let index = formation.offsets_m.keys().position(|id| *id == held)?;
        let offsets_m: Vec<Vector2<f64>> = formation.offsets_m.values().copied().collect();
        Some(Self {
            rev: formation.rev,
            held,
            index,
            targets: route::nearest_slots(&offsets_m, index),
            hops: Hops::from(vec![route::UNKNOWN; offsets_m.len()]),
            headway: route::Headway::default(),
        })
    }
}

/// What a tick looks up of a neighbour by its id: its formation offset (`None`: not in
/// the formation) and its tag. Kept from one tick to the next in id order, the order
/// the table gives neighbours in, so a tick finds them in one merge: the formation's
/// offsets are a hash map over the whole fleet, and at 100 000 robots in lockstep
/// its lookups, each a cache miss, were the largest single cost of a step (`perf`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Known {
    id: RobotId,
    offset_m: Option<Vector2<f64>>,
    tag: u32,
}

/// The law's inputs as a tick builds them. They live one set per thread, not per robot:
/// a simulator running 100 000 controllers on two threads would otherwise keep 100 000
/// sets of buffers (about 2 kB a robot) that only the tick running now reads.
#[derive(Default)]
struct LawBuffers {
    neighbours: Vec<Neighbour>,
    /// What each of `neighbours` said of the links a way round frees, in their order.
    way_round: Vec<Option<Arc<WayRoundNews>>>,
    /// The hop counts each of `neighbours` sent for this robot's formation, in their
    /// order (`crate::route`).
    hops: Vec<Option<Hops>>,
    /// Peers lost lately ([`NeighbourTable::lately_lost`]), for the links to keep.
    lately: Vec<Neighbour>,
    obstacles: Vec<Obstacle>,
    /// This tick's neighbours as [`Controller`] keeps them.
    known: Vec<Known>,
    /// This tick's neighbours as slot trades see them (filled only where slots trade).
    traders: Vec<Peer>,
}

thread_local! {
    static LAW_BUFFERS: RefCell<LawBuffers> = RefCell::default();
}

impl Controller {
    /// A controller for robot `id`, holding no formation yet (it holds still). Robots
    /// of one process may share their `config` (a simulator's thousands do).
    pub fn new(id: RobotId, config: impl Into<Arc<ControllerConfig>>) -> Self {
        let config = config.into();
        Self {
            id,
            tag: heading_reference::tag_of(id.as_str().as_bytes()),
            table: NeighbourTable::new(config.neighbour_timeout_s, config.max_range_m),
            config,
            formation: SharedFormation::default(),
            own_offset_m: None,
            slots: None,
            routes: None,
            law_state: LawState::default(),
            last: Command::still(Mode::Hold),
            own_speeds: SpeedHistory::default(),
            stopped: false,
            static_obstacles: Vec::new(),
            sensed_robots: Vec::new(),
            rejected_obstacles: 0,
            neighbour_count: 0,
            known: Vec::new(),
        }
    }

    /// This robot's id.
    pub fn id(&self) -> RobotId {
        self.id
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// Applies `formation` if its revision is higher than the one held and every offset
    /// is finite; returns whether it was applied. A new formation restarts the law's
    /// memory (bump timer, avoidance latch), so the fleet drives at the feed-forward peak
    /// again until it has re-formed.
    pub fn apply_formation(&mut self, formation: impl Into<SharedFormation>) -> bool {
        let formation = formation.into();
        if formation.formation().rev <= self.formation.formation().rev || !formation.is_finite() {
            return false;
        }
        self.own_offset_m = match formation.formation().objective {
            Objective::Heading => Some(Vector2::zeros()),
            Objective::Formation => formation.offset_m(&self.id),
        };
        self.formation = formation;
        self.slots = None;
        self.known.clear();
        self.law_state.restart();
        true
    }

    /// The formation held.
    pub fn formation(&self) -> &Formation {
        self.formation.formation()
    }

    /// The formation held, to share with another robot (a simulator's transport
    /// answering a formation query).
    pub fn shared_formation(&self) -> &SharedFormation {
        &self.formation
    }

    /// Stops (the next tick commands zero and holds) or resumes.
    pub fn set_stopped(&mut self, stopped: bool) {
        self.stopped = stopped;
    }

    /// The static obstacles of the environment this robot knows of; any with a
    /// non-finite number is dropped (and counted in [`Controller::rejected_obstacles`]).
    pub fn set_static_obstacles(&mut self, obstacles: Vec<Obstacle>) {
        self.static_obstacles = obstacles;
        let before = self.static_obstacles.len();
        self.static_obstacles.retain(obstacle_is_finite);
        self.rejected_obstacles += (before - self.static_obstacles.len()) as u64;
    }

    /// How many obstacles were dropped for a non-finite number.
    pub fn rejected_obstacles(&self) -> u64 {
        self.rejected_obstacles
    }

    /// Robots an on-board range sensor sees this tick; they count as obstacles beside
    /// the robots heard on the network, until replaced. Any with a non-finite number is
    /// dropped and counted.
    pub fn set_sensed_robots(&mut self, robots: impl IntoIterator<Item = Obstacle>) {
        self.sensed_robots.clear();
        for o in robots {
            if obstacle_is_finite(&o) {
                self.sensed_robots.push(o);
            } else {
                self.rejected_obstacles += 1;
            }
        }
    }

    /// The neighbour table, to read.
    pub fn table(&self) -> &NeighbourTable {
        &self.table
    }

    /// The neighbour table, to feed (from zenoh, or from a simulated graph).
    pub fn table_mut(&mut self) -> &mut NeighbourTable {
        &mut self.table
    }

    /// The last command issued.
    pub fn last_command(&self) -> Command {
        self.last
    }

    /// Whether the last command regulated to the formation (`formation` or `avoid`
    /// mode): the state's law fields are sent only then.
    fn regulating(&self) -> bool {
        matches!(self.last.mode, Mode::Formation | Mode::Avoid)
    }

    /// How far into its feed-forward bump this robot is at `now_s`, s (negative while
    /// its start is ahead; `−bump_delay_s` at the peak with no start), for its state's
    /// `bump` field: while the last command regulated to the formation
    /// (`formation` or `avoid` mode), else `None`.
    pub fn bump_s(&self, now_s: f64) -> Option<f64> {
        self.regulating()
            .then(|| self.law_state.feed_forward.bump_s(now_s, &self.config.gains))
    }

    /// The tag of the robot that set this robot's bump start, for its state's `bori`
    /// field: sent with `bump`.
    pub fn bump_origin(&self) -> Option<u32> {
        self.regulating().then(|| self.law_state.feed_forward.origin(self.tag))
    }

    /// This robot's heading reference, for its state's `href` field (`None` before its
    /// first tick).
    pub fn heading_reference(&self) -> Option<Vector2<f64>> {
        self.law_state.heading_reference
    }

    /// The lineage of this robot's heading reference, for its state's `hlin` field
    /// (`None` before its first tick).
    pub fn heading_lineage(&self) -> Option<Lineage> {
        self.law_state.heading_claim.map(|c| c.lineage)
    }

    /// The fleet's extent as this robot saw it on its last tick, for its state's `ext`
    /// field: while the last command regulated to the formation, else `None`.
    pub fn extent(&self) -> Option<Extent> {
        self.regulating()
            .then_some(self.law_state.extent)
            .flatten()
            .map(|e| e.extent)
    }

    /// This robot's formation reference carried to `now_s`, for its state's `fref`
    /// field: while the last command regulated to the formation, else `None`.
    pub fn formation_reference_m(&self, now_s: f64) -> Option<Vector2<f64>> {
        self.regulating()
            .then_some(self.law_state.formation_reference)
            .flatten()
            .map(|r| r.at(now_s))
    }

    /// The lineage of this robot's formation reference, for its state's `flin` field:
    /// sent with `fref`.
    pub fn formation_lineage(&self) -> Option<Lineage> {
        self.regulating()
            .then_some(self.law_state.formation_claim)
            .flatten()
            .map(|c| c.lineage)
    }

    /// What the robot tells its neighbours of the links a way round frees
    /// (`mesh_node::control::way_round`), while it regulates to the formation and takes
    /// part.
    pub fn way_round_news(&self) -> Option<Arc<WayRoundNews>> {
        self.regulating()
            .then(|| self.law_state.way_round.news().copied().map(Arc::new))
            .flatten()
    }

    /// The robot's hop counts to the holder of each slot (`crate::route`), for its
    /// state's `hops` field: while it regulates to a routed formation.
    pub fn hops(&self) -> Option<Hops> {
        self.regulating()
            .then(|| self.routes.as_ref().map(|r| r.hops.clone()))
            .flatten()
    }

    /// What the robot tells its neighbours of its formation slot (`crate::slots`):
    /// `None` while it holds its own and is in no trade.
    pub fn slot_news(&self) -> Option<Box<SlotNews>> {
        self.slots.as_ref().and_then(|s| s.news()).map(Box::new)
    }

    /// The radio's range, m, when the formation held is routed (`crate::route`): a
    /// formation of at most `route::SLOTS_MAX` slots, on a radio of limited range.
    fn routed(&self) -> Option<f64> {
        let formation = self.formation.formation();
        self.config
            .gains
            .link_range_m
            .filter(|_| formation.objective == Objective::Formation && formation.offsets_m.len() <= route::SLOTS_MAX)
    }

    /// This tick's routes at `now_s`, for a routed formation ([`Self::routed`]) on a
    /// radio of `range_m`: the robot's hop counts from its neighbours' (`heard`, in the
    /// order of `neighbours`), and, when its slot lies farther than twice its reach, the
    /// neighbour it heads for (`route::next_hop`, stuck or not by `route::Headway`).
    fn route(
        &mut self,
        range_m: f64,
        position_m: Vector2<f64>,
        neighbours: &[Neighbour],
        heard: &[Option<Hops>],
        now_s: f64,
    ) -> Option<Vector2<f64>> {
        let gains = &self.config.gains;
        let formation = self.formation.formation();
        let held = self.slots.as_ref().map_or(self.id, |s| s.slot(self.id));
        let mut routes = match self.routes.take() {
            Some(r) if r.rev == formation.rev && r.held == held => r,
            _ => Box::new(Routes::new(formation, held)?),
        };
        routes.hops = route::update(routes.hops.len(), routes.index, heard.iter().flatten().map(|h| &h[..]));
        let reach_m = range_m - gains.link_margin_m;
        let reference_m = self.law_state.formation_reference.map(|r| r.point_m);
        let slot_m = reference_m.zip(self.held_offset_m()).map(|(r, o)| r + o);
        let error_m = self.slot_error_m(position_m);
        let routed = error_m > 2.0 * reach_m;
        let detour_hops = routes
            .headway
            .stuck(error_m, routed, now_s)
            .then(|| route::detour_hops(error_m, reach_m));
        let next_m = slot_m.filter(|_| routed).and_then(|slot_m| {
            let with_counts = neighbours
                .iter()
                .zip(heard)
                .filter_map(|(n, h)| Some((&h.as_ref()?[..], n.pose.position_m)));
            route::next_hop(&routes.hops, &routes.targets, slot_m, with_counts, detour_hops)
        });
        self.routes = Some(routes);
        next_m
    }

    /// How far a robot at `position_m` is from the slot this one holds, m, by its
    /// formation reference (0 without a slot or a reference).
    fn slot_error_m(&self, position_m: Vector2<f64>) -> f64 {
        let reference_m = self.law_state.formation_reference.map(|r| r.point_m);
        self.held_offset_m().map_or(0.0, |o| {
            way_round::slot_error_m(consensus::virtual_position(position_m, o), reference_m)
        })
    }

    /// The offset this robot regulates to: that of the slot it holds (`None`: not in the
    /// formation held).
    pub fn held_offset_m(&self) -> Option<Vector2<f64>> {
        match self.slots.as_ref().and_then(|s| s.held()) {
            None => self.own_offset_m,
            Some(slot) => self.formation.offset_m(&slot),
        }
    }

    /// The tag of the robot this one is trading slots with, if any.
    fn trading_with(&self) -> Option<u32> {
        self.slots.as_ref().and_then(|s| s.partner())
    }

    /// How many neighbours the last tick used.
    pub fn neighbour_count(&self) -> usize {
        self.neighbour_count
    }

    /// One control tick at `now_s` with the robot's pose: returns the command to hold
    /// for one period, already saturated for the drive.
    ///
    /// **Decision (beyond the design page):** a neighbour's pose enters the law carried
    /// forward from when its state was heard to now, at the speeds that state says it
    /// commanded (they hold until its next tick). Taken as heard, states are on average
    /// half a control period old; at the feed-forward peak (0.37 m/s) that puts the
    /// reference about 2 cm behind, as large as `ε_tol`, and a fleet in real time (the
    /// zenoh mesh, not lockstep) never settled: it drove on at the peak for as long as it
    /// ran. And a neighbour's speed is compared with this robot's own when the state was
    /// heard (`mesh_node::control::Neighbour::own_speed_when_heard_mps`).
    pub fn step(&mut self, now_s: f64, pose: Pose) -> Command {
        self.step_facing(now_s, Facing::new(pose))
    }

    /// [`step`](Self::step) with the pose's heading unit vector worked out by the
    /// caller, which needs it too (the node core, for the state it sends).
    pub fn step_facing(&mut self, now_s: f64, facing: Facing) -> Command {
        LAW_BUFFERS.with_borrow_mut(|buffers| self.step_into(now_s, facing, buffers))
    }

    fn step_into(&mut self, now_s: f64, facing: Facing, buffers: &mut LawBuffers) -> Command {
        let pose = facing.pose;
        self.table.prune(now_s);
        let gains = &self.config.gains;
        let LawBuffers {
            neighbours,
            way_round,
            hops,
            lately: lately_lost,
            obstacles,
            known,
            traders,
        } = buffers;
        neighbours.clear();
        way_round.clear();
        hops.clear();
        lately_lost.clear();
        obstacles.clear();
        known.clear();
        traders.clear();
        let trading = gains.trade_slots && self.formation.formation().objective == Objective::Formation;
        let routing = self.routed();
        let rev = self.formation.formation().rev;
        let mut kept = self.known.iter().peekable();
        self.own_speeds.forget_before(now_s - self.config.neighbour_timeout_s);
        // Peers lost lately matter only to the links kept on a radio of limited range.
        let lately = self
            .table
            .lately_lost(now_s, gains.link_memory_s, pose.position_m)
            .take(if gains.link_range_m.is_some() { usize::MAX } else { 0 });
        let sensing_m = gains.sensing_radius_m;
        // One pass over the heard peers: each is a body to avoid when in sensing range
        // and, when a neighbour, one to carry forward, both from its heading's unit
        // vector, worked out once for its state (`PeerState::heading_unit`). Peers lost
        // lately come after, as neighbours only.
        for (seen, heard) in self
            .table
            .heard_and_whether_neighbour(now_s, pose.position_m)
            .map(|(h, neighbour)| (if neighbour { Seen::Neighbour } else { Seen::Heard }, h))
            .chain(lately.map(|h| (Seen::LatelyLost, h)))
        {
            let (id, s, heard_at_s) = (heard.id, heard.state, heard.heard_at_s);
            let sensed =
                seen != Seen::LatelyLost && id != self.id && (s.pose.position_m - pose.position_m).norm() <= sensing_m;
            if seen == Seen::Heard && !sensed {
                // Neither a body in range nor a neighbour: its heading is not needed.
                continue;
            }
            let heading_unit = s.heading_unit;
            if sensed {
                obstacles.push(
                    Obstacle::robot(s.pose.position_m, heading_unit * s.commanded_speed_mps)
                        .said_avoiding(s.mode == Mode::Avoid),
                );
            }
            let into_lately = match seen {
                Seen::Neighbour => false,
                Seen::Heard => continue,
                Seen::LatelyLost => true,
            };
            let looked_up = || Known {
                id,
                offset_m: self.formation.offset_m(&id),
                tag: heading_reference::tag_of(id.as_str().as_bytes()),
            };
            let found = if into_lately {
                looked_up()
            } else {
                while kept.next_if(|k| k.id < id).is_some() {}
                let found = kept.next_if(|k| k.id == id).copied().unwrap_or_else(looked_up);
                known.push(found);
                found
            };
            let offset_m = match (
                self.formation.formation().objective,
                heard.relayed.slots.and_then(|n| n.slot),
            ) {
                (Objective::Heading, _) => Some(Vector2::zeros()),
                (Objective::Formation, None) => found.offset_m,
                (Objective::Formation, Some(slot)) => self.formation.offset_m(&slot),
            };
            if let Some(offset_m) = offset_m {
                let tag = found.tag;
                // Carried forward to now at the speeds it commanded (see `step`).
                let age_s = (now_s - heard_at_s).max(0.0);
                let carried = |dt_s: f64| {
                    let mut pose = s.pose;
                    integrate_unicycle_from(
                        &mut pose,
                        heading_unit,
                        s.commanded_speed_mps,
                        s.commanded_turn_radps,
                        dt_s,
                    );
                    pose
                };
                let pose_now = carried(age_s);
                let period_s = self.config.period_s;
                // Only the links kept on a radio of limited range read it.
                let stopped_position_m = if age_s > period_s && s.mode == Mode::Avoid && gains.link_range_m.is_some() {
                    carried(period_s).position_m
                } else {
                    pose_now.position_m
                };
                let n = Neighbour {
                    pose: pose_now,
                    stopped_position_m,
                    offset_m,
                    commanded_speed_mps: s.commanded_speed_mps,
                    own_speed_when_heard_mps: self.own_speeds.at(heard_at_s).unwrap_or(self.last.v_mps),
                    bump_started_s: s.bump_s.map(|b| heard_at_s - b),
                    bump_origin: s.bump_origin.unwrap_or(tag),
                    tag,
                    heading_reference: s.heading_reference.unwrap_or(heading_unit),
                    heading_lineage: s.heading_lineage,
                    extent: s.extent,
                    formation_reference_m: s.formation_reference_m,
                    formation_lineage: s.formation_lineage,
                    age_s,
                };
                match into_lately {
                    false => {
                        if trading {
                            traders.push(Peer {
                                tag,
                                id,
                                position_m: pose_now.position_m,
                                news: heard.relayed.slots.copied().unwrap_or_default(),
                                error_m: way_round::error_m(&n),
                            });
                        }
                        neighbours.push(n);
                        way_round.push(heard.relayed.way_round.cloned());
                        if routing.is_some() {
                            hops.push(heard.relayed.hops.filter(|_| s.formation_rev == rev).cloned());
                        }
                    }
                    true => lately_lost.push(n),
                }
            }
        }
        obstacles.extend_from_slice(&self.sensed_robots);
        obstacles.extend_from_slice(&self.static_obstacles);
        self.neighbour_count = neighbours.len();
        if *known != self.known {
            self.known.clone_from(known);
        }
        if trading && !self.stopped {
            let me = Me {
                tag: self.tag,
                id: self.id,
                position_m: pose.position_m,
                reach_m: gains.link_range_m.map_or(f64::INFINITY, |r| r - gains.link_margin_m),
                error_m: self.slot_error_m(pose.position_m),
            };
            let formation = &self.formation;
            (self.slots.get_or_insert_default()).step(me, traders, |slot| formation.offset_m(&slot), now_s);
        }
        let own_offset_m = self.held_offset_m();
        // Routes only for a robot the law drives: a stopped or holding one sends no counts
        // (`Self::hops`), and its next counts come from its neighbours' alone.
        let route_m = match routing {
            Some(range_m) if !self.stopped && own_offset_m.is_some() => {
                self.route(range_m, pose.position_m, neighbours, hops, now_s)
            }
            Some(_) => None,
            None => {
                self.routes = None;
                None
            }
        };
        let gains = &self.config.gains;
        let buffers = &*buffers;

        let cmd = match (self.stopped, own_offset_m) {
            (true, _) => {
                self.law_state.restart();
                Command::still(Mode::Stopped)
            }
            (false, None) => self.smooth(&facing, Command::still(Mode::Hold), buffers),
            (false, Some(offset_m)) => {
                let input = LawInput {
                    facing,
                    offset_m,
                    tag: self.tag,
                    neighbours: &buffers.neighbours,
                    way_round: &buffers.way_round,
                    lately: &buffers.lately,
                    obstacles: &buffers.obstacles,
                    objective: self.formation.formation().objective,
                    speed_mps: self.last.v_mps,
                    t_s: now_s,
                    period_s: self.config.period_s,
                    held: self.trading_with(),
                    route_m,
                };
                let target = wheels::saturate(command(&input, &mut self.law_state, gains), &self.config.drive);
                self.smooth(&facing, target, buffers)
            }
        };
        self.last = cmd;
        self.own_speeds.push(now_s, cmd.v_mps);
        cmd
    }
}

impl Controller {
    /// `target` as the drive may follow it from the last command: within the
    /// acceleration limits (`mesh_node::control::smoothing`), saturated, and braked at
    /// once where the safety layer (or a needed link, `mesh_node::control::connectivity`)
    /// allows less speed for it.
    fn smooth(&self, facing: &Facing, target: Command, buffers: &LawBuffers) -> Command {
        let (drive, gains, period_s) = (&self.config.drive, &self.config.gains, self.config.period_s);
        let mut c = wheels::saturate(smoothing::limit_rate(&self.last, &target, drive, period_s), drive);
        c.v_mps = safety::limit_speed(facing, c.v_mps, c.w_radps, &buffers.obstacles, gains, period_s);
        let position_m = facing.pose.position_m;
        let drift_mps = self.law_state.drift_mps();
        // How far it is from its slot, by the reference the law left on this tick.
        let own_error_m = self.slot_error_m(position_m);
        let links = connectivity::Links::new(
            self.tag,
            position_m,
            own_error_m,
            &buffers.neighbours,
            &buffers.lately,
            gains,
            period_s,
        )
        .witnesses_not_freed(&buffers.way_round)
        .released(self.law_state.way_round.released())
        .held(self.trading_with());
        let needed = connectivity::needed_links(position_m, drift_mps, &links, gains, period_s);
        c.v_mps = connectivity::limit_speed(facing, c.v_mps, c.w_radps, &needed, gains, period_s);
        c
    }
}

/// The linear speeds this robot commanded over the last neighbour timeout, each with the
/// time it was issued, so a neighbour's speed is compared with the robot's own at the
/// time the neighbour's state was heard ([`crate::control::Neighbour`]).
#[derive(Debug, Clone, Default)]
struct SpeedHistory {
    issued: std::collections::VecDeque<(f64, f64)>,
}

impl SpeedHistory {
    fn push(&mut self, t_s: f64, v_mps: f64) {
        self.issued.push_back((t_s, v_mps));
    }

    /// Drops what no state heard since `t_s` can need: every command but the last one
    /// issued at or before `t_s`.
    fn forget_before(&mut self, t_s: f64) {
        while self.issued.get(1).is_some_and(|(t, _)| *t <= t_s) {
            self.issued.pop_front();
        }
    }

    /// The speed in force at `t_s`: the last one issued at or before it.
    fn at(&self, t_s: f64) -> Option<f64> {
        self.issued.iter().rev().find(|(t, _)| *t <= t_s).map(|(_, v)| *v)
    }
}

fn obstacle_is_finite(o: &Obstacle) -> bool {
    [
        o.centre_m.x,
        o.centre_m.y,
        o.radius_m,
        o.velocity_mps.x,
        o.velocity_mps.y,
    ]
    .iter()
    .all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::PeerState;

    fn id(s: &str) -> RobotId {
        RobotId::new(s).unwrap()
    }

    fn formation(rev: u64) -> Formation {
        Formation {
            rev,
            objective: Objective::Formation,
            offsets_m: [(id("a"), Vector2::new(0.0, 0.0)), (id("b"), Vector2::new(1.0, 0.0))]
                .into_iter()
                .collect(),
        }
    }

    #[test]
    fn higher_revision_wins() {
        let mut c = Controller::new(id("a"), ControllerConfig::with_period(0.1));
        assert!(c.apply_formation(formation(2)));
        assert!(!c.apply_formation(formation(2)));
        assert!(!c.apply_formation(formation(1)));
        assert!(c.apply_formation(formation(3)));
        assert_eq!(c.formation().rev, 3);
    }

    #[test]
    fn far_from_its_slot_on_a_short_radio_it_heads_for_the_neighbour_nearer_its_slots_holders() {
        // `a`'s slot lies metres ahead along +x; `b` stands ahead to its left and `c` to
        // its right, within the radio's 3 m but beyond the 2 m it senses bodies in (no
        // avoidance). `d` and `e` hold the two slots nearest `a`'s.
        let offsets_m = [
            ("a", Vector2::new(20.0, 0.0)),
            ("b", Vector2::new(1.5, 1.5)),
            ("c", Vector2::new(1.5, -1.5)),
            ("d", Vector2::new(19.0, 0.0)),
            ("e", Vector2::new(19.0, 1.0)),
        ];
        let turn = |b_hops: [u8; 5], c_hops: [u8; 5], link_range_m: Option<f64>| {
            let mut config = ControllerConfig::with_period(0.1);
            config.gains.link_range_m = link_range_m;
            let mut c = Controller::new(id("a"), config);
            c.apply_formation(Formation {
                rev: 1,
                objective: Objective::Formation,
                offsets_m: offsets_m.iter().map(|(n, o)| (id(n), *o)).collect(),
            });
            let mut w_radps = 0.0;
            for k in 0..2 {
                let t_s = f64::from(k) * 0.1;
                for (name, y_m, hops) in [("b", 1.5, b_hops), ("c", -1.5, c_hops)] {
                    let peer = PeerState {
                        pose: Pose::new(1.5, y_m, 0.0),
                        ..PeerState::standing_at(1.5)
                    };
                    let hops = Hops::from(&hops[..]);
                    let relayed = Relayed {
                        hops: Some(&hops),
                        ..Relayed::default()
                    };
                    c.table_mut().record(id(name), peer, relayed, t_s);
                }
                c.table_mut().set_reachable_exactly(&[id("b"), id("c")]);
                w_radps = c.step(t_s, Pose::new(0.0, 0.0, 0.0)).w_radps;
            }
            (w_radps, c.hops())
        };
        // In the formation's order (a, b, c, d, e): `b` is 2 hops from `d`, `c` 3.
        let (b_nearer, c_nearer) = ([1, 0, 1, 2, 3], [1, 1, 0, 3, 3]);
        let (w_radps, hops) = turn(b_nearer, c_nearer, Some(3.0));
        assert!(w_radps > 0.1, "to `b`, on its left: {w_radps}");
        assert_eq!(
            hops.as_deref(),
            Some(&[0, 1, 1, 3, 4][..]),
            "one more than the fewest heard"
        );
        let (w_radps, _) = turn(c_nearer, b_nearer, Some(3.0));
        assert!(w_radps < -0.1, "to `c`, on its right: {w_radps}");
        // Without a link range nothing is routed: straight ahead at the slot.
        let (w_radps, hops) = turn(b_nearer, c_nearer, None);
        assert!(w_radps.abs() < 1e-9 && hops.is_none(), "{w_radps} {hops:?}");
    }

    #[test]
    fn drives_with_a_neighbour_and_stops_on_command() {
        let mut c = Controller::new(id("a"), ControllerConfig::with_period(0.1));
        c.apply_formation(formation(1));
        let peer = PeerState::standing_at(4.0);
        c.table_mut().record(id("b"), peer, Relayed::default(), 0.0);
        c.table_mut().set_reachable(id("b"), true);
        let cmd = c.step(0.0, Pose::new(0.0, 0.0, 0.0));
        assert_eq!(cmd.mode, Mode::Formation);
        assert!(cmd.v_mps > 0.0);
        assert!(cmd.v_mps <= c.config().drive.max_wheel_speed_mps + 1e-12, "saturated");
        c.set_stopped(true);
        assert_eq!(c.step(0.1, Pose::new(0.0, 0.0, 0.0)), Command::still(Mode::Stopped));
        c.set_stopped(false);
        assert_eq!(c.step(0.2, Pose::new(0.0, 0.0, 0.0)).mode, Mode::Formation);
    }

    #[test]
    fn neighbours_kept_from_the_last_tick_follow_peers_and_formations() {
        let mut c = Controller::new(id("a"), ControllerConfig::with_period(0.1));
        c.apply_formation(formation(1));
        let mut t_s = 0.0;
        let mut tick_with = |c: &mut Controller, peers: &[&str]| {
            for (k, p) in peers.iter().enumerate() {
                c.table_mut()
                    .record(id(p), PeerState::standing_at(2.0 + k as f64), Relayed::default(), t_s);
            }
            c.table_mut()
                .set_reachable_exactly(&peers.iter().map(|p| id(p)).collect::<Vec<_>>());
            c.step(t_s, Pose::new(0.0, 0.0, 0.0));
            t_s += 0.1;
            c.neighbour_count()
        };
        // Of the peers, only those in the formation are the law's neighbours: "c" is
        // not in formation 1, and a peer that comes between two kept ones is found.
        assert_eq!(tick_with(&mut c, &["b"]), 1);
        assert_eq!(tick_with(&mut c, &["b", "c"]), 1);
        let with_c = |rev| Formation {
            offsets_m: [
                (id("a"), Vector2::zeros()),
                (id("b"), Vector2::new(1.0, 0.0)),
                (id("c"), Vector2::new(0.0, 1.0)),
            ]
            .into_iter()
            .collect(),
            ..formation(rev)
        };
        assert!(c.apply_formation(with_c(2)));
        assert_eq!(tick_with(&mut c, &["b", "c"]), 2, "a new formation's offsets");
        assert_eq!(tick_with(&mut c, &["a0", "b", "bb", "c"]), 2);
        assert!(c.apply_formation(formation(3)));
        assert_eq!(tick_with(&mut c, &["b", "c"]), 1, "c left the formation");
    }

    #[test]
    fn non_finite_obstacles_and_offsets_are_refused() {
        let mut c = Controller::new(id("a"), ControllerConfig::with_period(0.1));
        let mut bad = formation(1);
        bad.offsets_m.insert(id("b"), Vector2::new(f64::NAN, 0.0));
        assert!(!c.apply_formation(bad));
        c.set_static_obstacles(vec![Obstacle::circle(Vector2::new(1.0, 0.0), f64::NAN)]);
        c.set_sensed_robots([Obstacle::robot(Vector2::new(f64::INFINITY, 0.0), Vector2::zeros())]);
        assert_eq!(c.rejected_obstacles(), 2);
    }

    #[test]
    fn a_robot_outside_the_formation_holds() {
        let mut c = Controller::new(id("z"), ControllerConfig::with_period(0.1));
        c.apply_formation(formation(1));
        assert_eq!(c.step(0.0, Pose::new(0.0, 0.0, 0.0)), Command::still(Mode::Hold));
    }

    #[test]
    fn the_bump_says_where_it_is_and_follows_a_neighbour_that_started_later() {
        let mut c = Controller::new(id("a"), ControllerConfig::with_period(0.1));
        c.apply_formation(formation(1));
        c.table_mut().set_reachable(id("b"), true);
        let me = Pose::new(0.0, 0.0, 0.0);
        let b = |bump_s| PeerState {
            bump_s,
            ..PeerState::standing_at(1.0)
        };
        assert_eq!(c.bump_s(0.0), None, "nothing commanded yet");
        let delay_s = c.config().gains.bump_delay_s;
        // Hears b's state at `heard_s`, steps, and says when its own bump started.
        let mut start_after = |bump_s, heard_s: f64| {
            c.table_mut().record(id("b"), b(bump_s), Relayed::default(), heard_s);
            c.step(heard_s, me);
            heard_s - c.bump_s(heard_s).unwrap()
        };
        assert_eq!(
            start_after(None, 0.0),
            delay_s,
            "formed and agreeing: the bump is set for bump_delay_s later"
        );
        assert_eq!(
            start_after(None, 1.0),
            delay_s,
            "a neighbour that does not say holds nothing"
        );
        let started_s = start_after(Some(-2.0), 1.5);
        assert!(
            (started_s - 3.5).abs() < 1e-12,
            "heard at 1.5 s, starting 2 s later: {started_s}"
        );
        assert_eq!(start_after(Some(0.2), 1.6), 3.5, "an earlier start changes nothing");
        assert_eq!(
            start_after(Some(-delay_s), 2.0),
            2.0 + delay_s,
            "one at the peak with no start holds this robot bump_delay_s after it was heard"
        );
        c.set_stopped(true);
        c.step(2.1, me);
        assert_eq!(c.bump_s(2.1), None, "stopped: not regulating to the formation");
    }

    #[test]
    fn a_neighbour_speed_is_read_against_the_speed_in_force_when_it_was_heard() {
        let mut h = SpeedHistory::default();
        assert_eq!(h.at(1.0), None);
        for (t, v) in [(0.0, 0.3), (0.1, 0.2), (0.2, 0.1), (0.3, 0.0)] {
            h.push(t, v);
        }
        assert_eq!(h.at(0.15), Some(0.2));
        assert_eq!(h.at(0.2), Some(0.1), "issued at that instant");
        assert_eq!(h.at(5.0), Some(0.0));
        h.forget_before(0.25);
        assert_eq!(h.at(0.25), Some(0.1), "the command in force at the cut is kept");
        assert_eq!(h.at(0.05), None);
        assert_eq!(h.issued.len(), 2);
    }
}
