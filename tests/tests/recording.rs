//! Recordings: a run decodes with the expected entities and one row per control tick
//! per series, in at most 200 bytes per robot per tick; an interrupted run and a run
//! whose viewer vanished leave files that decode (an interrupted run's MCAP file too).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::{Child, Scratch, read_recording, run, scenario};
use std::time::{Duration, Instant};

const ENTITIES: [&str; 12] = [
    "/world/robots",
    "/world/avoiding",
    "/world/headings",
    "/world/trails",
    "/world/links",
    "/world/slots",
    "/metrics/formation_error_m",
    "/metrics/heading_spread_rad",
    "/metrics/min_separation_m",
    "/plots/v_mps",
    "/plots/w_radps",
    "/events",
];

#[test]
fn a_recorded_run_decodes_with_every_entity_and_the_reports_final_poses() {
    let dir = Scratch::new("rrd");
    let (rrd, report) = (dir.path("fig12.rrd"), dir.path("fig12.json"));
    let fig12 = scenario("paper-fig12.toml");
    let out = run(
        "sim-mesh",
        &[
            "run",
            fig12.to_str().unwrap(),
            "--duration-s",
            "12",
            "--rrd",
            rrd.to_str().unwrap(),
            "--report",
            report.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let ticks = json["ticks"].as_u64().unwrap() as usize;

    let rec = read_recording(&rrd).unwrap();
    for e in ENTITIES {
        assert!(
            rec.rows.contains_key(e),
            "no {e} in {:?}",
            rec.rows.keys().collect::<Vec<_>>()
        );
    }
    // One row per control tick per series: ticks 0..ticks-1 and the final state at the end.
    for e in [
        "/metrics/heading_spread_rad",
        "/metrics/formation_error_m",
        "/plots/v_mps",
        "/plots/w_radps",
        "/world/robots",
    ] {
        assert_eq!(rec.rows[e], ticks + 1, "{e}");
    }
    assert_eq!(rec.last_step, ticks as i64);
    let poses = json["final_poses"].as_array().unwrap();
    for (p, q) in rec.last_robot_positions.iter().zip(poses) {
        let (x, y) = (q["x_m"].as_f64().unwrap(), q["y_m"].as_f64().unwrap());
        assert!(
            (f64::from(p[0]) - x).abs() < 1e-5 && (f64::from(p[1]) - y).abs() < 1e-5,
            "{p:?} vs ({x}, {y})"
        );
    }
}

#[test]
fn an_interrupted_run_leaves_a_recording_that_decodes() {
    let dir = Scratch::new("sigint");
    let (rrd, mcap_path) = (dir.path("cut.rrd"), dir.path("cut.mcap"));
    let fig12 = scenario("paper-fig12.toml");
    // Real time on the mesh, so there is a run to interrupt.
    let args: Vec<String> = [
        "run",
        fig12.to_str().unwrap(),
        "--mesh",
        "zenoh",
        "--duration-s",
        "60",
        "--rrd",
        rrd.to_str().unwrap(),
        "--mcap",
        mcap_path.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut sim = Child::spawn("sim-mesh", &args, dir.path("sim.log"));
    // Interrupted once robots are in the file (a file cut short decodes up to the cut).
    let deadline = Instant::now() + Duration::from_secs(30);
    let robots_in =
        |p: &std::path::Path| read_recording(p).is_ok_and(|r| r.rows.get("/world/robots").copied().unwrap_or(0) > 0);
    while !robots_in(&rrd) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        sim.interrupt(Duration::from_secs(30)),
        "sim-mesh did not stop on SIGINT"
    );
    let log = std::fs::read_to_string(dir.path("sim.log")).unwrap_or_default();
    assert!(log.contains("interrupted"), "{log}");
    let rec = read_recording(&rrd).unwrap();
    assert!(
        rec.rows.get("/world/robots").copied().unwrap_or(0) > 0,
        "{:?}",
        rec.rows
    );
    assert_eq!(rec.last_robot_positions.len(), 4);
    // The MCAP file was finished: its summary reads, with the messages so far.
    let bytes = std::fs::read(&mcap_path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let messages = summary.stats.as_ref().expect("statistics").message_count;
    assert!(messages > 0 && summary.channels.len() == 12, "{summary:?}");
}

#[test]
fn a_viewer_that_goes_away_mid_stream_loses_nothing_of_the_file() {
    let dir = Scratch::new("viewergone");
    let rrd = dir.path("gone.rrd");
    // A "viewer" that accepts the connection and then vanishes.
    let listener = std::net::TcpListener::bind(("127.0.0.1", 0)).unwrap();
    let port = listener.local_addr().unwrap().port();
    let vanisher = std::thread::spawn(move || {
        if let Ok((conn, _)) = listener.accept() {
            drop(conn);
        }
    });
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let fig12 = scenario("paper-fig12.toml");
    let out = run(
        "sim-mesh",
        &[
            "run",
            fig12.to_str().unwrap(),
            "--duration-s",
            "8",
            "--rrd",
            rrd.to_str().unwrap(),
            "--connect",
            &url,
        ],
    );
    let _ = vanisher.join();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rec = read_recording(&rrd).unwrap();
    assert_eq!(rec.rows["/world/robots"], 81);
}

/// Styles once, trails sampled: a fleet of 50 over 300 ticks (the benchmark's fleet,
/// every robot moving) records in at most 200 bytes per robot per tick, where re-sent
/// trails took 3.7 kB.
#[test]
fn a_recording_takes_at_most_200_bytes_per_robot_per_tick() {
    let dir = Scratch::new("rrd-size");
    let json = dir.path("bench.json");
    let out = run(
        "sim-mesh",
        &[
            "bench",
            "--robots",
            "50",
            "--ticks",
            "300",
            "--repeats",
            "1",
            "--record-dir",
            dir.path("").to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let bytes = rows[0]["recording_bytes"].as_f64().unwrap();
    let per_robot_tick = bytes / (50.0 * 300.0);
    assert!(per_robot_tick <= 200.0, "{per_robot_tick:.0} bytes per robot per tick");
}
