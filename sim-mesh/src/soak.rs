//! `sim-mesh soak`: a long run of real zenoh nodes under churn, to show the mesh does
//! not fall over or leak. Robots stand on a lattice, each session linked to its lattice
//! neighbours on 127.0.0.1 (so a robot hears four peers at most); every churn period one
//! robot leaves (its node shut down, its session closed) and the one that has been gone
//! longest comes back as a fresh node on the same body, which learns the formation from
//! its peers. An operator session switches the formation between a tight and a loose
//! grid every formation period. The run is recorded in segments (one `.rrd` file per
//! `segment_s`), and every second the process's resident memory and the zenoh peers the
//! running sessions hold are sampled.
//!
//! It passes when no node task failed and the resident memory after the warm-up (the
//! first fifth of the run) grew by at most the stated bound.

use crate::memory::{heap_in_use_mib, rss_mib};
use crate::mesh_run::true_range_sensor;
use crate::run::ObserverError;
use mesh_node::base::SimBase;
use mesh_node::clock::MonotonicClock;
use mesh_node::control::{Command, Mode, Objective};
use mesh_node::controller::{ControllerConfig, Formation};
use mesh_node::fleet::{FleetView, FormationView, Measures};
use mesh_node::keys::Fleet;
use mesh_node::mesh::MeshSettings;
use mesh_node::metrics::formation_error_m;
use mesh_node::runtime::{Node, NodeOptions, StatusHandle};
use mesh_node::{Pose, RobotId};
use mesh_viz::MeshLogger;
use mesh_viz::logger::DrawOptions;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

/// What to soak.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// Robots.
    pub robots: usize,
    /// Length of the run, s.
    pub duration_s: f64,
    /// One robot leaves and one comes back this often, s.
    pub churn_period_s: f64,
    /// The formation switches this often, s.
    pub formation_period_s: f64,
    /// Where the recording segments go; none: no recording.
    pub record_dir: Option<PathBuf>,
    /// Length of one recording segment, s.
    pub segment_s: f64,
    /// Seed for who leaves and the start jitter.
    pub seed: u64,
    /// The pass bound on memory growth after the warm-up, MiB.
    pub max_rss_growth_mib: f64,
}

/// One memory sample.
#[derive(Debug, Clone, Serialize)]
pub struct RssSample {
    /// Time into the run, s.
    pub t_s: f64,
    /// Resident memory, MiB.
    pub rss_mib: f64,
    /// Bytes in live allocations, MiB (`None` if the allocator cannot say).
    pub heap_mib: Option<f64>,
    /// Robots whose node was running.
    pub up: usize,
    /// Zenoh peers the running nodes' sessions hold, summed (each link counts at both
    /// ends it has among the nodes).
    pub peer_links: usize,
}

/// What the soak saw.
#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    /// Robots.
    pub robots: usize,
    /// Length of the run, s.
    pub duration_s: f64,
    /// Nodes shut down (robots that left).
    pub leaves: u64,
    /// Nodes started again (robots that came back).
    pub joins: u64,
    /// Formations commanded.
    pub formations: u64,
    /// Node tasks that ended with an error or a panic (must be 0).
    pub node_failures: u64,
    /// Resident memory at the end of the warm-up, MiB.
    pub rss_after_warmup_mib: f64,
    /// Highest resident memory after the warm-up, MiB.
    pub rss_max_mib: f64,
    /// Growth after the warm-up, MiB.
    pub rss_growth_mib: f64,
    /// The bound it is held to, MiB.
    pub max_rss_growth_mib: f64,
    /// Growth of the heap in use after the warm-up (highest minus first), MiB: what
    /// live objects hold, without what the allocator keeps for later.
    pub heap_growth_mib: Option<f64>,
    /// Closest approach of two robots, m.
    pub min_separation_m: f64,
    /// Formation error at the end (robots up then), m.
    pub final_formation_error_m: Option<f64>,
    /// The recording segments written.
    pub recordings: Vec<PathBuf>,
    /// A memory sample per second.
    pub rss: Vec<RssSample>,
    /// No failure and memory within bound.
    pub passed: bool,
}

struct Up {
    status: StatusHandle,
    session: zenoh::Session,
    endpoint: String,
    shutdown: oneshot::Sender<()>,
    task: tokio::task::JoinHandle<Result<(), mesh_node::mesh::MeshError>>,
}

/// The lattice: columns, and each robot's cell.
fn lattice(n: usize) -> (usize, Vec<(usize, usize)>) {
    let cols = ((n as f64 * 2.0).sqrt().ceil() as usize).max(1);
    (cols, (0..n).map(|i| (i % cols, i / cols)).collect())
}

