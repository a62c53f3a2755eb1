//! A mesh across separate hosts: four `mesh-node --base sim` processes, each in its own
//! network namespace on one bridge, with zero configuration (they find each other by
//! multicast scouting), watched by `fleet-watch` from a fifth host. The network is then
//! broken and healed: one host cut off, one pair of hosts cut from each other, 30 %
//! packet loss and 50 ms of delay everywhere. Neighbour sets must follow reachability, a
//! formed fleet must come to rest and stay formed while the graph is connected (no
//! overlap), re-form after the partition heals, and the cut-off robot must not move on
//! the stale states it last heard.
//!
//! Root only (skipped with a message otherwise); the namespaces, links and processes
//! are removed at the end, also on failure. Addresses are 10.77.0.0/24 inside the
//! namespaces the test makes; nothing leaves them.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::base::integrate_unicycle;
use mesh_node::control::{DriveLimits, Gains, Pose};
use mesh_node::metrics::{
    CONVERGED_FORMATION_ERROR_M, CONVERGED_HEADING_SPREAD_RAD, formation_error_m, heading_spread_rad,
};
use mesh_tests::netns::{Net, Seen, watch};
use mesh_tests::{Scratch, fleet_certs};
use nalgebra::Vector2;
use std::time::{Duration, Instant};

/// The two tests run one after the other: eight debug-built nodes at once on two cores
/// would make this a test of the scheduler.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

const HOSTS: [&str; 4] = ["h0", "h1", "h2", "h3"];
const OFFSETS: [(f64, f64); 4] = [(0.0, 0.0), (1.2, 0.0), (1.2, 1.2), (0.0, 1.2)];
/// Start poses (x m, y m, heading deg). The headings span less than a half turn: spread
/// evenly around the circle, three robots that all hear each other can settle in the
/// twisted state of circular consensus (docs/control-law.md, known limits).
const STARTS: [(f64, f64, f64); 4] = [
    (-1.5, -1.0, 40.0),
    (2.5, -1.5, 120.0),
    (2.0, 2.5, 80.0),
    (-1.0, 2.0, -20.0),
];

/// Every host's node log, for a failure message.
fn host_logs(dir: &Scratch) -> String {
    HOSTS
        .iter()
        .map(|h| {
            format!(
                "--- {h}\n{}",
                std::fs::read_to_string(dir.path(&format!("{h}.log"))).unwrap_or_default()
            )
        })
        .collect()
}

fn snapshot(seen: &Seen) -> std::collections::BTreeMap<String, serde_json::Value> {
    seen.lock().map(|m| m.clone()).unwrap_or_default()
}

/// Polls `cond` every 50 ms until it holds or `timeout` passes; returns the time taken.
fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> Option<Duration> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if cond() {
            return Some(start.elapsed());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    None
}

fn neighbours(seen: &Seen) -> Vec<(String, u64)> {
    snapshot(seen)
        .iter()
        .map(|(id, v)| (id.clone(), v["neighbours"].as_u64().unwrap_or(0)))
        .collect()
}

/// Every host in `hosts` has a state newer than `after_s` saying `n` neighbours.
fn counts(seen: &Seen, hosts: &[&str], n: u64, after_s: f64) -> bool {
    let s = snapshot(seen);
    hosts.iter().all(|h| {
        s.get(*h)
            .is_some_and(|v| v["neighbours"].as_u64() == Some(n) && v["at_s"].as_f64().unwrap_or(0.0) > after_s)
    })
}

fn pose(v: &serde_json::Value) -> Pose {
    Pose::new(
        v["x_m"].as_f64().unwrap(),
        v["y_m"].as_f64().unwrap(),
        v["heading_rad"].as_f64().unwrap(),
    )
}

/// Every robot's latest state, carried forward at the speeds it commanded to the moment
/// of the newest one (as the robots carry their neighbours forward): under loss and delay
/// the observer hears the robots at moments a second or more apart.
fn poses_now(s: &std::collections::BTreeMap<String, serde_json::Value>) -> std::collections::BTreeMap<String, Pose> {
    let newest_s = s.values().filter_map(|v| v["at_s"].as_f64()).fold(0.0, f64::max);
    s.iter()
        .map(|(id, v)| {
            let mut p = pose(v);
            let age_s = newest_s - v["at_s"].as_f64().unwrap_or(newest_s);
            let (v_mps, w_radps) = (v["v_mps"].as_f64().unwrap_or(0.0), v["w_radps"].as_f64().unwrap_or(0.0));
            integrate_unicycle(&mut p, v_mps, w_radps, age_s);
            (id.clone(), p)
        })
        .collect()
}

