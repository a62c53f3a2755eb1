//! The consensus target on the virtual graph, (15)-(25).
//!
//! Robot i's virtual position is `p_i* = p_i − o_i` (`o_i` its formation offset; the
//! paper's `z_i = −o_i`) and its reference pose is the mean over its neighbours:
//!
//! ```text
//! p_id = (1/deg_i) Σ_j p_j*                       (18)
//! θ_id = θ_i + (1/deg_i) Σ_j wrap(θ_j − θ_i)       (25), on the circle
//! ```
//!
//! **Decision (heading on the circle):** the paper averages raw angles, which jumps when
//! headings straddle ±π (its Fig. 9). Averaging wrapped differences is the same law for
//! headings closer than π and correct on the circle.
//!
//! **Note (the limit):** `u_i = p_id − p_i*` is `−Δ⁻¹L p*` (random-walk Laplacian), not
//! `−D⁻¹LD⁻¹ p*` as (12) writes. On a fixed connected undirected graph it conserves
//! `Σ deg_i p_i*` and so converges to the degree-weighted average of the initial virtual
//! positions, `Σ deg_i p_i*(0) / Σ deg_i`; the plain average of (21) holds only for
//! regular graphs.
//!
//! **Limit (twisted states):** on a graph with cycles, headings that wind once around
//! the circle can settle with each robot a little ahead of the previous one around the
//! cycle: every robot's wrapped differences then average to zero, a stable equilibrium
//! of consensus on the circle. Trees cannot hold such a state.

use super::angle::wrap;
use super::types::{Neighbour, Pose};
use nalgebra::Vector2;

/// Robot i's reference pose from its neighbours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// `p_id`: the mean of the neighbours' virtual positions, m, world frame.
    pub virtual_position_m: Vector2<f64>,
    /// `θ_id`: the circle-safe mean heading, rad in (-pi, pi].
    pub heading_rad: f64,
}

/// The virtual position `p* = p − o`.
pub fn virtual_position(position_m: Vector2<f64>, offset_m: Vector2<f64>) -> Vector2<f64> {
    position_m - offset_m
}

/// The circle-safe mean heading of the neighbours, seen from `own_heading_rad`.
pub fn reference_heading(own_heading_rad: f64, neighbour_headings_rad: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for h in neighbour_headings_rad {
        sum += wrap(h - own_heading_rad);
        n += 1;
    }
    (n > 0).then(|| wrap(own_heading_rad + sum / n as f64))
}

/// The reference pose; `None` when the robot has no neighbours.
pub fn reference(me: &Pose, neighbours: &[Neighbour]) -> Option<Reference> {
    if neighbours.is_empty() {
        return None;
    }
    let sum = neighbours.iter().fold(Vector2::zeros(), |acc, n| {
        acc + virtual_position(n.pose.position_m, n.offset_m)
    });
    let heading_rad = reference_heading(me.heading_rad, neighbours.iter().map(|n| n.pose.heading_rad))?;
    Some(Reference {
        virtual_position_m: sum / neighbours.len() as f64,
        heading_rad,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, offset: (f64, f64)) -> Neighbour {
        Neighbour {
            pose: Pose::new(x, y, 0.0),
            offset_m: Vector2::new(offset.0, offset.1),
            commanded_speed_mps: 0.0,
            own_speed_when_heard_mps: 0.0,
            bump_started_s: None,
        }
    }

    #[test]
    fn reference_is_the_mean_virtual_position() {
        let me = Pose::new(0.0, 0.0, 0.0);
        let r = reference(&me, &[at(2.0, 0.0, (1.0, 0.0)), at(0.0, 4.0, (0.0, 1.0))]).unwrap();
        assert!((r.virtual_position_m - Vector2::new(0.5, 1.5)).norm() < 1e-12);
        assert!(reference(&me, &[]).is_none());
    }

    #[test]
    fn headings_straddling_pi_average_near_pi() {
        let h = reference_heading(
            170f64.to_radians(),
            [-170f64.to_radians(), 180f64.to_radians()].into_iter(),
        )
        .unwrap();
        assert!(
            (h - (-175f64).to_radians()).abs() < 1e-9,
            "mean of -170 and 180 is -175, got {h}"
        );
        let h = reference_heading(
            170f64.to_radians(),
            [-170f64.to_radians(), -175f64.to_radians()].into_iter(),
        )
        .unwrap();
        assert!((h - (-172.5f64).to_radians()).abs() < 1e-9, "got {}", h.to_degrees());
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
                    let r = reference(&Pose::new(pi.x, pi.y, 0.0), &ns).unwrap();
                    pi + dt * (r.virtual_position_m - pi)
                })
                .collect();
            p = next;
        }
        for x in &p {
            assert!((x - weighted).norm() < 1e-6, "{x} vs degree-weighted {weighted}");
        }
    }
}
