//! `sim-mesh run --mesh zenoh`: the paper's experiment on real sessions, reported like
//! lockstep, and joinable from outside through `--listen`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::{Child, Scratch, endpoint, free_port, run, scenario};
use std::time::{Duration, Instant};

#[test]
fn fig12_on_zenoh_converges_and_outside_clients_can_join() {
    let dir = Scratch::new("simzenoh");
    let report = dir.path("zenoh.json");
    let port = free_port();
    let fig12 = scenario("paper-fig12.toml");
    let args: Vec<String> = [
        "run",
        fig12.to_str().unwrap(),
        "--mesh",
        "zenoh",
        "--no-rrd",
        "--duration-s",
        "25",
        "--listen",
        &endpoint(port),
        "--report",
        report.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut sim = Child::spawn("sim-mesh", &args, dir.path("sim.log"));

    // An operator tool joins through --listen and finds every robot (gossip tells it
    // where they are; peers do not relay).
    let deadline = Instant::now() + Duration::from_secs(20);
    let listed = loop {
        let out = run(
            "mesh-node",
            &[
                "list",
                "--fleet",
                "paper-fig12",
                "--no-multicast",
                "--connect",
                &endpoint(port),
                "--wait-s",
                "1.5",
            ],
        );
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let robots = ["r1", "r2", "r3", "r4"]
            .iter()
            .filter(|id| text.lines().any(|l| l.starts_with(**id) && l.contains("yes")))
            .count();
        if robots == 4 || Instant::now() > deadline {
            break text;
        }
    };
    assert!(
        ["r1", "r2", "r3", "r4"]
            .iter()
            .all(|id| listed.lines().any(|l| l.starts_with(id))),
        "{listed}"
    );

    let finish = Instant::now() + Duration::from_secs(60);
    while !report.exists() && Instant::now() < finish {
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        sim.terminate(Duration::from_secs(30)) || report.exists(),
        "sim-mesh did not finish"
    );
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).expect("report written")).unwrap();
    assert!(json["converged_at_s"].is_number(), "{json}");
    assert_eq!(json["collisions"], 0);
    assert_eq!(json["robots"], 4);
    // Same fields as a lockstep report.
    let lockstep = dir.path("lockstep.json");
    let out = run(
        "sim-mesh",
        &[
            "run",
            fig12.to_str().unwrap(),
            "--no-rrd",
            "--duration-s",
            "25",
            "--report",
            lockstep.to_str().unwrap(),
        ],
    );
    assert!(out.status.success());
    let lock: serde_json::Value = serde_json::from_slice(&std::fs::read(&lockstep).unwrap()).unwrap();
    let keys = |v: &serde_json::Value| {
        v.as_object()
            .map(|o| o.keys().cloned().collect::<Vec<_>>())
            .unwrap_or_default()
    };
    assert_eq!(keys(&json), keys(&lock));
}
