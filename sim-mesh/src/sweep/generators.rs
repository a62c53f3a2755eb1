//! One generator per [`ScenarioClass`]: a [`Layout`] drawn from a seeded random stream.
//! Gains and drive are never touched (the law must work with its defaults).

use super::class::ScenarioClass;
use super::graphs::{
    bottleneck_m, deal, lattice, radio_components, random_connected, relative_neighbourhood_longest_m, ring,
    ring_with_chords,
};
use super::layout::Layout;
use super::shapes::{
    MIN_SLOT_GAP_M, MIN_START_GAP_M, Shape, circle, circle_radius_m, extent_m, formation, grid, grid_columns, scattered,
};
use crate::scenario::Graph;
use mesh_node::control::Gains;
use mesh_node::control::angle::wrap;
use nalgebra::{Rotation2, Vector2};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// Clearance a generated obstacle keeps from every start and slot beyond its radius, m
/// (a body, the safety margin and room to steer).
const OBSTACLE_CLEARANCE_M: f64 = 0.17 + 0.05 + 0.4;

/// The layout of one scenario of `class` with `robots` robots, lasting `duration_s`.
pub fn generate(class: ScenarioClass, rng: &mut ChaCha8Rng, robots: usize, index: usize, duration_s: f64) -> Layout {
    match class {
        ScenarioClass::RingOutward => ring_outward(rng, robots),
        ScenarioClass::FixedCycles => fixed_cycles(rng, robots),
        ScenarioClass::Switching => switching(rng, robots),
        ScenarioClass::Radio => radio(rng, robots, index % 2 == 1),
        ScenarioClass::Obstacles => obstacles(rng, robots),
        ScenarioClass::Swap => swap(rng, robots),
        ScenarioClass::Reform => reform(rng, robots, duration_s),
    }
}

/// Headings drawn uniformly, or (half the time) all within 45° of 180°, straddling the
/// wrap at ±180°. Also says which, in words.
fn headings(rng: &mut ChaCha8Rng, n: usize) -> (Vec<f64>, &'static str) {
    if rng.random_bool(0.5) {
        let h = (0..n)
            .map(|_| wrap(PI + rng.random_range(-PI / 4.0..PI / 4.0)))
            .collect();
        (h, "headings straddling 180 deg")
    } else {
        ((0..n).map(|_| rng.random_range(-PI..PI)).collect(), "random headings")
    }
}

/// A random shape's formation and its name.
fn any_formation(rng: &mut ChaCha8Rng, n: usize, not: Option<Shape>) -> (Shape, Vec<Vector2<f64>>) {
    let shape = Shape::draw(rng, not);
    (shape, formation(rng, n, shape))
}

fn ring_outward(rng: &mut ChaCha8Rng, n: usize) -> Layout {
    let radius_m = circle_radius_m(n, rng.random_range(MIN_SLOT_GAP_M..1.5));
    let phase_rad = rng.random_range(-PI..PI);
    let headings_rad = (0..n).map(|k| wrap(phase_rad + TAU * k as f64 / n as f64)).collect();
    let (shape, offsets) = any_formation(rng, n, None);
    Layout {
        starts_m: circle(n, radius_m, phase_rad),
        headings_rad,
        graph: Graph::Fixed(ring(n)),
        formations: vec![(0.0, offsets)],
        obstacles: Vec::new(),
        detail: format!("{shape} formation, circle of {radius_m:.2} m facing outward, ring graph"),
    }
}

fn fixed_cycles(rng: &mut ChaCha8Rng, n: usize) -> Layout {
    let starts_m = scattered(rng, n, MIN_START_GAP_M);
    let (headings_rad, heading_words) = headings(rng, n);
    let (edges, graph_words) = if rng.random_bool(0.5) {
        (ring_with_chords(rng, n), "ring with chords")
    } else {
        (random_connected(rng, n), "random connected graph")
    };
    let (shape, offsets) = any_formation(rng, n, None);
    Layout {
        starts_m,
        headings_rad,
        graph: Graph::Fixed(edges),
        formations: vec![(0.0, offsets)],
        obstacles: Vec::new(),
        detail: format!("{shape} formation, {heading_words}, {graph_words}"),
    }
}

fn switching(rng: &mut ChaCha8Rng, n: usize) -> Layout {
    let starts_m = scattered(rng, n, MIN_START_GAP_M);
    let (headings_rad, heading_words) = headings(rng, n);
    let union = random_connected(rng, n);
    let parts = rng.random_range(2..=4);
    let switch_period_s = rng.random_range(1..=10) as f64 / 10.0;
    let (shape, offsets) = any_formation(rng, n, None);
    Layout {
        starts_m,
        headings_rad,
        graph: Graph::Sequence {
            switch_period_s,
            graphs: deal(rng, &union, parts),
        },
        formations: vec![(0.0, offsets)],
        obstacles: Vec::new(),
        detail: format!("{shape} formation, {heading_words}, {parts} graphs switched every {switch_period_s} s"),
    }
}

fn radio(rng: &mut ChaCha8Rng, n: usize, lossy: bool) -> Layout {
    let starts_m = scattered(rng, n, MIN_START_GAP_M);
    let (headings_rad, heading_words) = headings(rng, n);
    let (shape, offsets) = any_formation(rng, n, None);
    // Enough range to connect the starts and the formation itself, with some to spare,
    // and at least enough for the law to form the formation: it keeps the links of the
    // relative neighbourhood graph within `range − link_margin`, so a formation with a
    // longer such link cannot be reached on this radio.
    let formable_m = (relative_neighbourhood_longest_m(&offsets) + Gains::default().link_margin_m) * 1.05;
    let mut range_m =
        (bottleneck_m(&starts_m).max(bottleneck_m(&offsets)) * rng.random_range(1.05..1.4)).max(formable_m);
    while radio_components(range_m, &starts_m) > 1 {
        range_m *= 1.05;
    }
    let loss_probability = if lossy { rng.random_range(0.1..0.3) } else { 0.0 };
    Layout {
        starts_m,
        headings_rad,
        graph: Graph::Radio {
            range_m,
            loss_probability,
        },
        formations: vec![(0.0, offsets)],
        obstacles: Vec::new(),
        detail: format!(
            "{shape} formation, {heading_words}, radio range {range_m:.2} m, loss {:.0} %",
            100.0 * loss_probability
        ),
    }
}

