//! Where generated robots start and the formations they are asked to form: point sets
//! in the world frame, m, with guaranteed spacing.

use nalgebra::{Rotation2, Vector2};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// Smallest distance between two start positions, m (bodies are 0.17 m in radius).
pub const MIN_START_GAP_M: f64 = 0.6;
/// Smallest distance between two formation slots, m.
pub const MIN_SLOT_GAP_M: f64 = 0.8;

/// The formation shapes the sweep draws from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// Evenly spaced on a line.
    Line,
    /// A square-ish grid, row by row.
    Grid,
    /// Evenly spaced on a circle.
    Circle,
    /// Random points at least the spacing apart.
    RandomPoints,
}

impl Shape {
    /// Every shape.
    pub const ALL: [Shape; 4] = [Shape::Line, Shape::Grid, Shape::Circle, Shape::RandomPoints];

    /// Its name in scenario descriptions.
    pub fn as_str(self) -> &'static str {
        match self {
            Shape::Line => "line",
            Shape::Grid => "grid",
            Shape::Circle => "circle",
            Shape::RandomPoints => "random-points",
        }
    }

    /// A shape drawn at random, other than `not` when given.
    pub fn draw(rng: &mut ChaCha8Rng, not: Option<Shape>) -> Shape {
        let choices: Vec<Shape> = Self::ALL.into_iter().filter(|s| Some(*s) != not).collect();
        choices[rng.random_range(0..choices.len())]
    }
}

impl std::fmt::Display for Shape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Columns of the grid that holds `n` points row by row.
pub fn grid_columns(n: usize) -> usize {
    ((n as f64).sqrt().ceil() as usize).max(1)
}

/// `n` points on a grid `spacing_m` apart, row by row, centred on the origin.
pub fn grid(n: usize, spacing_m: f64) -> Vec<Vector2<f64>> {
    let columns = grid_columns(n);
    centred(
        (0..n)
            .map(|k| Vector2::new((k % columns) as f64, (k / columns) as f64) * spacing_m)
            .collect(),
    )
}

/// Radius of the circle on which `n` points are `gap_m` apart (chord), at least `gap_m`.
pub fn circle_radius_m(n: usize, gap_m: f64) -> f64 {
    if n < 2 {
        return gap_m;
    }
    (gap_m / (2.0 * (PI / n as f64).sin())).max(gap_m)
}

/// `n` points evenly on a circle of `radius_m` about the origin, the first at angle
/// `phase_rad`.
pub fn circle(n: usize, radius_m: f64, phase_rad: f64) -> Vec<Vector2<f64>> {
    (0..n)
        .map(|k| {
            let a = phase_rad + TAU * k as f64 / n as f64;
            Vector2::new(a.cos(), a.sin()) * radius_m
        })
        .collect()
}

/// The points moved so that their centroid is the origin.
pub fn centred(points: Vec<Vector2<f64>>) -> Vec<Vector2<f64>> {
    let n = points.len().max(1) as f64;
    let mean = points.iter().sum::<Vector2<f64>>() / n;
    points.into_iter().map(|p| p - mean).collect()
}

/// `n` random points at least `gap_m` apart, by dart throwing in a square that leaves
/// room for them; if the darts run out, a jittered grid that keeps the gap.
fn random_points(rng: &mut ChaCha8Rng, n: usize, gap_m: f64) -> Vec<Vector2<f64>> {
    let side_m = (n as f64).sqrt() * gap_m * 1.6;
    let mut points: Vec<Vector2<f64>> = Vec::with_capacity(n);
    for _ in 0..n * 200 {
        if points.len() == n {
            return centred(points);
        }
        let p = Vector2::new(rng.random_range(0.0..side_m), rng.random_range(0.0..side_m));
        if points.iter().all(|q| (p - q).norm() >= gap_m) {
            points.push(p);
        }
    }
    scattered(rng, n, gap_m)
}

/// `n` formation offsets of a random `shape`, slots at least [`MIN_SLOT_GAP_M`] apart
/// (the spacing is drawn from 0.8–1.2 m), rotated at random, centred on the origin, in
/// random order (which robot takes which slot).
pub fn formation(rng: &mut ChaCha8Rng, n: usize, shape: Shape) -> Vec<Vector2<f64>> {
    let spacing_m = rng.random_range(MIN_SLOT_GAP_M..1.2);
    let points = match shape {
        Shape::Line => centred((0..n).map(|k| Vector2::new(k as f64 * spacing_m, 0.0)).collect()),
        Shape::Grid => grid(n, spacing_m),
        Shape::Circle => circle(n, circle_radius_m(n, spacing_m), 0.0),
        Shape::RandomPoints => random_points(rng, n, spacing_m),
    };
    let turn = Rotation2::new(rng.random_range(-PI..PI));
    let mut slots: Vec<Vector2<f64>> = points.into_iter().map(|p| turn * p).collect();
    slots.shuffle(rng);
    slots
}

/// `n` positions scattered over a lattice of cells `1.5 · gap_m` wide (a random subset
/// of a lattice with room for 1.5 n, each jittered by up to a sixth of the cell in x
/// and y), so any two are at least `gap_m` apart; centred on the origin, in random
/// order.
pub fn scattered(rng: &mut ChaCha8Rng, n: usize, gap_m: f64) -> Vec<Vector2<f64>> {
    let cell_m = 1.5 * gap_m;
    let jitter_m = cell_m / 6.0;
    let columns = ((1.5 * n as f64).sqrt().ceil() as usize).max(1);
    let mut cells: Vec<usize> = (0..columns * columns).collect();
    cells.shuffle(rng);
    let points = cells[..n]
        .iter()
        .map(|&c| {
            let jitter = Vector2::new(
                rng.random_range(-jitter_m..jitter_m),
                rng.random_range(-jitter_m..jitter_m),
            );
            Vector2::new((c % columns) as f64, (c / columns) as f64) * cell_m + jitter
        })
        .collect();
    centred(points)
}

/// Smallest distance between two of `points`, m (infinite for fewer than two), for
/// checks in tests.
#[cfg(test)]
pub(crate) fn min_gap_m(points: &[Vector2<f64>]) -> f64 {
    let mut gap_m = f64::INFINITY;
    for (i, p) in points.iter().enumerate() {
        for q in &points[i + 1..] {
            gap_m = gap_m.min((p - q).norm());
        }
    }
    gap_m
}

/// Largest distance of one of `points` from the origin, m.
pub fn extent_m(points: &[Vector2<f64>]) -> f64 {
    points.iter().map(|p| p.norm()).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn spacing_is_kept() {
        for seed in 0..10 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for n in [2, 5, 10, 20, 50, 100] {
                for shape in Shape::ALL {
                    let slots = formation(&mut rng, n, shape);
                    assert_eq!(slots.len(), n);
                    assert!(min_gap_m(&slots) >= MIN_SLOT_GAP_M - 1e-9, "{shape:?} {n}");
                }
                assert!(min_gap_m(&scattered(&mut rng, n, MIN_START_GAP_M)) >= MIN_START_GAP_M);
            }
        }
    }
}
