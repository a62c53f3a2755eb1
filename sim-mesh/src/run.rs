//! The lockstep runner: every robot's [`NodeCore`], the same core a robot on zenoh runs,
//! ticks on one simulated clock, with the graph source in place of the network.
//!
//! Each control tick at `t = k·T`:
//! 1. formations due by `t` are handed to the cores the operator reaches (revision =
//!    position in the file, from 1; every core unless the scenario's `operator_reach`
//!    names some), as an operator's command would be;
//! 2. the fleet metrics are sampled on the true poses;
//! 3. each core gets the graph's links as reachability, and its range sensor sees every
//!    robot within the sensing radius `R` (true positions), as obstacles only;
//! 4. every core takes the states of the previous tick (below), then ticks with its
//!    measured pose (plus seeded noise) and publishes its state (all from the same
//!    snapshot, so the robots' order does not matter);
//! 5. which states get through to the cores linked to their senders is drawn (each
//!    lost with the radio's loss probability);
//! 6. the commands are held for `T` while the unicycles are integrated in steps of
//!    `dt`, checking separation and collisions at every step where they could change
//!    (each body moves at most its speed times the time since the last check).
//!
//! The states of tick `t` are delivered, stamped `t`, at the start of step 4 of the
//! next tick, as typed messages or, with [`Delivery::Encoded`], encoded and decoded by
//! the real codec: each core takes its own and ticks at once, so that its data is read
//! from memory once a tick, not twice. A core that asks for a formation (it heard of
//! a newer one) gets the newest its links hold before it ticks; where formations are
//! handed out (step 1) and on the last tick, the states are delivered before step 1.
//! Every core sees the same calls in the same order as if the states were delivered
//! at the end of their own tick.

use crate::graph::GraphSource;
use crate::metrics::RunMetrics;
use crate::report::Report;
use crate::scenario::{Graph, Scenario};
use crate::workers::Workers;
use mesh_node::base::integrate_unicycle as integrate;
use mesh_node::control::{Command, Mode, Obstacle};
use mesh_node::controller::{ControllerConfig, Formation, SharedFormation};
use mesh_node::core::{NodeCore, NodeOptions, Output, TypedState};
use mesh_node::fleet::FormationView;
use mesh_node::keys::Fleet;
use mesh_node::mesh::Incoming;
use mesh_node::spatial::Grid;
use mesh_node::{Pose, RobotId};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::cell::RefCell;
use std::sync::Arc;

/// An observer's failure (e.g. the trace file could not be written); it ends the run.
pub type ObserverError = Box<dyn std::error::Error + Send + Sync>;

/// What one control tick looked like, for traces and viewers.
pub type TickView<'a> = mesh_node::fleet::FleetView<'a>;

/// Something that watches a run tick by tick.
pub trait TickObserver {
    /// Called once per control tick, after the controllers stepped.
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError>;

    /// Called once at the end with the final state (time = the run's duration, the
    /// poses the report gives, the last commands).
    fn on_finish(&mut self, _view: &TickView<'_>) -> Result<(), ObserverError> {
        Ok(())
    }
}

/// An observer that watches nothing.
pub struct NoObserver;

impl TickObserver for NoObserver {
    fn on_tick(&mut self, _: &TickView<'_>) -> Result<(), ObserverError> {
        Ok(())
    }
}

/// How the simulated transport hands states to the cores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Delivery {
    /// As typed messages (fast).
    #[default]
    Typed,
    /// Encoded by the sender and decoded, checked and ordered by the receiver's inbox,
    /// as on zenoh.
    Encoded,
}

/// How a lockstep run is carried out (none of it changes the report).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunOptions {
    /// How states cross the simulated transport.
    pub delivery: Delivery,
    /// Threads that tick the cores and deliver their states: each takes a contiguous
    /// share of the robots; everything random is drawn on the calling thread, in the
    /// order one thread would draw it, so the report is the same for any count.
    pub threads: usize,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            delivery: Delivery::Typed,
            threads: 1,
        }
    }
}

