//! A uniform grid over robot positions, for "who is within this radius" without
//! comparing all pairs. Built in linear time: the robots are bucketed by cell with a
//! counting sort that keeps index order, so queries are deterministic (results come by
//! cell, in the query's cell order, then by index).
//!
//! Where the occupied cells fill their bounding box well enough (a fleet, which keeps
//! its robots within radio range of each other), every cell of the box is kept, column
//! by column: a query reads each column of its cells as one run of robots, from memory
//! that neighbouring queries share. Positions spread too thinly for that (a few far-out
//! robots, a long diagonal line) go into an open-addressing table of occupied cells
//! instead, one hash probe per cell.

use nalgebra::Vector2;

type Cell = (i64, i64);

/// A box holds at most this many cells per position, plus [`DENSE_SLACK_CELLS`];
/// beyond it the cells are hashed.
const DENSE_CELLS_PER_POSITION: i128 = 4;
const DENSE_SLACK_CELLS: i128 = 64;

/// The box of cells kept whole: `x0 ≤ x < x0 + columns`, `y0 ≤ y < y0 + rows`.
#[derive(Debug, Clone, Copy)]
struct Span {
    x0: i64,
    y0: i64,
    columns: i64,
    rows: i64,
}

impl Span {
    /// The box of `cells`, if it holds few enough cells for `count` positions.
    fn around(cells: impl Iterator<Item = Cell>, count: usize) -> Option<Self> {
        let (mut lo, mut hi) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
        for (x, y) in cells {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
        // In i128, so that a box spanning the whole i64 range does not overflow.
        let columns = i128::from(hi.0) - i128::from(lo.0) + 1;
        let rows = i128::from(hi.1) - i128::from(lo.1) + 1;
        let most = DENSE_CELLS_PER_POSITION * count as i128 + DENSE_SLACK_CELLS;
        (columns > 0 && rows > 0 && columns * rows <= most).then_some(Self {
            x0: lo.0,
            y0: lo.1,
            columns: columns as i64,
            rows: rows as i64,
        })
    }

    fn cells(&self) -> usize {
        (self.columns * self.rows) as usize
    }

    /// The index of a cell inside the box.
    fn index(&self, (x, y): Cell) -> usize {
        ((x - self.x0) * self.rows + (y - self.y0)) as usize
    }

    /// The columns `from..=to`, clamped to the box; `None` when they miss it.
    fn columns_within(&self, from: i64, to: i64) -> Option<(i64, i64)> {
        clamp(from, to, self.x0, self.columns)
    }

    /// The rows `from..=to`, clamped to the box; `None` when they miss it.
    fn rows_within(&self, from: i64, to: i64) -> Option<(i64, i64)> {
        clamp(from, to, self.y0, self.rows)
    }
}

/// `from..=to` clamped to the `count` cells from `first` on; `None` when they miss them.
fn clamp(from: i64, to: i64, first: i64, count: i64) -> Option<(i64, i64)> {
    let (lo, hi) = (from.max(first), to.min(first + (count - 1)));
    (lo <= hi).then_some((lo, hi))
}

/// One occupied cell of a hashed grid: its robots are `order[start..start + len]`.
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
    /// The box of occupied cells, when every cell of it is kept.
    span: Option<Span>,
    /// With `span`: where each cell's robots start in `order`, by [`Span::index`], and
    /// one past the last robot at the end.
    starts: Vec<u32>,
    /// Without `span`: the occupied cells, open addressing with linear probing;
    /// `len == 0` is empty. A power of two in size, at most half full.
    slots: Vec<Slot>,
    /// Robot indices grouped by cell, ascending within a cell.
    order: Vec<u32>,
    /// Scratch of the build: each robot's cell index or slot.
    slot_of: Vec<u32>,
}

fn cell_of(p: Vector2<f64>, cell_size_m: f64) -> Cell {
    // `as` saturates, so far-out or non-finite positions land in an edge cell; their
    // distances still decide membership.
    (floor_i64(p.x / cell_size_m), floor_i64(p.y / cell_size_m))
}

