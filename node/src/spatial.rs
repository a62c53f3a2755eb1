//! A uniform grid over robot positions, for "who is within this radius" without
//! comparing all pairs. Built in linear time: the occupied cells go into an
//! open-addressing table, and the robots are bucketed by cell with a counting sort that
//! keeps index order, so queries are deterministic (results come by cell, in the query's
//! cell order, then by index) and a lookup costs one hash probe per cell.

use nalgebra::Vector2;

type Cell = (i64, i64);

/// One occupied cell: its robots are `order[start..start + len]`.
#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    cell: Cell,
    start: u32,
    len: u32,
}

/// Positions bucketed into square cells of a fixed size.
#[derive(Debug, Clone, Default)]
pub struct Grid {
    cell_size_m: f64,
    /// The occupied cells, open addressing with linear probing; `len == 0` is empty. A
    /// power of two in size, at most half full.
    slots: Vec<Slot>,
    /// Robot indices grouped by cell, ascending within a cell.
    order: Vec<u32>,
    /// Scratch of the build: each robot's slot.
    slot_of: Vec<u32>,
}

fn cell_of(p: Vector2<f64>, cell_size_m: f64) -> Cell {
    // `as` saturates, so far-out or non-finite positions land in an edge cell; their
    // distances still decide membership.
    ((p.x / cell_size_m).floor() as i64, (p.y / cell_size_m).floor() as i64)
}