/// What one robot's core put out on a tick. Two sets are kept, this tick's and the last
/// one's, whose states are delivered at the start of this tick.
#[derive(Clone)]
struct Outbox {
    command: Command,
    state: Option<TypedState>,
    encoded: Vec<u8>,
    /// The core asked for a formation on its tick.
    asking: bool,
    /// The states delivered to it made the core ask for a formation.
    asked: bool,
}

/// A core's scratch space for one tick, one per thread (only the tick running reads
/// it), reused from tick to tick so that a tick allocates nothing.
#[derive(Default)]
struct TickScratch {
    link_ids: Vec<RobotId>,
    sensed: Vec<Obstacle>,
}

thread_local! {
    static SCRATCH: RefCell<TickScratch> = RefCell::default();
}

/// What every core's tick reads besides its own core.
struct TickInputs<'a> {
    t_s: f64,
    ids: &'a [RobotId],
    heard_over: &'a [Vec<usize>],
    grid: &'a Grid,
    positions: &'a [Vector2<f64>],
    bodies: &'a [Obstacle],
    measured: &'a [Pose],
    sensing_radius_m: f64,
    delivery: Delivery,
}

impl TickInputs<'_> {
    /// Core `i`'s tick: its links heard over as reachability, the robots its range
    /// sensor sees, its measured pose; its command and state into `out`.
    fn tick(&self, i: usize, c: &mut NodeCore, out: &mut Outbox) {
        SCRATCH.with_borrow_mut(|scratch| {
            scratch.link_ids.clear();
            scratch.link_ids.extend(self.heard_over[i].iter().map(|&j| self.ids[j]));
            c.set_reachable_exactly(&scratch.link_ids);
            let sensed = &mut scratch.sensed;
            self.grid
                .for_each_within(self.positions, self.positions[i], self.sensing_radius_m, |j, _| {
                    if j != i {
                        sensed.push(self.bodies[j]);
                    }
                });
            c.set_sensed_robots(sensed.drain(..));
        });
        out.command = c.tick(self.t_s, Some(self.measured[i]));
        out.state = None;
        out.asking = false;
        while let Some(o) = c.poll_output() {
            match o {
                Output::State(m) => {
                    if self.delivery == Delivery::Encoded {
                        out.encoded = mesh_node::wire::encode_state(m.msg());
                    }
                    out.state = Some(*m);
                }
                Output::QueryFormation => out.asking = true,
                // No operator stops in a scenario, no one reads digests.
                _ => {}
            }
        }
    }
}

/// The states of the tick at `t_s`, on their way: which of them the radio let through
/// to whom (`kept`, from `kept_from[i]` on for robot `i`'s links in `heard_over`).
struct InFlight<'a> {
    t_s: f64,
    sent: &'a [Outbox],
    heard_over: &'a [Vec<usize>],
    kept: &'a [bool],
    kept_from: &'a [usize],
    ids: &'a [RobotId],
    delivery: Delivery,
}

