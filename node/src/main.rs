//! `mesh-node`: one robot on the mesh, and the operator commands that need no server.

use anyhow::{Context, bail};
use bridge_create::driver::MAX_WHEEL_SPEED_MPS;
use clap::{Parser, Subcommand, ValueEnum};
use mesh_node::RobotId;
use mesh_node::authority::{Authority, CommandKind, Signer};
use mesh_node::base::Base;
use mesh_node::base::SimBase;
use mesh_node::cli::MeshArgs;
use mesh_node::clock::MonotonicClock;
use mesh_node::config::{CreateModel, MeshOverrides, RobotConfig};
use mesh_node::control::{DriveLimits, Objective, Pose};
use mesh_node::controller::Formation;
use mesh_node::create_base::CreateBase;
use mesh_node::mesh;
use mesh_node::operator::{FleetWatch, Row};
use mesh_node::process::{init_logging, shutdown_signal};
use mesh_node::ros2::base::Ros2Base;
use mesh_node::ros2::face::Ros2Config;
use mesh_node::runtime::{Node, NodeOptions};
use mesh_node::wire::{self, StopMsg};
use nalgebra::Vector2;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A robot of a peer-to-peer formation mesh (Jin & Gans 2017 over zenoh).
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

// jemalloc hands back what a departed peer's zenoh state used; glibc's per-thread
// arenas keep much of it (the soak in docs/reliability.md).
#[global_allocator]
static ALLOCATOR: tikv_jemallocator::Jemalloc = tikv_jemallocator::Jemalloc;

