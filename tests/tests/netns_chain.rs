//! Commands and views that cross many hops: six `mesh-node --base sim` robots in
//! network namespaces, linked as a chain (each robot connects only to the next, with
//! multicast and gossip off, so each reaches only its two chain neighbours, like robots
//! strung along a corridor), the operator's session linked only to the first robot and
//! the observer's only to the last. Two successive formations and a stop and resume
//! must reach every robot, and the operator commands must count every robot's
//! acknowledgement; `mesh-node list` at the far end must show all six. Cutting the
//! chain in the middle leaves two fleets that keep running and each see only
//! themselves; a formation sent meanwhile reaches one half, and healing makes one fleet
//! that holds it.
//!
//! The times a stop and a formation took from the first robot to the last, read from the
//! robots' log timestamps, are printed (the benchmark figures of docs/performance.md).
//!
//! Root only (skipped with a message otherwise); the namespaces and processes are
//! removed at the end, also on failure. Addresses are 10.77.0.0/24 inside the
//! namespaces the test makes; nothing leaves them.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::Scratch;
use mesh_tests::netns::Net;
use std::time::{Duration, Instant};

const N: usize = 6;
const FLEET: &str = "chain";
const SPACING_M: f64 = 1.5;

fn host(k: usize) -> String {
    format!("h{k}")
}

fn endpoint(k: usize) -> String {
    format!("tcp/10.77.0.{}:7447", k + 1)
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

/// Flags that link a session only to `connect`.
fn linked_to(connect: &[String]) -> Vec<String> {
    let mut args = strings(&["--fleet", FLEET, "--no-multicast", "--no-gossip"]);
    for c in connect {
        args.extend(["--connect".to_owned(), c.clone()]);
    }
    args
}

/// `mesh-node list --json` from the `obs` host, linked only to robot `k`.
fn list(net: &Net, dir: &Scratch, k: usize) -> Vec<serde_json::Value> {
    let mut args = strings(&["list", "--json", "--wait-s", "1.5"]);
    args.extend(linked_to(&[endpoint(k)]));
    let out = dir.path("list.json");
    let status = net
        .spawn_to("obs", "mesh-node", &args, &dir.path("list.log"), &out)
        .wait()
        .unwrap();
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(dir.path("list.log")).unwrap_or_default()
    );
    let text = std::fs::read_to_string(&out).unwrap_or_default();
    serde_json::from_str::<Vec<serde_json::Value>>(&text).unwrap_or_default()
}

/// Robots listed with information younger than `fresh_s`, in id order.
fn fresh(rows: &[serde_json::Value], fresh_s: f64) -> Vec<String> {
    rows.iter()
        .filter(|r| r["age_s"].as_f64().is_some_and(|a| a < fresh_s))
        .filter_map(|r| r["id"].as_str().map(str::to_owned))
        .collect()
}

fn field(rows: &[serde_json::Value], id: &str, name: &str) -> Option<serde_json::Value> {
    rows.iter().find(|r| r["id"] == id).map(|r| r[name].clone())
}

/// Runs an operator command from `obs`, linked only to robot 0; its stdout.
fn operator(net: &Net, dir: &Scratch, args: &[&str]) -> String {
    let mut all = strings(args);
    all.extend(linked_to(&[endpoint(0)]));
    // Long enough for the acknowledgements to come back through five digest hops.
    all.extend(strings(&["--for-s", "5"]));
    let out = dir.path("operator.out");
    let status = net
        .spawn_to("obs", "mesh-node", &all, &dir.path("operator.log"), &out)
        .wait()
        .unwrap();
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(dir.path("operator.log")).unwrap_or_default()
    );
    std::fs::read_to_string(out).unwrap_or_default()
}

fn formation_file(dir: &Scratch, rev: u64, spacing_m: f64) -> String {
    let path = dir.path(&format!("f{rev}.toml"));
    let mut text = format!("rev = {rev}\n[offsets_m]\n");
    for k in 0..N {
        text += &format!("{} = [{}, 0.0]\n", host(k), k as f64 * spacing_m);
    }
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_owned()
}

/// Polls `cond` every 100 ms (each poll may take a while: it runs `list`) until it holds
/// or `timeout` passes.
fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    false
}

/// Seconds of the day of the first line of `log` that contains every one of `words`
/// (the robots log with a UTC RFC 3339 timestamp first).
fn logged_at_s(log: &str, words: &[&str]) -> Option<f64> {
    let line = log.lines().find(|l| words.iter().all(|w| l.contains(w)))?;
    let time = line.split_whitespace().next()?.split('T').nth(1)?.trim_end_matches('Z');
    let mut parts = time.split(':');
    let (h, m, s): (f64, f64, f64) = (
        parts.next()?.parse().ok()?,
        parts.next()?.parse().ok()?,
        parts.next()?.parse().ok()?,
    );
    Some(h * 3600.0 + m * 60.0 + s)
}

fn logs(dir: &Scratch) -> Vec<String> {
    (0..N)
        .map(|k| std::fs::read_to_string(dir.path(&format!("{}.log", host(k)))).unwrap_or_default())
        .collect()
}

/// How long `words` took to be logged from the first robot to the last, s.
fn spread_s(dir: &Scratch, words: &[&str]) -> Option<f64> {
    let logs = logs(dir);
    Some(logged_at_s(&logs[N - 1], words)? - logged_at_s(&logs[0], words)?)
}

