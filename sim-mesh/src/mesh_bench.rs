//! `sim-mesh bench --mesh zenoh`: the mesh on loopback at 10 Hz, measured.
//!
//! N nodes run in this process, each with its own zenoh session, linked one of three
//! ways ([`Links`]):
//! - `radio`: the nodes stand on a square lattice 1 m apart and a simulated radio
//!   ([`crate::radio`]) of 1.5 m range links each to its lattice neighbours (up to
//!   eight), as robots spread over a field would be;
//! - `full`: node 0 listens, the others connect to it and find the rest by gossip (as
//!   robots in one room would without multicast): every node links to every other;
//! - `multicast`: no endpoint is given; the nodes find each other by zenoh's multicast
//!   scouting, a robot's default (and by gossip): every node links to every other. This
//!   needs an interface that carries multicast, which loopback does not: run it inside
//!   a network namespace with one (`scripts/netns-mesh.sh up 1`, then
//!   `scripts/netns-mesh.sh exec h0 ...`; docs/performance.md).
//!
//! Measured, per size:
//! - discovery: from the first node's start until every node has all the neighbours
//!   its links give it;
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
use crate::radio::Radio;
use crate::run::ObserverError;
use mesh_node::base::SimBase;
use mesh_node::clock::{Clock, MonotonicClock};
use mesh_node::keys::Fleet;
use mesh_node::mesh::MeshSettings;
use mesh_node::runtime::{Node, NodeOptions, StatusHandle};
use mesh_node::{Pose, RobotId};
use nalgebra::Vector2;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

/// How the bench's nodes are linked (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Links {
    /// Lattice neighbours through a simulated radio.
    Radio,
    /// Every node to every other, by gossip.
    Full,
    /// Every node to every other, found by multicast scouting.
    Multicast,
}

impl Links {
    /// The name `--links` takes.
    pub fn as_str(self) -> &'static str {
        match self {
            Links::Radio => "radio",
            Links::Full => "full",
            Links::Multicast => "multicast",
        }
    }
}

/// How long discovery may take before the row says it did not finish.
const DISCOVERY_LIMIT: Duration = Duration::from_secs(120);

/// Lattice spacing of the radio layout, m.
const LATTICE_SPACING_M: f64 = 1.0;
/// Radio range of the radio layout, m: the eight lattice neighbours.
const LATTICE_RANGE_M: f64 = 1.5;

/// Node `k` of `n` on the square lattice.
fn lattice_position_m(k: usize, n: usize) -> Vector2<f64> {
    let side = (n as f64).sqrt().ceil() as usize;
    Vector2::new((k % side) as f64, (k / side) as f64) * LATTICE_SPACING_M
}

