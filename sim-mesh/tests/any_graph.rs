//! The law on graphs the paper's scenarios do not have, in lockstep: rings, crowds,
//! radio links that must hold, long lines.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::control::Mode;
use mesh_node::metrics::{CONVERGED_FORMATION_ERROR_M, CONVERGED_HEADING_SPREAD_RAD};
use sim_mesh::run::{ObserverError, TickObserver, TickView};
use sim_mesh::sweep::graphs::components;
use sim_mesh::sweep::{self, ScenarioClass, SweepOptions};
use sim_mesh::{NoObserver, Scenario, run};
use std::f64::consts::TAU;
use std::fmt::Write;

/// `[[robots]]` entries `r1..rn` at `(x, y, heading_deg)`.
fn robots(poses: impl IntoIterator<Item = (f64, f64, f64)>) -> String {
    let mut s = String::new();
    for (i, (x, y, h)) in poses.into_iter().enumerate() {
        writeln!(
            s,
            "[[robots]]\nid = \"r{}\"\nx_m = {x}\ny_m = {y}\nheading_deg = {h}\n",
            i + 1
        )
        .unwrap();
    }
    s
}

/// An inline offsets table for `r1..rn`.
fn offsets(slots: impl IntoIterator<Item = (f64, f64)>) -> String {
    let entries: Vec<String> = slots
        .into_iter()
        .enumerate()
        .map(|(i, (x, y))| format!("r{} = [{x}, {y}]", i + 1))
        .collect();
    format!("{{ {} }}", entries.join(", "))
}

fn path_edges(n: usize) -> String {
    let e: Vec<String> = (1..n).map(|i| format!("[\"r{i}\", \"r{}\"]", i + 1)).collect();
    format!("[{}]", e.join(", "))
}

/// The case that twisted heading consensus on the circle: robots evenly on a ring,
/// each facing outward, on the ring graph. Their unit headings cancel exactly.
#[test]
fn a_ring_of_robots_facing_outward_reaches_a_common_heading() {
    let n = 12;
    let poses = (0..n).map(|i| {
        let a = i as f64 * TAU / n as f64;
        (3.0 * a.cos(), 3.0 * a.sin(), a.to_degrees())
    });
    let mut edges: Vec<String> = (1..n).map(|i| format!("[\"r{i}\", \"r{}\"]", i + 1)).collect();
    edges.push(format!("[\"r{n}\", \"r1\"]"));
    let text = format!(
        "duration_s = 60.0\n[graph]\nkind = \"fixed\"\nedges = [{}]\n{}\n[[formations]]\nat_s = 0.0\nobjective = \"heading\"\n",
        edges.join(", "),
        robots(poses)
    );
    let r = run(&Scenario::parse(&text, "ring-outward").unwrap(), &mut NoObserver).unwrap();
    assert!(
        r.final_heading_spread_rad < CONVERGED_HEADING_SPREAD_RAD,
        "the headings did not agree:\n{r}"
    );
    assert!(r.converged_at_s.is_some(), "{r}");
}

/// Robots on a grid whose slots are the grid mirrored through its centre: every path
/// crosses the crowd.
#[test]
fn a_dense_swap_forms_without_a_collision() {
    let spacing_m = 1.0;
    let grid: Vec<(f64, f64)> = (0..9)
        .map(|k| ((k % 3) as f64 * spacing_m - 1.0, (k / 3) as f64 * spacing_m - 1.0))
        .collect();
    let slots: Vec<(f64, f64)> = grid.iter().map(|(x, y)| (-x, -y)).collect();
    let mut edges = Vec::new();
    for a in 1..=9 {
        for b in a + 1..=9 {
            edges.push(format!("[\"r{a}\", \"r{b}\"]"));
        }
    }
    let text = format!(
        "duration_s = 120.0\n[graph]\nkind = \"fixed\"\nedges = [{}]\n{}\n[[formations]]\nat_s = 0.0\noffsets_m = {}\n",
        edges.join(", "),
        robots(grid.iter().map(|(x, y)| (*x, *y, 90.0))),
        offsets(slots)
    );
    let r = run(&Scenario::parse(&text, "swap").unwrap(), &mut NoObserver).unwrap();
    assert_eq!(r.collisions, 0, "{r}");
    assert!(r.converged_at_s.is_some(), "never formed:\n{r}");
}

/// Counts the ticks on which the graph of links fell apart.
#[derive(Default)]
struct Connectivity {
    ticks: u64,
    split_ticks: u64,
    /// Each robot's last x, m.
    last_x_m: Vec<f64>,
}

impl TickObserver for Connectivity {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        self.ticks += 1;
        if components(view.links) > 1 {
            self.split_ticks += 1;
        }
        self.last_x_m = view.poses.iter().map(|p| p.position_m.x).collect();
        Ok(())
    }
}

/// A fleet on a radio whose range just connects it at the start, forming a wider
/// line: with the link range the radio's, no robot drives out of a link it needs.
#[test]
fn a_radio_fleet_connected_at_the_start_is_connected_at_every_tick() {
    let n = 6;
    let starts = (0..n).map(|i| ((i % 3) as f64 * 0.9, (i / 3) as f64 * 0.9, 90.0));
    let slots = (0..n).map(|i| (i as f64 * 1.4 - 3.5, 0.0));
    let text = format!(
        "duration_s = 120.0\n[graph]\nkind = \"radio\"\nrange_m = 1.6\n{}\n[[formations]]\nat_s = 0.0\noffsets_m = {}\n",
        robots(starts),
        offsets(slots)
    );
    let sc = Scenario::parse(&text, "radio-line").unwrap();
    assert_eq!(sc.gains.link_range_m, Some(1.6), "a radio scenario keeps its range");
    let mut watch = Connectivity::default();
    let r = run(&sc, &mut watch).unwrap();
    assert!(watch.ticks > 1000);
    assert_eq!(
        watch.split_ticks, 0,
        "the fleet split on {} ticks:\n{r}",
        watch.split_ticks
    );
    assert_eq!(r.collisions, 0, "{r}");
}