fn obstacles(rng: &mut ChaCha8Rng, n: usize) -> Layout {
    let (shape, offsets) = any_formation(rng, n, None);
    // The fleet gathers about the centroid of its starts: start on a ring about the
    // origin, well outside the formation, and put obstacles on the way in.
    let radius_m = circle_radius_m(n, MIN_SLOT_GAP_M).max(extent_m(&offsets) + 3.0);
    let starts_m = circle(n, radius_m, rng.random_range(-PI..PI));
    let headings_rad = (0..n).map(|_| rng.random_range(-PI..PI)).collect();
    let wanted = rng.random_range(2..=4);
    let mut placed: Vec<(Vector2<f64>, f64)> = Vec::with_capacity(wanted);
    for _ in 0..wanted * 50 {
        if placed.len() == wanted {
            break;
        }
        let robot = rng.random_range(0..n);
        let centre = starts_m[robot].lerp(&offsets[robot], rng.random_range(0.35..0.65));
        let r_m = rng.random_range(0.2..0.4);
        let clear_of = |p: &Vector2<f64>| (centre - p).norm() >= r_m + OBSTACLE_CLEARANCE_M;
        let apart = placed
            .iter()
            .all(|(c, r)| (centre - c).norm() >= r_m + r + 2.0 * OBSTACLE_CLEARANCE_M);
        if starts_m.iter().all(clear_of) && offsets.iter().all(clear_of) && apart {
            placed.push((centre, r_m));
        }
    }
    Layout {
        detail: format!(
            "{shape} formation, starts on a circle of {radius_m:.2} m, {} obstacles, random connected graph",
            placed.len()
        ),
        starts_m,
        headings_rad,
        graph: Graph::Fixed(random_connected(rng, n)),
        formations: vec![(0.0, offsets)],
        obstacles: placed,
    }
}

fn swap(rng: &mut ChaCha8Rng, n: usize) -> Layout {
    let spacing_m = rng.random_range(MIN_SLOT_GAP_M..1.2);
    let turn = Rotation2::new(rng.random_range(-PI..PI));
    // Centred on the origin, so the mirror of each start through the centre is minus it.
    let starts_m: Vec<Vector2<f64>> = grid(n, spacing_m).into_iter().map(|p| turn * p).collect();
    let offsets = starts_m.iter().map(|p| -p).collect();
    Layout {
        headings_rad: (0..n).map(|_| rng.random_range(-PI..PI)).collect(),
        starts_m,
        graph: Graph::Fixed(lattice(n, grid_columns(n))),
        formations: vec![(0.0, offsets)],
        obstacles: Vec::new(),
        detail: format!("grid of {spacing_m:.2} m mirrored through its centre, lattice graph"),
    }
}

fn reform(rng: &mut ChaCha8Rng, n: usize, duration_s: f64) -> Layout {
    let starts_m = scattered(rng, n, MIN_START_GAP_M);
    let (headings_rad, heading_words) = headings(rng, n);
    let (first, first_offsets) = any_formation(rng, n, None);
    let (second, second_offsets) = any_formation(rng, n, Some(first));
    // 60-100 s into a 300 s run, on a tenth of a second.
    let at_s = ((duration_s * rng.random_range(0.2..1.0 / 3.0) * 10.0).round() / 10.0).max(0.1);
    Layout {
        starts_m,
        headings_rad,
        graph: Graph::Fixed(random_connected(rng, n)),
        formations: vec![(0.0, first_offsets), (at_s, second_offsets)],
        obstacles: Vec::new(),
        detail: format!("{first} formation, then {second} at {at_s} s, {heading_words}, random connected graph"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::graphs::adjacency;
    use crate::sweep::graphs::components;
    use crate::sweep::shapes::min_gap_m;
    use rand::SeedableRng;

    #[test]
    fn every_class_keeps_its_promises() {
        for seed in 0..4 {
            for n in [5, 10, 20, 50, 100] {
                for class in ScenarioClass::ALL {
                    let mut rng = ChaCha8Rng::seed_from_u64(seed);
                    let l = generate(class, &mut rng, n, seed as usize, 300.0);
                    assert_eq!(l.starts_m.len(), n);
                    assert!(min_gap_m(&l.starts_m) >= MIN_START_GAP_M, "{class} {n}");
                    for (_, offsets) in &l.formations {
                        assert!(min_gap_m(offsets) >= MIN_SLOT_GAP_M - 1e-9, "{class} {n}");
                    }
                    match &l.graph {
                        Graph::Fixed(e) => assert_eq!(components(&adjacency(n, e)), 1, "{class} {n}"),
                        Graph::Sequence { graphs, .. } => {
                            assert_eq!(components(&adjacency(n, &graphs.concat())), 1, "{class} {n}")
                        }
                        Graph::Radio { range_m, .. } => {
                            assert_eq!(radio_components(*range_m, &l.starts_m), 1, "{class} {n}")
                        }
                    }
                    if class == ScenarioClass::Obstacles {
                        assert!(!l.obstacles.is_empty(), "{n}");
                    }
                }
            }
        }
    }
}