#[derive(Clone, Copy, ValueEnum)]
enum BaseKind {
    /// A simulated unicycle in this process.
    Sim,
    /// An iRobot Create on a serial port (--port, --model).
    Create,
    /// A ROS 2 base: Twist on <ns>/cmd_vel, Odometry from <ns>/odom (robot.toml [ros2]).
    Ros2,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one robot until Ctrl-C or SIGTERM.
    Run {
        #[command(flatten)]
        mesh: MeshArgs,
        /// Robot id ([A-Za-z0-9_-]{1,32}).
        #[arg(long)]
        id: Option<String>,
        /// robot.toml (see docs/mesh-node.md); defaults apply without it.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The robot base.
        #[arg(long, value_enum, default_value = "sim")]
        base: BaseKind,
        /// Serial port of the Create, e.g. /dev/ttyUSB0 (replaces [create] port).
        #[arg(long)]
        port: Option<String>,
        /// Which Create (replaces [create] model).
        #[arg(long, value_enum)]
        model: Option<CreateModel>,
        /// Start x, m: the sim base's, or the Create's odometry origin (replaces [start] x_m).
        #[arg(long, allow_hyphen_values = true)]
        x_m: Option<f64>,
        /// Start y, m (replaces [start] y_m).
        #[arg(long, allow_hyphen_values = true)]
        y_m: Option<f64>,
        /// Start heading, degrees (replaces [start] heading_deg).
        #[arg(long, allow_hyphen_values = true)]
        heading_deg: Option<f64>,
    },
    /// Command a formation to the fleet (FILE.toml: rev, objective, [offsets_m]).
    Formation {
        /// The formation file.
        file: PathBuf,
        #[command(flatten)]
        mesh: MeshArgs,
        /// Keep publishing for this long, s, so robots that connect meanwhile get it;
        /// then print how many robots hold it.
        #[arg(long, default_value_t = 2.0)]
        for_s: f64,
    },
    /// Stop every robot of the fleet (they hold until resume).
    Stop {
        #[command(flatten)]
        mesh: MeshArgs,
        /// Why, for the robots' logs.
        #[arg(long, default_value = "operator")]
        reason: String,
        /// Keep publishing for this long, s; then print how many robots hold it.
        #[arg(long, default_value_t = 2.0)]
        for_s: f64,
    },
    /// Resume every robot of the fleet.
    Resume {
        #[command(flatten)]
        mesh: MeshArgs,
        /// Keep publishing for this long, s; then print how many robots hold it.
        #[arg(long, default_value_t = 2.0)]
        for_s: f64,
    },
    /// List every robot of the connected fleet, heard directly or through the digests
    /// robots relay: hop distance, age of the information, mode, neighbours, formation,
    /// stop, drops and rejections, pose.
    List {
        #[command(flatten)]
        mesh: MeshArgs,
        /// Listen for this long before printing, s.
        #[arg(long, default_value_t = 2.0)]
        wait_s: f64,
        /// Print JSON (an array of robots) instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// A formation file.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FormationFile {
    /// Revision; default: milliseconds since the UNIX epoch, so a later command wins.
    rev: Option<u64>,
    /// "formation" (default) or "heading".
    #[serde(default)]
    objective: Objective,
    /// Offsets, [x, y] m, world frame.
    #[serde(default)]
    offsets_m: BTreeMap<String, [f64; 2]>,
}

/// What `run` was asked for.
struct RunArgs {
    mesh: MeshArgs,
    id: Option<String>,
    config: Option<PathBuf>,
    base: BaseKind,
    port: Option<String>,
    model: Option<CreateModel>,
    start: (Option<f64>, Option<f64>, Option<f64>),
}

async fn run_robot(args: RunArgs) -> anyhow::Result<()> {
    let RunArgs {
        mesh,
        id,
        config,
        base,
        port,
        model,
        start,
    } = args;
    let cfg = match &config {
        Some(path) => RobotConfig::load(path)?,
        None => RobotConfig::default(),
    };
    let fleet = mesh.fleet(cfg.fleet.as_deref())?;
    let id_text = id
        .as_deref()
        .or(cfg.id.as_deref())
        .context("--id is required (or `id` in the config)")?;
    let id = RobotId::new(id_text).with_context(|| format!("--id {id_text:?}"))?;
    let overrides = MeshOverrides {
        listen: mesh.listen.clone(),
        connect: mesh.connect.clone(),
        no_multicast: mesh.no_multicast,
        no_gossip: mesh.no_gossip,
        tls: mesh.tls.identity(),
    };
    let settings = cfg.mesh_settings(fleet, id, &overrides)?;
    let ros2 = cfg.ros2(matches!(base, BaseKind::Ros2))?;
    let options = NodeOptions {
        controller: cfg.controller()?.into(),
        external_pose_timeout_s: cfg.external_pose_timeout_s()?,
        authority: Authority::for_settings(fleet, &settings)?,
        ..NodeOptions::new(fleet, id)
    };
    let x = start.0.unwrap_or(cfg.start.x_m);
    let y = start.1.unwrap_or(cfg.start.y_m);
    let heading = start.2.unwrap_or(cfg.start.heading_deg);
    if !(x.is_finite() && y.is_finite() && heading.is_finite()) {
        bail!("the start pose must be finite, got ({x}, {y}, {heading} deg)");
    }
    let start = Pose::new(x, y, heading.to_radians());
    let clock = MonotonicClock::new();
    match base {
        BaseKind::Sim => {
            let session = mesh::open(&settings).await?;
            run_on(options, session, &ros2, SimBase::new(clock.clone(), start), clock).await
        }
        BaseKind::Ros2 => {
            let session = mesh::open(&settings).await?;
            let ns = ros2.base_namespace_for(&id);
            let timeout = Duration::from_millis(ros2.odom_timeout_ms);
            let base = Ros2Base::declare(&session, &ros2, ros2.base_keys, &ns, timeout, start).await?;
            tracing::info!(namespace = %ns, keys = ?ros2.base_keys, "driving a ROS 2 base");
            run_on(options, session, &ros2, base, clock).await
        }
        BaseKind::Create => {
            let driver = cfg.create_driver(port.as_deref(), model)?;
            // The law plans with the robot's real wheel base, and never past its wheels.
            let mut options = options;
            let drive = DriveLimits {
                wheel_base_m: driver.model.wheel_base_m(),
                max_wheel_speed_mps: options.controller.drive.max_wheel_speed_mps.min(MAX_WHEEL_SPEED_MPS),
                ..options.controller.drive
            };
            Arc::make_mut(&mut options.controller).drive = drive;
            let port = driver.port.clone();
            // The driver blocks while it connects; it retries for its connect timeout.
            let base = tokio::task::spawn_blocking(move || CreateBase::connect(driver, start)).await??;
            tracing::info!(%port, "connected to the Create");
            let session = mesh::open(&settings).await?;
            run_on(options, session, &ros2, base, clock).await
        }
    }
}

/// Runs the node on `base` until Ctrl-C or SIGTERM; the base is dropped on the way out
/// (a Create is then stopped and left in Passive).
async fn run_on<B: Base + 'static>(
    options: NodeOptions,
    session: zenoh::Session,
    ros2: &Ros2Config,
    base: B,
    clock: MonotonicClock,
) -> anyhow::Result<()> {
    let (id, fleet) = (options.id, options.fleet);
    let mut node = Node::start_on(options, session, base, clock).await?;
    if ros2.enabled {
        node.enable_ros2(ros2).await?;
        if let Some(face) = node.ros2() {
            tracing::info!(node_token = %face.names().node_token, "on the ROS 2 graph");
        }
    }
    tracing::info!(robot = %id, fleet = %fleet, "running");
    node.run_until(shutdown_signal()).await?;
    tracing::info!(robot = %id, "stopped and left the mesh");
    Ok(())
}