fn grid_formation(rev: u64, ids: &[RobotId], cells: &[(usize, usize)], spacing_m: f64) -> Formation {
    Formation {
        rev,
        objective: Objective::Formation,
        offsets_m: ids
            .iter()
            .zip(cells)
            .map(|(id, (c, r))| (*id, Vector2::new(*c as f64, *r as f64) * spacing_m))
            .collect(),
    }
}

struct World {
    fleet: Fleet,
    ids: Vec<RobotId>,
    cells: Vec<(usize, usize)>,
    bases: Vec<SimBase<MonotonicClock>>,
    clock: MonotonicClock,
    controller: ControllerConfig,
    operator_endpoint: String,
}

impl World {
    /// Starts robot `i`'s node, linked to its lattice neighbours that are up.
    async fn start(&self, i: usize, up: &BTreeMap<usize, Up>) -> Result<Up, ObserverError> {
        let (c, r) = self.cells[i];
        let mut connect = vec![self.operator_endpoint.clone()];
        for (j, u) in up {
            let (cj, rj) = self.cells[*j];
            if c.abs_diff(cj) + r.abs_diff(rj) == 1 {
                connect.push(u.endpoint.clone());
            }
        }
        let settings = MeshSettings::explicit(vec!["tcp/127.0.0.1:0".into()], connect);
        let options = NodeOptions {
            controller: self.controller.into(),
            ..NodeOptions::new(self.fleet, self.ids[i])
        };
        let mut node = Node::start(options, &settings, self.bases[i].clone(), self.clock.clone()).await?;
        let endpoint = crate::mesh_run::listening(&node).await?;
        node.set_range_sensor(true_range_sensor(
            self.bases.clone(),
            i,
            self.controller.gains.sensing_radius_m,
        ));
        let status = node.status_handle();
        let session = node.link().session().clone();
        let (tx, rx) = oneshot::channel();
        let task = tokio::spawn(node.run_until(async {
            let _ = rx.await;
        }));
        Ok(Up {
            status,
            session,
            endpoint,
            shutdown: tx,
            task,
        })
    }
}

/// Shuts a node down; true if it ended cleanly.
async fn stop(u: Up) -> bool {
    let _ = u.shutdown.send(());
    match u.task.await {
        Ok(Ok(())) => true,
        Ok(Err(e)) => {
            eprintln!("soak: a node ended with an error: {e}");
            false
        }
        Err(e) => {
            eprintln!("soak: a node task failed: {e}");
            false
        }
    }
}

fn open_segment(dir: &std::path::Path, k: usize, body_radius_m: f64) -> Result<(MeshLogger, PathBuf), ObserverError> {
    let path = dir.join(format!("soak-{k:03}.rrd"));
    let output = mesh_viz::sink::Output {
        rrd: Some(path.clone()),
        connect: None,
        spawn: false,
    };
    let rec = mesh_viz::sink::open("robot-mesh-soak", &output)?;
    let logger = MeshLogger::new(
        rec,
        DrawOptions {
            body_radius_m,
            ..DrawOptions::default()
        },
    );
    Ok((logger, path))
}

