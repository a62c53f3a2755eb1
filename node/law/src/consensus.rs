//! The consensus target on the virtual graph, (15)-(24).
//!
//! Robot i's virtual position is `p_i* = p_i − o_i` (`o_i` its formation offset; the
//! paper's `z_i = −o_i`) and its reference position is the mean over its neighbours:
//!
//! ```text
//! p_id = (1/deg_i) Σ_j p_j*                       (18)
//! ```
//!
//! The reference heading `θ_id` of (25) is not a mean of headings here: it comes from
//! [`super::heading_reference`], which cannot twist.
//!
//! **Note (the limit):** `u_i = p_id − p_i*` is `−Δ⁻¹L p*` (random-walk Laplacian), not
//! `−D⁻¹LD⁻¹ p*` as (12) writes. On a fixed connected undirected graph it conserves
//! `Σ deg_i p_i*` and so converges to the degree-weighted average of the initial virtual
//! positions, `Σ deg_i p_i*(0) / Σ deg_i`; the plain average of (21) holds only for
//! regular graphs.

use super::types::Neighbour;
use nalgebra::Vector2;

/// The virtual position `p* = p − o`.
pub fn virtual_position(position_m: Vector2<f64>, offset_m: Vector2<f64>) -> Vector2<f64> {
    position_m - offset_m
}

/// `p_id`, the mean of the neighbours' virtual positions, m, world frame; `None` when
/// the robot has no neighbours.
pub fn reference_position(neighbours: &[Neighbour]) -> Option<Vector2<f64>> {
    if neighbours.is_empty() {
        return None;
    }
    let sum = neighbours.iter().fold(Vector2::zeros(), |acc, n| {
        acc + virtual_position(n.pose.position_m, n.offset_m)
    });
    Some(sum / neighbours.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Pose;

    fn at(x: f64, y: f64, offset: (f64, f64)) -> Neighbour {
        Neighbour {
            pose: Pose::new(x, y, 0.0),
            offset_m: Vector2::new(offset.0, offset.1),
            commanded_speed_mps: 0.0,
            own_speed_when_heard_mps: 0.0,
            bump_started_s: None,
            tag: 0,
            heading_reference: Vector2::new(1.0, 0.0),
            extent: None,
        }
    }

    #[test]
    fn reference_is_the_mean_virtual_position() {
        let r = reference_position(&[at(2.0, 0.0, (1.0, 0.0)), at(0.0, 4.0, (0.0, 1.0))]).unwrap();
        assert!((r - Vector2::new(0.5, 1.5)).norm() < 1e-12);
        assert!(reference_position(&[]).is_none());
    }

    /// Single-integrator consensus `ṗ_i* = p_id − p_i*` on a fixed irregular graph.
    #[test]
    fn single_integrator_core_reaches_the_degree_weighted_average() {
        // A path 0-1-2 with a pendant 3 on 1: degrees 1, 3, 1, 1 (irregular).
        let edges = [(0usize, 1usize), (1, 2), (1, 3)];
        let mut p: Vec<Vector2<f64>> = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(4.0, 1.0),
            Vector2::new(-2.0, 3.0),
            Vector2::new(6.0, -5.0),
        ];
        let adj: Vec<Vec<usize>> = (0..p.len())
            .map(|i| {
                edges
                    .iter()
                    .filter_map(|&(a, b)| {
                        if a == i {
                            Some(b)
                        } else if b == i {
                            Some(a)
                        } else {
                            None
                        }
                    })
                    .collect()
            })
            .collect();
        let total_deg: f64 = adj.iter().map(|n| n.len() as f64).sum();
        let weighted = p
            .iter()
            .zip(&adj)
            .fold(Vector2::zeros(), |s, (x, n)| s + x * n.len() as f64)
            / total_deg;
        let plain = p.iter().sum::<Vector2<f64>>() / p.len() as f64;
        assert!(
            (weighted - plain).norm() > 0.5,
            "the test graph must tell the two apart"
        );

        let dt = 0.01;
        for _ in 0..5000 {
            let next: Vec<Vector2<f64>> = p
                .iter()
                .enumerate()
                .map(|(i, &pi)| {
                    let ns: Vec<Neighbour> = adj[i].iter().map(|&j| at(p[j].x, p[j].y, (0.0, 0.0))).collect();
                    let r = reference_position(&ns).unwrap();
                    pi + dt * (r - pi)
                })
                .collect();
            p = next;
        }
        for x in &p {
            assert!((x - weighted).norm() < 1e-6, "{x} vs degree-weighted {weighted}");
        }
    }
}
