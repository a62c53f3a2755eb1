//! What a run measures, accumulated sample by sample, the same way in lockstep and on
//! the zenoh mesh: convergence per formation and overall, separation and collisions,
//! time in avoidance. The per-sample metrics are `mesh_node::metrics`'.

use crate::report::{ConvergenceTracker, FinalPose, FormationReport, Report};
use crate::scenario::Scenario;
use mesh_node::control::{Command, Mode, Objective};
use mesh_node::fleet::{FormationView, Measures};
use mesh_node::metrics::Separation;
use mesh_node::spatial::Grid;
use mesh_node::{Pose, RobotId};
use nalgebra::Vector2;
use std::collections::BTreeSet;

/// Slack for the rounding of integrated positions in [`RunMetrics::separation_may_change`], m.
const ROUNDING_M: f64 = 1e-9;

/// The accumulator.
#[derive(Debug, Clone)]
pub struct RunMetrics {
    contact_m: f64,
    segments: Vec<FormationReport>,
    overall: ConvergenceTracker,
    segment: ConvergenceTracker,
    min_separation_m: Option<f64>,
    closest_now_m: Option<f64>,
    /// The search for the closest pair, kept from check to check.
    separation: Separation,
    in_contact: BTreeSet<(usize, usize)>,
    collisions: u64,
    robot_ticks: u64,
    avoid_ticks: u64,
    last: (Option<f64>, f64),
}

impl RunMetrics {
    /// Bodies closer than `contact_m` (two body radii) have collided.
    pub fn new(contact_m: f64) -> Self {
        Self {
            contact_m,
            segments: Vec::new(),
            overall: ConvergenceTracker::default(),
            segment: ConvergenceTracker::default(),
            min_separation_m: None,
            closest_now_m: None,
            separation: Separation::default(),
            in_contact: BTreeSet::new(),
            collisions: 0,
            robot_ticks: 0,
            avoid_ticks: 0,
            last: (None, 0.0),
        }
    }

    /// A new formation (revision `rev`) is in force from `t_s`.
    pub fn formation_started(&mut self, rev: u64, objective: Objective, t_s: f64) {
        if let Some(done) = self.segments.last_mut() {
            done.converged_at_s = self.segment.since_s();
        }
        self.segments.push(FormationReport {
            rev,
            objective,
            from_s: t_s,
            converged_at_s: None,
        });
        self.segment = ConvergenceTracker::default();
    }

    /// Samples convergence at `t_s` against the formation in force; returns the
    /// measures, the separation being that of the last [`separation`](Self::separation)
    /// check.
    pub fn sample(&mut self, t_s: f64, poses: &[Pose], formation: &FormationView<'_>) -> Measures {
        let m = Measures::of(poses, formation, self.closest_now_m);
        let converged = ConvergenceTracker::is_converged(m.formation_error_m, m.heading_spread_rad);
        self.overall.observe(t_s, converged);
        self.segment.observe(t_s, converged);
        self.last = (m.formation_error_m, m.heading_spread_rad);
        m
    }

    /// Counts one control tick's modes.
    pub fn modes(&mut self, commands: &[Command]) {
        self.robot_ticks += commands.len() as u64;
        self.avoid_ticks += commands.iter().filter(|c| c.mode == Mode::Avoid).count() as u64;
    }

    /// Checks separation and contacts at `positions`; `grid` must be built over them.
    pub fn separation(&mut self, positions: &[Vector2<f64>], grid: &Grid) {
        let closest = self.separation.min_m(positions, grid);
        self.closest_now_m = closest;
        self.min_separation_m = match (self.min_separation_m, closest) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        if closest.is_some_and(|d| d < self.contact_m) || !self.in_contact.is_empty() {
            let mut touching = BTreeSet::new();
            grid.for_each_pair_within(positions, self.contact_m, |i, j, d| {
                if d < self.contact_m {
                    touching.insert((i, j));
                }
            });
            self.collisions += touching.difference(&self.in_contact).count() as u64;
            self.in_contact = touching;
        }
    }

    /// Whether a check at positions each at most `moved_m` from those of the last
    /// [`separation`](Self::separation) check could find anything new: a pair closer
    /// than the closest so far, or a contact begun or ended. Two bodies close by at most
    /// twice `moved_m`, so when the closest pair of the last check is farther than that
    /// from both the closest so far and contact, with none in contact, nothing can.
    pub fn separation_may_change(&self, moved_m: f64) -> bool {
        match (self.closest_now_m, self.min_separation_m) {
            (Some(now_m), Some(min_m)) => {
                !self.in_contact.is_empty() || now_m - 2.0 * moved_m - ROUNDING_M <= min_m.max(self.contact_m)
            }
            _ => true,
        }
    }

