//! `mesh-viz`: watch a live fleet in the Rerun viewer, or record it (`.rrd`, MCAP).

use clap::Parser;
use mesh_node::cli::MeshArgs;
use mesh_node::mesh;
use mesh_node::process::{init_logging, shutdown_signal};
use mesh_viz::MeshLogger;
use mesh_viz::logger::DrawOptions;
use mesh_viz::mcap_log::McapLog;
use mesh_viz::observer::{Heard, Observer};
use mesh_viz::sink::{self, Output};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A passive observer of a robot fleet: it joins the mesh without a liveliness token,
/// never publishes (so no robot counts it as a neighbour), and streams what it hears to
/// the Rerun viewer or into a recording.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// The fleet to watch (required) and how to reach it: from any one robot, the
    /// robots' digests show the whole connected fleet.
    #[command(flatten)]
    mesh: MeshArgs,
    /// Record into this .rrd file.
    #[arg(long, value_name = "FILE.rrd")]
    rrd: Option<PathBuf>,
    /// Write what is seen as ROS 2 messages into this MCAP file (odometry, poses and
    /// transforms per robot, the fleet metrics).
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
    /// Stream to a running Rerun viewer (default URL rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = sink::DEFAULT_VIEWER_URL)]
    viewer: Option<String>,
    /// Spawn the Rerun viewer (`rerun` on PATH) and stream to it.
    #[arg(long)]
    spawn: bool,
    /// Views per second.
    #[arg(long, default_value_t = 10.0)]
    rate_hz: f64,
    /// Stop after this long, s (default: until Ctrl-C or SIGTERM).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Body radius drawn for each robot, m.
    #[arg(long, default_value_t = 0.17)]
    body_radius_m: f64,
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    init_logging();
    let cli = Cli::parse();
    let fleet = cli.mesh.fleet(None)?;
    anyhow::ensure!(
        cli.rate_hz.is_finite() && cli.rate_hz > 0.0,
        "--rate-hz must be positive"
    );
    let output = Output {
        rrd: cli.rrd.clone(),
        connect: cli.viewer.clone(),
        spawn: cli.spawn,
    };
    anyhow::ensure!(
        !output.is_empty() || cli.mcap.is_some(),
        "nothing to do: give --rrd FILE, --viewer [URL], --spawn or --mcap FILE"
    );

    let mut logger = if output.is_empty() {
        None
    } else {
        Some(MeshLogger::new(
            sink::open("robot-mesh", &output)?,
            DrawOptions {
                body_radius_m: cli.body_radius_m,
                ..DrawOptions::default()
            },
        ))
    };
    let mut mcap = cli.mcap.as_deref().map(McapLog::create).transpose()?;
    let settings = cli.mesh.settings()?;
    let session = mesh::open(&settings).await?;
    let mut observer = Observer::join(&session, fleet).await?;
    // Learn the formation held now, as a late joiner does (a query, not a publication).
    observer.learn_formation(Duration::from_secs(1));
    tracing::info!(%fleet, "observing");

    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / cli.rate_hz);
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let end = cli.duration_s.map(|d| start + Duration::from_secs_f64(d.max(0.0)));
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    let mut step = 0u64;
    let result: anyhow::Result<()> = 'run: loop {
        tokio::select! {
            _ = &mut shutdown => break Ok(()),
            _ = tick.tick() => {
                if end.is_some_and(|e| Instant::now() >= e) {
                    break Ok(());
                }
                let t_s = start.elapsed().as_secs_f64();
                for h in observer.take_heard() {
                    let (level, text) = match h {
                        Heard::Joined(id) => ("INFO", format!("{id} joined")),
                        Heard::Left(id) => ("WARN", format!("{id} left")),
                        Heard::Formation(rev) => ("INFO", format!("formation rev {rev} published")),
                        Heard::Stop(true, why) => ("WARN", format!("stop ({why})")),
                        Heard::Stop(false, _) => ("INFO", "resume".to_owned()),
                        Heard::Rejected(sender, reason) => ("WARN", format!("rejected a message from {sender}: {reason}")),
                    };
                    if let Some(Err(e)) = logger.as_mut().map(|l| l.log_event(step, t_s, level, &text)) {
                        break 'run Err(e.into());
                    }
                }
                let logged = observer.with_view(step, t_s, |view| {
                    if let Some(l) = logger.as_mut() {
                        l.log(view)?;
                    }
                    mcap.as_mut().map_or(Ok(()), |m| m.log(view))
                });
                if let Err(e) = logged {
                    break Err(e.into());
                }
                step += 1;
            }
        }
    };
    let _ = session.close().await;
    if let Some(Err(e)) = logger.as_ref().map(|l| l.flush(Duration::from_secs(10))) {
        tracing::warn!("{e} (the recording file, if any, is still complete)");
    }
    drop(logger);
    if let Some(m) = mcap {
        m.finish()?;
    }
    result
}