impl InFlight<'_> {
    /// Hands core `i` the states its links carried; whether it then asks for a
    /// formation.
    fn deliver(&self, i: usize, c: &mut NodeCore) -> bool {
        let links = &self.heard_over[i];
        for (&j, _) in links.iter().zip(&self.kept[self.kept_from[i]..]).filter(|(_, k)| **k) {
            let Some(m) = &self.sent[j].state else { continue };
            match self.delivery {
                Delivery::Typed => c.handle_state(self.t_s, m),
                Delivery::Encoded => c.handle(
                    self.t_s,
                    Incoming::State {
                        key_id: self.ids[j].to_string(),
                        bytes: self.sent[j].encoded.clone(),
                    },
                ),
            }
        }
        let mut asked = false;
        while let Some(o) = c.poll_output() {
            asked |= o == Output::QueryFormation;
        }
        asked
    }

    /// Whether core `i` asks for a formation: on its last tick, or on the states just
    /// delivered to it (`asked`).
    fn asks(&self, i: usize, asked: bool) -> bool {
        self.sent[i].asking || asked
    }

    /// Answers, in robot order, every core that asks for a formation (`asked`: on the
    /// states just delivered) with the newest its links hold.
    fn answer(&self, cores: &mut [NodeCore], asked: impl Fn(usize) -> bool) {
        for i in (0..cores.len()).filter(|&i| self.asks(i, asked(i))) {
            let newest = self.heard_over[i]
                .iter()
                .map(|&j| cores[j].controller().shared_formation())
                .max_by_key(|f| f.formation().rev)
                .cloned();
            if let Some(f) = newest {
                cores[i].apply_formation(self.t_s, f, None);
                while cores[i].poll_output().is_some() {}
            }
        }
    }
}

/// Runs `scenario` to its end in lockstep, typed messages on one thread, and reports.
pub fn run(scenario: &Scenario, observer: &mut dyn TickObserver) -> Result<Report, ObserverError> {
    run_with(scenario, observer, RunOptions::default())
}

