//! `sim-mesh bench`: lockstep throughput on a generated fleet.
//!
//! N robots start on a jittered square lattice, with random headings, and must reach
//! the lattice itself as their formation (so every robot moves). Two fleets ([`Fleet`]):
//! on a radio whose range gives about six robots within it (`spacing = range ·
//! sqrt(π/6)`), so avoidance and the links kept are live (the default); or sparse, a
//! fixed graph of degree up to six (each robot linked to its lattice neighbours right,
//! below and below right, and to those that link to it) on a lattice wide enough that
//! the robots start, and stay while they form, beyond each other's sensing radius (a
//! test runs it), so none has a body to avoid: the law's consensus, references and
//! regulation alone, as a vectorised prototype of the law would run them. Each size runs `ticks` control ticks, `repeats` times; the figure is
//! robot-control-steps per second (robots × ticks / wall time of the run, set-up
//! excluded), reported as the median with the min-max spread. With a recording folder,
//! each run is followed by one that records into an `.rrd` file there; the median over
//! these pairs of the difference, per robot per tick, is the cost of recording.

use crate::memory::peak_rss_mib;
use crate::run::{NoObserver, RunOptions, run_with};
use crate::scenario::{FormationChange, Graph, Robot, Scenario};
use crate::sweep::graphs::lattice;
use mesh_node::RobotId;
use mesh_node::control::{DriveLimits, Gains, Objective};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;

/// Radio range of the generated fleet, m.
pub const RADIO_RANGE_M: f64 = 2.0;

/// Which fleet the lockstep bench generates (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Fleet {
    /// On a radio, about six robots in range, avoidance and the links kept live.
    Radio,
    /// A fixed graph of degree up to six, robots beyond each other's sensing radius.
    Sparse,
}

impl Fleet {
    /// The name `--fleet` takes.
    pub fn as_str(self) -> &'static str {
        match self {
            Fleet::Radio => "radio",
            Fleet::Sparse => "sparse",
        }
    }
}

/// How far a robot starts from its lattice slot along each axis, at most, as a share of
/// the spacing.
const JITTER_FRACTION: f64 = 0.3;

/// One size's measurement.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// Which fleet.
    pub fleet: Fleet,
    /// Robots in the fleet.
    pub robots: usize,
    /// Control ticks per run.
    pub ticks: u64,
    /// Runs measured.
    pub repeats: usize,
    /// Threads that ticked the robots.
    pub threads: usize,
    /// Median robot-control-steps per second.
    pub steps_per_s_median: f64,
    /// Slowest run's robot-control-steps per second.
    pub steps_per_s_min: f64,
    /// Fastest run's robot-control-steps per second.
    pub steps_per_s_max: f64,
    /// Median nanoseconds per robot-step (including integration and metrics).
    pub ns_per_robot_step_median: f64,
    /// Recording cost: ns per robot per tick with a recording minus without, the median
    /// over pairs of runs.
    pub recording_ns_per_robot_step: Option<f64>,
    /// Size of one run's recording, bytes.
    pub recording_bytes: Option<u64>,
    /// Peak resident memory of this process after this size's runs (VmHWM), MiB.
    pub peak_rss_mib: f64,
}

