//! `net-delay`: delays every packet netfilter queues to it by a fixed time, then lets it
//! go: `tc netem delay` for kernels built without netem. Run it inside the network
//! namespace whose packets it delays, after a rule such as
//! `iptables -A OUTPUT -o eth0 -j NFQUEUE --queue-num 7` (scripts/netns-mesh.sh does
//! both). Packets leave in the order they came, each `--delay-ms` after it was queued;
//! while nothing runs on the queue, the kernel drops what the rule sends there. Stops on
//! SIGINT or SIGTERM, letting every held packet go first, and prints (and with
//! `--report`, writes) how many it passed and how long it held them.

use clap::Parser;
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Delay every packet of a netfilter queue by a fixed time.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// The netfilter queue to serve (the rule's --queue-num).
    #[arg(long, default_value_t = 0)]
    queue: u16,
    /// How long each packet is held, ms.
    #[arg(long)]
    delay_ms: u64,
    /// Also write the exit line (JSON) to this file.
    #[arg(long, value_name = "FILE")]
    report: Option<std::path::PathBuf>,
}

/// Longest the loop sleeps between looking for new packets, so a packet's delay is
/// `--delay-ms` plus at most this.
const POLL: Duration = Duration::from_micros(500);

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let delay = Duration::from_millis(cli.delay_ms);
    let stop = Arc::new(AtomicBool::new(false));
    let on_signal = stop.clone();
    ctrlc::set_handler(move || on_signal.store(true, Ordering::Relaxed))?;
    let mut queue = nfq::Queue::open()?;
    queue.bind(cli.queue)?;
    // Only the verdict is needed, not the packet's bytes.
    queue.set_copy_range(cli.queue, 0)?;
    queue.set_queue_max_len(cli.queue, 8192)?;
    queue.set_nonblocking(true);
    let mut held: VecDeque<(Instant, nfq::Message)> = VecDeque::new();
    let (mut passed, mut held_s_sum, mut held_s_max) = (0u64, 0.0f64, 0.0f64);
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        let now = Instant::now();
        while held.front().is_some_and(|(due, _)| stopping || *due <= now) {
            if let Some((due, mut msg)) = held.pop_front() {
                msg.set_verdict(nfq::Verdict::Accept);
                queue.verdict(msg)?;
                let held_s = (Instant::now() + delay).saturating_duration_since(due).as_secs_f64();
                passed += 1;
                held_s_sum += held_s;
                held_s_max = held_s_max.max(held_s);
            }
        }
        if stopping {
            break;
        }
        match queue.recv() {
            Ok(msg) => held.push_back((Instant::now() + delay, msg)),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                let until_due = held.front().map_or(POLL, |(due, _)| due.saturating_duration_since(now));
                std::thread::sleep(until_due.min(POLL));
            }
            Err(e) => return Err(e.into()),
        }
    }
    let line = serde_json::json!({
        "delay_ms": cli.delay_ms,
        "passed": passed,
        "held_ms_mean": if passed > 0 { 1e3 * held_s_sum / passed as f64 } else { 0.0 },
        "held_ms_max": 1e3 * held_s_max,
    })
    .to_string();
    println!("{line}");
    if let Some(path) = &cli.report {
        std::fs::write(path, format!("{line}\n"))?;
    }
    Ok(())
}
