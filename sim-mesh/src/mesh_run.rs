//! `--mesh zenoh`: every robot is a real `mesh_node::runtime::Node` with its own zenoh
//! session on loopback, the same code as `mesh-node`, over a simulated unicycle that
//! moves in real time.
//!
//! - Sessions use explicit 127.0.0.1 endpoints with multicast and gossip autoconnect
//!   off, so they form only the links the scenario asks for: the edges of a fixed
//!   graph, the union of a sequence's graphs, and under a radio graph the pairs within
//!   range, through a simulated radio ([`crate::radio`]) that makes and breaks each
//!   pair's link as the robots move (checked every control period on the true poses).
//! - What changes faster than sessions can (a sequence's current graph, radio loss) is
//!   applied at the receiving node's boundary: a state from a robot that is not linked
//!   now, or lost (seeded Bernoulli), is dropped on arrival. A dropped peer stops being
//!   a neighbour when its last state goes stale (the neighbour timeout), not on the
//!   instant as in lockstep; a broken radio link ends the peer's liveliness at once.
//! - Each robot's range sensor sees the true poses of the robots within `R`, as in
//!   lockstep; pose noise is added to what the base reports.
//! - Formations are commanded on the mesh, as `mesh-node formation` does, by an operator
//!   session that also listens on `--listen` for outside clients (which reach the
//!   robots themselves through gossip).
//! - With a TLS folder (`--tls-dir`, as `scripts/fleet-certs.sh DIR r1 r2 ... operator`
//!   writes it) every session links over mutual TLS against `DIR/ca.crt`, each robot
//!   with `DIR/<id>.crt` and `.key`, the operator with `DIR/operator.crt` and `.key`;
//!   the operator then signs its formations and the robots take only formations signed
//!   by `operator` ([`mesh_node::authority`]).
//! - The metrics are sampled from the true poses every integration step (separation)
//!   and every control period (convergence, modes), with the same accumulator as the
//!   lockstep runner, so both modes report the same fields.

use crate::metrics::RunMetrics;
use crate::radio::Radio;
use crate::report::Report;
use crate::run::{ObserverError, TickObserver, TickView};
use crate::scenario::{Edges, Graph, Scenario};
use mesh_node::authority::{Authority, CommandKind, Signer};
use mesh_node::base::{Base, SimBase};
use mesh_node::clock::{Clock, MonotonicClock};
use mesh_node::control::{Command, Mode, Obstacle};
use mesh_node::controller::{ControllerConfig, Formation};
use mesh_node::fleet::FormationView;
use mesh_node::keys::Fleet;
use mesh_node::mesh::MeshSettings;
use mesh_node::runtime::{Node, NodeOptions, RangeSensor, StatusHandle};
use mesh_node::spatial::Grid;
use mesh_node::tls::TlsIdentity;
use mesh_node::{Pose, RobotId};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::Duration;
use tokio::sync::oneshot;

/// A base that reports its pose with seeded Gaussian noise.
struct NoisyBase {
    inner: SimBase<MonotonicClock>,
    rng: ChaCha8Rng,
    position: Option<Normal<f64>>,
    heading: Option<Normal<f64>>,
}

impl Base for NoisyBase {
    fn command(&mut self, v_mps: f64, w_radps: f64) {
        self.inner.command(v_mps, w_radps);
    }

    fn pose(&mut self) -> Option<Pose> {
        let mut p = self.inner.true_pose();
        if let Some(n) = self.position {
            p.position_m.x += n.sample(&mut self.rng);
            p.position_m.y += n.sample(&mut self.rng);
        }
        if let Some(n) = self.heading {
            p.heading_rad = mesh_node::control::angle::wrap(p.heading_rad + n.sample(&mut self.rng));
        }
        Some(p)
    }
}

fn endpoint(port: u16, tls: bool) -> String {
    let scheme = if tls { "tls" } else { "tcp" };
    format!("{scheme}/127.0.0.1:{port}")
}

/// The name of the operator session's certificate in a TLS folder.
pub const OPERATOR_CERT_NAME: &str = "operator";

/// `name`'s identity in `dir`, checked (a missing or wrong file is named in the error).
fn identity(dir: &Path, name: &str) -> Result<TlsIdentity, ObserverError> {
    let tls = TlsIdentity::in_dir(dir, name);
    tls.check().map_err(|e| format!("--tls-dir: {e}"))?;
    Ok(tls)
}

