//! `sim-mesh`: run a scenario of simulated robots and report.

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use mesh_viz::MeshLogger;
use mesh_viz::logger::DrawOptions;
use mesh_viz::mcap_log::McapLog;
use sim_mesh::observers::{Fanout, Interrupt, Interrupted, Progress, Recorder};
use sim_mesh::scenario::Scenario;
use sim_mesh::trace::TraceWriter;
use sim_mesh::{Delivery, RunOptions, TickObserver, run_with};
use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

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

#[derive(clap::Args)]
struct RunArgs {
    /// Scenario file (TOML, see docs/scenarios.md); the embedded paper-fig4 when omitted.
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
    /// Record the run here (open it with `rerun FILE.rrd`) [default: runs/<scenario>.rrd].
    #[arg(long, value_name = "FILE.rrd")]
    rrd: Option<PathBuf>,
    /// Do not write a recording file.
    #[arg(long, conflicts_with = "rrd")]
    no_rrd: bool,
    /// Also write the run as ROS 2 messages into this MCAP file (odometry, poses and
    /// transforms per robot, the fleet metrics; open it in Foxglove or `ros2 bag info`).
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
    /// Stream to a running Rerun viewer (default URL rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = mesh_viz::sink::DEFAULT_VIEWER_URL)]
    connect: Option<String>,
    /// Spawn the Rerun viewer (`rerun` on PATH) and stream to it.
    #[arg(long)]
    spawn: bool,
    /// How the robots talk.
    #[arg(long, value_enum, default_value = "lockstep")]
    mesh: MeshKind,
    /// With --mesh lockstep: pass every state through the real codec (encoded by its
    /// sender, decoded and checked by each receiver's inbox) instead of as a typed
    /// message; the report is the same, the run slower.
    #[arg(long)]
    encoded: bool,
    /// With --mesh lockstep: threads that tick the robots (the report is the same for
    /// any count).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    threads: u16,
    /// With --mesh zenoh: an endpoint (e.g. tcp/127.0.0.1:7447) where outside clients can
    /// join the simulated mesh.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Option<String>,
    /// With --mesh zenoh: link every session over mutual TLS with the certificates in
    /// DIR (ca.crt, <robot id>.crt/.key for every robot, operator.crt/.key), as
    /// `scripts/fleet-certs.sh DIR <ids...> operator` issues them; --listen is then a
    /// tls/ endpoint.
    #[arg(long, value_name = "DIR")]
    tls_dir: Option<PathBuf>,
}