/// Runs the soak in real time.
pub async fn soak(o: &SoakOptions) -> Result<SoakReport, ObserverError> {
    for (name, v) in [
        ("--minutes", o.duration_s),
        ("--churn-period-s", o.churn_period_s),
        ("--formation-period-s", o.formation_period_s),
        ("--segment-s", o.segment_s),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("{name} must be positive, got {v}").into());
        }
    }
    if o.robots < 2 {
        return Err(format!("--robots must be at least 2, got {}", o.robots).into());
    }
    let n = o.robots;
    let (_, cells) = lattice(n);
    let ids: Vec<RobotId> = (0..n)
        .map(|i| RobotId::new(&format!("s{i}")))
        .collect::<Result<_, _>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let clock = MonotonicClock::new();
    let spacings_m = [1.2, 1.6];
    let bases: Vec<SimBase<MonotonicClock>> = cells
        .iter()
        .map(|(c, r)| {
            let x = *c as f64 * 1.4 + rng.random_range(-0.2..0.2);
            let y = *r as f64 * 1.4 + rng.random_range(-0.2..0.2);
            SimBase::new(clock.clone(), Pose::new(x, y, rng.random_range(-0.5..0.5)))
        })
        .collect();
    let controller = ControllerConfig::with_period(0.1);
    let operator = mesh_node::mesh::open(&MeshSettings::explicit(vec!["tcp/127.0.0.1:0".into()], Vec::new())).await?;
    let operator_endpoint = operator
        .info()
        .locators()
        .await
        .into_iter()
        .next()
        .map(|l| l.to_string())
        .ok_or("the operator listens nowhere")?;
    let world = World {
        fleet: Fleet::new("soak")?,
        ids,
        cells,
        bases,
        clock,
        controller,
        operator_endpoint,
    };

    let mut up: BTreeMap<usize, Up> = BTreeMap::new();
    for i in 0..n {
        let u = world.start(i, &up).await?;
        up.insert(i, u);
    }
    let mut down: Vec<(usize, f64)> = Vec::new();
    let (mut leaves, mut joins, mut failures) = (0u64, 0u64, 0u64);
    let mut formation = grid_formation(1, &world.ids, &world.cells, spacings_m[0]);
    let mut formation_bytes = mesh_node::wire::encode_formation(&formation);
    let mut recordings = Vec::new();
    let mut segment = match &o.record_dir {
        Some(dir) => {
            let (logger, path) = open_segment(dir, 0, controller.gains.body_radius_m)?;
            recordings.push(path);
            Some(logger)
        }
        None => None,
    };
    let mut rss = Vec::new();
    let mut min_separation_m = f64::INFINITY;
    let period = Duration::from_secs_f64(controller.period_s);
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let start = Instant::now();
    let (mut next_churn_s, mut next_formation_s, mut next_put_s, mut next_rss_s) =
        (o.churn_period_s, o.formation_period_s, 0.0, 0.0);
    let mut next_segment_s = o.segment_s;
    let (mut poses, mut commands, mut links) = (Vec::new(), Vec::new(), Vec::new());
    let index: BTreeMap<RobotId, usize> = world.ids.iter().enumerate().map(|(i, id)| (*id, i)).collect();
    let mut last_error = None;
    for step in 0u64.. {
        tick.tick().await;
        let t_s = start.elapsed().as_secs_f64();
        if t_s >= o.duration_s {
            break;
        }
        if t_s >= next_churn_s {
            next_churn_s += o.churn_period_s;
            if let Some(at) = down.iter().position(|(_, since)| t_s - since >= o.churn_period_s) {
                let (i, _) = down.remove(at);
                let u = world.start(i, &up).await?;
                up.insert(i, u);
                joins += 1;
            }
            let candidates: Vec<usize> = up.keys().copied().collect();
            if candidates.len() > 1 {
                let i = candidates[rng.random_range(0..candidates.len())];
                if let Some(u) = up.remove(&i) {
                    failures += u64::from(!stop(u).await);
                    down.push((i, t_s));
                    leaves += 1;
                }
            }
        }
        if t_s >= next_formation_s {
            next_formation_s += o.formation_period_s;
            let rev = formation.rev + 1;
            formation = grid_formation(rev, &world.ids, &world.cells, spacings_m[(rev as usize - 1) % 2]);
            formation_bytes = mesh_node::wire::encode_formation(&formation);
            next_put_s = t_s;
        }
        if t_s >= next_put_s {
            // The operator repeats its command, as `mesh-node formation --for-s` does.
            next_put_s += 1.0;
            operator
                .put(world.fleet.formation(), formation_bytes.clone())
                .await
                .map_err(|e| e.to_string())?;
        }
        if t_s >= next_rss_s {
            next_rss_s += 1.0;
            let mut peer_links = 0;
            for u in up.values() {
                peer_links += u.session.info().peers_zid().await.count();
            }
            rss.push(RssSample {
                t_s,
                rss_mib: rss_mib(),
                heap_mib: heap_in_use_mib(),
                up: up.len(),
                peer_links,
            });
        }
        poses.clear();
        poses.extend(world.bases.iter().map(|b| b.true_pose()));
        commands.clear();
        links.clear();
        for i in 0..n {
            match up.get(&i).and_then(|u| u.status.lock().ok().map(|s| s.clone())) {
                Some(s) => {
                    commands.push(Command {
                        v_mps: s.command.0,
                        w_radps: s.command.1,
                        mode: s.mode.unwrap_or(Mode::Hold),
                    });
                    links.push(s.neighbours.iter().filter_map(|id| index.get(id).copied()).collect());
                }
                None => {
                    commands.push(Command::still(Mode::Stopped));
                    links.push(Vec::new());
                }
            }
        }
        let mut closest_now_m = f64::INFINITY;
        for (i, a) in poses.iter().enumerate() {
            for b in &poses[i + 1..] {
                closest_now_m = closest_now_m.min((a.position_m - b.position_m).norm());
            }
        }
        min_separation_m = min_separation_m.min(closest_now_m);
        if let (Some(dir), true) = (&o.record_dir, t_s >= next_segment_s) {
            next_segment_s += o.segment_s;
            if let Some(old) = segment.take() {
                old.flush(Duration::from_secs(10))?;
            }
            let (logger, path) = open_segment(dir, recordings.len(), controller.gains.body_radius_m)?;
            recordings.push(path);
            segment = Some(logger);
        }
        if let Some(logger) = segment.as_mut() {
            let offsets: Vec<Vector2<f64>> = world.ids.iter().map(|id| formation.offsets_m[id]).collect();
            let in_force = FormationView {
                rev: formation.rev,
                objective: formation.objective,
                offsets_m: &offsets,
            };
            let view = FleetView {
                step,
                t_s,
                ids: &world.ids,
                poses: &poses,
                commands: &commands,
                links: &links,
                formation: in_force,
                measures: Measures::of(&poses, &in_force, closest_now_m.is_finite().then_some(closest_now_m)),
            };
            if let Err(e) = logger.log(&view) {
                last_error = Some(e);
                break;
            }
        }
    }
    if let Some(logger) = segment.take() {
        logger.flush(Duration::from_secs(10))?;
    }
    let final_formation_error_m = {
        let (p, off): (Vec<Pose>, Vec<Vector2<f64>>) = up
            .keys()
            .map(|i| (world.bases[*i].true_pose(), formation.offsets_m[&world.ids[*i]]))
            .unzip();
        formation_error_m(&p, &off)
    };
    for (_, u) in std::mem::take(&mut up) {
        failures += u64::from(!stop(u).await);
    }
    let _ = operator.close().await;
    if let Some(e) = last_error {
        return Err(e.into());
    }
    let warmup_s = 0.2 * o.duration_s;
    let after: Vec<&RssSample> = rss.iter().filter(|s| s.t_s >= warmup_s).collect();
    let rss_after_warmup_mib = after.first().map_or(0.0, |s| s.rss_mib);
    let rss_max_mib = after.iter().map(|s| s.rss_mib).fold(rss_after_warmup_mib, f64::max);
    let rss_growth_mib = rss_max_mib - rss_after_warmup_mib;
    let heap: Option<Vec<f64>> = after.iter().map(|s| s.heap_mib).collect();
    let heap_growth_mib = heap.filter(|h| !h.is_empty()).map(|h| {
        let max = h.iter().copied().fold(f64::MIN, f64::max);
        max - h[0]
    });
    Ok(SoakReport {
        robots: n,
        duration_s: o.duration_s,
        leaves,
        joins,
        formations: formation.rev,
        node_failures: failures,
        rss_after_warmup_mib,
        rss_max_mib,
        rss_growth_mib,
        max_rss_growth_mib: o.max_rss_growth_mib,
        heap_growth_mib,
        min_separation_m,
        final_formation_error_m,
        recordings,
        passed: failures == 0 && rss_growth_mib <= o.max_rss_growth_mib,
        rss,
    })
}

