//! Every benchmark runs at its smallest size, so none can rot unnoticed. (The figures
//! themselves are measured with release builds; see docs/performance.md.)

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::{Scratch, run};

/// `sim-mesh bench` of 10 robots over 5 ticks, once, with `extra` arguments, writing its
/// JSON into `dir`: what it printed, and the rows of the JSON.
fn lockstep_bench(dir: &Scratch, extra: &[&str]) -> (String, serde_json::Value) {
    let json = dir.path("b.json");
    let mut args = vec!["bench", "--robots", "10", "--ticks", "5", "--repeats", "1", "--json"];
    args.push(json.to_str().unwrap());
    args.extend_from_slice(extra);
    let out = run("sim-mesh", &args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    (String::from_utf8_lossy(&out.stdout).into_owned(), rows)
}

#[test]
fn lockstep_bench_with_recording_runs_and_writes_json() {
    let dir = Scratch::new("bench-lockstep");
    let (printed, rows) = lockstep_bench(&dir, &["--record-dir", dir.path("").to_str().unwrap()]);
    assert!(printed.contains("robot-steps/s"));
    let row = &rows[0];
    assert_eq!(row["fleet"], "radio");
    assert_eq!(row["robots"], 10);
    assert!(row["steps_per_s_median"].as_f64().unwrap() > 0.0);
    assert!(row["recording_bytes"].as_u64().unwrap() > 0);
    assert!(row["peak_rss_mib"].as_f64().unwrap() > 0.0);
}

#[test]
fn lockstep_bench_of_a_sparse_fleet_runs_and_says_which_fleet() {
    let dir = Scratch::new("bench-sparse");
    let (printed, rows) = lockstep_bench(&dir, &["--fleet", "sparse"]);
    assert!(printed.contains("sparse"));
    assert_eq!(rows[0]["fleet"], "sparse");
    assert!(rows[0]["steps_per_s_median"].as_f64().unwrap() > 0.0);
}

#[test]
fn mesh_bench_runs_and_writes_json() {
    let dir = Scratch::new("bench-mesh");
    let json = dir.path("m.json");
    let out = run(
        "sim-mesh",
        &[
            "bench",
            "--mesh",
            "zenoh",
            "--robots",
            "2",
            "--window-s",
            "0.5",
            "--json",
            json.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let row = &rows[0];
    assert_eq!(row["peers"], 2);
    assert!(row["discovery_s"].is_number(), "{row}");
    assert!(row["latency_samples"].as_u64().unwrap() > 0, "{row}");
    assert!(
        row["killed_noticed_s"].is_number() && row["frozen_noticed_s"].is_number(),
        "{row}"
    );
}
