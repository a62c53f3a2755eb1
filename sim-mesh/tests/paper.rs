//! The paper's scenarios, run in lockstep: each must converge and never collide.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::metrics::{CONVERGED_FORMATION_ERROR_M, CONVERGED_HEADING_SPREAD_RAD};
use sim_mesh::run::{ObserverError, TickObserver, TickView};
use sim_mesh::{NoObserver, Report, Scenario, run};
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    // The checkout being tested, not the one compiled in (a shared target dir may reuse
    // another checkout's build).
    let path = std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("../scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn assert_converged_without_collisions(r: &Report) {
    assert!(r.converged_at_s.is_some(), "{} never converged:\n{r}", r.scenario);
    assert!(r.final_heading_spread_rad < CONVERGED_HEADING_SPREAD_RAD, "{r}");
    if let Some(e) = r.final_formation_error_m {
        assert!(e < CONVERGED_FORMATION_ERROR_M, "{r}");
    }
    assert_eq!(r.collisions, 0, "{r}");
    let contact_m = 2.0 * 0.17;
    assert!(r.min_separation_m.is_none_or(|d| d >= contact_m), "{r}");
}

#[test]
fn fig4_converges_after_avoiding_and_comes_to_rest() {
    let r = assert_comes_to_rest(&scenario("paper-fig4"), 10.0);
    assert_converged_without_collisions(&r);
    assert!(
        r.avoidance_time_fraction > 0.0,
        "paths cross, so avoidance must trigger:\n{r}"
    );
    assert_eq!(r.robots, 7);
}

#[test]
fn fig7_converges_to_the_pentagon_then_again_to_the_line_and_comes_to_rest() {
    let r = assert_comes_to_rest(&scenario("paper-fig7"), 5.0);
    assert_converged_without_collisions(&r);
    assert_eq!(r.formations.len(), 2, "{r}");
    let (pentagon, line) = (&r.formations[0], &r.formations[1]);
    assert!(
        pentagon.converged_at_s.is_some_and(|t| t < line.from_s),
        "pentagon before the switch:\n{r}"
    );
    assert!((line.from_s - 15.0).abs() < 1e-9);
    assert!(line.converged_at_s.is_some(), "re-converges to the line:\n{r}");
}

#[test]
fn fig12_converges_with_create_bodies_and_comes_to_rest() {
    // At rest at 24.4 s of the 40 s run (docs/control-law.md): still for the last 15 s.
    let r = assert_comes_to_rest(&scenario("paper-fig12"), 15.0);
    assert_converged_without_collisions(&r);
    assert_eq!(r.robots, 4);
}

#[test]
fn heading_only_agrees_from_headings_all_round_the_circle() {
    let sc = scenario("heading-only");
    let r = run(&sc, &mut NoObserver).unwrap();
    assert_converged_without_collisions(&r);
    assert!(
        r.final_formation_error_m.is_none(),
        "no formation under the heading objective"
    );
    for (start, end) in sc.robots.iter().zip(&r.final_poses) {
        let moved = ((start.start_m.x - end.x_m).powi(2) + (start.start_m.y - end.y_m).powi(2)).sqrt();
        assert!(
            moved < 1e-9,
            "heading-only consensus turns in place, {} moved {moved} m",
            end.id
        );
    }
}

/// Watches every robot's heading on every tick.
struct HeadingWatch {
    min_abs_heading_rad: f64,
}

impl TickObserver for HeadingWatch {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        for p in view.poses {
            self.min_abs_heading_rad = self.min_abs_heading_rad.min(p.heading_rad.abs());
        }
        Ok(())
    }
}

#[test]
fn headings_straddling_pi_meet_near_pi_the_short_way() {
    let text = r#"
        duration_s = 20.0
        [graph]
        kind = "fixed"
        edges = [["a", "b"], ["b", "c"], ["c", "d"]]
        [[robots]]
        id = "a"
        x_m = 0.0
        y_m = 0.0
        heading_deg = 170.0
        [[robots]]
        id = "b"
        x_m = 1.0
        y_m = 0.0
        heading_deg = -170.0
        [[robots]]
        id = "c"
        x_m = 2.0
        y_m = 0.0
        heading_deg = 175.0
        [[robots]]
        id = "d"
        x_m = 3.0
        y_m = 0.0
        heading_deg = -165.0
        [[formations]]
        at_s = 0.0
        objective = "heading"
    "#;
    let sc = Scenario::parse(text, "straddle").unwrap();
    let mut watch = HeadingWatch {
        min_abs_heading_rad: f64::INFINITY,
    };
    let r = run(&sc, &mut watch).unwrap();
    assert!(r.converged_at_s.is_some(), "{r}");
    // The fleet agrees on one of its references (the lowest lineage's), so it ends on a
    // heading inside the arc it started in: from 170 deg through 180 to -165 deg.
    for p in &r.final_poses {
        let off_pi = std::f64::consts::PI - p.theta_rad.abs();
        assert!(
            off_pi < 15.5f64.to_radians(),
            "{} ends at {} deg, outside the arc the headings started in",
            p.id,
            p.theta_rad.to_degrees()
        );
    }
    // Turning the long way round would sweep through 0; the short way stays beyond 160 deg.
    assert!(
        watch.min_abs_heading_rad > 160f64.to_radians(),
        "a robot swung to {} deg",
        watch.min_abs_heading_rad.to_degrees()
    );
}

