//! The stress sweep at its smallest: five robots, one scenario of every class, a
//! full 300 s run each. It must run every class, give the same JSON on one thread and
//! on two, have no collision, dump scenario files that load back as the very
//! scenarios it ran, and write JSON that `sim-mesh compare` reads back.

#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use sim_mesh::Scenario;
use sim_mesh::sweep::{
    Comparison, ScenarioClass, SweepOptions, SweepReport, compare, dump_all, scenario, scenario_file, sweep,
};

fn smallest(threads: usize) -> SweepOptions {
    SweepOptions {
        seed: 11,
        count: 1,
        robots: vec![5],
        classes: ScenarioClass::ALL.to_vec(),
        duration_s: 300.0,
        threads,
        trade_slots: false,
    }
}

fn json(report: &SweepReport) -> String {
    serde_json::to_string_pretty(report).unwrap()
}

#[test]
fn the_smallest_sweep_is_deterministic_and_collision_free() {
    let one = sweep(&smallest(1), &|_| {}).unwrap();
    let two = sweep(&smallest(2), &|_| {}).unwrap();
    assert_eq!(json(&one), json(&two), "1 thread and 2 threads differ");

    let classes: Vec<ScenarioClass> = one.scenarios.iter().map(|o| o.class).collect();
    assert_eq!(
        classes,
        ScenarioClass::ALL.to_vec(),
        "one scenario of every class, in order"
    );
    assert_eq!(one.totals.scenarios, ScenarioClass::ALL.len());
    for (o, draw) in one.scenarios.iter().zip(smallest(1).plan()) {
        assert_eq!(o.collisions, 0, "{} (seed {}): {:?}", o.name, o.seed, o.failure);
        // Each outcome says how it was generated, as its dump's description does.
        let description = scenario_file(&draw, 300.0).description;
        assert!(
            !o.layout.is_empty() && description.ends_with(&format!(": {}", o.layout)),
            "{}: {:?} against {description:?}",
            o.name,
            o.layout
        );
        assert!(
            o.connected_at_start || o.class == ScenarioClass::Switching,
            "{}",
            o.name
        );
    }
    assert_eq!(one.totals.collisions, 0);
    assert_eq!(one.totals.success_rate, 1.0, "{}", one.failures());
    println!("{}", one.table());
    compared_with_itself_and_with_one_scenario_failed(&one);
}

/// `one`'s JSON, read back as `sim-mesh compare` reads it: against itself nothing
/// changes; against a copy in which its first scenario failed, that one is listed.
fn compared_with_itself_and_with_one_scenario_failed(one: &SweepReport) {
    let dir = std::env::temp_dir().join(format!("sim-mesh-compare-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (same, failed) = (dir.join("same.json"), dir.join("failed.json"));
    std::fs::write(&same, json(one)).unwrap();
    let mut worse = one.clone();
    worse.scenarios[0].success = false;
    worse.scenarios[0].failure = Some("collided".to_owned());
    std::fs::write(&failed, json(&worse)).unwrap();

    let load = |path: &std::path::Path| compare::load(&[path.to_owned()]).unwrap();
    let itself = Comparison::new(load(&same), load(&same)).unwrap();
    assert_eq!(itself.pairs.len(), ScenarioClass::ALL.len());
    assert_eq!(itself.lost().count() + itself.gained().count(), 0);
    assert!(itself.changed_cells().is_empty());
    assert!(itself.pairs.iter().all(|p| p.sweep_seed == 11 && p.before == p.after));

    let c = Comparison::new(load(&same), load(&failed)).unwrap();
    let lost: Vec<&str> = c.lost().map(|p| p.after.name.as_str()).collect();
    assert_eq!(lost, [one.scenarios[0].name.as_str()]);
    assert_eq!(c.changed_cells(), vec![(one.scenarios[0].class, 5, 0, 1)]);
    let text = c.to_string();
    assert!(text.contains("collided") && text.contains("of seed 11"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn dumped_scenarios_load_back_as_the_ones_run() {
    let options = smallest(1);
    let dir = std::env::temp_dir().join(format!("sim-mesh-sweep-test-{}", std::process::id()));
    let paths = dump_all(&options, &dir).unwrap();
    assert_eq!(paths.len(), ScenarioClass::ALL.len());
    for (draw, path) in options.plan().iter().zip(&paths) {
        let loaded = Scenario::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(
            loaded,
            scenario(draw, options.duration_s).unwrap(),
            "{}",
            path.display()
        );
        assert_eq!(
            loaded,
            scenario(draw, options.duration_s).unwrap(),
            "generation is repeatable"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
