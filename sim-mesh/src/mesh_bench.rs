//! `sim-mesh bench --mesh zenoh`: the mesh on loopback at 10 Hz, measured.
//!
//! N nodes run in this process, each with its own zenoh session: node 0 listens, the
//! others connect to it and find the rest by gossip (as robots would without
//! multicast). Measured, per size:
//! - discovery: from the first node's start until every node has N − 1 neighbours;
//! - state latency: a watcher session connected to every node takes, for each state it
//!   receives, its clock minus the state's `t` (all share one clock), over a window;
//! - CPU and memory: this process's CPU time and resident memory over the window,
//!   divided by N (so they include each node's share of the runtime);
//! - stale ticks: over the window, the fraction of node ticks on which some reachable
//!   peer's last state was older than 1.5 control periods (data arriving late or not at
//!   all);
//! - loss of a peer: one extra `mesh-node` process joins; the time from killing it
//!   (SIGKILL: the OS closes its sockets) and from freezing it (SIGSTOP: it goes silent,
//!   so only the lease can tell) until no node counts it as a neighbour.

use crate::memory::rss_mib;
use crate::run::ObserverError;
use mesh_node::base::SimBase;
use mesh_node::clock::{Clock, MonotonicClock};
use mesh_node::keys::Fleet;
use mesh_node::mesh::MeshSettings;
use mesh_node::runtime::{Node, NodeOptions, StatusHandle};
use mesh_node::{Pose, RobotId};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