/// Formation error (m) and heading spread (rad) of `hosts`, from their latest states.
fn metrics(seen: &Seen, hosts: &[&str], rev: u64) -> Option<(f64, f64)> {
    let s = snapshot(seen);
    let now = poses_now(&s);
    let mut poses = Vec::new();
    let mut offsets = Vec::new();
    for h in hosts {
        let v = s.get(*h)?;
        if v["rev"].as_u64() != Some(rev) {
            return None;
        }
        poses.push(now[*h]);
        let k: usize = h[1..].parse().unwrap();
        offsets.push(Vector2::new(OFFSETS[k].0, OFFSETS[k].1));
    }
    Some((formation_error_m(&poses, &offsets)?, heading_spread_rad(&poses)))
}

fn converged(seen: &Seen, hosts: &[&str], rev: u64) -> bool {
    metrics(seen, hosts, rev).is_some_and(|(e, h)| e < CONVERGED_FORMATION_ERROR_M && h < CONVERGED_HEADING_SPREAD_RAD)
}

/// Every robot in `hosts` was last heard commanding no motion, after `after_s`.
fn at_rest(seen: &Seen, hosts: &[&str], after_s: f64) -> bool {
    let s = snapshot(seen);
    hosts.iter().all(|h| {
        s.get(*h).is_some_and(|v| {
            v["at_s"].as_f64().unwrap_or(0.0) > after_s && v["v_mps"].as_f64().is_some_and(|x| x.abs() < 0.01)
        })
    })
}

fn min_separation_m(seen: &Seen) -> f64 {
    let s: Vec<Pose> = poses_now(&snapshot(seen)).into_values().collect();
    let mut d = f64::INFINITY;
    for (i, a) in s.iter().enumerate() {
        for b in &s[i + 1..] {
            d = d.min((a.position_m - b.position_m).norm());
        }
    }
    d
}

fn latest_at_s(seen: &Seen) -> f64 {
    snapshot(seen)
        .values()
        .filter_map(|v| v["at_s"].as_f64())
        .fold(0.0, f64::max)
}

