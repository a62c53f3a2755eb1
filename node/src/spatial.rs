//! A uniform grid over robot positions, for "who is within this radius" without
//! comparing all pairs. Built by sorting (cell, index) pairs, so queries are
//! deterministic: results come by cell, then by index.

use nalgebra::Vector2;

type Cell = (i64, i64);

/// Positions bucketed into square cells of a fixed size.
#[derive(Debug, Clone, Default)]
pub struct Grid {
    cell_size_m: f64,
    entries: Vec<(Cell, u32)>,
}

fn cell_of(p: Vector2<f64>, cell_size_m: f64) -> Cell {
    // `as` saturates, so far-out or non-finite positions land in an edge cell; their
    // distances still decide membership.
    ((p.x / cell_size_m).floor() as i64, (p.y / cell_size_m).floor() as i64)
}

impl Grid {
    /// A grid over `positions` with cells `cell_size_m` wide (> 0).
    pub fn build(positions: &[Vector2<f64>], cell_size_m: f64) -> Self {
        let mut g = Self::default();
        g.rebuild(positions, cell_size_m);
        g
    }

    /// Rebuilds in place, reusing the allocation.
    pub fn rebuild(&mut self, positions: &[Vector2<f64>], cell_size_m: f64) {
        self.cell_size_m = cell_size_m;
        self.entries.clear();
        self.entries.extend(
            positions
                .iter()
                .enumerate()
                .map(|(i, p)| (cell_of(*p, cell_size_m), i as u32)),
        );
        self.entries.sort_unstable();
    }

    /// The cell size, m.
    pub fn cell_size_m(&self) -> f64 {
        self.cell_size_m
    }

    /// Calls `f(index, distance_m)` for every position within `radius_m` of `centre`
    /// (itself included, at distance 0, when `centre` is one of them).
    pub fn for_each_within(
        &self,
        positions: &[Vector2<f64>],
        centre: Vector2<f64>,
        radius_m: f64,
        mut f: impl FnMut(usize, f64),
    ) {
        if self.entries.is_empty() || radius_m.is_nan() || radius_m < 0.0 {
            return;
        }
        let rings = (radius_m / self.cell_size_m).ceil().min(1e6) as i64;
        let (cx, cy) = cell_of(centre, self.cell_size_m);
        for dx in -rings..=rings {
            for dy in -rings..=rings {
                let cell = (cx.saturating_add(dx), cy.saturating_add(dy));
                let start = self.entries.partition_point(|(c, _)| *c < cell);
                for &(c, i) in &self.entries[start..] {
                    if c != cell {
                        break;
                    }
                    let i = i as usize;
                    let d = (positions[i] - centre).norm();
                    if d <= radius_m {
                        f(i, d);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_the_points_within_the_radius() {
        let pts: Vec<Vector2<f64>> = (0..200)
            .map(|k| {
                let k = k as f64;
                Vector2::new((k * 0.37).sin() * 10.0, (k * 0.91).cos() * 10.0)
            })
            .collect();
        let grid = Grid::build(&pts, 1.5);
        for radius in [0.5, 1.5, 4.0] {
            for (i, c) in pts.iter().enumerate() {
                let mut found = Vec::new();
                grid.for_each_within(&pts, *c, radius, |j, _| found.push(j));
                found.sort_unstable();
                let expected: Vec<usize> = (0..pts.len()).filter(|&j| (pts[j] - c).norm() <= radius).collect();
                assert_eq!(found, expected, "point {i}, radius {radius}");
            }
        }
    }
}
