//! Heading agreement that cannot twist: linear consensus on an auxiliary reference
//! vector, the robot steering to its argument (Scardovi, Sarlette & Sepulchre 2007;
//! Sarlette & Sepulchre 2009).
//!
//! **Decision (replaces (25)):** the paper averages the robots' physical headings, and
//! on the circle that consensus has stable *twisted* equilibria on every graph with a
//! cycle (robots on a ring facing outward never agree; crossing paths that turn robots
//! a lot leave them wound once around the circle). Instead every robot keeps a
//! reference `z_i ∈ ℝ²`, shares it in its state, and on each tick mixes it with the mean
//! of its neighbours' references:
//!
//! ```text
//! z_i ← z_i + μ (mean_j z_j − z_i)          μ = Gains::reference_mix, in (0, 1]
//! θ_id = atan2(z_i)
//! ```
//!
//! This is linear consensus in the plane: every update is a convex combination, so the
//! references converge to one common vector on every connected graph and on every
//! jointly connected switching sequence (Moreau 2005), with delays and lost states
//! alike, and there is no twisted equilibrium because nothing is averaged on the
//! circle. The reference is not the physical heading: the robot's heading follows
//! `θ_id` through the regulation law, and turning to avoid an obstacle does not
//! disturb the agreement.
//!
//! **Tie-breaker:** consensus fails only when the common vector is zero. Started from
//! the unit headings that is exactly robots facing outward on a circle, so each robot
//! starts from its unit heading scaled by a weight in `[1, 2)` taken from a hash of its
//! id ([`tie_break_weight`]): headings that cancel exactly no longer give references
//! that cancel. (With [`super::lineage`], a robot that hears a lower lineage takes
//! that neighbour's reference over, so the fleet agrees on one robot's reference and
//! mixing only corrects what is left apart; the weights still keep mixed references
//! from cancelling.) Only an exact
//! algebraic relation between the weights could still cancel; a reference shorter than
//! [`MIN_REFERENCE`] leaves the robot on its own heading rather than on a direction of
//! rounding noise.
//!
//! A neighbour that does not share a reference (a client of the wire contract without
//! the `href` field) counts with its unit heading.

use nalgebra::Vector2;

/// A reference shorter than this has no direction: the robot keeps its own heading.
pub const MIN_REFERENCE: f64 = 1e-9;

/// A robot's tie-breaker weight in `[1, 2)`, from its tag ([`tag_of`]).
pub fn tie_break_weight(tag: u32) -> f64 {
    1.0 + f64::from(tag) / (f64::from(u32::MAX) + 1.0)
}

/// A 32-bit tag for a robot id (FNV-1a of its bytes): the tie-breaker's seed and the
/// origin the fleet spread names ([`super::spread`]).
pub fn tag_of(id: &[u8]) -> u32 {
    id.iter()
        .fold(0x811c_9dc5_u32, |h, b| (h ^ u32::from(*b)).wrapping_mul(0x0100_0193))
}

/// The reference a robot starts from: its unit heading times its weight.
pub fn initial(heading_rad: f64, weight: f64) -> Vector2<f64> {
    Vector2::new(heading_rad.cos(), heading_rad.sin()) * weight
}

/// One consensus step: `own` mixed by `mix` with the mean of `neighbours`; `own`
/// unchanged when there are none.
pub fn update(own: Vector2<f64>, neighbours: impl Iterator<Item = Vector2<f64>>, mix: f64) -> Vector2<f64> {
    let (sum, n) = neighbours.fold((Vector2::zeros(), 0usize), |(s, n), z| (s + z, n + 1));
    if n == 0 {
        return own;
    }
    own + (sum / n as f64 - own) * mix
}

/// The heading a reference asks for, rad; `fallback_rad` when it has no direction.
pub fn heading_rad(reference: Vector2<f64>, fallback_rad: f64) -> f64 {
    if reference.norm() < MIN_REFERENCE {
        fallback_rad
    } else {
        reference.y.atan2(reference.x)
    }
}

/// The unit vector along [`heading_rad`]: the reference scaled to unit length, or the
/// direction of `fallback_rad` when it has no direction.
pub fn heading_unit(reference: Vector2<f64>, fallback_rad: f64) -> Vector2<f64> {
    let norm = reference.norm();
    if norm < MIN_REFERENCE {
        Vector2::new(fallback_rad.cos(), fallback_rad.sin())
    } else {
        reference / norm
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::angle::wrap;
    use std::f64::consts::TAU;

    /// Runs the consensus on a ring of `n` robots, each starting facing outward.
    fn ring_facing_outward(n: usize, ticks: usize) -> Vec<f64> {
        let mut z: Vec<Vector2<f64>> = (0..n)
            .map(|i| {
                let heading = i as f64 * TAU / n as f64;
                initial(heading, tie_break_weight(tag_of(format!("r{i}").as_bytes())))
            })
            .collect();
        for _ in 0..ticks {
            z = (0..n)
                .map(|i| update(z[i], [z[(i + 1) % n], z[(i + n - 1) % n]].into_iter(), 0.5))
                .collect();
        }
        z.iter().map(|r| heading_rad(*r, 0.0)).collect()
    }

    #[test]
    fn a_ring_facing_outward_agrees() {
        for n in [3usize, 8, 20] {
            let headings = ring_facing_outward(n, 4000);
            for h in &headings {
                assert!(
                    wrap(h - headings[0]).abs() < 1e-6,
                    "{n} robots: {headings:?} do not agree"
                );
            }
        }
    }

    #[test]
    fn unit_headings_that_cancel_do_not_give_references_that_cancel() {
        let sum: Vector2<f64> = (0..6)
            .map(|i| {
                initial(
                    i as f64 * TAU / 6.0,
                    tie_break_weight(tag_of(format!("r{i}").as_bytes())),
                )
            })
            .sum();
        assert!(sum.norm() > 0.01, "{sum}");
    }

    #[test]
    fn weights_and_tags_are_in_range_and_distinct() {
        assert_eq!(tie_break_weight(0), 1.0);
        assert!(tie_break_weight(u32::MAX) < 2.0);
        assert_ne!(tag_of(b"r1"), tag_of(b"r2"));
    }

    #[test]
    fn no_neighbours_keep_the_reference_and_a_zero_one_keeps_the_heading() {
        let z = Vector2::new(0.3, 0.4);
        assert_eq!(update(z, std::iter::empty(), 0.5), z);
        assert_eq!(
            update(z, [Vector2::new(0.5, 0.4)].into_iter(), 0.5),
            Vector2::new(0.4, 0.4)
        );
        assert_eq!(heading_rad(Vector2::zeros(), 1.25), 1.25);
        assert_eq!(heading_unit(Vector2::zeros(), 0.0), Vector2::new(1.0, 0.0));
        let u = heading_unit(Vector2::new(-0.3, 0.4), 0.0);
        let h = heading_rad(Vector2::new(-0.3, 0.4), 0.0);
        assert!((u - Vector2::new(h.cos(), h.sin())).norm() < 1e-15);
    }
}