/// Runs `scenario` to its end in lockstep as `options` say.
pub fn run_with(
    scenario: &Scenario,
    observer: &mut dyn TickObserver,
    options: RunOptions,
) -> Result<Report, ObserverError> {
    let RunOptions { delivery, threads } = options;
    let n = scenario.robots.len();
    let period_s = scenario.control_period_s;
    let ticks = ((scenario.duration_s / period_s).round() as u64).max(1);
    let substeps = ((period_s / scenario.integration_step_s).round() as usize).max(1);
    let dt_s = period_s / substeps as f64;
    let gains = scenario.gains;
    let contact_m = 2.0 * gains.body_radius_m;
    let loss_probability = match scenario.graph {
        Graph::Radio { loss_probability, .. } => loss_probability,
        _ => 0.0,
    };
    let workers = Workers::new(threads, n).map_err(|e| Box::new(e) as ObserverError)?;
    let mut rng = ChaCha8Rng::seed_from_u64(scenario.seed);
    let position_noise = Normal::new(0.0, scenario.position_stddev_m).ok();
    let heading_noise = Normal::new(0.0, scenario.heading_stddev_rad).ok();

    // One configuration for every robot: each tick reads it, and at 100 000 robots
    // copies of it would each be read from memory.
    let config = Arc::new(ControllerConfig {
        gains,
        drive: scenario.drive,
        ..ControllerConfig::with_period(period_s)
    });
    let statics: Vec<Obstacle> = scenario
        .obstacles
        .iter()
        .map(|(c, r)| Obstacle::circle(*c, *r))
        .collect();
    let ids: Vec<RobotId> = scenario.robots.iter().map(|r| r.id).collect();
    let fleet = Fleet::new("lockstep").map_err(|e| Box::new(e) as ObserverError)?;
    let mut cores: Vec<NodeCore> = ids
        .iter()
        .map(|id| {
            let options = NodeOptions {
                controller: Arc::clone(&config),
                digest: false,
                event_history: 0,
                ..NodeOptions::new(fleet, *id)
            };
            let mut c = NodeCore::new(options, 1);
            c.set_static_obstacles(statics.clone());
            c
        })
        .collect();
    let mut poses: Vec<Pose> = scenario
        .robots
        .iter()
        .map(|r| Pose::new(r.start_m.x, r.start_m.y, r.start_heading_rad))
        .collect();
    let mut positions: Vec<Vector2<f64>> = poses.iter().map(|p| p.position_m).collect();
    let mut measured = poses.clone();
    let mut commands = vec![Command::still(Mode::Hold); n];
    let mut graph = GraphSource::new(&scenario.graph, n);
    let mut grid = Grid::default();
    let outbox = Outbox {
        command: Command::still(Mode::Hold),
        state: None,
        encoded: Vec::new(),
        asking: false,
        asked: false,
    };
    // This tick's outboxes and the last tick's, whose states are on their way.
    let (mut outboxes, mut sent) = (vec![outbox.clone(); n], vec![outbox; n]);
    // The tick whose states in `sent` are still to be delivered.
    let mut in_flight_t_s: Option<f64> = None;
    // The links the last states came over: a robot's neighbours on a tick are those it
    // heard over them, as in the discrete-time model, where tick t + 1 uses the states of
    // tick t over the graph of tick t. (Gating them by the next tick's graph as well kept
    // only the links two consecutive graphs share: on a sequence switched every tick
    // whose graphs share none, no robot ever had a neighbour.)
    let mut heard_over: Vec<Vec<usize>> = vec![Vec::new(); n];
    // Each robot's body as the others' range sensors show it.
    let mut bodies: Vec<Obstacle> = Vec::with_capacity(n);
    let (mut kept, mut kept_from) = (Vec::<bool>::new(), Vec::<usize>::with_capacity(n + 1));

    let mut next_formation = 0usize;
    // Where slots trade, the offset each robot holds now (`mesh_node::slots`), by index.
    let mut held_offsets_m: Vec<Vector2<f64>> = Vec::new();
    let mut metrics = RunMetrics::new(contact_m);
    grid.rebuild(&positions, gains.sensing_radius_m);
    metrics.separation(&positions, &grid);

    for k in 0..=ticks {
        let t_s = k as f64 * period_s;
        let formation_due =
            |next: usize| next < scenario.formations.len() && scenario.formations[next].at_s <= t_s + 1e-9;
        // The last tick's states are delivered together with this tick's work (each core
        // takes its states and ticks at once, while its data is in the cache), unless a
        // formation is handed out first or this tick runs no core.
        let in_flight = in_flight_t_s.take().map(|t_s| InFlight {
            t_s,
            sent: &sent,
            heard_over: &heard_over,
            kept: &kept,
            kept_from: &kept_from,
            ids: &ids,
            delivery,
        });
        let in_flight = match in_flight {
            Some(f) if formation_due(next_formation) || k == ticks => {
                workers.for_each(&mut cores, &mut outboxes, |i, c, out| out.asked = f.deliver(i, c));
                f.answer(&mut cores, |i| outboxes[i].asked);
                None
            }
            f => f,
        };
        while formation_due(next_formation) {
            let change = &scenario.formations[next_formation];
            let rev = next_formation as u64 + 1;
            let formation = Formation {
                rev,
                objective: change.objective,
                offsets_m: ids.iter().copied().zip(change.offsets_m.iter().copied()).collect(),
            };
            let shared = SharedFormation::new(formation);
            match &scenario.operator_reach {
                Some(reach) => reach
                    .iter()
                    .for_each(|&i| cores[i].apply_formation(t_s, shared.clone(), None)),
                None => cores
                    .iter_mut()
                    .for_each(|c| c.apply_formation(t_s, shared.clone(), None)),
            }
            metrics.formation_started(rev, change.objective, t_s);
            next_formation += 1;
        }
        let current = &scenario.formations[next_formation - 1];
        let offsets_m = if gains.trade_slots && current.offsets_m.len() == n {
            held_offsets_m.clear();
            held_offsets_m.extend(
                (cores.iter().zip(&current.offsets_m)).map(|(c, own)| c.controller().held_offset_m().unwrap_or(*own)),
            );
            &held_offsets_m
        } else {
            &current.offsets_m
        };
        let formation = FormationView {
            rev: metrics.formation_count() as u64,
            objective: current.objective,
            offsets_m,
        };
        let measures = metrics.sample(t_s, &poses, &formation);
        let links = graph.links_at(t_s, &positions, &workers);
        if k < ticks {
            for (m, p) in measured.iter_mut().zip(&poses) {
                *m = *p;
                if let Some(noise) = position_noise {
                    m.position_m.x += noise.sample(&mut rng);
                    m.position_m.y += noise.sample(&mut rng);
                }
                if let Some(noise) = heading_noise {
                    m.heading_rad = mesh_node::control::angle::wrap(m.heading_rad + noise.sample(&mut rng));
                }
            }
            // `grid` is still built over `positions`: the last integration step rebuilt it.
            // Every core senses the others moving at the speeds of the last tick.
            bodies.clear();
            bodies.extend(poses.iter().zip(&commands).map(|(p, c)| Obstacle::robot_at(p, c.v_mps)));
            let inputs = TickInputs {
                t_s,
                ids: &ids,
                heard_over: &heard_over,
                grid: &grid,
                positions: &positions,
                bodies: &bodies,
                measured: &measured,
                sensing_radius_m: gains.sensing_radius_m,
                delivery,
            };
            match &in_flight {
                None => workers.for_each(&mut cores, &mut outboxes, |i, c, out| inputs.tick(i, c, out)),
                Some(f) => {
                    // A core that asks for a formation ticks once it is answered.
                    workers.for_each(&mut cores, &mut outboxes, |i, c, out| {
                        out.asked = f.deliver(i, c);
                        if !f.asks(i, out.asked) {
                            inputs.tick(i, c, out);
                        }
                    });
                    f.answer(&mut cores, |i| outboxes[i].asked);
                    for (i, (c, out)) in cores.iter_mut().zip(&mut outboxes).enumerate() {
                        if f.asks(i, out.asked) {
                            inputs.tick(i, c, out);
                        }
                    }
                }
            }
            for (c, out) in commands.iter_mut().zip(&outboxes) {
                *c = out.command;
            }
            // Which states get through the radio, drawn here in robot order.
            kept.clear();
            kept_from.clear();
            for (i, near) in links.iter().enumerate() {
                kept_from.push(kept.len());
                for &j in near {
                    let sent = outboxes[j].state.is_some();
                    kept.push(sent && (loss_probability == 0.0 || rng.random::<f64>() >= loss_probability));
                }
                debug_assert_eq!(kept.len() - kept_from[i], near.len());
            }
            for (heard, now) in heard_over.iter_mut().zip(links) {
                heard.clone_from(now);
            }
            std::mem::swap(&mut outboxes, &mut sent);
            in_flight_t_s = Some(t_s);
            metrics.modes(&commands);
        }
        let view = TickView {
            step: k,
            t_s,
            ids: &ids,
            poses: &poses,
            commands: &commands,
            links,
            formation,
            measures,
        };
        if k == ticks {
            observer.on_finish(&view)?;
            break;
        }
        observer.on_tick(&view)?;

        // The fastest body this tick (a speed that is not a number moves as far as any).
        let fastest_mps = commands
            .iter()
            .map(|c| {
                if c.v_mps.is_finite() {
                    c.v_mps.abs()
                } else {
                    f64::INFINITY
                }
            })
            .fold(0.0, f64::max);
        let mut unchecked_s = 0.0;
        for step in 1..=substeps {
            for ((pose, p), cmd) in poses.iter_mut().zip(&mut positions).zip(&commands) {
                integrate(pose, cmd.v_mps, cmd.w_radps, dt_s);
                *p = pose.position_m;
            }
            unchecked_s += dt_s;
            // Every step where separation could change is checked, and the last always
            // (the next tick senses with the grid and samples its closest pair).
            if step == substeps || metrics.separation_may_change(fastest_mps * unchecked_s) {
                grid.rebuild(&positions, gains.sensing_radius_m);
                metrics.separation(&positions, &grid);
                unchecked_s = 0.0;
            }
        }
    }
    Ok(metrics.report(scenario, ticks, &ids, &poses))
}
