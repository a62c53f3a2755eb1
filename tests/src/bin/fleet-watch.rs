//! `fleet-watch`: prints every state, rejection and liveliness change of a fleet as one
//! JSON line (through `mesh_node::watch`), for test harnesses that run where the test
//! process cannot open a session itself (a network namespace). A passive peer: no token, no publications, so no robot counts it
//! as a neighbour. Finds the fleet by multicast scouting unless told where to connect.

use clap::Parser;
use mesh_node::mesh;
use std::io::Write;
use std::time::{Duration, Instant};

/// Print a fleet's states and liveliness changes as JSON lines.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// The fleet (required) and how to reach it (multicast scouting finds the fleet
    /// without endpoints).
    #[command(flatten)]
    mesh: mesh_node::cli::MeshArgs,
    /// Stop after this long, s.
    #[arg(long, default_value_t = 600.0)]
    for_s: f64,
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    use mesh_node::watch::{Watch, Watched};
    let cli = Cli::parse();
    anyhow::ensure!(cli.for_s.is_finite() && cli.for_s > 0.0, "--for-s must be positive");
    let fleet = cli.mesh.fleet(None)?;
    let session = mesh::open(&cli.mesh.settings()?).await?;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let _watch = Watch::start(
        &session,
        fleet,
        std::sync::Arc::new(move |w: Watched| {
            let _ = tx.send(w);
        }),
    )
    .await?;
    let start = Instant::now();
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(cli.for_s);
    let mut out = std::io::stdout().lock();
    while let Ok(Some(seen)) = tokio::time::timeout_at(deadline, rx.recv()).await {
        let at_s = start.elapsed().as_secs_f64();
        let line = match seen {
            Watched::State(m) => serde_json::json!({
                "kind": "state", "at_s": at_s, "id": m.id.as_str(), "seq": m.seq, "t_s": m.t_s,
                "x_m": m.pose.position_m.x, "y_m": m.pose.position_m.y, "heading_rad": m.pose.heading_rad,
                "v_mps": m.cmd_v_mps, "w_radps": m.cmd_w_radps, "mode": m.mode.as_str(),
                "rev": m.rev, "neighbours": m.neighbours, "rejected": m.rejected,
                "stopped": m.halt.map(|h| h.stopped), "dropped": m.dropped,
            }),
            Watched::Rejected { sender, reason, .. } => {
                serde_json::json!({"kind": "rejected", "at_s": at_s, "id": sender, "reason": reason})
            }
            Watched::Alive { id, present } => {
                serde_json::json!({"kind": "alive", "at_s": at_s, "id": id.as_str(), "present": present})
            }
            // Digests, formations and stops are not what the harnesses read.
            _ => continue,
        };
        writeln!(out, "{line}")?;
        out.flush()?;
    }
    session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