#[test]
fn neighbour_sets_follow_reachability_and_the_formation_reforms_after_a_partition() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let Some(net) = Net::up("nsm", HOSTS.len()) else { return };
    let dir = Scratch::new("netns");
    let fleet = "nsfleet";
    let (_watcher, seen) = watch(&net, fleet, &[], &dir.path("watch.log"));
    let mut nodes = Vec::new();
    for (k, h) in HOSTS.iter().enumerate() {
        let (x, y, th) = STARTS[k];
        let args: Vec<String> = ["run", "--fleet", fleet, "--id", h]
            .iter()
            .map(|s| s.to_string())
            .chain(["--x-m".into(), x.to_string(), "--y-m".into(), y.to_string()])
            .chain(["--heading-deg".into(), th.to_string()])
            .collect();
        nodes.push(net.spawn(h, "mesh-node", &args, &dir.path(&format!("{h}.log")), false));
    }
    let logs = || host_logs(&dir);

    // Zero configuration: multicast scouting on the shared segment finds everyone.
    let discovery = wait_until(Duration::from_secs(20), || counts(&seen, &HOSTS, 3, 0.0));
    assert!(discovery.is_some(), "{:?}\n{}", neighbours(&seen), logs());

    // A formation from the observer host, then h3 is cut off while the robots move.
    let file = dir.path("square.toml");
    let mut text = "rev = 3\n[offsets_m]\n".to_owned();
    for (h, (x, y)) in HOSTS.iter().zip(OFFSETS) {
        text += &format!("{h} = [{x}, {y}]\n");
    }
    std::fs::write(&file, text).unwrap();
    let args: Vec<String> = ["formation", file.to_str().unwrap(), "--fleet", fleet, "--for-s", "0.3"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let status = net
        .spawn("obs", "mesh-node", &args, &dir.path("formation.log"), false)
        .wait()
        .unwrap();
    assert!(status.success());
    let moving = wait_until(Duration::from_secs(10), || {
        snapshot(&seen)
            .get("h3")
            .is_some_and(|v| v["rev"] == 3 && v["v_mps"].as_f64().unwrap_or(0.0).abs() > 0.05)
    });
    assert!(moving.is_some(), "h3 never drove: {:?}", snapshot(&seen).get("h3"));
    net.must(&["cut", "h3"]);
    let cut_at = latest_at_s(&seen);
    let h3_at_cut = pose(&snapshot(&seen)["h3"]);
    let noticed = wait_until(Duration::from_secs(5), || counts(&seen, &HOSTS[..3], 2, cut_at));
    assert!(
        noticed.is_some(),
        "the cut host stayed a neighbour: {:?}",
        neighbours(&seen)
    );
    // The three that still reach each other form their part of the square.
    let partial = wait_until(Duration::from_secs(40), || converged(&seen, &HOSTS[..3], 3));
    assert!(
        partial.is_some(),
        "h0-h2 did not converge: {:?}",
        metrics(&seen, &HOSTS[..3], 3)
    );

    net.must(&["heal", "h3"]);
    let healed_at = latest_at_s(&seen);
    // h3's first state after the heal says where it stood while cut off (taken before it
    // has had time to drive with its neighbours back).
    let mut h3_back = None;
    let heard = wait_until(Duration::from_secs(15), || {
        let s = snapshot(&seen);
        h3_back = s
            .get("h3")
            .filter(|v| v["at_s"].as_f64().unwrap_or(0.0) > healed_at)
            .map(pose);
        h3_back.is_some()
    });
    assert!(heard.is_some(), "h3 unheard after the heal\n{}", logs());
    let rejoined = wait_until(Duration::from_secs(15), || counts(&seen, &HOSTS, 3, healed_at));
    assert!(rejoined.is_some(), "{:?}\n{}", neighbours(&seen), logs());
    // Alone, h3 had no fresh neighbour: it drove on with its references for at most
    // `alone_drift_s`, no faster than its wheels, then braked and held still. Before
    // that its neighbours counted until the neighbour timeout (mesh-node's default,
    // three periods of 0.1 s), and its state at the cut was up to a period old.
    let (gains, drive) = (Gains::default(), DriveLimits::default());
    let speed_mps = drive.max_wheel_speed_mps;
    let (period_s, timeout_s) = (0.1, 0.3);
    let bound_m = (period_s + timeout_s + gains.alone_drift_s) * speed_mps
        + speed_mps * speed_mps / (2.0 * drive.max_accel_mps2)
        + 0.1;
    let drift_m = (h3_back.unwrap().position_m - h3_at_cut.position_m).norm();
    assert!(
        drift_m < bound_m,
        "h3 moved {drift_m} m while cut off (at most {bound_m} m)"
    );
    // The others drove on while h3 held: it now chases its slot at what its wheels
    // have beyond the fleet's drift (the law's "Chasing"), and then regulates.
    let gap_m = {
        let s = snapshot(&seen);
        let slot_m = pose(&s["h0"]).position_m + Vector2::new(OFFSETS[3].0 - OFFSETS[0].0, OFFSETS[3].1 - OFFSETS[0].1);
        (pose(&s["h3"]).position_m - slot_m).norm()
    };
    let chase_s = gap_m / (speed_mps - gains.peak_feed_forward_mps());
    let reformed = wait_until(Duration::from_secs_f64(25.0 + chase_s), || converged(&seen, &HOSTS, 3));
    assert!(
        reformed.is_some(),
        "no re-formation within {:.0} s of chasing a gap of {gap_m:.2} m: {:?}",
        25.0 + chase_s,
        metrics(&seen, &HOSTS, 3)
    );
    // Formed, the fleet comes to rest (the feed-forward bump runs out) and stays formed.
    let reformed_at = latest_at_s(&seen);
    let rested = wait_until(Duration::from_secs(45), || at_rest(&seen, &HOSTS, reformed_at));
    assert!(
        rested.is_some(),
        "the formed fleet never came to rest: {:?}",
        snapshot(&seen)
    );
    assert!(converged(&seen, &HOSTS, 3), "{:?}", metrics(&seen, &HOSTS, 3));

    // h0 and h1 lose each other; the graph stays connected through h2 and h3.
    net.must(&["cut-pair", "h0", "h1"]);
    let pair_at = latest_at_s(&seen);
    let pair_noticed = wait_until(Duration::from_secs(5), || {
        counts(&seen, &HOSTS[..2], 2, pair_at) && counts(&seen, &HOSTS[2..], 3, pair_at)
    });
    assert!(pair_noticed.is_some(), "{:?}", neighbours(&seen));
    let (mut worst_m, mut pair_closest_m) = (0.0f64, f64::INFINITY);
    let hold_until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < hold_until {
        worst_m = worst_m.max(metrics(&seen, &HOSTS, 3).map_or(f64::INFINITY, |m| m.0));
        pair_closest_m = pair_closest_m.min(min_separation_m(&seen));
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        pair_closest_m > 0.34,
        "bodies overlapped with a pair cut: {pair_closest_m} m"
    );
    assert!(
        worst_m < CONVERGED_FORMATION_ERROR_M,
        "the formation broke with a pair cut: {worst_m} m"
    );
    net.must(&["heal-pair", "h0", "h1"]);
    let pair_healed_at = latest_at_s(&seen);
    let pair_back = wait_until(Duration::from_secs(15), || counts(&seen, &HOSTS, 3, pair_healed_at));
    assert!(pair_back.is_some(), "{:?}", neighbours(&seen));

    // 30 % of every host's packets dropped and 50 ms of delay on all they send (tc netem,
    // or NFQUEUE and net-delay where the kernel has no netem).
    let lossy = match net.run(&["loss", "30"]) {
        Ok(()) => Some(net.run(&["delay", "50"])),
        Err(e) => {
            eprintln!("SKIPPED the loss phase: {e}");
            None
        }
    };
    let (mut worst_loss_m, mut closest_m, mut fewest, mut clean) = (0.0f64, f64::INFINITY, 3u64, None);
    let mut delay_note = String::new();
    let mut worst_at = String::new();
    if let Some(delay) = &lossy {
        if let Err(e) = delay {
            eprintln!("delay not applied: {e}");
        }
        let lossy_until = Instant::now() + Duration::from_secs(8);
        while Instant::now() < lossy_until {
            if let Some((e, _)) = metrics(&seen, &HOSTS, 3) {
                if e > worst_loss_m {
                    worst_at = format!("{:?}", snapshot(&seen));
                }
                worst_loss_m = worst_loss_m.max(e);
            }
            closest_m = closest_m.min(min_separation_m(&seen));
            fewest = fewest.min(neighbours(&seen).iter().map(|(_, n)| *n).min().unwrap_or(0));
            std::thread::sleep(Duration::from_millis(50));
        }
        assert!(
            worst_loss_m < CONVERGED_FORMATION_ERROR_M,
            "formation error under loss: {worst_loss_m} m at {worst_at}"
        );
        assert!(closest_m > 0.34, "bodies overlapped under loss: {closest_m} m");
        net.must(&["clear"]);
        let cleared_at = latest_at_s(&seen);
        clean = wait_until(Duration::from_secs(15), || counts(&seen, &HOSTS, 3, cleared_at));
        assert!(clean.is_some(), "{:?}", neighbours(&seen));
        // Without netem the delay is net-delay's: every host's traffic must have gone
        // through it, each packet held the full 50 ms.
        let reports = net.delay_reports();
        if matches!(delay, Ok(())) && !reports.is_empty() {
            for h in HOSTS.iter().chain(&["obs"]) {
                let r = &reports
                    .get(*h)
                    .unwrap_or_else(|| panic!("no net-delay report from {h}: {reports:?}"));
                let passed = r["passed"].as_u64().unwrap_or(0);
                let mean_ms = r["held_ms_mean"].as_f64().unwrap_or(0.0);
                assert!(passed > 0 && mean_ms >= 50.0, "{h}: {r}");
            }
            let passed: u64 = reports.values().filter_map(|r| r["passed"].as_u64()).sum();
            let max_ms = reports
                .values()
                .filter_map(|r| r["held_ms_max"].as_f64())
                .fold(0.0, f64::max);
            delay_note = format!(" (net-delay: {passed} packets held, the longest {max_ms:.1} ms)");
        }
    }

    eprintln!(
        "netns figures: discovery {:.2} s; cut host noticed {:.2} s; rejoined {:.2} s after heal, \
         re-formed {:.2} s after heal, at rest {:.2} s later; h3 drift while cut {drift_m:.3} m; pair cut noticed {:.2} s, \
         worst formation error during it {worst_m:.3} m, back {:.2} s after heal; under 30 % loss{}: \
         worst formation error {worst_loss_m:.3} m, closest {closest_m:.2} m, fewest neighbours seen {fewest}; \
         full sets {:.2} s after clearing{delay_note}",
        discovery.unwrap().as_secs_f64(),
        noticed.unwrap().as_secs_f64(),
        rejoined.unwrap().as_secs_f64(),
        rejoined.unwrap().as_secs_f64() + reformed.unwrap().as_secs_f64(),
        rested.unwrap().as_secs_f64(),
        pair_noticed.unwrap().as_secs_f64(),
        pair_back.unwrap().as_secs_f64(),
        match &lossy {
            Some(Ok(())) => " and 50 ms delay",
            Some(Err(_)) => " (delay not applied)",
            None => " (skipped: no nft)",
        },
        clean.map_or(f64::NAN, |d| d.as_secs_f64()),
    );
    drop(nodes);
}

