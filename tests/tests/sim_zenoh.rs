//! `sim-mesh run --mesh zenoh`: the paper's experiment on real sessions, reported like
//! lockstep, and joinable from outside through `--listen`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::tls::TlsIdentity;
use mesh_tests::{Child, Scratch, endpoint, free_port, run, scenario};
use std::path::Path;
use std::time::{Duration, Instant};

/// The tests run one after the other: two real-time fleets at once on two cores would
/// make the time to come to rest a measure of the scheduler.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Long enough for fig12 to converge (about 10 s) and come to rest. Its graphs switch,
/// so a robot's spread keeps news up to the window (10 s) old, and the bump's start is
/// set up to twice that ahead (docs/control-law.md, "There and back"): under load 16
/// runs here came to rest 18.6 to 33.2 s in, most near 21 s.
const ZENOH_RUN_S: f64 = 50.0;

#[test]
fn fig12_on_zenoh_converges_comes_to_rest_and_outside_clients_can_join() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = Scratch::new("simzenoh");
    let report = dir.path("zenoh.json");
    let trace = dir.path("zenoh.csv");
    let port = free_port();
    let mut sim = start_fig12_on_zenoh(
        &dir,
        ZENOH_RUN_S,
        &endpoint(port),
        &report,
        &["--trace", trace.to_str().unwrap()],
    );

    // An operator tool joins through --listen and finds every robot (gossip tells it
    // where they are; peers do not relay).
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut listed = 0;
    while listed < 4 && Instant::now() < deadline {
        listed = listed_robots(&endpoint(port), &[]);
    }
    assert_eq!(listed, 4, "an outside client lists every robot");

    let json = finished_report(&mut sim, &report, Duration::from_secs_f64(ZENOH_RUN_S + 35.0));
    assert!(json["converged_at_s"].is_number(), "{json}");
    assert_eq!(json["collisions"], 0);
    assert_eq!(json["robots"], 4);
    // Formed, the fleet comes to rest: on a real mesh, neighbour states taken as heard
    // (half a period old on average) once kept it driving at the feed-forward peak.
    let last_moving_s = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let (t, v) = (f.first()?.parse::<f64>().ok()?, f.get(5)?.parse::<f64>().ok()?);
            (v.abs() > 1e-3).then_some(t)
        })
        .fold(0.0, f64::max);
    assert!(
        last_moving_s < ZENOH_RUN_S - 5.0,
        "still driving at {last_moving_s} s of {ZENOH_RUN_S} s: {json}"
    );
    // Same fields as a lockstep report.
    let fig12 = scenario("paper-fig12.toml");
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

/// `sim-mesh run paper-fig12 --mesh zenoh` for `duration_s`, listening on `listen`,
/// reporting to `report`, with `extra` arguments; its log in `dir`.
fn start_fig12_on_zenoh(dir: &Scratch, duration_s: f64, listen: &str, report: &Path, extra: &[&str]) -> Child {
    let fig12 = scenario("paper-fig12.toml");
    let mut args: Vec<String> = [
        "run",
        fig12.to_str().unwrap(),
        "--mesh",
        "zenoh",
        "--no-rrd",
        "--duration-s",
        &duration_s.to_string(),
        "--listen",
        listen,
        "--report",
        report.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(extra.iter().map(|s| s.to_string()));
    Child::spawn("sim-mesh", &args, dir.path("sim.log"))
}

/// The report `sim` writes at `report` when it finishes, waiting at most `within`.
fn finished_report(sim: &mut Child, report: &Path, within: Duration) -> serde_json::Value {
    let finish = Instant::now() + within;
    while !report.exists() && Instant::now() < finish {
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        sim.terminate(Duration::from_secs(30)) || report.exists(),
        "sim-mesh did not finish"
    );
    serde_json::from_slice(&std::fs::read(report).expect("report written")).unwrap()
}

/// `mesh-node list` through `port`, with `extra` flags; the robots it lists as reachable.
fn listed_robots(port_endpoint: &str, extra: &[&str]) -> usize {
    let mut args = vec![
        "list",
        "--fleet",
        "paper-fig12",
        "--no-multicast",
        "--connect",
        port_endpoint,
        "--wait-s",
        "1.5",
    ];
    args.extend_from_slice(extra);
    let out = run("mesh-node", &args);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    ["r1", "r2", "r3", "r4"]
        .iter()
        .filter(|id| text.lines().any(|l| l.starts_with(**id) && l.contains("yes")))
        .count()
}

#[test]
fn fig12_on_zenoh_over_mutual_tls_converges_and_only_fleet_certificates_join() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = Scratch::new("simzenohtls");
    let certs = dir.path("certs");
    mesh_tests::fleet_certs(&certs, &["r1", "r2", "r3", "r4", "operator", "viewer"]);
    let report = dir.path("tls.json");
    let port = free_port();
    let listen = format!("tls/127.0.0.1:{port}");
    let mut sim = start_fig12_on_zenoh(&dir, 20.0, &listen, &report, &["--tls-dir", certs.to_str().unwrap()]);
    let viewer = TlsIdentity::in_dir(&certs, "viewer");
    let tls = [
        "--tls-ca",
        viewer.ca_file.to_str().unwrap(),
        "--tls-cert",
        viewer.cert_file.to_str().unwrap(),
        "--tls-key",
        viewer.key_file.to_str().unwrap(),
    ];
    let deadline = Instant::now() + Duration::from_secs(15);
    let mut with_certificate = 0;
    while with_certificate < 4 && Instant::now() < deadline {
        with_certificate = listed_robots(&listen, &tls);
    }
    assert_eq!(with_certificate, 4, "a fleet certificate lists every robot");
    let plain = format!("tcp/127.0.0.1:{port}");
    assert_eq!(
        listed_robots(&plain, &[]),
        0,
        "plain TCP to a TLS listener reaches no robot"
    );

    let json = finished_report(&mut sim, &report, Duration::from_secs(50));
    assert!(json["converged_at_s"].is_number(), "{json}");
    assert_eq!(json["collisions"], 0);
}
