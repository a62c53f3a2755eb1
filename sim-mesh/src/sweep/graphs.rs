//! Graph builders for generated scenarios (edges as robot indices, smaller first) and
//! the connectivity checks the sweep needs.

use crate::graph::GraphSource;
use crate::scenario::{Edges, Graph};
use crate::workers::Workers;
use nalgebra::Vector2;
use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeSet;

/// Highest degree the random graphs give a robot.
pub const MAX_DEGREE: usize = 6;

fn edge(a: usize, b: usize) -> (usize, usize) {
    (a.min(b), a.max(b))
}

/// The ring `0 – 1 – … – n−1 – 0` (a path for two robots, nothing for one).
pub fn ring(n: usize) -> Edges {
    if n < 2 {
        return Vec::new();
    }
    let set: BTreeSet<_> = (0..n).map(|i| edge(i, (i + 1) % n)).collect();
    set.into_iter().collect()
}

/// Adds up to `extra` random edges to `edges` between robots whose degree stays at most
/// [`MAX_DEGREE`].
fn add_random_edges(rng: &mut ChaCha8Rng, n: usize, edges: Edges, extra: usize) -> Edges {
    let mut degree = vec![0usize; n];
    for &(a, b) in &edges {
        degree[a] += 1;
        degree[b] += 1;
    }
    let mut set: BTreeSet<_> = edges.into_iter().collect();
    let mut added = 0;
    // Bounded tries: a crowded graph may have no room left.
    for _ in 0..extra * 20 {
        if added == extra || n < 3 {
            break;
        }
        let (a, b) = (rng.random_range(0..n), rng.random_range(0..n));
        if a == b || degree[a] >= MAX_DEGREE || degree[b] >= MAX_DEGREE || !set.insert(edge(a, b)) {
            continue;
        }
        degree[a] += 1;
        degree[b] += 1;
        added += 1;
    }
    set.into_iter().collect()
}

/// A ring with between one and `n / 2` random chords.
pub fn ring_with_chords(rng: &mut ChaCha8Rng, n: usize) -> Edges {
    let chords = rng.random_range(1..=(n / 2).max(1));
    add_random_edges(rng, n, ring(n), chords)
}

/// A random spanning tree (each robot joins a random earlier one, in a shuffled
/// order) plus about `n / 2` random edges that close cycles; degrees at most
/// [`MAX_DEGREE`] (the tree's at most three).
pub fn random_connected(rng: &mut ChaCha8Rng, n: usize) -> Edges {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(rng);
    let mut degree = vec![0usize; n];
    let mut tree = Vec::with_capacity(n.saturating_sub(1));
    for k in 1..n {
        let open: Vec<usize> = order[..k].iter().copied().filter(|&j| degree[j] < 3).collect();
        // A tree of degree three always has a robot with room: the last one joined has
        // degree one.
        let parent = open[rng.random_range(0..open.len())];
        degree[parent] += 1;
        degree[order[k]] += 1;
        tree.push(edge(parent, order[k]));
    }
    let extra = rng.random_range(1..=(n / 2).max(1));
    add_random_edges(rng, n, tree, extra)
}

/// The 4-neighbour lattice of robots laid out row by row, `columns` to a row.
pub fn lattice(n: usize, columns: usize) -> Edges {
    let mut edges = Vec::new();
    for i in 0..n {
        if (i + 1) % columns != 0 && i + 1 < n {
            edges.push((i, i + 1));
        }
        if i + columns < n {
            edges.push((i, i + columns));
        }
    }
    edges.sort_unstable();
    edges
}

/// Deals the edges of `union` at random into `parts` graphs (each gets at least one
/// when there are enough edges); together they are `union` again.
pub fn deal(rng: &mut ChaCha8Rng, union: &Edges, parts: usize) -> Vec<Edges> {
    let mut shuffled = union.clone();
    shuffled.shuffle(rng);
    let mut graphs = vec![Vec::new(); parts];
    for (k, e) in shuffled.into_iter().enumerate() {
        let g = if k < parts { k } else { rng.random_range(0..parts) };
        graphs[g].push(e);
    }
    for g in &mut graphs {
        g.sort_unstable();
    }
    graphs
}

