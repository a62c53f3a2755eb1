//! `sim-mesh`: run a scenario of simulated robots and report.

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use sim_mesh::scenario::Scenario;
use sim_mesh::trace::TraceWriter;
use sim_mesh::{NoObserver, TickObserver, run};
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

/// Simulated robot fleets running the mesh-node control law.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum MeshKind {
    /// Every controller ticks on one simulated clock, no network (fast, deterministic).
    Lockstep,
    /// Every robot is a real node with its own zenoh session on loopback, in real time.
    Zenoh,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario in lockstep and print its metrics.
    Run {
        /// Scenario file (TOML, see docs/scenarios.md); the embedded paper-fig4 when
        /// omitted.
        scenario: Option<PathBuf>,
        /// Seed for noise and radio loss, replacing the scenario's.
        #[arg(long)]
        seed: Option<u64>,
        /// Simulated time to run, s, replacing the scenario's.
        #[arg(long)]
        duration_s: Option<f64>,
        /// Write the report as JSON here.
        #[arg(long, value_name = "FILE.json")]
        report: Option<PathBuf>,
        /// Write one CSV row per robot per control tick here: t,id,x,y,theta,v,w,mode.
        #[arg(long, value_name = "FILE.csv")]
        trace: Option<PathBuf>,
        /// How the robots talk.
        #[arg(long, value_enum, default_value = "lockstep")]
        mesh: MeshKind,
        /// With --mesh zenoh: an endpoint (e.g. tcp/127.0.0.1:7447) where outside clients
        /// can join the simulated mesh.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Option<String>,
    },
    /// Measure and print a table (use a release build). Lockstep: throughput on
    /// generated fleets (radio range, about six neighbours each, avoidance on). Zenoh:
    /// discovery, state latency, CPU and memory per peer, time to notice a lost peer.
    Bench {
        /// Fleet sizes, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "10,100,1000")]
        robots: Vec<usize>,
        /// What to measure.
        #[arg(long, value_enum, default_value = "lockstep")]
        mesh: MeshKind,
        /// With --mesh zenoh: how long latency and CPU are sampled per size, s.
        #[arg(long, default_value_t = 5.0)]
        window_s: f64,
        /// Control ticks per run.
        #[arg(long, default_value_t = 100)]
        ticks: u64,
        /// Runs per size (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Write the rows as JSON here too.
        #[arg(long, value_name = "FILE.json")]
        json: Option<PathBuf>,
    },
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Cmd::Run {
            scenario,
            seed,
            duration_s,
            report,
            trace,
            mesh,
            listen,
        } => {
            let mut sc = match &scenario {
                Some(path) => Scenario::load(path)?,
                None => Scenario::default_scenario()?,
            };
            if let Some(seed) = seed {
                sc.seed = seed;
            }
            if let Some(d) = duration_s {
                anyhow::ensure!(d.is_finite() && d > 0.0, "--duration-s must be positive, got {d}");
                sc.duration_s = d;
            }
            anyhow::ensure!(
                listen.is_none() || mesh == MeshKind::Zenoh,
                "--listen needs --mesh zenoh"
            );
            let runtime = match mesh {
                MeshKind::Zenoh => Some(tokio::runtime::Runtime::new()?),
                MeshKind::Lockstep => None,
            };
            let go = |observer: &mut dyn TickObserver| match &runtime {
                Some(rt) => rt.block_on(sim_mesh::mesh_run::run_on_mesh(&sc, listen.clone(), observer)),
                None => run(&sc, observer),
            };
            let result = match &trace {
                Some(path) => {
                    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
                    let mut writer = TraceWriter::new(BufWriter::new(file))?;
                    let r = go(&mut writer);
                    writer.finish()?;
                    r
                }
                None => go(&mut NoObserver),
            };
            let result = result.map_err(|e| anyhow::anyhow!(e))?;
            print!("{result}");
            if let Some(path) = &report {
                let json = serde_json::to_string_pretty(&result)?;
                std::fs::write(path, json + "\n").with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(())
        }
        Cmd::Bench {
            robots,
            mesh: MeshKind::Zenoh,
            window_s,
            json,
            ..
        } => {
            anyhow::ensure!(window_s.is_finite() && window_s > 0.0, "--window-s must be positive");
            anyhow::ensure!(
                robots.iter().all(|n| *n >= 2),
                "--robots sizes must be at least 2 on the mesh"
            );
            let runtime = tokio::runtime::Runtime::new()?;
            let binary = std::env::current_exe()?.with_file_name(format!("mesh-node{}", std::env::consts::EXE_SUFFIX));
            let mut rows = Vec::with_capacity(robots.len());
            for n in robots {
                let window = std::time::Duration::from_secs_f64(window_s);
                let row = runtime
                    .block_on(sim_mesh::mesh_bench::measure(n, window, Some(binary.clone())))
                    .map_err(|e| anyhow::anyhow!(e))?;
                rows.push(row);
            }
            print!("{}", sim_mesh::mesh_bench::table(&rows));
            if let Some(path) = &json {
                std::fs::write(path, serde_json::to_string_pretty(&rows)? + "\n")
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(())
        }
        Cmd::Bench {
            robots,
            ticks,
            repeats,
            json,
            ..
        } => {
            anyhow::ensure!(ticks > 0 && repeats > 0, "--ticks and --repeats must be positive");
            let mut rows = Vec::with_capacity(robots.len());
            for n in robots {
                anyhow::ensure!(n > 0, "--robots sizes must be positive");
                rows.push(sim_mesh::bench::measure(n, ticks, repeats).map_err(|e| anyhow::anyhow!(e))?);
            }
            print!("{}", sim_mesh::bench::table(&rows));
            if let Some(path) = &json {
                std::fs::write(path, serde_json::to_string_pretty(&rows)? + "\n")
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(())
        }
    }
}
