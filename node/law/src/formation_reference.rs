//! Where the formation is: linear consensus on a shared reference point, the robots
//! regulating to their slots around it.
//!
//! **Decision (replaces the neighbour mean of (18) as the regulation target):** with
//! `p_id` the mean of the neighbours' virtual positions, a robot's error is a discrete
//! Laplacian of the fleet's, and a unicycle closes cross-track error only through its
//! slow steering mode (`s² + k_θ s + k_y v_d² = 0`, a 3.4 s pole at the feed-forward
//! peak): on a sparse graph the two slow modes multiply, and a line of 12 robots on a
//! path took 276 s to form. As for the headings ([`super::heading_reference`]), each
//! robot keeps a reference point `c_i` in the frame of virtual positions, shares it
//! (the state's `fref`), and mixes it with its neighbours':
//!
//! ```text
//! c_i ← c_i + μ (mean_j c_j − c_i)            μ = Gains::reference_mix
//! c_i moves on at v_d along θ_id between ticks (the fleet's common drift)
//! p_id = c_i                                  the robot regulates (30) to c_i + o_i
//! ```
//!
//! `c_i` starts at the robot's own virtual position when it first takes up a
//! formation and is kept through later ones; a robot that hears a lower lineage takes
//! that neighbour's reference over ([`super::lineage`]), so the fleet agrees on one
//! robot's point within as many ticks as it has hops, and mixing corrects the rest.
//! The consensus runs on numbers, at the rate of the graph, not of the robots' turning;
//! each robot then tracks a target that is already the fleet's. A neighbour's `c_j` is
//! carried forward over its state's age at this robot's own drift (they agree once the
//! fleet does). A neighbour that does not share one counts with its virtual position.
//!
//! **Decision (along the drift, the farthest behind):** once one lineage's reference
//! has flooded the fleet, what is left apart comes from the drift: each robot moves its
//! reference on at its own `v_d`, which follows its own estimate of the fleet's spread
//! ([`super::feed_forward::drift_mps`]), and those estimates change hop by hop, a tick
//! a hop apart. The references part along the drift, and mixing closes that at the rate
//! of its slowest mode, on a ring of 100 robots about `2π²μ/n²` a tick, a time constant
//! of 100 s: half the rings of 100 in the sweep ended 0.16 to 0.45 m from formed, one
//! side of the ring ahead of the other. So along the robot's own drift the reference
//! takes an extreme of its own and its neighbours' (a min-consensus, which agrees in as
//! many ticks as the fleet has hops on any graph, and holds on switching ones), and
//! only across the drift the mean. The extreme is the farthest behind, so the fleet
//! drives at its slowest robot's drift: the robot that knows of the widest spread, the
//! one far from its slot among them. The fastest is the one that knows least, with a
//! thin view of the fleet or none (a spread of 3 m in its estimate where the fleet's is
//! 10 m, or neighbours lost); with the farthest ahead, as first built, its drift was
//! handed to the whole fleet, which drove away from its stragglers (a switching fleet
//! of 100 drove at 0.35 to 0.4 m/s where its spread asked for 0.07 m/s, its farthest
//! robot closing at 0.17 m/s). While the robot does not drift (its bump run out) it
//! mixes along the drift too.

use nalgebra::Vector2;

/// A robot's formation reference: a point in the frame of virtual positions, valid at
/// a time, and how fast it drifts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormationReference {
    /// `c_i` at `t_s`, m, world frame of virtual positions.
    pub point_m: Vector2<f64>,
    /// When `point_m` holds, s.
    pub t_s: f64,
    /// The drift since then, m/s: `v_d` along `θ_id` of the tick that set it.
    pub drift_mps: Vector2<f64>,
}

impl FormationReference {
    /// The reference carried forward to `t_s` at its drift.
    pub fn at(&self, t_s: f64) -> Vector2<f64> {
        self.point_m + self.drift_mps * (t_s - self.t_s).max(0.0)
    }

    /// The reference carried forward to `t_s`, driving on from there at `drift_mps`: a
    /// step with no neighbours to mix with.
    pub fn carried(&self, t_s: f64, drift_mps: Vector2<f64>) -> Self {
        Self {
            point_m: self.at(t_s),
            t_s,
            drift_mps,
        }
    }
}

