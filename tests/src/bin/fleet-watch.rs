//! `fleet-watch`: prints every state and liveliness change of a fleet as one JSON line,
//! for test harnesses that run where the test process cannot open a session itself (a
//! network namespace). A passive peer: no token, no publications, so no robot counts it
//! as a neighbour. Finds the fleet by multicast scouting unless told where to connect.

use clap::Parser;
use mesh_node::keys::Fleet;
use mesh_node::mesh::{self, MeshSettings};
use std::io::Write;
use std::time::{Duration, Instant};

/// Print a fleet's states and liveliness changes as JSON lines.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// The fleet.
    #[arg(long)]
    fleet: String,
    /// Endpoints to connect to (multicast scouting finds the fleet without them).
    #[arg(long)]
    connect: Vec<String>,
    /// Stop after this long, s.
    #[arg(long, default_value_t = 600.0)]
    for_s: f64,
    #[command(flatten)]
    tls: mesh_node::tls::TlsArgs,
}

enum Seen {
    State(String, Vec<u8>),
    Alive(String, bool),
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    anyhow::ensure!(cli.for_s.is_finite() && cli.for_s > 0.0, "--for-s must be positive");
    let fleet = Fleet::new(&cli.fleet)?;
    let tls = cli.tls.identity();
    let settings = MeshSettings {
        connect: cli.connect.clone(),
        tls,
        ..MeshSettings::robot()
    };
    let session = mesh::open(&settings).await?;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let tx2 = tx.clone();
    let _states = session
        .declare_subscriber(fleet.state_all())
        .callback(move |s| {
            if let Some(id) = fleet.id_in("state", s.key_expr().as_str()) {
                let _ = tx.send(Seen::State(id.to_owned(), s.payload().to_bytes().into_owned()));
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let _alive = session
        .liveliness()
        .declare_subscriber(fleet.alive_all())
        .history(true)
        .callback(move |s| {
            if let Some(id) = fleet.id_in("alive", s.key_expr().as_str()) {
                let present = s.kind() == zenoh::sample::SampleKind::Put;
                let _ = tx2.send(Seen::Alive(id.to_owned(), present));
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let start = Instant::now();
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(cli.for_s);
    let mut out = std::io::stdout().lock();
    while let Ok(Some(seen)) = tokio::time::timeout_at(deadline, rx.recv()).await {
        let at_s = start.elapsed().as_secs_f64();
        let line = match seen {
            Seen::State(id, bytes) => match mesh_node::wire::decode_state(&bytes, &id) {
                Ok(m) => serde_json::json!({
                    "kind": "state", "at_s": at_s, "id": id, "seq": m.seq, "t_s": m.t_s,
                    "x_m": m.pose.position_m.x, "y_m": m.pose.position_m.y, "heading_rad": m.pose.heading_rad,
                    "v_mps": m.cmd_v_mps, "w_radps": m.cmd_w_radps, "mode": m.mode.as_str(),
                    "rev": m.rev, "neighbours": m.neighbours, "rejected": m.rejected,
                }),
                Err(e) => serde_json::json!({"kind": "rejected", "at_s": at_s, "id": id, "reason": format!("{e:?}")}),
            },
            Seen::Alive(id, present) => {
                serde_json::json!({"kind": "alive", "at_s": at_s, "id": id, "present": present})
            }
        };
        writeln!(out, "{line}")?;
        out.flush()?;
    }
    session.close().await.map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