/// A fleet name for the scenario: its name's allowed characters, at most 32.
fn fleet_name(scenario: &Scenario) -> Result<Fleet, ObserverError> {
    let name: String = scenario
        .name
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
        .take(32)
        .collect();
    Ok(Fleet::new(if name.is_empty() { "sim" } else { &name })?)
}

/// The direct session links the scenario asks for (a radio graph's go through the
/// radio instead).
fn session_edges(graph: &Graph) -> Edges {
    match graph {
        Graph::Fixed(edges) => edges.clone(),
        Graph::Sequence { graphs, .. } => graphs
            .iter()
            .flatten()
            .copied()
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect(),
        Graph::Radio { .. } => Vec::new(),
    }
}

/// Whether `(i, j)` is linked at `t_s` (for the boundary filter).
fn linked_now(graph: &Graph, i: usize, j: usize, t_s: f64) -> bool {
    match graph {
        Graph::Fixed(_) | Graph::Radio { .. } => true,
        Graph::Sequence {
            switch_period_s,
            graphs,
        } => {
            let slot = ((t_s / switch_period_s + 1e-9).floor().max(0.0) as usize) % graphs.len();
            graphs[slot].binary_search(&(i.min(j), i.max(j))).is_ok()
        }
    }
}

/// Robot `own`'s range sensor: the true poses (and speeds) of the other `bodies` within
/// `sensing_m`, as lockstep gives them.
pub(crate) fn true_range_sensor(bodies: Vec<SimBase<MonotonicClock>>, own: usize, sensing_m: f64) -> RangeSensor {
    Box::new(move |pose| {
        bodies
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != own)
            .filter_map(|(_, b)| {
                let p = b.true_pose();
                ((p.position_m - pose.position_m).norm() <= sensing_m)
                    .then(|| Obstacle::robot_at(&p, b.held_command().0))
            })
            .collect()
    })
}

/// Where `node` listens: the first locator its session reports.
pub(crate) async fn listening<B: Base, C: Clock>(node: &Node<B, C>) -> Result<String, ObserverError> {
    Ok(node
        .link()
        .locators()
        .await
        .into_iter()
        .next()
        .ok_or("a robot listens nowhere")?)
}

struct Robot {
    base: SimBase<MonotonicClock>,
    status: StatusHandle,
    shutdown: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<Result<(), mesh_node::mesh::MeshError>>,
}