#[test]
fn same_scenario_and_seed_give_identical_reports() {
    let mut sc = scenario("paper-fig12");
    sc.position_stddev_m = 0.005;
    sc.heading_stddev_rad = 0.005;
    sc.duration_s = 10.0;
    let a = serde_json::to_string(&run(&sc, &mut NoObserver).unwrap()).unwrap();
    let b = serde_json::to_string(&run(&sc, &mut NoObserver).unwrap()).unwrap();
    assert_eq!(a, b);
    sc.seed += 1;
    let c = serde_json::to_string(&run(&sc, &mut NoObserver).unwrap()).unwrap();
    assert_ne!(a, c, "the seed drives the noise");
}

#[test]
fn radio_range_graph_with_loss_converges() {
    let mut sc = scenario("paper-fig12");
    sc.graph = sim_mesh::scenario::Graph::Radio {
        range_m: 5.0,
        loss_probability: 0.3,
    };
    let r = run(&sc, &mut NoObserver).unwrap();
    assert_converged_without_collisions(&r);
}

/// The fastest any robot was commanded to drive on each tick.
#[derive(Default)]
struct SpeedWatch {
    fastest_mps: Vec<(f64, f64)>,
}

impl SpeedWatch {
    /// The last time any robot was commanded to drive, s (0 if none ever was).
    fn last_moving_s(&self) -> f64 {
        self.fastest_mps
            .iter()
            .filter(|(_, v)| *v > 1e-3)
            .map(|(t, _)| *t)
            .fold(0.0, f64::max)
    }
}

/// Runs `sc` and checks that its fleet, once formed, comes to rest at least `still_s`
/// before the end: the bumps of robots that settle on different ticks must fall
/// together (docs/control-law.md, feed-forward), or the first to stop goes back to the
/// peak and the fleet drives on, formed, for ever.
fn assert_comes_to_rest(sc: &Scenario, still_s: f64) -> Report {
    let mut watch = SpeedWatch::default();
    let r = run(sc, &mut watch).unwrap();
    let last_moving_s = watch.last_moving_s();
    assert!(
        last_moving_s < sc.duration_s - still_s,
        "{}: converged at {:?} s and still driving at {last_moving_s} s of {} s",
        sc.name,
        r.converged_at_s,
        sc.duration_s
    );
    r
}

impl TickObserver for SpeedWatch {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        let fastest = view.commands.iter().map(|c| c.v_mps.abs()).fold(0.0, f64::max);
        self.fastest_mps.push((view.t_s, fastest));
        Ok(())
    }
}

/// Under state loss a neighbour's state is up to a neighbour timeout old. A formed
/// fleet must still come to rest: read against the robot's speed and reference now, the
/// age of a state looked like disagreement and kept the fleet driving at the
/// feed-forward peak for ever (docs/control-law.md, feed-forward).
#[test]
fn a_formed_fleet_comes_to_rest_under_state_loss() {
    let text = r#"
        duration_s = 60.0
        seed = 3
        [graph]
        kind = "radio"
        range_m = 50.0
        loss_probability = 0.3
        [[robots]]
        id = "r0"
        x_m = -1.5
        y_m = -1.0
        heading_deg = 40
        [[robots]]
        id = "r1"
        x_m = 2.5
        y_m = -1.5
        heading_deg = 120
        [[robots]]
        id = "r2"
        x_m = 2.0
        y_m = 2.5
        heading_deg = 80
        [[robots]]
        id = "r3"
        x_m = -1.0
        y_m = 2.0
        heading_deg = -20
        [[formations]]
        at_s = 0.0
        offsets_m = { r0 = [0.0, 0.0], r1 = [1.2, 0.0], r2 = [1.2, 1.2], r3 = [0.0, 1.2] }
    "#;
    let sc = Scenario::parse(text, "loss").unwrap();
    let r = assert_comes_to_rest(&sc, 20.0);
    assert_converged_without_collisions(&r);
}

/// Turn-rate reversals larger than 1 rad/s between two consecutive ticks, over all
/// robots: on a differential drive, both wheels reversing.
#[derive(Default)]
struct Reversals {
    last_w_radps: Vec<f64>,
    count: u64,
}

impl TickObserver for Reversals {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        for (i, c) in view.commands.iter().enumerate() {
            if let Some(last) = self.last_w_radps.get(i)
                && last * c.w_radps < 0.0
                && (last - c.w_radps).abs() > 1.0
            {
                self.count += 1;
            }
        }
        self.last_w_radps = view.commands.iter().map(|c| c.w_radps).collect();
        Ok(())
    }
}

#[test]
fn the_turn_rate_never_reverses_by_more_than_one_radian_per_second_between_ticks() {
    for name in ["paper-fig4", "paper-fig7", "paper-fig12", "heading-only"] {
        let mut watch = Reversals::default();
        run(&scenario(name), &mut watch).unwrap();
        assert_eq!(watch.count, 0, "{name}: {} reversals", watch.count);
    }
}