impl std::fmt::Display for SoakReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "   t s  RSS MiB  heap MiB  nodes up  peer links")?;
        let every = (self.rss.len() / 20).max(1);
        for s in self.rss.iter().step_by(every) {
            writeln!(
                f,
                "{:>6.0}  {:>7.1}  {:>8}  {:>8}  {:>10}",
                s.t_s,
                s.rss_mib,
                s.heap_mib.map_or("-".to_owned(), |h| format!("{h:.1}")),
                s.up,
                s.peer_links
            )?;
        }
        writeln!(f, "robots                  {}", self.robots)?;
        writeln!(f, "duration                {:.0} s", self.duration_s)?;
        writeln!(f, "leaves / joins          {} / {}", self.leaves, self.joins)?;
        writeln!(f, "formations              {}", self.formations)?;
        writeln!(f, "node failures           {}", self.node_failures)?;
        writeln!(
            f,
            "RSS after warm-up       {:.1} MiB, max {:.1} MiB, growth {:.1} MiB (bound {:.1} MiB)",
            self.rss_after_warmup_mib, self.rss_max_mib, self.rss_growth_mib, self.max_rss_growth_mib
        )?;
        if let Some(g) = self.heap_growth_mib {
            writeln!(f, "heap in use             growth {g:.1} MiB after the warm-up")?;
        }
        writeln!(f, "closest approach        {:.3} m", self.min_separation_m)?;
        if let Some(e) = self.final_formation_error_m {
            writeln!(f, "final formation error   {e:.3} m")?;
        }
        writeln!(f, "recordings              {}", self.recordings.len())?;
        writeln!(
            f,
            "result                  {}",
            if self.passed { "passed" } else { "FAILED" }
        )
    }
}