#[test]
fn commands_and_the_fleet_view_cross_a_chain_of_six_and_a_healed_cut() {
    let Some(net) = Net::up("chn", N) else { return };
    let dir = Scratch::new("netns-chain");
    let mut robots = Vec::new();
    for k in 0..N {
        let mut args = strings(&["run", "--id", &host(k), "--listen", &endpoint(k)]);
        args.extend(linked_to(&if k + 1 < N { vec![endpoint(k + 1)] } else { vec![] }));
        args.extend(strings(&["--x-m", &(k as f64 * SPACING_M).to_string(), "--y-m", "0"]));
        robots.push(net.spawn(
            &host(k),
            "mesh-node",
            &args,
            &dir.path(&format!("{}.log", host(k))),
            false,
        ));
    }
    let all: Vec<String> = (0..N).map(host).collect();
    let chain_neighbours = |rows: &[serde_json::Value]| {
        (0..N)
            .map(|k| {
                field(rows, &host(k), "neighbours")
                    .and_then(|v| v.as_u64())
                    .unwrap_or(99)
            })
            .collect::<Vec<_>>()
    };

    // The observer at the far end lists every robot, and the neighbour sets are the chain.
    let mut rows = Vec::new();
    let listed = wait_until(Duration::from_secs(30), || {
        rows = list(&net, &dir, N - 1);
        fresh(&rows, 3.0) == all && chain_neighbours(&rows) == [1, 2, 2, 2, 2, 1]
    });
    assert!(listed, "{rows:#?}\n{}", logs(&dir).join("\n"));
    let far = rows.iter().find(|r| r["id"] == "h0").unwrap();
    assert_eq!(far["hops"], 6, "h0 is six hops from an observer linked to h5: {far}");
    assert_eq!(field(&rows, "h5", "hops").unwrap(), 1);

    // Two successive formations reach every robot, acknowledged by all six.
    for (rev, spacing) in [(1, SPACING_M), (2, SPACING_M + 0.2)] {
        let out = operator(&net, &dir, &["formation", &formation_file(&dir, rev, spacing)]);
        assert!(out.contains("acknowledged by 6 of 6 robots"), "rev {rev}: {out}");
        assert!(
            wait_until(Duration::from_secs(10), || {
                rows = list(&net, &dir, N - 1);
                all.iter()
                    .all(|h| field(&rows, h, "rev").and_then(|v| v.as_u64()) == Some(rev))
            }),
            "rev {rev}: {rows:#?}"
        );
    }
    let formation_s = spread_s(&dir, &["formation applied", "rev=2"]);

    // A stop from one end halts the far end; a resume follows it.
    let out = operator(&net, &dir, &["stop", "--reason", "chain test"]);
    assert!(out.contains("acknowledged by 6 of 6 robots"), "stop: {out}");
    rows = list(&net, &dir, N - 1);
    for h in &all {
        assert_eq!(field(&rows, h, "stopped").unwrap(), true, "{h}: {rows:#?}");
        assert_eq!(field(&rows, h, "mode").unwrap(), "stopped", "{h}: {rows:#?}");
    }
    let stop_s = spread_s(&dir, &["stopped", "chain test"]);
    let out = operator(&net, &dir, &["resume"]);
    assert!(out.contains("acknowledged by 6 of 6 robots"), "resume: {out}");

    // Cut the chain between h2 and h3: two fleets, each seeing only itself.
    net.must(&["cut-pair", "h2", "h3"]);
    let (left, right) = (all[..3].to_vec(), all[3..].to_vec());
    assert!(
        wait_until(Duration::from_secs(20), || {
            rows = list(&net, &dir, N - 1);
            fresh(&rows, 2.0) == right && field(&rows, "h3", "neighbours").and_then(|v| v.as_u64()) == Some(1)
        }),
        "the right half must see only itself: {rows:#?}"
    );
    // A formation sent meanwhile reaches the left half only, and both halves keep running.
    let out = operator(&net, &dir, &["formation", &formation_file(&dir, 3, SPACING_M)]);
    assert!(out.contains("acknowledged by 3 of"), "rev 3 on a cut chain: {out}");
    rows = list(&net, &dir, 0);
    assert_eq!(fresh(&rows, 2.0), left, "the left half sees only itself: {rows:#?}");
    for h in &left {
        assert_eq!(field(&rows, h, "rev").unwrap(), 3, "{h}: {rows:#?}");
    }
    rows = list(&net, &dir, N - 1);
    for h in &right {
        assert_eq!(
            field(&rows, h, "rev").unwrap(),
            2,
            "{h} is cut off from rev 3: {rows:#?}"
        );
        assert_ne!(field(&rows, h, "mode").unwrap(), "stopped", "{h}: {rows:#?}");
    }

    // Healed: one fleet again, and it holds the newest formation.
    net.must(&["heal-pair", "h2", "h3"]);
    assert!(
        wait_until(Duration::from_secs(30), || {
            rows = list(&net, &dir, N - 1);
            fresh(&rows, 3.0) == all
                && all
                    .iter()
                    .all(|h| field(&rows, h, "rev").and_then(|v| v.as_u64()) == Some(3))
        }),
        "healed: {rows:#?}\n{}",
        logs(&dir).join("\n")
    );

    println!("chain of {N}: formation rev 2 took {formation_s:?} s from h0 to h5, the stop {stop_s:?} s");
    for mut r in robots {
        let _ = r.kill();
        let _ = r.wait();
    }
}