/// A fleet of `robots` of the kind `kind`, as described in the module docs, seeded.
pub fn fleet(kind: Fleet, robots: usize, ticks: u64, seed: u64) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let spacing_m = match kind {
        Fleet::Radio => RADIO_RANGE_M * (std::f64::consts::PI / 6.0).sqrt(),
        // Two robots jittered towards each other start `1 − 2 · JITTER_FRACTION` of the
        // spacing apart: a quarter beyond the sensing radius.
        Fleet::Sparse => 1.25 * Gains::default().sensing_radius_m / (1.0 - 2.0 * JITTER_FRACTION),
    };
    let side = (robots as f64).sqrt().ceil() as usize;
    let mut members = Vec::with_capacity(robots);
    let mut offsets_m = Vec::with_capacity(robots);
    for k in 0..robots {
        let slot = Vector2::new((k % side) as f64, (k / side) as f64) * spacing_m;
        let j = JITTER_FRACTION;
        let jitter = Vector2::new(rng.random_range(-j..j), rng.random_range(-j..j)) * spacing_m;
        let id = RobotId::new(&format!("b{k}")).unwrap_or_else(|_| unreachable!("b<number> is a valid id"));
        members.push(Robot {
            id,
            start_m: slot + jitter,
            start_heading_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        });
        offsets_m.push(slot);
    }
    Scenario {
        name: format!("bench-{}-{robots}", kind.as_str()),
        duration_s: ticks as f64 * 0.1,
        control_period_s: 0.1,
        integration_step_s: 0.1,
        seed,
        gains: Gains::default(),
        drive: DriveLimits::default(),
        robots: members,
        graph: match kind {
            Fleet::Radio => Graph::Radio {
                range_m: RADIO_RANGE_M,
                loss_probability: 0.0,
            },
            Fleet::Sparse => Graph::Fixed(lattice_edges(robots, side)),
        },
        formations: vec![FormationChange {
            at_s: 0.0,
            objective: Objective::Formation,
            offsets_m,
        }],
        obstacles: Vec::new(),
        position_stddev_m: 0.0,
        heading_stddev_rad: 0.0,
        operator_reach: None,
    }
}

/// The edges of `robots` on a lattice `side` wide: each robot to its neighbours right,
/// below ([`lattice`]) and below right.
fn lattice_edges(robots: usize, side: usize) -> Vec<(usize, usize)> {
    let mut edges = lattice(robots, side);
    edges.extend(
        (0..robots)
            .filter(|k| k % side + 1 < side && k + side + 1 < robots)
            .map(|k| (k, k + side + 1)),
    );
    edges.sort_unstable();
    edges
}

