//! The lockstep simulator runs the robots' own `NodeCore`: its reports are the same
//! whether states cross as typed messages or through the real codec and inbox, and
//! whatever the number of threads ticking the cores; and a formation the operator hands
//! to one robot reaches a whole chain only because the cores pass it on (a lockstep
//! path that went around the core would leave the far robots holding nothing).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::metrics::CONVERGED_FORMATION_ERROR_M;
use sim_mesh::scenario::Graph;
use sim_mesh::{Delivery, NoObserver, RunOptions, Scenario, run_with};
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&path).unwrap()
}

fn report(sc: &Scenario, delivery: Delivery, threads: usize) -> String {
    let options = RunOptions { delivery, threads };
    serde_json::to_string(&run_with(sc, &mut NoObserver, options).unwrap()).unwrap()
}

#[test]
fn typed_and_encoded_states_give_the_same_report() {
    for name in ["paper-fig7", "paper-fig12"] {
        let mut sc = scenario(name);
        sc.position_stddev_m = 0.005;
        sc.duration_s = 20.0;
        assert_eq!(
            report(&sc, Delivery::Typed, 1),
            report(&sc, Delivery::Encoded, 1),
            "{name}"
        );
    }
}

#[test]
fn any_thread_count_gives_the_same_report_byte_for_byte() {
    // 200 robots on a lossy radio with noisy poses: every random draw must come in the
    // same order whatever the threads.
    let mut sc = sim_mesh::bench::fleet(sim_mesh::bench::Fleet::Radio, 200, 60, 7);
    sc.graph = Graph::Radio {
        range_m: sim_mesh::bench::RADIO_RANGE_M,
        loss_probability: 0.2,
    };
    sc.position_stddev_m = 0.01;
    sc.heading_stddev_rad = 0.01;
    let one = report(&sc, Delivery::Typed, 1);
    for threads in [2, 3] {
        assert_eq!(one, report(&sc, Delivery::Typed, threads), "{threads} threads");
    }
    assert_eq!(one, report(&sc, Delivery::Encoded, 2), "encoded, 2 threads");
}

/// Twelve robots on a line whose graph is the chain r0 - r1 - ... - r11; the operator
/// reaches r0 only, with two formations.
const CHAIN: &str = r#"
name = "chain"
duration_s = 90.0
operator_reach = ["r0"]
[graph]
kind = "fixed"
edges = [["r0", "r1"], ["r1", "r2"], ["r2", "r3"], ["r3", "r4"], ["r4", "r5"], ["r5", "r6"],
         ["r6", "r7"], ["r7", "r8"], ["r8", "r9"], ["r9", "r10"], ["r10", "r11"]]
"#;

#[test]
fn a_formation_handed_to_one_robot_reaches_the_far_end_of_a_chain() {
    let mut text = CHAIN.to_owned();
    for k in 0..12 {
        text += &format!("[[robots]]\nid = \"r{k}\"\nx_m = {}\ny_m = 0.3\n", 1.5 * k as f64);
    }
    for (at_s, spacing) in [(0.0, 1.5), (20.0, 1.2)] {
        text += &format!("[[formations]]\nat_s = {at_s}\n[formations.offsets_m]\n");
        for k in 0..12 {
            text += &format!("r{k} = [{}, 0.0]\n", spacing * k as f64);
        }
    }
    let dir = std::env::temp_dir().join(format!("node-core-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("chain.toml");
    std::fs::write(&path, text).unwrap();
    let sc = Scenario::load(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(sc.operator_reach, Some(vec![0]));
    let r = run_with(&sc, &mut NoObserver, RunOptions::default()).unwrap();
    let error_m = r.final_formation_error_m.unwrap();
    assert!(
        error_m < CONVERGED_FORMATION_ERROR_M,
        "the second formation, relayed robot to robot, must be held by all twelve: error {error_m} m"
    );
    assert_eq!(r.collisions, 0);
    // Robots here ask for the second formation on ticks where none is handed out, and
    // tick once answered: the same report on any thread, with typed or encoded states.
    let one = serde_json::to_string(&r).unwrap();
    assert_eq!(one, report(&sc, Delivery::Typed, 2), "2 threads");
    assert_eq!(one, report(&sc, Delivery::Encoded, 2), "encoded, 2 threads");
}