/// One consensus step at `t_s`: `own` (or, for a first step, `start_m`) carried to
/// now and mixed by `mix` with the mean of `neighbours`' references across its drift,
/// and the farthest behind of them and itself along it (all mixed while it does not
/// drift); `drift_mps` is the fleet's drift from now on.
pub fn update(
    own: Option<FormationReference>,
    start_m: Vector2<f64>,
    neighbours: impl Iterator<Item = Vector2<f64>>,
    mix: f64,
    t_s: f64,
    drift_mps: Vector2<f64>,
) -> FormationReference {
    let mine = own.map_or(start_m, |r| r.at(t_s));
    // Across the drift, the mean; along it, the farthest behind (not without a drift).
    let along = own
        .map(|r| r.drift_mps)
        .filter(|d| d.norm_squared() > 1e-18)
        .map(|d| d.normalize());
    let ahead = |c: &Vector2<f64>| along.map_or(0.0, |u| c.dot(&u));
    let (sum, n, hindmost) = neighbours.fold((Vector2::zeros(), 0usize, ahead(&mine)), |(s, n, f), c| {
        (s + c, n + 1, f.min(ahead(&c)))
    });
    let point_m = if n == 0 {
        mine
    } else {
        let mixed = mine + (sum / n as f64 - mine) * mix;
        along.map_or(mixed, |u| mixed + u * (hindmost - mixed.dot(&u)))
    };
    FormationReference {
        point_m,
        t_s,
        drift_mps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_agrees_on_one_point_and_drifts_with_the_fleet() {
        let n = 12;
        let drift = Vector2::new(0.1, 0.0);
        let mut refs: Vec<Option<FormationReference>> = vec![None; n];
        let starts: Vec<Vector2<f64>> = (0..n).map(|i| Vector2::new(0.0, (i * i) as f64 * 0.05)).collect();
        for k in 0..3000 {
            let t = k as f64 * 0.1;
            let now: Vec<Vector2<f64>> = (0..n).map(|i| refs[i].map_or(starts[i], |r| r.at(t))).collect();
            refs = (0..n)
                .map(|i| {
                    let ns = [i.wrapping_sub(1), i + 1]
                        .into_iter()
                        .filter(|&j| j < n)
                        .map(|j| now[j]);
                    Some(update(refs[i], starts[i], ns, 0.5, t, drift))
                })
                .collect();
        }
        let first = refs[0].unwrap().point_m;
        for r in refs.iter().flatten() {
            assert!((r.point_m - first).norm() < 1e-6, "{} vs {first}", r.point_m);
        }
        assert!((first.x - 0.1 * 299.9).abs() < 1e-6, "drifted with the fleet: {first}");
    }

    #[test]
    fn alone_it_only_drifts() {
        let r = update(
            None,
            Vector2::new(1.0, 2.0),
            std::iter::empty(),
            0.5,
            3.0,
            Vector2::new(0.0, 0.5),
        );
        assert_eq!(r.at(5.0), Vector2::new(1.0, 3.0));
    }

    #[test]
    fn along_the_drift_the_farthest_behind_across_it_the_mean() {
        let drift = Vector2::new(0.3, 0.0);
        let own = Some(FormationReference {
            point_m: Vector2::new(0.0, 0.0),
            t_s: 1.0,
            drift_mps: drift,
        });
        let neighbours = [Vector2::new(0.5, 1.0), Vector2::new(-0.2, -0.2)];
        let r = update(own, Vector2::zeros(), neighbours.into_iter(), 0.5, 1.0, drift);
        assert!((r.point_m.x + 0.2).abs() < 1e-12, "the farthest behind: {}", r.point_m);
        assert!(
            (r.point_m.y - 0.2).abs() < 1e-12,
            "the mean, mixed by half: {}",
            r.point_m
        );
        // Without a drift, the mean along it too.
        let still = own.map(|r| FormationReference {
            drift_mps: Vector2::zeros(),
            ..r
        });
        let r = update(
            still,
            Vector2::zeros(),
            neighbours.into_iter(),
            0.5,
            1.0,
            Vector2::zeros(),
        );
        assert!((r.point_m - Vector2::new(0.075, 0.2)).norm() < 1e-12, "{}", r.point_m);
    }
}