/// Robot-control-steps per second of one run, recording into `recording` if given.
fn measure_rate(
    scenario: &crate::scenario::Scenario,
    threads: usize,
    recording: Option<&std::path::Path>,
) -> Result<f64, crate::run::ObserverError> {
    let options = RunOptions {
        threads,
        ..RunOptions::default()
    };
    let mut recorder = match recording {
        Some(path) => {
            let output = mesh_viz::sink::Output {
                rrd: Some(path.to_path_buf()),
                ..Default::default()
            };
            let rec = mesh_viz::sink::open("robot-mesh-bench", &output)?;
            Some(crate::observers::Recorder(mesh_viz::MeshLogger::new(
                rec,
                Default::default(),
            )))
        }
        None => None,
    };
    let started = Instant::now();
    let report = match recorder.as_mut() {
        Some(r) => run_with(scenario, r, options)?,
        None => run_with(scenario, &mut NoObserver, options)?,
    };
    // The recording's cost includes getting it onto the disk.
    drop(recorder);
    let wall_s = started.elapsed().as_secs_f64();
    Ok((report.robots as f64 * report.ticks as f64) / wall_s)
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Measures one size of `kind`; with `record_dir`, also the cost of recording into it.
pub fn measure(
    kind: Fleet,
    robots: usize,
    ticks: u64,
    repeats: usize,
    threads: usize,
    record_dir: Option<&std::path::Path>,
) -> Result<BenchRow, crate::run::ObserverError> {
    let scenario = fleet(kind, robots, ticks, 1);
    let path = record_dir.map(|dir| dir.join(format!("{}.rrd", scenario.name)));
    // With a recording, each run without one is paired with one that records, run
    // right after it, so that the machine's drift over the runs cancels in each pair's
    // difference.
    let mut rates = Vec::with_capacity(repeats);
    let mut recording_ns = Vec::with_capacity(repeats);
    for _ in 0..repeats.max(1) {
        let rate = measure_rate(&scenario, threads, None)?;
        rates.push(rate);
        if let Some(path) = &path {
            let with = measure_rate(&scenario, threads, Some(path))?;
            recording_ns.push(1e9 / with - 1e9 / rate);
        }
    }
    rates.sort_by(f64::total_cmp);
    let median_rate = rates[rates.len() / 2];
    let recording_bytes = path.and_then(|p| std::fs::metadata(p).map(|m| m.len()).ok());
    Ok(BenchRow {
        fleet: kind,
        robots,
        ticks,
        repeats: rates.len(),
        threads,
        steps_per_s_median: median_rate,
        steps_per_s_min: rates[0],
        steps_per_s_max: rates[rates.len() - 1],
        ns_per_robot_step_median: 1e9 / median_rate,
        recording_ns_per_robot_step: (!recording_ns.is_empty()).then(|| median(recording_ns)),
        recording_bytes,
        peak_rss_mib: peak_rss_mib(),
    })
}

/// The table printed for a set of rows.
pub fn table(rows: &[BenchRow]) -> String {
    let mut out = String::from(
        "fleet   robots  threads  ticks  runs  robot-steps/s (median)  spread (min..max)        ns/robot-step  recording ns/robot-tick  rrd bytes  peak RSS MiB\n",
    );
    for r in rows {
        let rec = r
            .recording_ns_per_robot_step
            .map_or("-".to_owned(), |v| format!("{v:.0}"));
        let bytes = r.recording_bytes.map_or("-".to_owned(), |v| v.to_string());
        out += &format!(
            "{:<6}  {:>6}  {:>7}  {:>5}  {:>4}  {:>22.0}  {:>10.0}..{:<10.0}  {:>13.0}  {:>23}  {:>9}  {:>12.1}\n",
            r.fleet.as_str(),
            r.robots,
            r.threads,
            r.ticks,
            r.repeats,
            r.steps_per_s_median,
            r.steps_per_s_min,
            r.steps_per_s_max,
            r.ns_per_robot_step_median,
            rec,
            bytes,
            r.peak_rss_mib
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::graphs::components;
    use mesh_node::metrics::min_separation_m;
    use mesh_node::spatial::Grid;

    #[test]
    fn a_sparse_fleet_is_connected_with_degree_at_most_six_and_nothing_in_sensing_range() {
        for robots in [1, 2, 7, 100, 1000] {
            let sc = fleet(Fleet::Sparse, robots, 10, 3);
            let Graph::Fixed(edges) = &sc.graph else {
                panic!("a sparse fleet has a fixed graph")
            };
            let mut links = vec![Vec::new(); robots];
            for &(a, b) in edges {
                links[a].push(b);
                links[b].push(a);
            }
            assert_eq!(components(&links), 1, "{robots} robots");
            assert!(links.iter().all(|l| l.len() <= 6), "{robots} robots");
            let starts: Vec<_> = sc.robots.iter().map(|r| r.start_m).collect();
            let closest = min_separation_m(&starts, &Grid::build(&starts, sc.gains.sensing_radius_m));
            assert!(
                closest.is_none_or(|d| d > sc.gains.sensing_radius_m),
                "{robots} robots: {closest:?} m"
            );
        }
    }

    #[test]
    fn a_sparse_fleet_forms_with_no_robot_ever_in_another_s_sensing_radius() {
        for seed in [1, 2] {
            let sc = fleet(Fleet::Sparse, 100, 300, seed);
            let report = run_with(&sc, &mut NoObserver, RunOptions::default()).expect("no observer to fail");
            let closest = report.min_separation_m.expect("100 robots");
            assert!(closest > sc.gains.sensing_radius_m, "seed {seed}: {closest} m");
            assert_eq!(report.avoidance_time_fraction, 0.0, "seed {seed}");
            assert!(report.converged_at_s.is_some(), "seed {seed}: formed within 30 s");
        }
    }
}
