//! Fleet metrics, defined once and used by every report, test and plot
//! (control-law.md, "Metrics").
//!
//! - formation error `e_f = sqrt(mean_i ‖(p_i − p̄) − (o_i − ō)‖²)`, translation-aligned,
//!   world frame;
//! - heading spread `max_i |wrap(θ_i − θ̄)|`, `θ̄` the circular mean;
//! - minimum centre-to-centre distance.

use crate::control::Pose;
use crate::control::angle::{circular_mean, wrap};
use crate::spatial::Grid;
use nalgebra::Vector2;

/// Formation error is below this for a converged fleet, m.
pub const CONVERGED_FORMATION_ERROR_M: f64 = 0.05;
/// Heading spread is below this for a converged fleet, rad (2 degrees).
pub const CONVERGED_HEADING_SPREAD_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// The translation-aligned formation error, m; `None` for an empty fleet.
pub fn formation_error_m(poses: &[Pose], offsets_m: &[Vector2<f64>]) -> Option<f64> {
    debug_assert_eq!(poses.len(), offsets_m.len(), "one offset per pose");
    let n = poses.len().min(offsets_m.len());
    if n == 0 {
        return None;
    }
    let mean_p = poses[..n].iter().fold(Vector2::zeros(), |s, p| s + p.position_m) / n as f64;
    let mean_o = offsets_m[..n].iter().sum::<Vector2<f64>>() / n as f64;
    let sum_sq: f64 = poses[..n]
        .iter()
        .zip(&offsets_m[..n])
        .map(|(p, o)| ((p.position_m - mean_p) - (o - mean_o)).norm_squared())
        .sum();
    Some((sum_sq / n as f64).sqrt())
}

/// The largest heading deviation from the circular mean, rad; 0 for fewer than two
/// robots, pi when the headings cancel out.
pub fn heading_spread_rad(poses: &[Pose]) -> f64 {
    if poses.len() < 2 {
        return 0.0;
    }
    match circular_mean(poses.iter().map(|p| p.heading_rad)) {
        Some(mean) => poses
            .iter()
            .map(|p| wrap(p.heading_rad - mean).abs())
            .fold(0.0, f64::max),
        None => std::f64::consts::PI,
    }
}

/// The smallest centre-to-centre distance between two of `positions`, m, using `grid`
/// (built over the same positions) for the pairs closer than its cell size; when no
/// pair is that close, over a grid of cells four times as wide in turn until one finds
/// a pair (each step linear in the robots), up to the diagonal of the box of the finite
/// positions; past it, or with no such box or a cell size that is not positive, over
/// all pairs. Positions that are not finite are in no pair. `None` for fewer than two
/// robots. Tick after tick, [`Separation`] gives the same numbers for less.
pub fn min_separation_m(positions: &[Vector2<f64>], grid: &Grid) -> Option<f64> {
    Separation::default().min_m(positions, grid)
}

/// [`min_separation_m`] tick after tick: it starts where the last search found its
/// closest pair, in the wider grid it kept, so a fleet spread wider than the grid's
/// cells is not searched from the cell size up again on every tick. Any radius within
/// which a pair lies gives the closest pair exactly, so the numbers are the same.
#[derive(Debug, Clone, Default)]
pub struct Separation {
    wider: Grid,
    /// The radius, wider than the grid's cells, that the last search found a pair
    /// within: the least of the cell size times a power of four that holds it.
    found_within_m: Option<f64>,
}