#[derive(clap::Args)]
struct SweepArgs {
    /// Seed of the sweep; every scenario's seed derives from it, its class, size and index.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Scenarios per class and fleet size.
    #[arg(long, default_value_t = 6)]
    count: usize,
    /// Fleet sizes, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "5,10,20,50,100")]
    robots: Vec<usize>,
    /// Scenario classes, comma-separated [default: all].
    #[arg(long, value_enum, value_delimiter = ',')]
    classes: Vec<sim_mesh::sweep::ScenarioClass>,
    /// Simulated time of every scenario, s.
    #[arg(long, default_value_t = 300.0)]
    duration_s: f64,
    /// Worker threads (the results do not depend on it).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Write every scenario's outcome and the table's figures as JSON here.
    #[arg(long, value_name = "FILE.json")]
    json: Option<PathBuf>,
    /// Also write every generated scenario into DIR as <name>.toml (rerun one with
    /// `sim-mesh run DIR/<name>.toml`).
    #[arg(long, value_name = "DIR")]
    dump: Option<PathBuf>,
    /// List every failed scenario (name, class, size, seed, why, and how it was drawn)
    /// after the table.
    #[arg(long)]
    failures: bool,
    /// Let neighbours trade their formation slots (`trade_slots` in `[gains]`), for
    /// interchangeable robots; a robot keeps its own slot otherwise.
    #[arg(long)]
    trade_slots: bool,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario, print its metrics, and record it for the Rerun viewer.
    Run(RunArgs),
    /// Measure and print a table (use a release build). Lockstep: throughput on
    /// generated fleets (radio range, about six neighbours each, avoidance on; or sparse:
    /// a fixed graph, nothing to avoid). Zenoh:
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
        /// With --mesh zenoh: how the nodes are linked: `radio` (a lattice, each node
        /// linked to its up to eight lattice neighbours through a simulated radio),
        /// `full` (every node to every other, by gossip) or `multicast` (every node to
        /// every other, found by multicast scouting; needs an interface that carries
        /// multicast, e.g. inside `scripts/netns-mesh.sh exec h0`).
        #[arg(long, value_enum, default_value = "radio")]
        links: sim_mesh::mesh_bench::Links,
        /// Control ticks per run.
        #[arg(long, default_value_t = 100)]
        ticks: u64,
        /// Runs per size (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Write the rows as JSON here too.
        #[arg(long, value_name = "FILE.json")]
        json: Option<PathBuf>,
        /// Lockstep: also measure the cost of recording, writing the .rrd files here.
        #[arg(long, value_name = "DIR")]
        record_dir: Option<PathBuf>,
        /// Lockstep: threads that tick the robots.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
        threads: u16,
        /// Lockstep: which fleet: `radio` (about six robots in radio range, avoidance and
        /// the links kept live) or `sparse` (a fixed graph of degree up to six, robots
        /// beyond each other's sensing radius: the law without avoidance).
        #[arg(long, value_enum, default_value = "radio")]
        fleet: sim_mesh::bench::Fleet,
    },
    /// Stress sweep: seeded random scenarios of every class (docs/robustness.md) run in
    /// lockstep with default gains; prints success, convergence time, collisions, graph
    /// splits and turn-rate reversals by class and fleet size.
    Sweep(SweepArgs),
    /// Compare two sets of sweep results (`sweep --json`) scenario by scenario, matched
    /// by name and seed: failures, success rate, collisions, splits, reversals and
    /// median convergence of each side, the cells whose failures changed, and every
    /// scenario that succeeded on one side only (docs/robustness.md, "Judging a change").
    Compare {
        /// Sweep results before the change (one or more `sweep --json` files).
        #[arg(long, num_args = 1.., required = true, value_name = "FILE.json")]
        before: Vec<PathBuf>,
        /// Sweep results after the change, of the same sweeps.
        #[arg(long, num_args = 1.., required = true, value_name = "FILE.json")]
        after: Vec<PathBuf>,
    },
    /// Run real zenoh nodes for a long time under churn (robots leave and come back,
    /// formations switch), recorded in segments, and check that nothing fails and that
    /// memory stays flat. Exits 1 when it does not pass.
    Soak {
        /// Robots (on a lattice, each linked to its lattice neighbours).
        #[arg(long, default_value_t = 50)]
        robots: usize,
        /// Length of the run, minutes.
        #[arg(long, default_value_t = 10.0)]
        minutes: f64,
        /// One robot leaves and one comes back this often, s.
        #[arg(long, default_value_t = 3.0)]
        churn_period_s: f64,
        /// The formation switches this often, s.
        #[arg(long, default_value_t = 20.0)]
        formation_period_s: f64,
        /// Where the recording segments go (soak-000.rrd, ...).
        #[arg(long, value_name = "DIR", default_value = "runs/soak")]
        rrd_dir: PathBuf,
        /// Do not record.
        #[arg(long)]
        no_rrd: bool,
        /// Length of one recording segment, s.
        #[arg(long, default_value_t = 60.0)]
        segment_s: f64,
        /// Memory may grow by at most this after the warm-up (the first fifth), MiB.
        #[arg(long, default_value_t = 32.0)]
        max_rss_growth_mib: f64,
        /// Seed for who leaves.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Write the report (with every memory sample) as JSON here.
        #[arg(long, value_name = "FILE.json")]
        report: Option<PathBuf>,
    },
}

