//! The lockstep runner: every robot's controller ticks on one simulated clock, with the
//! graph source in place of the network.
//!
//! Each control tick at `t = k·T`:
//! 1. formations due by `t` are applied to every controller (revision = position in the
//!    file, from 1), as an operator's command would be;
//! 2. the fleet metrics are sampled on the true poses;
//! 3. each robot measures its pose (plus seeded noise) and publishes its state: that
//!    pose and the command it issued on the previous tick;
//! 4. each robot's neighbour table gets the graph's links as reachability and the
//!    linked robots' states (each lost with the radio's loss probability); its range
//!    sensor sees every robot within the sensing radius `R` (true positions), as
//!    obstacles only;
//! 5. every controller steps (all from the same snapshot, so the robots' order does not
//!    matter), and the commands are held for `T` while the unicycles are integrated in
//!    steps of `dt`, checking separation and collisions at every step.

use crate::graph::GraphSource;
use crate::metrics::RunMetrics;
use crate::report::Report;
use crate::scenario::{Graph, Scenario};
use mesh_node::base::integrate_unicycle as integrate;
use mesh_node::control::{Command, Mode, Obstacle};
use mesh_node::controller::{ControllerConfig, Formation, SharedFormation};
use mesh_node::neighbours::PeerState;
use mesh_node::spatial::Grid;
use mesh_node::{Controller, Pose, RobotId};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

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

/// Runs `scenario` to its end in lockstep and reports.
pub fn run(scenario: &Scenario, observer: &mut dyn TickObserver) -> Result<Report, ObserverError> {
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
    let mut rng = ChaCha8Rng::seed_from_u64(scenario.seed);
    let position_noise = Normal::new(0.0, scenario.position_stddev_m).ok();
    let heading_noise = Normal::new(0.0, scenario.heading_stddev_rad).ok();

    let config = ControllerConfig {
        gains,
        drive: scenario.drive,
        ..ControllerConfig::with_period(period_s)
    };
    let statics: Vec<Obstacle> = scenario
        .obstacles
        .iter()
        .map(|(c, r)| Obstacle::circle(*c, *r))
        .collect();
    let ids: Vec<RobotId> = scenario.robots.iter().map(|r| r.id).collect();
    let mut controllers: Vec<Controller> = ids
        .iter()
        .map(|id| {
            let mut c = Controller::new(*id, config);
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
    let mut link_ids: Vec<RobotId> = Vec::new();
    let mut published: Vec<PeerState> = Vec::with_capacity(n);
    let mut sensed: Vec<Obstacle> = Vec::new();

    let mut next_formation = 0usize;
    let mut metrics = RunMetrics::new(contact_m);
    grid.rebuild(&positions, gains.sensing_radius_m);
    metrics.separation(&positions, &grid);

    for k in 0..=ticks {
        let t_s = k as f64 * period_s;
        while next_formation < scenario.formations.len() && scenario.formations[next_formation].at_s <= t_s + 1e-9 {
            let change = &scenario.formations[next_formation];
            let rev = next_formation as u64 + 1;
            let formation = Formation {
                rev,
                objective: change.objective,
                offsets_m: ids.iter().copied().zip(change.offsets_m.iter().copied()).collect(),
            };
            let shared = SharedFormation::new(formation);
            for c in &mut controllers {
                c.apply_formation(shared.clone());
            }
            metrics.formation_started(rev, change.objective, t_s);
            next_formation += 1;
        }
        let current = &scenario.formations[next_formation - 1];
        let (formation_error, spread) = metrics.sample(t_s, &poses, current.objective, &current.offsets_m);
        let links = graph.links_at(t_s, &positions);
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
            published.clear();
            published.extend(
                measured
                    .iter()
                    .zip(&commands)
                    .zip(&controllers)
                    .map(|((pose, cmd), c)| PeerState {
                        pose: *pose,
                        commanded_speed_mps: cmd.v_mps,
                        commanded_turn_radps: cmd.w_radps,
                        mode: cmd.mode,
                        formation_rev: metrics.formation_count() as u64,
                        bump_s: c.bump_s(t_s),
                        heading_reference: c.heading_reference(),
                        extent: c.extent(),
                        formation_reference_m: c.formation_reference_m(t_s),
                    }),
            );
            // `grid` is still built over `positions`: the last integration step rebuilt it.
            for (i, c) in controllers.iter_mut().enumerate() {
                link_ids.clear();
                link_ids.extend(links[i].iter().map(|&j| ids[j]));
                let table = c.table_mut();
                table.set_reachable_exactly(&link_ids);
                for &j in &links[i] {
                    if loss_probability == 0.0 || rng.random::<f64>() >= loss_probability {
                        table.record(ids[j], published[j], t_s);
                    }
                }
                sensed.clear();
                grid.for_each_within(&positions, positions[i], gains.sensing_radius_m, |j, _| {
                    if j != i {
                        sensed.push(Obstacle::robot_at(&poses[j], commands[j].v_mps));
                    }
                });
                c.set_sensed_robots(sensed.drain(..));
            }
            for (i, c) in controllers.iter_mut().enumerate() {
                commands[i] = c.step(t_s, measured[i]);
            }
            metrics.modes(&commands);
        }
        let view = TickView {
            step: k,
            t_s,
            ids: &ids,
            poses: &poses,
            commands: &commands,
            links,
            formation_rev: metrics.formation_count() as u64,
            objective: current.objective,
            offsets_m: &current.offsets_m,
            formation_error_m: formation_error,
            heading_spread_rad: spread,
            min_separation_m: metrics.closest_now_m(),
        };
        if k == ticks {
            observer.on_finish(&view)?;
            break;
        }
        observer.on_tick(&view)?;

        for _ in 0..substeps {
            for ((pose, p), cmd) in poses.iter_mut().zip(&mut positions).zip(&commands) {
                integrate(pose, cmd.v_mps, cmd.w_radps, dt_s);
                *p = pose.position_m;
            }
            grid.rebuild(&positions, gains.sensing_radius_m);
            metrics.separation(&positions, &grid);
        }
    }
    Ok(metrics.report(scenario, ticks, &ids, &poses))
}