/// What an operator command is acknowledged by: the robots that hold it.
type Holds = fn(&Row, u64) -> bool;

/// Puts the command `bytes` of `kind` on `key` every 200 ms for `for_s`, watching the
/// fleet meanwhile, and reports how many robots hold `mark` (the revision or epoch
/// sent) by the end. With a TLS identity the command goes signed with its key, as
/// robots under access control require (`docs/security.md`).
async fn publish_for(
    mesh: &MeshArgs,
    (kind, key, bytes): (CommandKind, String, Vec<u8>),
    for_s: f64,
    mark: u64,
    holds: Holds,
) -> anyhow::Result<()> {
    anyhow::ensure!(for_s.is_finite() && for_s >= 0.0, "--for-s must be >= 0, got {for_s}");
    let fleet = mesh.fleet(None)?;
    // The settings check the TLS files first, so a bad one is named by its flag.
    let settings = mesh.settings()?;
    let bytes = match &settings.tls {
        Some(tls) => wire::encode_signed(&bytes, &Signer::from_identity(tls)?.sign(fleet, kind, &bytes)),
        None => bytes,
    };
    let session = mesh::open(&settings).await?;
    let watch = FleetWatch::start(&session, fleet).await?;
    let sent = Instant::now();
    let deadline = sent + Duration::from_secs_f64(for_s);
    loop {
        session
            .put(&key, bytes.clone())
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        if Instant::now() >= deadline {
            break;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let (acked, known) = watch.acknowledged(sent, |r| holds(r, mark));
    println!("acknowledged by {acked} of {known} robots known");
    session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

/// Stops (`stop`) or resumes the fleet with a new epoch, as `mesh-node stop`/`resume`.
async fn halt(mesh: &MeshArgs, stop: bool, reason: String, for_s: f64) -> anyhow::Result<()> {
    let fleet = mesh.fleet(None)?;
    let epoch = unix_ms()?;
    let msg = StopMsg {
        stop,
        reason,
        epoch: Some(epoch),
    };
    println!(
        "{} epoch {epoch} to fleet {fleet}",
        if stop { "stop" } else { "resume" }
    );
    let holds: Holds = if stop {
        |r, epoch| r.stop_epoch >= epoch && r.stopped
    } else {
        |r, epoch| r.stop_epoch >= epoch && !r.stopped
    };
    let command = (CommandKind::Stop, fleet.stop(), wire::encode_stop(&msg));
    publish_for(mesh, command, for_s, epoch, holds).await
}

/// Milliseconds since the Unix epoch: the default formation revision and the stop
/// epoch, so a later command from any operator with a sane clock is newer.
fn unix_ms() -> anyhow::Result<u64> {
    Ok(std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)?
        .as_millis() as u64)
}

fn load_formation(file: &PathBuf) -> anyhow::Result<Formation> {
    let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let f: FormationFile = toml::from_str(&text).with_context(|| format!("{}", file.display()))?;
    let rev = match f.rev {
        Some(rev) => rev,
        None => unix_ms()?,
    };
    let mut offsets_m = BTreeMap::new();
    for (name, [x, y]) in f.offsets_m {
        let id = RobotId::new(&name).with_context(|| format!("offsets_m.{name}"))?;
        if !(x.is_finite() && y.is_finite()) {
            bail!("offsets_m.{name}: offsets must be finite");
        }
        offsets_m.insert(id, Vector2::new(x, y));
    }
    if f.objective == Objective::Formation && offsets_m.is_empty() {
        bail!("offsets_m: the formation objective needs an offset for every robot");
    }
    Ok(Formation {
        rev,
        objective: f.objective,
        offsets_m,
    })
}

async fn list(mesh: &MeshArgs, wait_s: f64, json: bool) -> anyhow::Result<()> {
    anyhow::ensure!(
        wait_s.is_finite() && wait_s > 0.0,
        "--wait-s must be positive, got {wait_s}"
    );
    let fleet = mesh.fleet(None)?;
    let session = mesh::open(&mesh.settings()?).await?;
    let watch = FleetWatch::start(&session, fleet).await?;
    tokio::time::sleep(Duration::from_secs_f64(wait_s)).await;
    let rows = watch.rows();
    session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "{:<12} {:<5} {:>4} {:>6} {:<10} {:>10} {:>14} {:<7} {:>7} {:>8} {:>7}  pose (x m, y m, heading deg)",
        "robot", "alive", "hops", "age_s", "mode", "neighbours", "rev", "stopped", "dropped", "rejected", "bump_s"
    );
    for r in &rows {
        println!(
            "{:<12} {:<5} {:>4} {:>6.1} {:<10} {:>10} {:>14} {:<7} {:>7} {:>8} {:>7}  ({:.2}, {:.2}, {:.1})",
            r.id,
            if r.alive { "yes" } else { "no" },
            r.hops,
            r.age_s,
            r.mode,
            r.neighbours,
            r.rev,
            if r.stopped { "yes" } else { "no" },
            r.dropped,
            r.rejected.map_or("-".to_owned(), |n| n.to_string()),
            r.bump_s.map_or("-".to_owned(), |b| format!("{b:.1}")),
            r.x_m,
            r.y_m,
            r.heading_deg
        );
    }
    Ok(())
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    init_logging();
    match Cli::parse().command {
        Cmd::Run {
            mesh,
            id,
            config,
            base,
            port,
            model,
            x_m,
            y_m,
            heading_deg,
        } => {
            run_robot(RunArgs {
                mesh,
                id,
                config,
                base,
                port,
                model,
                start: (x_m, y_m, heading_deg),
            })
            .await
        }
        Cmd::Formation { file, mesh, for_s } => {
            let fleet = mesh.fleet(None)?;
            let f = load_formation(&file)?;
            println!("formation rev {} to fleet {fleet}", f.rev);
            let bytes = wire::encode_formation(&f);
            let command = (CommandKind::Formation, fleet.formation(), bytes);
            publish_for(&mesh, command, for_s, f.rev, |r, rev| r.rev >= rev).await
        }
        Cmd::Stop { mesh, reason, for_s } => halt(&mesh, true, reason, for_s).await,
        Cmd::Resume { mesh, for_s } => halt(&mesh, false, "operator".into(), for_s).await,
        Cmd::List { mesh, wait_s, json } => list(&mesh, wait_s, json).await,
    }
}
