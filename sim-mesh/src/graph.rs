//! Graph sources: who is linked to whom at each tick.

use crate::scenario::{Edges, Graph};
use crate::workers::Workers;
use mesh_node::spatial::Grid;
use nalgebra::Vector2;

/// Produces each tick's links from a validated [`Graph`].
#[derive(Debug, Clone)]
pub struct GraphSource {
    kind: Kind,
    links: Vec<Vec<usize>>,
    grid: Grid,
}

#[derive(Debug, Clone)]
enum Kind {
    /// Adjacency lists of each graph (one for a fixed graph) and the switch period.
    Listed {
        graphs: Vec<Vec<Vec<usize>>>,
        switch_period_s: f64,
    },
    Radio {
        range_m: f64,
    },
}

fn adjacency(n: usize, edges: &Edges) -> Vec<Vec<usize>> {
    let mut adj = vec![Vec::new(); n];
    for &(a, b) in edges {
        adj[a].push(b);
        adj[b].push(a);
    }
    for list in &mut adj {
        list.sort_unstable();
    }
    adj
}

impl GraphSource {
    /// A source for `n` robots.
    pub fn new(graph: &Graph, n: usize) -> Self {
        let kind = match graph {
            Graph::Fixed(edges) => Kind::Listed {
                graphs: vec![adjacency(n, edges)],
                switch_period_s: f64::INFINITY,
            },
            Graph::Sequence {
                switch_period_s,
                graphs,
            } => Kind::Listed {
                graphs: graphs.iter().map(|e| adjacency(n, e)).collect(),
                switch_period_s: *switch_period_s,
            },
            Graph::Radio { range_m, .. } => Kind::Radio { range_m: *range_m },
        };
        Self {
            kind,
            links: vec![Vec::new(); n],
            grid: Grid::default(),
        }
    }

    /// The links at `t_s` for robots at `positions_m` (used by the radio source, whose
    /// robots look for their links on `workers`): for each robot, its linked robots in
    /// index order.
    pub fn links_at(&mut self, t_s: f64, positions_m: &[Vector2<f64>], workers: &Workers) -> &[Vec<usize>] {
        match &self.kind {
            Kind::Listed {
                graphs,
                switch_period_s,
            } => {
                // The small epsilon keeps t = k * period from landing just below a switch.
                let slot = if switch_period_s.is_finite() {
                    ((t_s / switch_period_s + 1e-9).floor() as usize) % graphs.len()
                } else {
                    0
                };
                &graphs[slot]
            }
            Kind::Radio { range_m } => {
                let range_m = *range_m;
                self.grid.rebuild(positions_m, range_m);
                let grid = &self.grid;
                workers.for_each_one(&mut self.links, |i, list| {
                    list.clear();
                    grid.for_each_within(positions_m, positions_m[i], range_m, |j, _| {
                        if j != i {
                            list.push(j);
                        }
                    });
                    list.sort_unstable();
                });
                &self.links
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequence_switches_on_time() {
        let g = Graph::Sequence {
            switch_period_s: 0.1,
            graphs: vec![vec![(0, 1)], vec![(1, 2)]],
        };
        let mut s = GraphSource::new(&g, 3);
        let p = [Vector2::zeros(); 3];
        assert_eq!(s.links_at(0.0, &p, &Workers::Here)[0], vec![1]);
        assert_eq!(
            s.links_at(0.3, &p, &Workers::Here)[1],
            vec![2],
            "t = 3 * 0.1 is the second graph"
        );
        assert_eq!(s.links_at(0.2, &p, &Workers::Here)[1], vec![0]);
    }

    #[test]
    fn radio_links_within_range() {
        let g = Graph::Radio {
            range_m: 1.0,
            loss_probability: 0.0,
        };
        let mut s = GraphSource::new(&g, 3);
        let p = [Vector2::new(0.0, 0.0), Vector2::new(0.9, 0.0), Vector2::new(2.5, 0.0)];
        let links = s.links_at(0.0, &p, &Workers::Here);
        assert_eq!(links[0], vec![1]);
        assert_eq!(links[1], vec![0]);
        assert!(links[2].is_empty());
    }
}
