//! The short soak: `sim-mesh soak` with a dozen real zenoh nodes for 30 s, one robot
//! leaving and one coming back every second, the formation switching every 5 s, recorded
//! in 10 s segments. No node may fail, memory must stay within the soak's bound after
//! the warm-up, and every segment must be a recording Rerun's own decoder reads.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::{Scratch, read_recording, run};

#[test]
fn a_short_soak_under_churn_passes_and_every_segment_is_a_valid_recording() {
    let dir = Scratch::new("soak");
    let rrd_dir = dir.path("rrd");
    let report = dir.path("soak.json");
    let out = run(
        "sim-mesh",
        &[
            "soak",
            "--robots",
            "12",
            "--minutes",
            "0.5",
            "--churn-period-s",
            "1",
            "--formation-period-s",
            "5",
            "--segment-s",
            "10",
            "--rrd-dir",
            rrd_dir.to_str().unwrap(),
            "--report",
            report.to_str().unwrap(),
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["node_failures"], 0, "{r}");
    assert_eq!(r["passed"], true, "{r}");
    assert!(
        r["leaves"].as_u64().unwrap() >= 20 && r["joins"].as_u64().unwrap() >= 20,
        "churn: {r}"
    );
    assert!(r["formations"].as_u64().unwrap() >= 6, "formation switches: {r}");
    assert!(
        r["rss_growth_mib"].as_f64().unwrap() <= r["max_rss_growth_mib"].as_f64().unwrap(),
        "{r}"
    );
    let segments = r["recordings"].as_array().unwrap();
    assert_eq!(segments.len(), 3, "{r}");
    for path in segments {
        let rec = read_recording(std::path::Path::new(path.as_str().unwrap())).unwrap();
        let rows = rec.rows.get("/world/robots").copied().unwrap_or(0);
        assert!(rows >= 50, "{path}: {rows} rows of /world/robots");
    }
}
