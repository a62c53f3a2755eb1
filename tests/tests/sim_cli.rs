//! `sim-mesh run` as a user runs it: the table, the JSON report, the CSV trace, and
//! the errors for bad files.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::{Scratch, run, scenario};

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn run_writes_report_and_trace() {
    let dir = Scratch::new("report");
    let (report, trace) = (dir.path("r.json"), dir.path("t.csv"));
    let fig12 = scenario("paper-fig12.toml");
    let out = run(
        "sim-mesh",
        &[
            "run",
            fig12.to_str().unwrap(),
            "--no-rrd",
            "--report",
            report.to_str().unwrap(),
            "--trace",
            trace.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("converged at") && stdout.contains("collisions"),
        "{stdout}"
    );

    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    for key in [
        "scenario",
        "robots",
        "duration_s",
        "converged_at_s",
        "final_formation_error_m",
        "final_heading_spread_rad",
        "min_separation_m",
        "collisions",
        "avoidance_time_fraction",
        "final_poses",
    ] {
        assert!(json.get(key).is_some(), "report lacks {key}: {json}");
    }
    assert_eq!(json["scenario"], "paper-fig12");
    assert_eq!(json["robots"], 4);
    assert!(json["converged_at_s"].is_number());
    let poses = json["final_poses"].as_array().unwrap();
    assert_eq!(poses.len(), 4);
    for p in poses {
        assert!(p["id"].is_string() && p["x_m"].is_number() && p["y_m"].is_number() && p["theta_rad"].is_number());
    }

    let csv = std::fs::read_to_string(&trace).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,id,x,y,theta,v,w,mode"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let ticks = json["ticks"].as_u64().unwrap() as usize;
    assert_eq!(rows.len(), 4 * ticks, "one row per robot per control tick");
    assert!(rows.iter().all(|r| r.len() == 8));
    assert!(rows.iter().any(|r| r[7] == "avoid") || json["avoidance_time_fraction"] == 0.0);
    assert_eq!(rows[0][0], "0.000");
    assert_eq!(rows[4][0], "0.100", "the second tick starts one control period later");
}

#[test]
fn the_same_seed_gives_a_byte_identical_report() {
    let dir = Scratch::new("determinism");
    let fig7 = scenario("paper-fig7.toml");
    let mut reports = Vec::new();
    for (k, seed) in ["3", "3", "4"].iter().enumerate() {
        let path = dir.path(&format!("r{k}.json"));
        let out = run(
            "sim-mesh",
            &[
                "run",
                fig7.to_str().unwrap(),
                "--no-rrd",
                "--seed",
                seed,
                "--duration-s",
                "5",
                "--report",
                path.to_str().unwrap(),
            ],
        );
        assert!(out.status.success(), "{}", text(&out.stderr));
        reports.push(std::fs::read(&path).unwrap());
    }
    assert_eq!(reports[0], reports[1]);
    let r: serde_json::Value = serde_json::from_slice(&reports[2]).unwrap();
    assert_eq!(r["seed"], 4);
    assert_eq!(r["duration_s"], 5.0);
}

#[test]
fn no_scenario_runs_the_embedded_default() {
    let out = run("sim-mesh", &["run", "--no-rrd", "--duration-s", "1"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("paper-fig4"), "{}", text(&out.stdout));
}

#[test]
fn bad_files_fail_with_the_field_named() {
    let dir = Scratch::new("bad");
    let good = std::fs::read_to_string(scenario("paper-fig12.toml")).unwrap();
    let cases = [
        (good.replace("seed = 12", "seed = 12\nspeed_limit = 3"), "speed_limit"),
        (
            format!("{good}\n[[obstacles]]\nx_m = 0.0\ny_m = 0.0\nradius_m = -1.0\n"),
            "obstacles[0].radius_m",
        ),
        (
            good.replacen("id = \"r2\"", "id = \"r1\"", 1),
            "robots[1].id: duplicate id",
        ),
    ];
    for (k, (body, expected)) in cases.iter().enumerate() {
        let path = dir.path(&format!("bad{k}.toml"));
        std::fs::write(&path, body).unwrap();
        let out = run("sim-mesh", &["run", "--no-rrd", path.to_str().unwrap()]);
        assert!(!out.status.success(), "accepted case {k}");
        let stderr = text(&out.stderr);
        assert!(
            stderr.contains(expected),
            "case {k}: expected {expected:?} in\n{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let missing = run(
        "sim-mesh",
        &["run", "--no-rrd", dir.path("nope.toml").to_str().unwrap()],
    );
    assert!(!missing.status.success());
    assert!(text(&missing.stderr).contains("cannot read scenario"));
}

#[test]
fn spawn_without_a_viewer_on_path_says_how_to_get_one() {
    let out = std::process::Command::new(mesh_tests::binary("sim-mesh"))
        .args(["run", "--no-rrd", "--spawn", "--duration-s", "1"])
        .env("PATH", "/nonexistent")
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = text(&out.stderr);
    assert!(stderr.contains("pip install rerun-sdk==0.36.3"), "{stderr}");
}
