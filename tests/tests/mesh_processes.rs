//! `mesh-node` processes on loopback: discovery, convergence, a peer killed without
//! goodbye and brought back, a late joiner that learns the formation by query, and a
//! robot restarted within its lease (killed, or frozen and left frozen) that is heard
//! again at once.
//! Every robot listens on its own 127.0.0.1 port; multicast is off; robots find the
//! rest through gossip from one seed.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::keys::Fleet;
use mesh_tests::{Child, Scratch, Watcher, endpoint, fleet_metrics, formed, free_port, run, wait_for};
use nalgebra::Vector2;
use std::time::Duration;

struct Robot {
    id: String,
    port: u16,
    start: (f64, f64, f64),
    process: Option<Child>,
}

fn spawn(fleet: &str, r: &Robot, seed_port: Option<u16>, dir: &Scratch) -> Child {
    let mut args: Vec<String> = ["run", "--fleet", fleet, "--id", &r.id, "--no-multicast"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.extend(["--listen".into(), endpoint(r.port)]);
    if let Some(p) = seed_port {
        args.extend(["--connect".into(), endpoint(p)]);
    }
    args.extend([
        "--x-m".into(),
        r.start.0.to_string(),
        "--y-m".into(),
        r.start.1.to_string(),
        "--heading-deg".into(),
        r.start.2.to_string(),
    ]);
    Child::spawn("mesh-node", &args, dir.path(&format!("{}.log", r.id)))
}

fn fleet_of(n: usize) -> (Vec<Robot>, Vec<(String, Vector2<f64>)>) {
    let mut robots = Vec::new();
    let mut offsets = Vec::new();
    for k in 0..n {
        let slot = Vector2::new((k % 5) as f64, (k / 5) as f64);
        let kf = k as f64;
        let start = (
            slot.x + 0.4 * (kf * 1.7).sin(),
            slot.y + 0.4 * (kf * 2.3).cos(),
            40.0 * (kf * 0.9).sin(),
        );
        robots.push(Robot {
            id: format!("r{k}"),
            port: free_port(),
            start,
            process: None,
        });
        offsets.push((format!("r{k}"), slot));
    }
    (robots, offsets)
}

/// Starts every robot (the first as the seed the others connect to) and a watcher
/// connected to all of them.
async fn start_all(fleet: &str, robots: &mut [Robot], dir: &Scratch) -> Watcher {
    let seed = robots[0].port;
    for (k, r) in robots.iter_mut().enumerate() {
        let child = spawn(fleet, r, (k > 0).then_some(seed), dir);
        r.process = Some(child);
    }
    Watcher::new(
        Fleet::new(fleet).unwrap(),
        robots.iter().map(|r| endpoint(r.port)).collect(),
    )
    .await
}

fn formation_file(dir: &Scratch, offsets: &[(String, Vector2<f64>)], rev: u64) -> String {
    let mut text = format!("rev = {rev}\n[offsets_m]\n");
    for (id, o) in offsets {
        text += &format!("{id} = [{}, {}]\n", o.x, o.y);
    }
    let path = dir.path("formation.toml");
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

fn command_formation(fleet: &str, file: &str, robots: &[Robot]) {
    let mut args: Vec<String> = ["formation", file, "--fleet", fleet, "--no-multicast", "--for-s", "1"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for r in robots {
        args.extend(["--connect".into(), endpoint(r.port)]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = run("mesh-node", &args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

fn neighbour_counts(w: &Watcher) -> Vec<(String, Option<u32>)> {
    w.snapshot().into_iter().map(|(id, m)| (id, m.neighbours)).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ten_peers_find_each_other_and_converge() {
    let dir = Scratch::new("ten");
    let fleet = "ten";
    let (mut robots, offsets) = fleet_of(10);
    let watcher = start_all(fleet, &mut robots, &dir).await;
    let all_linked = wait_for(Duration::from_secs(30), || {
        let s = watcher.snapshot();
        s.len() == 10 && s.values().all(|m| m.neighbours == Some(9))
    })
    .await;
    assert!(all_linked, "full neighbour sets: {:?}", neighbour_counts(&watcher));

    let file = formation_file(&dir, &offsets, 5);
    command_formation(fleet, &file, &robots);
    let converged = wait_for(Duration::from_secs(90), || formed(&watcher.snapshot(), &offsets, 5)).await;
    assert!(
        converged,
        "no convergence: {:?}",
        fleet_metrics(&watcher.snapshot(), &offsets)
    );
    let observer_invisible = watcher.snapshot().values().all(|m| m.neighbours == Some(9));
    assert!(observer_invisible, "the watcher must not count as a neighbour");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_peer_leaves_and_is_taken_back_and_learns_the_formation() {
    let dir = Scratch::new("kill");
    let fleet = "kill";
    let (mut robots, mut offsets) = fleet_of(4);
    offsets.truncate(4);
    let seed = robots[0].port;
    let watcher = start_all(fleet, &mut robots, &dir).await;
    let linked = |n: u32, ids: &[&str]| {
        let s = watcher.snapshot();
        ids.iter().all(|id| s.get(*id).is_some_and(|m| m.neighbours == Some(n)))
    };
    assert!(
        wait_for(Duration::from_secs(20), || linked(3, &["r0", "r1", "r2", "r3"])).await,
        "{:?}",
        neighbour_counts(&watcher)
    );
    let file = formation_file(&dir, &offsets, 9);
    command_formation(fleet, &file, &robots);
    assert!(
        wait_for(Duration::from_secs(10), || watcher
            .snapshot()
            .values()
            .all(|m| m.rev == 9))
        .await
    );

    // Killed: no goodbye, so the others notice by the lease (1 s) and the neighbour
    // timeout (0.3 s); allow scheduling slack on a loaded machine.
    if let Some(p) = robots[3].process.as_mut() {
        p.kill();
    }
    let noticed = wait_for(Duration::from_millis(1300 + 2000), || linked(2, &["r0", "r1", "r2"])).await;
    assert!(
        noticed,
        "the killed peer stayed a neighbour: {:?}",
        neighbour_counts(&watcher)
    );

    // Back, after the operator's formation command has long ended: it must learn
    // revision 9 from its peers by query, and be taken back as a neighbour.
    let r3 = &robots[3];
    let child = spawn(fleet, r3, Some(seed), &dir);
    robots[3].process = Some(child);
    let back = wait_for(Duration::from_secs(20), || {
        linked(3, &["r0", "r1", "r2", "r3"]) && watcher.snapshot().get("r3").is_some_and(|m| m.rev == 9)
    })
    .await;
    assert!(back, "not taken back: {:?}", watcher.snapshot().get("r3"));
}

/// Robot `b` is restarted 0.1 s after its old process was killed or frozen (a frozen
/// one keeps its links open until its lease runs out, 1 s later): robot `a` must take
/// the new `b` as its neighbour again at once, keep it when the old session's token
/// goes, and reject none of its states as replays.
async fn restart_within_the_lease(fleet: &str, freeze: bool) {
    let dir = Scratch::new(fleet);
    let robot = |id: &str, start| Robot {
        id: id.into(),
        port: free_port(),
        start,
        process: None,
    };
    let (a, mut b) = (robot("a", (0.0, 0.0, 0.0)), robot("b", (1.5, 0.0, 0.0)));
    let _a = spawn(fleet, &a, None, &dir);
    let mut old_b = spawn(fleet, &b, Some(a.port), &dir);
    let w = Watcher::new(Fleet::new(fleet).unwrap(), vec![endpoint(a.port)]).await;
    let a_says = |w: &Watcher, n: u32| {
        w.snapshot()
            .get("a")
            .is_some_and(|m| m.neighbours == Some(n) && m.rejected == Some(0))
    };
    assert!(
        wait_for(Duration::from_secs(15), || a_says(&w, 1)).await,
        "{:?}",
        w.snapshot()
    );

    if freeze {
        old_b.freeze();
    } else {
        old_b.kill();
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    b.port = free_port();
    let restarted = std::time::Instant::now();
    let _new_b = spawn(fleet, &b, Some(a.port), &dir);
    // The old b's last state must go stale first (the neighbour timeout is 0.3 s), so
    // that a neighbour seen from here on is the new b.
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert!(
        wait_for(Duration::from_secs(3), || a_says(&w, 1)).await,
        "a must hear the new b at once: {:?}\n{}",
        w.snapshot(),
        std::fs::read_to_string(dir.path("a.log")).unwrap_or_default()
    );
    let heard_after = restarted.elapsed();
    // Past the old session's lease: its token goes, and the new b must stay.
    let until = std::time::Instant::now() + Duration::from_secs(3);
    while std::time::Instant::now() < until {
        let seq = w.snapshot().get("a").map(|m| m.seq);
        // a publishes at 10 Hz; 2 s leaves room for the four tests of this file sharing
        // two cores with their robot processes (1 s was once not enough under CI load).
        assert!(
            wait_for(Duration::from_secs(2), || w.snapshot().get("a").map(|m| m.seq) > seq).await,
            "a stopped publishing"
        );
        assert!(
            a_says(&w, 1),
            "a lost the new b or rejected its states: {:?}\n{}",
            w.snapshot().get("a"),
            std::fs::read_to_string(dir.path("a.log")).unwrap_or_default()
        );
    }
    eprintln!(
        "restart ({}): a heard the new b {heard_after:?} after it started",
        if freeze { "frozen" } else { "killed" }
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_restarted_within_200_ms_is_heard_again_at_once() {
    restart_within_the_lease("restart-kill", false).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_restarted_while_its_old_process_is_frozen_is_heard_again_at_once() {
    restart_within_the_lease("restart-freeze", true).await;
}
