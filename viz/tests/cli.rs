//! `mesh-viz` refuses to run with nowhere to send what it sees, and says why.

use std::process::Command;

#[test]
fn no_output_is_a_clear_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_mesh-viz"))
        .args(["--fleet", "lab"])
        .output()
        .expect("mesh-viz runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--rrd FILE, --viewer [URL], --spawn or --mcap FILE"),
        "{stderr}"
    );
}

#[test]
fn a_bad_fleet_name_is_named() {
    let out = Command::new(env!("CARGO_BIN_EXE_mesh-viz"))
        .args(["--fleet", "a/b", "--rrd", "/nonexistent/x.rrd"])
        .output()
        .expect("mesh-viz runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--fleet"));
}
