//! The fleet's links as the logger draws and reports them: pairs of robot indices,
//! sorted, each once, and the line segments between their positions.
//!
//! A fleet of 1000 robots has about 3000 links, drawn anew every tick since the robots
//! move. Built as a `BTreeSet`, with one `Vec` per segment for `rerun::LineStrips2D`,
//! they were over half of the logger's time on the simulator's thread; a sorted `Vec`
//! and one Arrow array of all the segments' points do the same work in place.

use rerun::SerializedComponentBatch;
use rerun::external::arrow::array::{Array, ArrayRef, FixedSizeListArray, Float32Array, ListArray};
use rerun::external::arrow::buffer::OffsetBuffer;
use rerun::external::arrow::datatypes::{DataType, Field};
use std::sync::Arc;

/// One link: the indices of its two robots, the lower first.
pub type Pair = (u32, u32);

/// The links of one tick, `(i, j)` with `i < j`, sorted.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Links(Vec<Pair>);

impl Links {
    /// Fills `self` with the links of `neighbours` (each robot's neighbour indices, of
    /// `n` robots; a link heard one way counts, out-of-range indices and self-links do
    /// not).
    pub fn fill(&mut self, neighbours: &[Vec<usize>], n: usize) {
        self.0.clear();
        // Row by row, the links to robots of higher index, each row sorted: the whole is
        // sorted without sorting it. A link heard only by its higher end is the rare
        // exception, sorted in at the end.
        let mut one_way = false;
        for (i, ns) in neighbours.iter().enumerate().take(n) {
            let row = self.0.len();
            for &j in ns.iter().filter(|&&j| j < n && j != i) {
                if j > i {
                    self.0.push((i as u32, j as u32));
                } else if !neighbours[j].contains(&i) {
                    self.0.push((j as u32, i as u32));
                    one_way = true;
                }
            }
            self.0[row..].sort_unstable();
        }
        if one_way {
            self.0.sort_unstable();
        }
        self.0.dedup();
    }

    /// The links, sorted.
    pub fn pairs(&self) -> &[Pair] {
        &self.0
    }

    /// How many links there are.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The links in `self` and not in `other`, and those in `other` and not in `self`,
    /// in order (a merge of the two sorted lists).
    pub fn changes(&self, other: &Links) -> (Vec<Pair>, Vec<Pair>) {
        let (mut only_self, mut only_other) = (Vec::new(), Vec::new());
        let (a, b) = (&self.0, &other.0);
        let (mut i, mut j) = (0, 0);
        while i < a.len() && j < b.len() {
            match a[i].cmp(&b[j]) {
                std::cmp::Ordering::Equal => (i, j) = (i + 1, j + 1),
                std::cmp::Ordering::Less => {
                    only_self.push(a[i]);
                    i += 1;
                }
                std::cmp::Ordering::Greater => {
                    only_other.push(b[j]);
                    j += 1;
                }
            }
        }
        only_self.extend_from_slice(&a[i..]);
        only_other.extend_from_slice(&b[j..]);
        (only_self, only_other)
    }

    /// The segments between the linked robots' `positions`, as the strips of a
    /// `rerun::LineStrips2D` (a list of two-point strips).
    pub fn strips(&self, positions: &[[f32; 2]]) -> SerializedComponentBatch {
        SerializedComponentBatch::new(self.segments(positions), rerun::LineStrips2D::descriptor_strips())
    }

    /// The Arrow array of [`Self::strips`]: what rerun makes of `LineStrip2D`s.
    fn segments(&self, positions: &[[f32; 2]]) -> ArrayRef {
        let points: Float32Array = self
            .0
            .iter()
            .flat_map(|&(i, j)| {
                let (a, b) = (positions[i as usize], positions[j as usize]);
                [a[0], a[1], b[0], b[1]]
            })
            .collect();
        let point = Arc::new(Field::new("item", DataType::Float32, false));
        let points = FixedSizeListArray::new(point, 2, Arc::new(points), None);
        let strip = Arc::new(Field::new("item", points.data_type().clone(), false));
        let offsets = OffsetBuffer::from_lengths(std::iter::repeat_n(2, self.0.len()));
        Arc::new(ListArray::new(strip, offsets, Arc::new(points), None))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rerun::{Loggable, components::LineStrip2D};

    #[test]
    fn links_heard_either_way_count_once_in_order() {
        let mut l = Links::default();
        l.fill(&[vec![2, 1], vec![0, 7], vec![0, 2]], 3);
        assert_eq!(l.pairs(), &[(0, 1), (0, 2)]);
        // Heard by the higher end only, and listed twice.
        l.fill(&[vec![], vec![0], vec![1, 0, 1], vec![2]], 4);
        assert_eq!(l.pairs(), &[(0, 1), (0, 2), (1, 2), (2, 3)]);
    }

    #[test]
    fn changes_are_what_each_side_has_alone() {
        let (mut now, mut before) = (Links::default(), Links::default());
        now.fill(&[vec![1, 3], vec![2], vec![], vec![]], 4);
        before.fill(&[vec![1, 2], vec![], vec![3], vec![]], 4);
        let (gained, lost) = now.changes(&before);
        assert_eq!((gained, lost), (vec![(0, 3), (1, 2)], vec![(0, 2), (2, 3)]));
    }

    #[test]
    fn the_segments_are_the_array_rerun_makes_of_the_same_strips() {
        let mut l = Links::default();
        l.fill(&[vec![1, 2], vec![], vec![]], 3);
        let p = [[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]];
        let ours = l.strips(&p).array;
        let theirs = LineStrip2D::to_arrow([LineStrip2D::from([p[0], p[1]]), LineStrip2D::from([p[0], p[2]])]).unwrap();
        assert_eq!(ours.data_type(), theirs.data_type());
        assert_eq!(ours.to_data(), theirs.to_data());
    }
}