fn run_scenario(args: RunArgs) -> anyhow::Result<ExitCode> {
    let mut sc = match &args.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::default_scenario()?,
    };
    if let Some(seed) = args.seed {
        sc.seed = seed;
    }
    if let Some(d) = args.duration_s {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--duration-s must be positive, got {d}");
        sc.duration_s = d;
    }
    anyhow::ensure!(
        args.listen.is_none() || args.mesh == MeshKind::Zenoh,
        "--listen needs --mesh zenoh"
    );
    anyhow::ensure!(
        args.tls_dir.is_none() || args.mesh == MeshKind::Zenoh,
        "--tls-dir needs --mesh zenoh"
    );
    anyhow::ensure!(
        !args.encoded || args.mesh == MeshKind::Lockstep,
        "--encoded needs --mesh lockstep"
    );
    let rrd = match (&args.rrd, args.no_rrd) {
        (_, true) => None,
        (Some(path), false) => Some(path.clone()),
        (None, false) => Some(PathBuf::from("runs").join(format!("{}.rrd", sc.name))),
    };
    let output = mesh_viz::sink::Output {
        rrd: rrd.clone(),
        connect: args.connect.clone(),
        spawn: args.spawn,
    };

    let interrupted = Arc::new(AtomicBool::new(false));
    let flag = interrupted.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).context("cannot install the Ctrl-C handler")?;

    let mut recorder = if output.is_empty() {
        None
    } else {
        let rec = mesh_viz::sink::open("robot-mesh", &output)?;
        let logger = MeshLogger::new(
            rec,
            DrawOptions {
                body_radius_m: sc.gains.body_radius_m,
                ..DrawOptions::default()
            },
        );
        logger.log_obstacles(&sc.obstacles)?;
        Some(Recorder(logger))
    };
    let mut mcap = match &args.mcap {
        Some(path) => Some(Recorder(McapLog::create(path)?)),
        None => None,
    };
    let mut trace = match &args.trace {
        Some(path) => {
            let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
            Some(TraceWriter::new(BufWriter::new(file))?)
        }
        None => None,
    };
    let ticks = ((sc.duration_s / sc.control_period_s).round() as u64).max(1);
    let mut progress = std::io::stdout().is_terminal().then(|| Progress::new(ticks));
    let mut stop = Interrupt(interrupted.clone());
    let mut observers: Vec<&mut dyn TickObserver> = vec![&mut stop];
    if let Some(r) = recorder.as_mut() {
        observers.push(r);
    }
    if let Some(m) = mcap.as_mut() {
        observers.push(m);
    }
    if let Some(t) = trace.as_mut() {
        observers.push(t);
    }
    if let Some(p) = progress.as_mut() {
        observers.push(p);
    }
    let mut all = Fanout(observers);
    let result = match args.mesh {
        MeshKind::Zenoh => tokio::runtime::Runtime::new()?.block_on(sim_mesh::mesh_run::run_on_mesh(
            &sc,
            args.listen.clone(),
            args.tls_dir.as_deref(),
            &mut all,
        )),
        MeshKind::Lockstep => {
            let delivery = if args.encoded {
                Delivery::Encoded
            } else {
                Delivery::Typed
            };
            let threads = usize::from(args.threads);
            run_with(&sc, &mut all, RunOptions { delivery, threads })
        }
    };
    drop(all);
    drop(progress);
    if let Some(t) = trace {
        t.finish()?;
    }
    // Finished on an interrupt too: the summary makes the file whole.
    if let Some(Recorder(log)) = mcap {
        log.finish()?;
    }
    if let Some(Recorder(logger)) = &recorder
        && let Err(e) = logger.flush(Duration::from_secs(10))
    {
        eprintln!("warning: {e} (the recording file, if any, is still complete)");
    }
    drop(recorder);
    let report = match result {
        Ok(report) => report,
        Err(e) if e.downcast_ref::<Interrupted>().is_some() => {
            eprintln!("{e}");
            if let Some(path) = &rrd {
                eprintln!(
                    "recording so far: {} (open it with `rerun {}`)",
                    path.display(),
                    path.display()
                );
            }
            if let Some(path) = &args.mcap {
                eprintln!("ROS 2 messages so far: {}", path.display());
            }
            return Ok(ExitCode::from(130));
        }
        Err(e) => return Err(anyhow::anyhow!(e)),
    };
    print!("{report}");
    if let Some(path) = &args.report {
        let json = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, json + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &rrd {
        println!(
            "recording               {} (open it with `rerun {}`)",
            path.display(),
            path.display()
        );
    }
    if let Some(path) = &args.mcap {
        println!("ROS 2 messages (MCAP)   {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn run_sweep(args: SweepArgs) -> anyhow::Result<ExitCode> {
    let options = sim_mesh::sweep::SweepOptions {
        seed: args.seed,
        count: args.count,
        robots: args.robots,
        classes: if args.classes.is_empty() {
            sim_mesh::sweep::ScenarioClass::ALL.to_vec()
        } else {
            args.classes
        },
        duration_s: args.duration_s,
        threads: args.threads,
        trade_slots: args.trade_slots,
    };
    if let Some(dir) = &args.dump {
        let paths = sim_mesh::sweep::dump_all(&options, dir)?;
        eprintln!("wrote {} scenario files to {}", paths.len(), dir.display());
    }
    let total = options.plan().len() as u64;
    let bar = std::io::stderr()
        .is_terminal()
        .then(|| indicatif::ProgressBar::new(total));
    let report = sim_mesh::sweep::sweep(&options, &|_| {
        if let Some(bar) = &bar {
            bar.inc(1);
        }
    })?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    print!("{}", report.table());
    let failed = report.totals.scenarios - report.totals.successes;
    if args.failures {
        print!("{}", report.failures());
    } else if failed > 0 {
        println!("{failed} scenarios failed; --failures lists them, --dump DIR writes them to rerun");
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

fn main() -> anyhow::Result<ExitCode> {
    match Cli::parse().command {
        Cmd::Run(args) => run_scenario(args),
        Cmd::Sweep(args) => run_sweep(args),
        Cmd::Compare { before, after } => {
            let before = sim_mesh::sweep::compare::load(&before)?;
            let after = sim_mesh::sweep::compare::load(&after)?;
            print!("{}", sim_mesh::sweep::Comparison::new(before, after)?);
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Soak {
            robots,
            minutes,
            churn_period_s,
            formation_period_s,
            rrd_dir,
            no_rrd,
            segment_s,
            max_rss_growth_mib,
            seed,
            report,
        } => {
            let options = sim_mesh::soak::SoakOptions {
                robots,
                duration_s: minutes * 60.0,
                churn_period_s,
                formation_period_s,
                record_dir: (!no_rrd).then_some(rrd_dir),
                segment_s,
                seed,
                max_rss_growth_mib,
            };
            let r = tokio::runtime::Runtime::new()?
                .block_on(sim_mesh::soak::soak(&options))
                .map_err(|e| anyhow::anyhow!(e))?;
            print!("{r}");
            if let Some(path) = &report {
                std::fs::write(path, serde_json::to_string_pretty(&r)? + "\n")
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(if r.passed { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
        Cmd::Bench {
            robots,
            mesh: MeshKind::Zenoh,
            window_s,
            links,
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
                    .block_on(sim_mesh::mesh_bench::measure(n, links, window, Some(binary.clone())))
                    .map_err(|e| anyhow::anyhow!(e))?;
                rows.push(row);
            }
            print!("{}", sim_mesh::mesh_bench::table(&rows));
            if let Some(path) = &json {
                std::fs::write(path, serde_json::to_string_pretty(&rows)? + "\n")
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Bench {
            robots,
            ticks,
            repeats,
            json,
            record_dir,
            threads,
            fleet,
            ..
        } => {
            anyhow::ensure!(ticks > 0 && repeats > 0, "--ticks and --repeats must be positive");
            let mut rows = Vec::with_capacity(robots.len());
            for n in robots {
                anyhow::ensure!(n > 0, "--robots sizes must be positive");
                rows.push(
                    sim_mesh::bench::measure(fleet, n, ticks, repeats, usize::from(threads), record_dir.as_deref())
                        .map_err(|e| anyhow::anyhow!(e))?,
                );
            }
            print!("{}", sim_mesh::bench::table(&rows));
            if let Some(path) = &json {
                std::fs::write(path, serde_json::to_string_pretty(&rows)? + "\n")
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