/// One size's figures.
#[derive(Debug, Clone, Serialize)]
pub struct MeshBenchRow {
    /// Nodes.
    pub peers: usize,
    /// How they were linked.
    pub links: Links,
    /// Neighbours per node the links give, mean.
    pub neighbours_mean: f64,
    /// Time until every node had all its neighbours, s (`null` if not within 120 s).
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
    links: Links,
    window: Duration,
    mesh_node_binary: Option<PathBuf>,
) -> Result<MeshBenchRow, ObserverError> {
    let fleet = Fleet::new(&format!("bench{peers}"))?;
    let clock = MonotonicClock::new();
    let positions_m: Vec<Vector2<f64>> = (0..peers).map(|k| lattice_position_m(k, peers)).collect();
    let expected: Vec<usize> = match links {
        Links::Full | Links::Multicast => vec![peers - 1; peers],
        Links::Radio => positions_m
            .iter()
            .map(|p| {
                positions_m
                    .iter()
                    .filter(|q| *q != p && (*q - p).norm() <= LATTICE_RANGE_M)
                    .count()
            })
            .collect(),
    };
    let mut radio = Radio::default();
    // Each node listens on a port the OS picks, read back from the session.
    let mut endpoints: Vec<String> = Vec::with_capacity(peers);
    let mut statuses: Vec<StatusHandle> = Vec::new();
    let mut stops = Vec::new();
    let mut tasks = Vec::new();
    let started = Instant::now();
    for (k, p) in positions_m.iter().enumerate() {
        let settings = match links {
            Links::Full => MeshSettings {
                listen: vec![endpoint(0)],
                connect: endpoints.first().cloned().into_iter().collect(),
                multicast_scouting: false,
                ..MeshSettings::robot()
            },
            Links::Radio => MeshSettings {
                wait_for_peers: false,
                ..MeshSettings::explicit(vec![endpoint(0)], radio.relays_for_next().await?)
            },
            // Started one after another here, so no open waits for peers; robots
            // starting together would each wait up to zenoh's scouting delay.
            Links::Multicast => MeshSettings {
                listen: vec![endpoint(0)],
                wait_for_peers: false,
                ..MeshSettings::robot()
            },
        };
        let id = RobotId::new(&format!("p{k}"))?;
        let base = SimBase::new(clock.clone(), Pose::new(p.x, p.y, 0.0));
        let node = Node::start(NodeOptions::new(fleet, id), &settings, base, clock.clone()).await?;
        let listening = crate::mesh_run::listening(&node).await?;
        if links == Links::Radio {
            radio.joined(&listening)?;
            radio.set_range(&positions_m[..=k], LATTICE_RANGE_M);
        }
        endpoints.push(listening);
        statuses.push(node.status_handle());
        let (tx, rx) = oneshot::channel::<()>();
        stops.push(tx);
        tasks.push(tokio::spawn(node.run_until(async {
            let _ = rx.await;
        })));
    }
    // Every node has its neighbours, and while the extra process is up one more: every
    // node when fully linked (it finds the rest by gossip), node 0 (which it dials) on
    // the radio.
    let full = |statuses: &[StatusHandle], extra: usize| {
        statuses.iter().zip(&expected).enumerate().all(|(k, (s, n))| {
            let n = n + if k == 0 || links != Links::Radio { extra } else { 0 };
            s.lock().map(|s| s.neighbours.len() == n).unwrap_or(false)
        })
    };
    let discovery_s = wait_until(DISCOVERY_LIMIT, || full(&statuses, 0))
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
                .args((links == Links::Radio).then_some("--no-gossip"))
                .env("RUST_LOG", "error")
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()?;
            let joined = wait_until(Duration::from_secs(30), || full(&statuses, 1)).await;
            if joined.is_some() {
                let _ = std::process::Command::new("kill")
                    .args([format!("-{signal}"), child.id().to_string()])
                    .status();
                let noticed = wait_until(Duration::from_secs(30), || full(&statuses, 0)).await;
                match signal {
                    "KILL" => killed_noticed_s = noticed,
                    _ => frozen_noticed_s = noticed,
                }
            }
            let _ = child.kill();
            let _ = child.wait();
            let _ = wait_until(Duration::from_secs(10), || full(&statuses, 0)).await;
        }
    }

    let _ = watcher.close().await;
    // Closing the radio fails the reconnect attempts waiting in its backlogs, which the
    // sessions would otherwise wait out on close.
    drop(radio);
    for tx in stops {
        let _ = tx.send(());
    }
    for t in tasks {
        let _ = tokio::time::timeout(Duration::from_secs(10), t).await;
    }
    Ok(MeshBenchRow {
        peers,
        links,
        neighbours_mean: expected.iter().sum::<usize>() as f64 / peers as f64,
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
        "peers      links  neighbours  discovery s  latency p50 ms  p99 ms  samples  cpu/peer %  rss/peer MiB  stale ticks %  killed noticed s  frozen noticed s  sent B/s/peer  digest B/s/peer\n",
    );
    for r in rows {
        out += &format!(
            "{:>5}  {:>9}  {:>10.1}  {:>11}  {:>14.2}  {:>6.2}  {:>7}  {:>10.2}  {:>12.1}  {:>13.2}  {:>16}  {:>16}  {:>13.0}  {:>15.0}\n",
            r.peers,
            r.links.as_str(),
            r.neighbours_mean,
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