/// `x.floor() as i64`, the same for every `x`, without the call to `floor` that the
/// baseline x86-64 (no SSE4.1 rounding) makes: truncate, then step down below zero.
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t.saturating_sub(1) } else { t }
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
        self.slot_of.clear();
        self.order.clear();
        self.order.resize(positions.len(), 0);
        let cells = positions.iter().map(|p| cell_of(*p, cell_size_m));
        self.span = Span::around(cells.clone(), positions.len());
        match self.span {
            Some(span) => {
                // Counted two places on, summed, then each cell's start in the place
                // after it is the cursor as its robots are placed: it ends as the start
                // of the next cell.
                self.starts.clear();
                self.starts.resize(span.cells() + 2, 0);
                for cell in cells {
                    let c = span.index(cell);
                    self.starts[c + 2] += 1;
                    self.slot_of.push(c as u32);
                }
                for c in 2..self.starts.len() {
                    self.starts[c] += self.starts[c - 1];
                }
                for (i, &c) in self.slot_of.iter().enumerate() {
                    let cursor = &mut self.starts[c as usize + 1];
                    self.order[*cursor as usize] = i as u32;
                    *cursor += 1;
                }
                self.starts.pop();
            }
            None => {
                let size = (2 * positions.len()).next_power_of_two().max(16);
                self.slots.clear();
                self.slots.resize(size, Slot::default());
                for cell in cells {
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
                for (i, &k) in self.slot_of.iter().enumerate() {
                    let slot = &mut self.slots[k as usize];
                    self.order[(slot.start + slot.len) as usize] = i as u32;
                    slot.len += 1;
                }
            }
        }
    }

    /// The slot of `cell` in a hashed grid: where it is, or the empty slot where it
    /// would go.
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

    /// The robots of the cells `(x, from..=to)`, in cell order, then by index.
    fn column(&self, x: i64, from: i64, to: i64, mut f: impl FnMut(&[u32])) {
        match self.span {
            Some(span) => {
                let (Some(_), Some((lo, hi))) = (span.columns_within(x, x), span.rows_within(from, to)) else {
                    return;
                };
                let (a, b) = (span.index((x, lo)), span.index((x, hi)));
                f(&self.order[self.starts[a] as usize..self.starts[b + 1] as usize]);
            }
            // Cells past the edge of the i64 range do not exist (and would repeat the
            // edge).
            None => {
                for y in from..=to {
                    let slot = self.slots[self.probe((x, y))];
                    f(&self.order[slot.start as usize..(slot.start + slot.len) as usize]);
                }
            }
        }
    }

    /// Calls `f(cell, robots)` for every occupied cell, in no particular order.
    fn for_each_occupied(&self, mut f: impl FnMut(Cell, &[u32])) {
        match self.span {
            Some(span) => {
                for (c, w) in self.starts.windows(2).enumerate().filter(|(_, w)| w[0] < w[1]) {
                    let c = c as i64;
                    let cell = (span.x0 + c / span.rows, span.y0 + c % span.rows);
                    f(cell, &self.order[w[0] as usize..w[1] as usize]);
                }
            }
            None => {
                for s in self.slots.iter().filter(|s| s.len > 0) {
                    f(s.cell, &self.order[s.start as usize..(s.start + s.len) as usize]);
                }
            }
        }
    }

    /// The cell size, m.
    pub fn cell_size_m(&self) -> f64 {
        self.cell_size_m
    }

    /// The cells within `rings` of `c` along one axis that exist in the i64 range.
    fn around(c: i64, rings: i64) -> (i64, i64) {
        (c.saturating_sub(rings), c.saturating_add(rings))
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
        let ((x_lo, x_hi), (y_lo, y_hi)) = (Self::around(cx, rings), Self::around(cy, rings));
        let (x_lo, x_hi) = match self.span {
            Some(span) => match span.columns_within(x_lo, x_hi) {
                Some(xs) => xs,
                None => return,
            },
            None => (x_lo, x_hi),
        };
        for x in x_lo..=x_hi {
            self.column(x, y_lo, y_hi, |robots| {
                for &i in robots {
                    let i = i as usize;
                    let d = (positions[i] - centre).norm();
                    if d <= radius_m {
                        f(i, d);
                    }
                }
            });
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
        let mut pair = |a: u32, b: u32| {
            let (a, b) = (a as usize, b as usize);
            let d = (positions[a] - positions[b]).norm();
            if d <= radius_m {
                f(a.min(b), a.max(b), d);
            }
        };
        self.for_each_occupied(|(x, y), mine| {
            for (k, &a) in mine.iter().enumerate() {
                for &b in &mine[k + 1..] {
                    pair(a, b);
                }
            }
            let mut against = |theirs: &[u32]| {
                for &a in mine {
                    for &b in theirs {
                        pair(a, b);
                    }
                }
            };
            // The rest of this column ahead, then the columns ahead whole.
            if let Some(y1) = y.checked_add(1) {
                self.column(x, y1, y.saturating_add(rings), &mut against);
            }
            let (y_lo, y_hi) = Self::around(y, rings);
            for dx in 1..=rings {
                let Some(cx) = x.checked_add(dx) else { break };
                self.column(cx, y_lo, y_hi, &mut against);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_i64_is_floor_as_i64() {
        let specials = [
            0.0,
            -0.0,
            -0.5,
            0.5,
            -1.0,
            1.0,
            4503599627370495.5,
            -4503599627370495.5,
            9.3e18,
            -9.3e18,
        ];
        let more = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ];
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let randoms = std::iter::repeat_with(move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            f64::from_bits(x)
        });
        for v in specials.into_iter().chain(more).chain(randoms.take(100_000)) {
            for v in [v, v / 1e300, v * 1e-10] {
                assert_eq!(floor_i64(v), v.floor() as i64, "{v}");
            }
        }
    }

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
    fn a_box_kept_whole_and_hashed_cells_give_the_same_results_in_the_same_order() {
        let mut pts: Vec<Vector2<f64>> = (0..150)
            .map(|k| {
                let k = k as f64;
                Vector2::new((k * 0.37).sin() * 6.0, (k * 0.91).cos() * 6.0)
            })
            .collect();
        let whole = Grid::build(&pts, 1.0);
        assert!(whole.span.is_some());
        // One robot far out makes the box too big to keep whole.
        pts.push(Vector2::new(5e3, -5e3));
        let hashed = Grid::build(&pts, 1.0);
        assert!(hashed.span.is_none());
        let near = &pts[..150];
        for radius_m in [0.3, 1.0, 2.5] {
            for c in near.iter().chain([&Vector2::new(40.0, 0.0), &Vector2::new(6.5, -6.5)]) {
                let (mut a, mut b) = (Vec::new(), Vec::new());
                whole.for_each_within(near, *c, radius_m, |j, d| a.push((j, d)));
                hashed.for_each_within(&pts, *c, radius_m, |j, d| b.push((j, d)));
                assert_eq!(a, b, "around {c:?}, radius {radius_m} m");
            }
            let (mut a, mut b) = (Vec::new(), Vec::new());
            whole.for_each_pair_within(near, radius_m, |i, j, _| a.push((i, j)));
            hashed.for_each_pair_within(&pts, radius_m, |i, j, _| b.push((i, j)));
            a.sort_unstable();
            b.sort_unstable();
            assert_eq!(a, b, "pairs within {radius_m} m");
        }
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