/// Connected components of `n` robots under adjacency lists `links`.
pub fn components(links: &[Vec<usize>]) -> usize {
    let n = links.len();
    let mut seen = vec![false; n];
    let mut stack = Vec::new();
    let mut count = 0;
    for start in 0..n {
        if seen[start] {
            continue;
        }
        count += 1;
        seen[start] = true;
        stack.push(start);
        while let Some(i) = stack.pop() {
            for &j in &links[i] {
                if !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    count
}

/// Connected components of the radio graph of `range_m` over `positions_m`, by the
/// runner's own rule.
pub fn radio_components(range_m: f64, positions_m: &[Vector2<f64>]) -> usize {
    let graph = Graph::Radio {
        range_m,
        loss_probability: 0.0,
    };
    components(GraphSource::new(&graph, positions_m.len()).links_at(0.0, positions_m, &Workers::Here))
}

/// The longest edge of a minimum spanning tree over `positions_m`: the smallest range
/// that connects them, m (0 for fewer than two).
pub fn bottleneck_m(positions_m: &[Vector2<f64>]) -> f64 {
    let n = positions_m.len();
    if n < 2 {
        return 0.0;
    }
    // Prim's algorithm on the complete graph.
    let mut joined = vec![false; n];
    let mut nearest_m = vec![f64::INFINITY; n];
    nearest_m[0] = 0.0;
    let mut longest_m: f64 = 0.0;
    for _ in 0..n {
        let mut next = None;
        for i in (0..n).filter(|&i| !joined[i]) {
            if next.is_none_or(|j: usize| nearest_m[i] < nearest_m[j]) {
                next = Some(i);
            }
        }
        let Some(i) = next else { break };
        joined[i] = true;
        longest_m = longest_m.max(nearest_m[i]);
        for j in 0..n {
            if !joined[j] {
                nearest_m[j] = nearest_m[j].min((positions_m[i] - positions_m[j]).norm());
            }
        }
    }
    longest_m
}

/// The longest link of the relative neighbourhood graph over `positions_m` (a pair no
/// third point is closer to than they are to each other), m (0 for fewer than two):
/// the links the law keeps on a radio (`mesh_law::connectivity`), so a formation whose
/// graph has a link longer than `range − link_margin` cannot be formed on that radio.
pub fn relative_neighbourhood_longest_m(positions_m: &[Vector2<f64>]) -> f64 {
    let distance = |i: usize, j: usize| (positions_m[i] - positions_m[j]).norm();
    let n = positions_m.len();
    let mut longest_m: f64 = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            let d_m = distance(i, j);
            let bypassed = || (0..n).any(|k| k != i && k != j && distance(i, k).max(distance(j, k)) < d_m);
            if d_m > longest_m && !bypassed() {
                longest_m = d_m;
            }
        }
    }
    longest_m
}

/// Adjacency lists of `edges` over `n` robots (for checks in tests).
#[cfg(test)]
pub(crate) fn adjacency(n: usize, edges: &Edges) -> Vec<Vec<usize>> {
    let mut adj = vec![Vec::new(); n];
    for &(a, b) in edges {
        adj[a].push(b);
        adj[b].push(a);
    }
    adj
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn random_graphs_are_connected_with_cycles_and_bounded_degree() {
        for seed in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for n in [5, 10, 20, 50, 100] {
                for edges in [random_connected(&mut rng, n), ring_with_chords(&mut rng, n)] {
                    let adj = adjacency(n, &edges);
                    assert_eq!(components(&adj), 1);
                    assert!(edges.len() >= n, "a connected graph with a cycle");
                    assert!(adj.iter().all(|l| l.len() <= MAX_DEGREE));
                }
            }
        }
    }

    #[test]
    fn lattice_ring_and_deal() {
        assert_eq!(components(&adjacency(7, &lattice(7, 3))), 1);
        assert_eq!(ring(5).len(), 5);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let union = ring(6);
        let parts = deal(&mut rng, &union, 3);
        let mut back: Vec<_> = parts.concat();
        back.sort_unstable();
        assert_eq!(back, union);
    }

    #[test]
    fn bottleneck_connects_the_radio_graph() {
        let p = [Vector2::new(0.0, 0.0), Vector2::new(1.0, 0.0), Vector2::new(1.0, 2.5)];
        assert!((bottleneck_m(&p) - 2.5).abs() < 1e-12);
        assert_eq!(radio_components(2.6, &p), 1);
        assert_eq!(radio_components(2.4, &p), 2);
    }

    #[test]
    fn the_relative_neighbourhood_graph_keeps_links_longer_than_the_bottleneck() {
        // A unit square: its diagonals are bypassed by the corners.
        let square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(x, y)| Vector2::new(x, y));
        assert!((relative_neighbourhood_longest_m(&square) - 1.0).abs() < 1e-12);
        // A pentagon whose side from (0, 0) to (2, 0) is its longest: no corner is closer
        // to both of its ends than they are to each other, so it is a link, though the
        // other four sides (all under 1.97 m) connect the five.
        let ring = [(0.0, 0.0), (-0.5, 1.9), (1.0, 3.0), (2.5, 1.9), (2.0, 0.0)].map(|(x, y)| Vector2::new(x, y));
        assert!((relative_neighbourhood_longest_m(&ring) - 2.0).abs() < 1e-12);
        assert!(bottleneck_m(&ring) < 1.97);
    }
}
