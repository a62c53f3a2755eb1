//! Every benchmark runs at its smallest size, so none can rot unnoticed. (The figures
//! themselves are measured with release builds; see docs/performance.md.)

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::{Scratch, run};

#[test]
fn lockstep_bench_with_recording_runs_and_writes_json() {
    let dir = Scratch::new("bench-lockstep");
    let json = dir.path("b.json");
    let out = run(
        "sim-mesh",
        &[
            "bench",
            "--robots",
            "10",
            "--ticks",
            "5",
            "--repeats",
            "1",
            "--record-dir",
            dir.path("").to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("robot-steps/s"));
    let rows: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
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
    let json = dir.path("b.json");
    let args = [
        "bench",
        "--robots",
        "10",
        "--ticks",
        "5",
        "--repeats",
        "1",
        "--fleet",
        "sparse",
        "--json",
    ];
    let out = run("sim-mesh", &[&args[..], &[json.to_str().unwrap()]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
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