/// Runs `scenario` on real zenoh sessions in real time. `listen` is an extra endpoint
/// for outside clients (a viewer, a script); with `tls_dir`, every link is mutual TLS
/// (see the module docs).
pub async fn run_on_mesh(
    scenario: &Scenario,
    listen: Option<String>,
    tls_dir: Option<&Path>,
    observer: &mut dyn TickObserver,
) -> Result<Report, ObserverError> {
    let n = scenario.robots.len();
    let fleet = fleet_name(scenario)?;
    let period_s = scenario.control_period_s;
    let ticks = ((scenario.duration_s / period_s).round() as u64).max(1);
    let substeps = ((period_s / scenario.integration_step_s).round() as usize).max(1);
    let gains = scenario.gains;
    let ids: Vec<RobotId> = scenario.robots.iter().map(|r| r.id).collect();
    let index: BTreeMap<RobotId, usize> = ids.iter().enumerate().map(|(i, id)| (*id, i)).collect();
    // Each robot listens on a port the OS picks, read back from its session.
    let mut endpoints: Vec<String> = Vec::with_capacity(n);
    let edges = session_edges(&scenario.graph);
    let radio_range_m = match scenario.graph {
        Graph::Radio { range_m, .. } => Some(range_m),
        _ => None,
    };
    let mut radio = Radio::default();
    let clock = MonotonicClock::new();
    let bases: Vec<SimBase<MonotonicClock>> = scenario
        .robots
        .iter()
        .map(|r| SimBase::new(clock.clone(), Pose::new(r.start_m.x, r.start_m.y, r.start_heading_rad)))
        .collect();
    let statics: Vec<Obstacle> = scenario
        .obstacles
        .iter()
        .map(|(c, r)| Obstacle::circle(*c, *r))
        .collect();
    let controller = ControllerConfig {
        gains,
        drive: scenario.drive,
        ..ControllerConfig::with_period(period_s)
    };

    let mut robots = Vec::with_capacity(n);
    for (i, id) in ids.iter().enumerate() {
        let connect = if radio_range_m.is_some() {
            radio.relays_for_next().await.map_err(|e| {
                format!("the radio cannot open its links for {n} robots (a pair needs two file descriptors): {e}")
            })?
        } else {
            edges
                .iter()
                .filter(|(a, b)| *b == i && *a < i)
                .map(|(a, _)| endpoints[*a].clone())
                .collect()
        };
        let settings = MeshSettings {
            tls: tls_dir.map(|d| identity(d, id.as_str())).transpose()?,
            // Robots link in the background (a radio pair out of range never does).
            wait_for_peers: false,
            ..MeshSettings::explicit(vec![endpoint(0, tls_dir.is_some())], connect)
        };
        let base = NoisyBase {
            inner: bases[i].clone(),
            rng: ChaCha8Rng::seed_from_u64(scenario.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)),
            position: (scenario.position_stddev_m > 0.0)
                .then(|| Normal::new(0.0, scenario.position_stddev_m).ok())
                .flatten(),
            heading: (scenario.heading_stddev_rad > 0.0)
                .then(|| Normal::new(0.0, scenario.heading_stddev_rad).ok())
                .flatten(),
        };
        let options = NodeOptions {
            controller: controller.into(),
            authority: tls_dir
                .map(|d| {
                    let operator = RobotId::new(OPERATOR_CERT_NAME)?;
                    Ok::<_, ObserverError>(Authority::new(fleet, &d.join("ca.crt"), vec![operator])?)
                })
                .transpose()?,
            ..NodeOptions::new(fleet, *id)
        };
        let mut node = Node::start(options, &settings, base, clock.clone()).await?;
        let listening = listening(&node).await?;
        if radio_range_m.is_some() {
            radio.joined(&listening)?;
        }
        endpoints.push(listening);
        node.set_static_obstacles(statics.clone());

        let (graph, index, filter_clock) = (scenario.graph.clone(), index.clone(), clock.clone());
        let mut loss_rng = ChaCha8Rng::seed_from_u64(scenario.seed.wrapping_add(1 + i as u64));
        node.set_state_filter(Box::new(move |m| {
            let Some(&j) = index.get(&m.id) else { return false };
            if !linked_now(&graph, i, j, filter_clock.now_s()) {
                return false;
            }
            match graph {
                Graph::Radio { loss_probability, .. } => {
                    loss_probability == 0.0 || loss_rng.random::<f64>() >= loss_probability
                }
                _ => true,
            }
        }));
        node.set_range_sensor(true_range_sensor(bases.clone(), i, gains.sensing_radius_m));
        let status = node.status_handle();
        let (tx, rx) = oneshot::channel();
        let task = tokio::spawn(node.run_until(async {
            let _ = rx.await;
        }));
        robots.push(Robot {
            base: bases[i].clone(),
            status,
            shutdown: Some(tx),
            task,
        });
    }

    let operator_listen = listen.unwrap_or_else(|| endpoint(0, tls_dir.is_some()));
    let operator_settings = MeshSettings {
        tls: tls_dir.map(|d| identity(d, OPERATOR_CERT_NAME)).transpose()?,
        ..MeshSettings::explicit(vec![operator_listen], endpoints.clone())
    };
    let operator = mesh_node::mesh::open(&operator_settings).await?;
    let signer = operator_settings.tls.as_ref().map(Signer::from_identity).transpose()?;

    let mut metrics = RunMetrics::new(2.0 * gains.body_radius_m);
    let mut grid = Grid::default();
    let mut next_formation = 0usize;
    let mut pending: Option<Vec<u8>> = None;
    let mut commands = vec![Command::still(Mode::Hold); n];
    let mut positions: Vec<Vector2<f64>> = vec![Vector2::zeros(); n];
    let mut links: Vec<Vec<usize>> = vec![Vec::new(); n];
    let dt = Duration::from_secs_f64(period_s / substeps as f64);
    let start = clock.now_s();
    let mut step = tokio::time::interval(dt);
    step.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut result = Ok(());
    let mut final_poses: Option<Vec<Pose>> = None;
    'run: for k in 0..=ticks {
        let t_s = k as f64 * period_s;
        while next_formation < scenario.formations.len() && scenario.formations[next_formation].at_s <= t_s + 1e-9 {
            let change = &scenario.formations[next_formation];
            let rev = next_formation as u64 + 1;
            let f = Formation {
                rev,
                objective: change.objective,
                offsets_m: ids.iter().copied().zip(change.offsets_m.iter().copied()).collect(),
            };
            let bytes = mesh_node::wire::encode_formation(&f);
            pending = Some(match &signer {
                Some(s) => mesh_node::wire::encode_signed(&bytes, &s.sign(fleet, CommandKind::Formation, &bytes)),
                None => bytes,
            });
            metrics.formation_started(rev, change.objective, t_s);
            next_formation += 1;
        }
        let rev = metrics.formation_count() as u64;
        if let Some(bytes) = &pending {
            // Repeated until every robot holds it: sessions may still be linking up.
            if robots
                .iter()
                .all(|r| r.status.lock().map(|s| s.formation_rev >= rev).unwrap_or(false))
            {
                pending = None;
            } else if let Err(e) = operator.put(fleet.formation(), bytes.clone()).await {
                result = Err(ObserverError::from(e.to_string()));
                break 'run;
            }
        }
        let current = &scenario.formations[next_formation - 1];
        let poses: Vec<Pose> = robots.iter().map(|r| r.base.true_pose()).collect();
        if let Some(range_m) = radio_range_m {
            for (p, pose) in positions.iter_mut().zip(&poses) {
                *p = pose.position_m;
            }
            radio.set_range(&positions, range_m);
        }
        let formation = FormationView {
            rev,
            objective: current.objective,
            offsets_m: &current.offsets_m,
        };
        let measures = metrics.sample(t_s, &poses, &formation);
        if k < ticks {
            for (c, r) in commands.iter_mut().zip(&robots) {
                let st = r.status.lock().map(|s| s.clone()).unwrap_or_default();
                *c = Command {
                    v_mps: st.command.0,
                    w_radps: st.command.1,
                    mode: st.mode.unwrap_or(Mode::Hold),
                };
            }
            metrics.modes(&commands);
            for (l, r) in links.iter_mut().zip(&robots) {
                let st = r.status.lock().map(|s| s.neighbours.clone()).unwrap_or_default();
                *l = st.iter().filter_map(|id| index.get(id).copied()).collect();
            }
        }
        let view = TickView {
            step: k,
            t_s,
            ids: &ids,
            poses: &poses,
            commands: &commands,
            links: &links,
            formation,
            measures,
        };
        if k == ticks {
            if let Err(e) = observer.on_finish(&view) {
                result = Err(e);
            }
            final_poses = Some(poses.clone());
            break;
        }
        if let Err(e) = observer.on_tick(&view) {
            result = Err(e);
            break 'run;
        }
        for _ in 0..substeps {
            step.tick().await;
            for (p, r) in positions.iter_mut().zip(&robots) {
                *p = r.base.true_pose().position_m;
            }
            grid.rebuild(&positions, gains.sensing_radius_m);
            metrics.separation(&positions, &grid);
        }
        // Stay on the simulated schedule: tick k + 1 starts at (k + 1) periods.
        let behind_s = clock.now_s() - start - (k + 1) as f64 * period_s;
        if behind_s < 0.0 {
            tokio::time::sleep(Duration::from_secs_f64(-behind_s)).await;
        }
    }

    let poses: Vec<Pose> = final_poses.unwrap_or_else(|| robots.iter().map(|r| r.base.true_pose()).collect());
    for r in &mut robots {
        if let Some(tx) = r.shutdown.take() {
            let _ = tx.send(());
        }
    }
    // Closing the radio fails the reconnect attempts waiting in its backlogs, which the
    // sessions would otherwise wait out on close.
    drop(radio);
    for r in robots {
        match r.task.await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => tracing_free_warn(&e.to_string()),
            Err(e) => tracing_free_warn(&e.to_string()),
        }
    }
    let _ = operator.close().await;
    result?;
    Ok(metrics.report(scenario, ticks, &ids, &poses))
}

fn tracing_free_warn(message: &str) {
    eprintln!("warning: a robot's node ended with an error: {message}");
}