fn hash(cell: Cell) -> usize {
    let h = (cell.0 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (cell.1 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    (h ^ (h >> 29)) as usize
}

impl Grid {
    /// A grid over `positions` with cells `cell_size_m` wide (> 0).
    pub fn build(positions: &[Vector2<f64>], cell_size_m: f64) -> Self {
        let mut g = Self::default();
        g.rebuild(positions, cell_size_m);
        g
    }

    /// Rebuilds in place, reusing the allocations.
    pub fn rebuild(&mut self, positions: &[Vector2<f64>], cell_size_m: f64) {
        self.cell_size_m = cell_size_m;
        let size = (2 * positions.len()).next_power_of_two().max(16);
        self.slots.clear();
        self.slots.resize(size, Slot::default());
        self.slot_of.clear();
        for p in positions {
            let cell = cell_of(*p, cell_size_m);
            let k = self.probe(cell);
            let slot = &mut self.slots[k];
            slot.cell = cell;
            slot.len += 1;
            self.slot_of.push(k as u32);
        }
        let mut start = 0;
        for slot in self.slots.iter_mut().filter(|s| s.len > 0) {
            slot.start = start;
            start += slot.len;
            // Counts again as the robots are placed.
            slot.len = 0;
        }
        self.order.clear();
        self.order.resize(positions.len(), 0);
        for (i, &k) in self.slot_of.iter().enumerate() {
            let slot = &mut self.slots[k as usize];
            self.order[(slot.start + slot.len) as usize] = i as u32;
            slot.len += 1;
        }
    }

    /// The slot of `cell`: where it is, or the empty slot where it would go.
    fn probe(&self, cell: Cell) -> usize {
        let mask = self.slots.len() - 1;
        let mut k = hash(cell) & mask;
        loop {
            let s = &self.slots[k];
            if s.len == 0 || s.cell == cell {
                return k;
            }
            k = (k + 1) & mask;
        }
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
        if self.order.is_empty() || radius_m.is_nan() || radius_m < 0.0 {
            return;
        }
        let rings = (radius_m / self.cell_size_m).ceil().min(1e6) as i64;
        let (cx, cy) = cell_of(centre, self.cell_size_m);
        // Cells past the edge of the i64 range do not exist (and would repeat the edge).
        for x in (-rings..=rings).filter_map(|dx| cx.checked_add(dx)) {
            for y in (-rings..=rings).filter_map(|dy| cy.checked_add(dy)) {
                let slot = self.slots[self.probe((x, y))];
                let start = slot.start as usize;
                for &i in &self.order[start..start + slot.len as usize] {
                    let i = i as usize;
                    let d = (positions[i] - centre).norm();
                    if d <= radius_m {
                        f(i, d);
                    }
                }
            }
        }
    }
    /// Calls `f(i, j, distance_m)` once for every pair `i < j` of positions within
    /// `radius_m` of each other, in no particular order: each cell is paired with itself
    /// and with the half of its surrounding cells that lies ahead of it.
    pub fn for_each_pair_within(
        &self,
        positions: &[Vector2<f64>],
        radius_m: f64,
        mut f: impl FnMut(usize, usize, f64),
    ) {
        if self.order.is_empty() || radius_m.is_nan() || radius_m < 0.0 {
            return;
        }
        let rings = (radius_m / self.cell_size_m).ceil().min(1e6) as i64;
        let robots = |s: &Slot| &self.order[s.start as usize..(s.start + s.len) as usize];
        let mut pair = |a: u32, b: u32| {
            let (a, b) = (a as usize, b as usize);
            let d = (positions[a] - positions[b]).norm();
            if d <= radius_m {
                f(a.min(b), a.max(b), d);
            }
        };
        for home in self.slots.iter().filter(|s| s.len > 0) {
            let mine = robots(home);
            for (k, &a) in mine.iter().enumerate() {
                for &b in &mine[k + 1..] {
                    pair(a, b);
                }
            }
            let (x, y) = home.cell;
            for dx in 0..=rings {
                for dy in -rings..=rings {
                    if dx == 0 && dy <= 0 {
                        continue;
                    }
                    let (Some(cx), Some(cy)) = (x.checked_add(dx), y.checked_add(dy)) else {
                        continue;
                    };
                    let other = self.slots[self.probe((cx, cy))];
                    for &a in mine {
                        for &b in robots(&other) {
                            pair(a, b);
                        }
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

    #[test]
    fn results_come_by_cell_then_index_and_far_points_are_found() {
        let pts = vec![
            Vector2::new(0.5, 0.5),
            Vector2::new(-0.5, 0.5),
            Vector2::new(0.6, 0.4),
            Vector2::new(1e300, 0.0),
            Vector2::new(f64::NAN, 0.0),
            Vector2::new(0.1, 0.9),
        ];
        let grid = Grid::build(&pts, 1.0);
        let mut found = Vec::new();
        grid.for_each_within(&pts, pts[0], 1.5, |j, _| found.push(j));
        // Cell (-1, 0) before cell (0, 0), whose robots come in index order.
        assert_eq!(found, [1, 0, 2, 5]);
        let mut far = Vec::new();
        grid.for_each_within(&pts, pts[3], 1.0, |j, _| far.push(j));
        assert_eq!(far, [3]);
    }

    #[test]
    fn pairs_are_those_within_the_radius_each_once() {
        let pts: Vec<Vector2<f64>> = (0..300)
            .map(|k| {
                let k = k as f64;
                Vector2::new((k * 0.37).sin() * 8.0, (k * 0.91).cos() * 8.0)
            })
            .collect();
        for (cell_m, radius_m) in [(1.0, 1.0), (1.0, 2.5), (2.0, 0.7)] {
            let grid = Grid::build(&pts, cell_m);
            let mut found = Vec::new();
            grid.for_each_pair_within(&pts, radius_m, |i, j, d| {
                assert!((d - (pts[i] - pts[j]).norm()).abs() < 1e-15);
                found.push((i, j));
            });
            found.sort_unstable();
            let mut expected = Vec::new();
            for i in 0..pts.len() {
                for j in i + 1..pts.len() {
                    if (pts[i] - pts[j]).norm() <= radius_m {
                        expected.push((i, j));
                    }
                }
            }
            assert_eq!(found, expected, "cell {cell_m} m, radius {radius_m} m");
        }
    }
}
