//! `mesh-viz` against a simulated mesh on loopback: it records every robot, no robot
//! counts it as a neighbour, and, started after the formation was commanded, it learns
//! the formation from the robots and records the formation error.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::{Child, Scratch, endpoint, free_port, read_recording, run};
use std::time::{Duration, Instant};

const SQUARE: &str = r#"
name = "watched"
duration_s = 60.0
[graph]
kind = "fixed"
edges = [["a", "b"], ["a", "c"], ["a", "d"], ["b", "c"], ["b", "d"], ["c", "d"]]
[[robots]]
id = "a"
x_m = -1.0
y_m = -1.0
[[robots]]
id = "b"
x_m = 1.0
y_m = -1.0
[[robots]]
id = "c"
x_m = 1.0
y_m = 1.0
[[robots]]
id = "d"
x_m = -1.0
y_m = 1.0
[[formations]]
at_s = 0.0
offsets_m = { a = [0.0, 0.0], b = [1.0, 0.0], c = [1.0, 1.0], d = [0.0, 1.0] }
"#;

/// Each robot's neighbour count and feed-forward bump as `mesh-node list --json` gives
/// them.
fn neighbour_counts(port: u16) -> Vec<(String, u64, Option<f64>)> {
    let out = run(
        "mesh-node",
        &[
            "list",
            "--json",
            "--fleet",
            "watched",
            "--no-multicast",
            "--connect",
            &endpoint(port),
            "--wait-s",
            "1.5",
        ],
    );
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap_or_default();
    rows.iter()
        .map(|r| {
            (
                r["id"].as_str().unwrap_or_default().to_owned(),
                r["neighbours"].as_u64().unwrap_or(0),
                r["bump_s"].as_f64(),
            )
        })
        .collect()
}

#[test]
fn the_observer_records_every_robot_and_is_nobodys_neighbour() {
    let dir = Scratch::new("observer");
    let scenario = dir.path("watched.toml");
    std::fs::write(&scenario, SQUARE).unwrap();
    let port = free_port();
    let args: Vec<String> = [
        "run",
        scenario.to_str().unwrap(),
        "--mesh",
        "zenoh",
        "--no-rrd",
        "--listen",
        &endpoint(port),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let _sim = Child::spawn("sim-mesh", &args, dir.path("sim.log"));
    // Three neighbours each, so each regulates to the formation and says where its bump is.
    let all_three = |counts: &[(String, u64, Option<f64>)]| {
        counts.len() == 4
            && counts
                .iter()
                .all(|(_, n, bump_s)| *n == 3 && bump_s.is_some_and(f64::is_finite))
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut before = neighbour_counts(port);
    while !all_three(&before) && Instant::now() < deadline {
        before = neighbour_counts(port);
    }
    assert!(all_three(&before), "{before:?}");

    let rrd = dir.path("watched.rrd");
    let viz_args: Vec<String> = [
        "--fleet",
        "watched",
        "--no-multicast",
        "--connect",
        &endpoint(port),
        "--rrd",
        rrd.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut viz = Child::spawn("mesh-viz", &viz_args, dir.path("viz.log"));
    // While it watches, every robot still counts exactly the three others.
    for _ in 0..3 {
        let during = neighbour_counts(port);
        assert!(all_three(&during), "the observer changed a neighbour count: {during:?}");
    }
    assert!(
        viz.terminate(Duration::from_secs(20)),
        "mesh-viz did not stop on SIGTERM"
    );
    let rec = read_recording(&rrd).unwrap();
    assert!(
        rec.rows.get("/world/robots").copied().unwrap_or(0) > 0,
        "{:?}",
        rec.rows
    );
    assert_eq!(rec.last_robot_positions.len(), 4, "every robot recorded");
    assert!(
        rec.rows.get("/metrics/formation_error_m").copied().unwrap_or(0) > 0,
        "started after the formation, the observer must learn it: {:?}",
        rec.rows
    );
}