/// Ten robots on a radio barely longer than the formation's links (`radio-10-015` of
/// the sweep's `--count 16`, a circle): two of them inside the ring, each with its slot
/// beyond the other, are joined by a taut link that closes a cycle, and before links
/// that a way round makes redundant could open (`mesh_node::control::way_round`) that
/// link held them 0.5 m from formed for the whole run. The fleet forms, and is connected
/// at every tick.
#[test]
fn a_taut_link_that_closes_a_cycle_opens_and_the_fleet_forms_connected() {
    let options = SweepOptions {
        seed: 1,
        count: 16,
        robots: vec![10],
        classes: vec![ScenarioClass::Radio],
        duration_s: 300.0,
        threads: 1,
        trade_slots: false,
    };
    let draw = options.plan().into_iter().find(|d| d.index == 15).unwrap();
    let sc = sweep::scenario(&draw, options.duration_s).unwrap();
    let mut watch = Connectivity::default();
    let r = run(&sc, &mut watch).unwrap();
    assert_eq!(
        watch.split_ticks, 0,
        "the fleet split on {} ticks:\n{r}",
        watch.split_ticks
    );
    assert!(r.converged_at_s.is_some(), "never formed:\n{r}");
    assert_eq!(r.collisions, 0, "{r}");
}

/// The formation error when the fleet first came to rest.
#[derive(Default)]
struct RestWatch {
    moved: bool,
    error_at_rest_m: Option<f64>,
}

impl TickObserver for RestWatch {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        let still = view
            .commands
            .iter()
            .all(|c| c.v_mps.abs() < 1e-3 && c.w_radps.abs() < 1e-3 && c.mode == Mode::Formation);
        if !still {
            self.moved = true;
        } else if self.moved && self.error_at_rest_m.is_none() {
            self.error_at_rest_m = view.measures.formation_error_m;
        }
        Ok(())
    }
}

/// Errors below the tolerance at each robot add up along a line; the fleet must not
/// stop before the whole line is formed. Both a rank abreast and a file along the
/// heading (where bumps that fall apart are formation error) must come to rest formed.
#[test]
fn a_long_line_does_not_stop_before_it_is_formed() {
    let n = 16;
    for (name, along) in [("rank", false), ("file", true)] {
        let place = |lateral: f64, ahead: f64| if along { (ahead, lateral) } else { (lateral, ahead) };
        let starts = (0..n).map(|i| {
            let (x, y) = place(((i * 7) % 5) as f64 * 0.3, i as f64 * 0.8);
            (x, y, 0.0)
        });
        let slots = (0..n).map(|i| place(0.0, i as f64 * 0.9));
        let text = format!(
            "duration_s = 300.0\n[graph]\nkind = \"fixed\"\nedges = {}\n{}\n[[formations]]\nat_s = 0.0\noffsets_m = {}\n",
            path_edges(n),
            robots(starts),
            offsets(slots)
        );
        let mut watch = RestWatch::default();
        let r = run(&Scenario::parse(&text, name).unwrap(), &mut watch).unwrap();
        let at_rest = watch
            .error_at_rest_m
            .unwrap_or_else(|| panic!("the {name} never came to rest"));
        assert!(
            at_rest < CONVERGED_FORMATION_ERROR_M,
            "the {name} came to rest {at_rest} m from formed:\n{r}"
        );
    }
}

/// A file of robots on a radio that just links each to the next, every slot at the
/// other end of the file from its robot. With fixed slots the robots pass one another
/// along the file, up to 7 m each; interchangeable robots trade slots with their
/// neighbours instead (`mesh_node::slots`), and the file forms where it stands,
/// connected at every tick, its robots near where they started.
#[test]
fn interchangeable_robots_trade_slots_and_a_reversed_file_forms_where_it_stands() {
    let n = 8;
    let starts = (0..n).map(|i| (i as f64, 0.0, 90.0));
    let slots = (0..n).map(|i| ((n - 1 - i) as f64, 0.0));
    let text = format!(
        "duration_s = 60.0\n[graph]\nkind = \"radio\"\nrange_m = 1.3\n[gains]\ntrade_slots = true\n{}\n[[formations]]\nat_s = 0.0\noffsets_m = {}\n",
        robots(starts),
        offsets(slots)
    );
    let mut watch = Connectivity::default();
    let r = run(&Scenario::parse(&text, "reversed-file").unwrap(), &mut watch).unwrap();
    assert!(r.converged_at_s.is_some(), "{r}");
    assert!(
        r.final_formation_error_m
            .is_some_and(|e| e < CONVERGED_FORMATION_ERROR_M),
        "{r}"
    );
    assert_eq!((watch.split_ticks, r.collisions), (0, 0), "{r}");
    // Each robot's own slot is |7 − 2i| m along the file from it, 32 m in all; traded,
    // the robots move about their own positions.
    let moved_m: f64 = watch
        .last_x_m
        .iter()
        .enumerate()
        .map(|(i, x)| (x - i as f64).abs())
        .sum();
    assert!(moved_m < 10.0, "{moved_m} m along the file: {:?}\n{r}", watch.last_x_m);
}