/// One size's figures.
#[derive(Debug, Clone, Serialize)]
pub struct MeshBenchRow {
    /// Nodes.
    pub peers: usize,
    /// Time until every node had N − 1 neighbours, s (`null` if not within the limit).
    pub discovery_s: Option<f64>,
    /// State latency to a watcher, median, ms.
    pub latency_p50_ms: f64,
    /// State latency, 99th percentile, ms.
    pub latency_p99_ms: f64,
    /// States measured for the latency.
    pub latency_samples: usize,
    /// CPU per node, percent of one core.
    pub cpu_per_peer_percent: f64,
    /// Resident memory per node (this process's RSS / N), MiB.
    pub rss_per_peer_mib: f64,
    /// Fraction of node ticks with a late reachable peer, over the window.
    pub stale_tick_fraction: f64,
    /// Time until a killed peer left every node's neighbours, s.
    pub killed_noticed_s: Option<f64>,
    /// Time until a frozen (silent) peer left every node's neighbours, s.
    pub frozen_noticed_s: Option<f64>,
    /// Payload bytes each node put per second over the window (states, digests and
    /// relays), mean over the nodes.
    pub sent_bytes_per_peer_per_s: f64,
    /// Of which digests.
    pub digest_bytes_per_peer_per_s: f64,
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

fn cpu_seconds() -> f64 {
    // utime + stime of this process, in clock ticks (field 14 and 15 of /proc/self/stat).
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit_once(')').map_or("", |(_, rest)| rest);
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

async fn wait_until(limit: Duration, mut condition: impl FnMut() -> bool) -> Option<f64> {
    let start = Instant::now();
    while start.elapsed() < limit {
        if condition() {
            return Some(start.elapsed().as_secs_f64());
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    None
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Measures one size; `window` is how long latency and CPU are sampled.
pub async fn measure(
    peers: usize,
    window: Duration,
    mesh_node_binary: Option<PathBuf>,
) -> Result<MeshBenchRow, ObserverError> {
    let fleet = Fleet::new(&format!("bench{peers}"))?;
    let clock = MonotonicClock::new();
    // Each node listens on a port the OS picks, read back from the session.
    let mut endpoints: Vec<String> = Vec::with_capacity(peers);
    let mut statuses: Vec<StatusHandle> = Vec::new();
    let mut stops = Vec::new();
    let mut tasks = Vec::new();
    let started = Instant::now();
    for k in 0..peers {
        let connect = endpoints.first().cloned().into_iter().collect();
        let settings = MeshSettings {
            listen: vec![endpoint(0)],
            connect,
            multicast_scouting: false,
            ..MeshSettings::robot()
        };
        let id = RobotId::new(&format!("p{k}"))?;
        let base = SimBase::new(clock.clone(), Pose::new(k as f64, 0.0, 0.0));
        let node = Node::start(NodeOptions::new(fleet, id), &settings, base, clock.clone()).await?;
        let bound = node.link().locators().await;
        endpoints.push(bound.into_iter().next().ok_or("a node listens nowhere")?);
        statuses.push(node.status_handle());
        let (tx, rx) = oneshot::channel::<()>();
        stops.push(tx);
        tasks.push(tokio::spawn(node.run_until(async {
            let _ = rx.await;
        })));
    }
    let full = |statuses: &[StatusHandle], n: usize| {
        statuses
            .iter()
            .all(|s| s.lock().map(|s| s.neighbours.len() == n).unwrap_or(false))
    };
    let discovery_s = wait_until(Duration::from_secs(60), || full(&statuses, peers - 1))
        .await
        .map(|_| started.elapsed().as_secs_f64());

    // Latency and load over the window.
    let watcher = mesh_node::mesh::open(&MeshSettings::explicit(vec![endpoint(0)], endpoints.clone())).await?;
    let samples: Arc<Mutex<Vec<f64>>> = Arc::default();
    let (s, c, f) = (samples.clone(), clock.clone(), fleet);
    let subscriber = watcher
        .declare_subscriber(fleet.state_all())
        .callback(move |sample| {
            let now = c.now_s();
            if let Some(id) = f.id_in("state", sample.key_expr().as_str())
                && let Ok(m) = mesh_node::wire::decode_state(&sample.payload().to_bytes(), id)
                && let Ok(mut v) = s.lock()
            {
                v.push((now - m.t_s) * 1e3);
            }
        })
        .await?;
    tokio::time::sleep(Duration::from_millis(500)).await;
    if let Ok(mut v) = samples.lock() {
        v.clear();
    }
    let sent = |statuses: &[StatusHandle]| {
        statuses.iter().fold((0u64, 0u64), |(all, digests), s| {
            let b = s.lock().map(|s| s.sent_bytes).unwrap_or_default();
            (all + b.states + b.digests + b.relays, digests + b.digests)
        })
    };
    let sent0 = sent(&statuses);
    let (cpu0, t0) = (cpu_seconds(), Instant::now());
    let (mut node_ticks, mut late_ticks) = (0u64, 0u64);
    let mut seen: Vec<u64> = statuses
        .iter()
        .map(|s| s.lock().map(|s| s.ticks).unwrap_or(0))
        .collect();
    while t0.elapsed() < window {
        tokio::time::sleep(Duration::from_millis(20)).await;
        for (s, last) in statuses.iter().zip(&mut seen) {
            let (ticks, late) = s.lock().map(|s| (s.ticks, s.late_peers)).unwrap_or((*last, 0));
            if ticks > *last {
                node_ticks += 1;
                late_ticks += u64::from(late > 0);
                *last = ticks;
            }
        }
    }
    let cpu_per_peer_percent = 100.0 * (cpu_seconds() - cpu0) / t0.elapsed().as_secs_f64() / peers as f64;
    let sent1 = sent(&statuses);
    let per_peer_per_s = |bytes: u64| bytes as f64 / t0.elapsed().as_secs_f64() / peers as f64;
    let sent_bytes_per_peer_per_s = per_peer_per_s(sent1.0 - sent0.0);
    let digest_bytes_per_peer_per_s = per_peer_per_s(sent1.1 - sent0.1);
    let rss_per_peer_mib = rss_mib() / peers as f64;
    drop(subscriber);
    let mut lat = samples.lock().map(|v| v.clone()).unwrap_or_default();
    lat.sort_by(f64::total_cmp);

    // A peer process, killed and frozen.
    let (mut killed_noticed_s, mut frozen_noticed_s) = (None, None);
    if let Some(bin) = mesh_node_binary.filter(|b| b.exists()) {
        for signal in ["KILL", "STOP"] {
            let mut child = std::process::Command::new(&bin)
                .args(["run", "--fleet", fleet.as_str(), "--id", "extra", "--no-multicast"])
                .args(["--listen", &endpoint(0), "--connect", &endpoints[0]])
                .env("RUST_LOG", "error")
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()?;
            let joined = wait_until(Duration::from_secs(30), || full(&statuses, peers)).await;
            if joined.is_some() {
                let _ = std::process::Command::new("kill")
                    .args([format!("-{signal}"), child.id().to_string()])
                    .status();
                let noticed = wait_until(Duration::from_secs(30), || full(&statuses, peers - 1)).await;
                match signal {
                    "KILL" => killed_noticed_s = noticed,
                    _ => frozen_noticed_s = noticed,
                }
            }
            let _ = child.kill();
            let _ = child.wait();
            let _ = wait_until(Duration::from_secs(10), || full(&statuses, peers - 1)).await;
        }
    }

    let _ = watcher.close().await;
    for tx in stops {
        let _ = tx.send(());
    }
    for t in tasks {
        let _ = tokio::time::timeout(Duration::from_secs(10), t).await;
    }
    Ok(MeshBenchRow {
        peers,
        discovery_s,
        latency_p50_ms: percentile(&lat, 0.5),
        latency_p99_ms: percentile(&lat, 0.99),
        latency_samples: lat.len(),
        cpu_per_peer_percent,
        rss_per_peer_mib,
        stale_tick_fraction: if node_ticks == 0 {
            1.0
        } else {
            late_ticks as f64 / node_ticks as f64
        },
        killed_noticed_s,
        frozen_noticed_s,
        sent_bytes_per_peer_per_s,
        digest_bytes_per_peer_per_s,
    })
}

/// The table printed for a set of rows.
pub fn table(rows: &[MeshBenchRow]) -> String {
    let opt = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.3}"));
    let mut out = String::from(
        "peers  discovery s  latency p50 ms  p99 ms  samples  cpu/peer %  rss/peer MiB  stale ticks %  killed noticed s  frozen noticed s  sent B/s/peer  digest B/s/peer\n",
    );
    for r in rows {
        out += &format!(
            "{:>5}  {:>11}  {:>14.2}  {:>6.2}  {:>7}  {:>10.2}  {:>12.1}  {:>13.2}  {:>16}  {:>16}  {:>13.0}  {:>15.0}\n",
            r.peers,
            opt(r.discovery_s),
            r.latency_p50_ms,
            r.latency_p99_ms,
            r.latency_samples,
            r.cpu_per_peer_percent,
            r.rss_per_peer_mib,
            100.0 * r.stale_tick_fraction,
            opt(r.killed_noticed_s),
            opt(r.frozen_noticed_s),
            r.sent_bytes_per_peer_per_s,
            r.digest_bytes_per_peer_per_s
        );
    }
    let held = rows
        .iter()
        .filter(|r| r.stale_tick_fraction < 0.01)
        .map(|r| r.peers)
        .max();
    out += &format!(
        "largest N measured with under 1 % stale ticks: {}\n",
        held.map_or("none".to_owned(), |n| n.to_string())
    );
    out
}