    /// How many formations have started.
    pub fn formation_count(&self) -> usize {
        self.segments.len()
    }

    /// The report, with the final poses.
    pub fn report(mut self, scenario: &Scenario, ticks: u64, ids: &[RobotId], poses: &[Pose]) -> Report {
        if let Some(done) = self.segments.last_mut() {
            done.converged_at_s = self.segment.since_s();
        }
        Report {
            scenario: scenario.name.clone(),
            seed: scenario.seed,
            robots: ids.len(),
            duration_s: ticks as f64 * scenario.control_period_s,
            control_period_s: scenario.control_period_s,
            ticks,
            converged_at_s: self.overall.since_s(),
            final_formation_error_m: self.last.0,
            final_heading_spread_rad: self.last.1,
            min_separation_m: self.min_separation_m,
            collisions: self.collisions,
            avoidance_time_fraction: if self.robot_ticks == 0 {
                0.0
            } else {
                self.avoid_ticks as f64 / self.robot_ticks as f64
            },
            formations: self.segments,
            final_poses: ids
                .iter()
                .zip(poses)
                .map(|(id, p)| FinalPose {
                    id: id.to_string(),
                    x_m: p.position_m.x,
                    y_m: p.position_m.y,
                    theta_rad: p.heading_rad,
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mesh_node::base::integrate_unicycle;

    /// Bodies checked at every step and only where
    /// [`RunMetrics::separation_may_change`] says a check could find something new: the
    /// closest approach, the contacts and each tick's closest pair come out the same.
    #[test]
    fn checks_skipped_where_nothing_can_change_change_nothing() {
        // Without contacts, the closest approach so far decides alone.
        for contact_m in [0.34, 0.0] {
            wander(contact_m);
        }
    }

    /// Twelve bodies wandering in a crowd for 600 ticks, those closer than `contact_m`
    /// in contact, checked both ways.
    fn wander(contact_m: f64) {
        let (substeps, dt_s) = (10, 0.01);
        let mut poses: Vec<Pose> = (0..12)
            .map(|i| Pose::new(f64::from(i % 4) * 1.5, f64::from(i / 4) * 1.5, f64::from(i)))
            .collect();
        let mut positions: Vec<Vector2<f64>> = poses.iter().map(|p| p.position_m).collect();
        let (mut every, mut skipping) = (RunMetrics::new(contact_m), RunMetrics::new(contact_m));
        let (mut every_grid, mut skipping_grid) = (Grid::default(), Grid::default());
        for (metrics, grid) in [(&mut every, &mut every_grid), (&mut skipping, &mut skipping_grid)] {
            grid.rebuild(&positions, 2.0);
            metrics.separation(&positions, grid);
        }
        let mut random = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            random ^= random << 13;
            random ^= random >> 7;
            random ^= random << 17;
            (random >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut skipped, mut checked) = (0, 0);
        for _ in 0..600 {
            // Each tick a new speed and turn rate; bodies far from the middle turn back.
            let commands: Vec<(f64, f64)> = poses
                .iter()
                .map(|p| {
                    let home = (-p.position_m).y.atan2((-p.position_m).x);
                    let w = if p.position_m.norm() > 3.0 {
                        2.0 * mesh_node::control::angle::wrap(home - p.heading_rad)
                    } else {
                        4.0 * next() - 2.0
                    };
                    (next(), w)
                })
                .collect();
            let fastest_mps = commands.iter().map(|c| c.0.abs()).fold(0.0, f64::max);
            let mut unchecked_s = 0.0;
            for step in 1..=substeps {
                for ((pose, p), &(v, w)) in poses.iter_mut().zip(&mut positions).zip(&commands) {
                    integrate_unicycle(pose, v, w, dt_s);
                    *p = pose.position_m;
                }
                every_grid.rebuild(&positions, 2.0);
                every.separation(&positions, &every_grid);
                unchecked_s += dt_s;
                if step == substeps || skipping.separation_may_change(fastest_mps * unchecked_s) {
                    skipping_grid.rebuild(&positions, 2.0);
                    skipping.separation(&positions, &skipping_grid);
                    unchecked_s = 0.0;
                    checked += 1;
                } else {
                    skipped += 1;
                }
            }
            assert_eq!(skipping.closest_now_m, every.closest_now_m);
        }
        assert!(
            (contact_m == 0.0 || every.collisions > 0) && skipped > 0 && checked > 600,
            "{every:?}, {skipped} skipped"
        );
        assert_eq!(
            (skipping.min_separation_m, skipping.collisions, &skipping.in_contact),
            (every.min_separation_m, every.collisions, &every.in_contact)
        );
    }
}