/// Mutual TLS with zero configuration: robots with fleet certificates find each other by
/// multicast scouting (which then advertises `tls/` locators) and link over TLS; a host
/// on the same segment running a robot without a certificate is never linked, and no
/// robot counts it.
#[test]
fn robots_with_fleet_certificates_find_each_other_by_multicast_and_a_plain_robot_stays_out() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let Some(net) = Net::up("nst", 4) else { return };
    let dir = Scratch::new("netns-tls");
    let certs = dir.path("certs");
    fleet_certs(&certs, &["h0", "h1", "h2", "watch", "operator"]);
    let fleet = "tlsfleet";
    let tls = |name: &str| -> Vec<String> {
        vec![
            "--tls-ca".into(),
            certs.join("ca.crt").to_string_lossy().into_owned(),
            "--tls-cert".into(),
            certs.join(format!("{name}.crt")).to_string_lossy().into_owned(),
            "--tls-key".into(),
            certs.join(format!("{name}.key")).to_string_lossy().into_owned(),
        ]
    };
    let (_watcher, seen) = watch(&net, fleet, &tls("watch"), &dir.path("watch.log"));
    let mut nodes = Vec::new();
    for (k, h) in HOSTS[..3].iter().enumerate() {
        let config = dir.path(&format!("{h}.toml"));
        let toml = format!(
            "fleet = \"{fleet}\"\nid = \"{h}\"\n\n[mesh.tls]\nca_file = \"certs/ca.crt\"\ncert_file = \"certs/{h}.crt\"\n\
             key_file = \"certs/{h}.key\"\n\n[mesh.acl]\nrobots = [\"h0\", \"h1\", \"h2\"]\noperators = [\"operator\"]\n\
             observers = [\"watch\"]\n\n[start]\nx_m = {}\n",
            2.0 * k as f64
        );
        std::fs::write(&config, toml).unwrap();
        let args = vec!["run".into(), "--config".into(), config.to_string_lossy().into_owned()];
        nodes.push(net.spawn(h, "mesh-node", &args, &dir.path(&format!("{h}.log")), false));
    }
    // h3: the same fleet and id rules, no certificate, plain TCP.
    let args: Vec<String> = ["run", "--fleet", fleet, "--id", "h3", "--y-m", "2"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    nodes.push(net.spawn("h3", "mesh-node", &args, &dir.path("h3.log"), false));
    let logs = || host_logs(&dir);
    let linked = wait_until(Duration::from_secs(20), || counts(&seen, &HOSTS[..3], 2, 0.0));
    assert!(linked.is_some(), "{:?}\n{}", neighbours(&seen), logs());
    // Two more seconds of scouting at least: the plain robot must stay out. (On a loaded
    // machine a robot may miss a neighbour's state for a moment; it must have both again.)
    let since = latest_at_s(&seen);
    let still = wait_until(Duration::from_secs(10), || counts(&seen, &HOSTS[..3], 2, since + 2.0));
    assert!(still.is_some(), "{:?}", neighbours(&seen));
    assert!(
        !snapshot(&seen).contains_key("h3"),
        "the observer heard the plain robot"
    );
    let h3 = std::fs::read_to_string(dir.path("h3.log")).unwrap_or_default();
    assert!(!h3.contains("neighbour gained"), "the plain robot linked: {h3}");
    eprintln!(
        "netns TLS figures: full neighbour sets over TLS by multicast in {:.2} s",
        linked.unwrap().as_secs_f64()
    );
    drop(nodes);
}