impl Separation {
    /// The smallest distance between two of `positions`, m, as [`min_separation_m`].
    pub fn min_m(&mut self, positions: &[Vector2<f64>], grid: &Grid) -> Option<f64> {
        if positions.len() < 2 {
            return None;
        }
        let closest_within = |grid: &Grid, radius_m: f64| {
            let mut best = f64::INFINITY;
            grid.for_each_pair_within(positions, radius_m, |_, _, d| best = best.min(d));
            best
        };
        let cell_m = grid.cell_size_m();
        let (mut radius_m, mut best) = match self.found_within_m.filter(|r| *r > cell_m) {
            Some(r) => {
                self.wider.rebuild(positions, r);
                (r, closest_within(&self.wider, r))
            }
            None => (cell_m, closest_within(grid, cell_m)),
        };
        if !best.is_finite() {
            // `f64::min` and `max` pass over NaN, so the box is that of the finite positions.
            let (lo, hi) = positions.iter().fold(
                (Vector2::repeat(f64::INFINITY), Vector2::repeat(f64::NEG_INFINITY)),
                |(lo, hi), p| (lo.zip_map(p, f64::min), hi.zip_map(p, f64::max)),
            );
            let diagonal_m = (hi - lo).norm();
            while !best.is_finite() && radius_m > 0.0 && diagonal_m.is_finite() && radius_m <= diagonal_m {
                radius_m *= 4.0;
                self.wider.rebuild(positions, radius_m);
                best = closest_within(&self.wider, radius_m);
            }
        }
        if best.is_finite() {
            // A fleet that drew together is searched from a narrower radius next time.
            while radius_m / 4.0 >= best && radius_m / 4.0 > cell_m {
                radius_m /= 4.0;
            }
            self.found_within_m = (radius_m > cell_m).then_some(radius_m);
            return Some(best);
        }
        self.found_within_m = None;
        for (i, p) in positions.iter().enumerate() {
            for q in &positions[i + 1..] {
                best = best.min((p - q).norm());
            }
        }
        Some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formation_error_ignores_translation() {
        let offsets = [Vector2::new(0.0, 0.0), Vector2::new(1.0, 0.0)];
        let poses = [Pose::new(5.0, 5.0, 0.0), Pose::new(6.0, 5.0, 0.0)];
        assert!(formation_error_m(&poses, &offsets).unwrap() < 1e-12);
        let poses = [Pose::new(5.0, 5.0, 0.0), Pose::new(7.0, 5.0, 0.0)];
        assert!((formation_error_m(&poses, &offsets).unwrap() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn heading_spread_is_circular() {
        let poses = [
            Pose::new(0.0, 0.0, 179f64.to_radians()),
            Pose::new(0.0, 0.0, -179f64.to_radians()),
        ];
        assert!((heading_spread_rad(&poses) - 1f64.to_radians()).abs() < 1e-9);
    }

    #[test]
    fn min_separation_is_exact_near_and_far() {
        let near = [Vector2::new(0.0, 0.0), Vector2::new(0.3, 0.4), Vector2::new(3.0, 0.0)];
        let grid = Grid::build(&near, 1.0);
        assert!((min_separation_m(&near, &grid).unwrap() - 0.5).abs() < 1e-12);
        let far = [Vector2::new(0.0, 0.0), Vector2::new(30.0, 40.0)];
        let grid = Grid::build(&far, 1.0);
        assert!((min_separation_m(&far, &grid).unwrap() - 50.0).abs() < 1e-12);
    }

    #[test]
    fn min_separation_of_a_fleet_spread_wider_than_the_cell_is_that_of_all_pairs() {
        // A jittered lattice 7 m apart, with a grid of 1 m cells: no pair within a cell.
        let positions: Vec<Vector2<f64>> = (0..400)
            .map(|k| {
                let jitter = ((k * 7919) % 1000) as f64 / 1000.0;
                Vector2::new(7.0 * (k % 20) as f64 + 2.0 * jitter, 7.0 * (k / 20) as f64 - jitter)
            })
            .collect();
        let all_pairs = (0..positions.len())
            .flat_map(|i| (i + 1..positions.len()).map(move |j| (i, j)))
            .map(|(i, j)| (positions[i] - positions[j]).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(all_pairs > 1.0);
        let grid = Grid::build(&positions, 1.0);
        assert_eq!(min_separation_m(&positions, &grid), Some(all_pairs));
    }

    #[test]
    fn separation_tick_after_tick_is_that_of_a_fresh_search() {
        // A lattice 7 m apart that draws together to 0.5 m and spreads out again, with a
        // grid of 1 m cells: the search kept from tick to tick starts at radii that are
        // too wide, then too narrow, and still gives the fresh search's numbers.
        let lattice = |spacing_m: f64| -> Vec<Vector2<f64>> {
            (0..100)
                .map(|k| {
                    let jitter = ((k * 7919) % 1000) as f64 / 1000.0;
                    Vector2::new((k % 10) as f64, (k / 10) as f64 + 0.1 * jitter) * spacing_m
                })
                .collect()
        };
        let mut kept = Separation::default();
        for spacing_m in [7.0, 7.0, 30.0, 0.5, 0.5, 3.0, 12.0, 0.2, 40.0] {
            let positions = lattice(spacing_m);
            let grid = Grid::build(&positions, 1.0);
            let fresh = min_separation_m(&positions, &grid);
            assert_eq!(kept.min_m(&positions, &grid), fresh, "{spacing_m} m apart");
            let all_pairs = (0..positions.len())
                .flat_map(|i| (i + 1..positions.len()).map(move |j| (i, j)))
                .map(|(i, j)| (positions[i] - positions[j]).norm())
                .fold(f64::INFINITY, f64::min);
            assert_eq!(fresh, Some(all_pairs), "{spacing_m} m apart");
        }
    }

    #[test]
    fn min_separation_leaves_out_a_position_that_is_not_finite() {
        let positions = [
            Vector2::new(0.0, 0.0),
            Vector2::new(f64::NAN, 0.0),
            Vector2::new(5.0, 0.0),
        ];
        let grid = Grid::build(&positions, 1.0);
        assert_eq!(min_separation_m(&positions, &grid), Some(5.0));
        let positions = [
            Vector2::new(f64::NAN, 0.0),
            Vector2::new(0.0, 0.0),
            Vector2::new(5.0, 0.0),
        ];
        assert_eq!(min_separation_m(&positions, &Grid::build(&positions, 1.0)), Some(5.0));
    }
}
