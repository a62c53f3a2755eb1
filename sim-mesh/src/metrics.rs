//! What a run measures, accumulated sample by sample, the same way in lockstep and on
//! the zenoh mesh: convergence per formation and overall, separation and collisions,
//! time in avoidance. The per-sample metrics are `mesh_node::metrics`'.

use crate::report::{ConvergenceTracker, FinalPose, FormationReport, Report};
use crate::scenario::Scenario;
use mesh_node::control::{Command, Mode, Objective};
use mesh_node::fleet::{FormationView, Measures};
use mesh_node::metrics::min_separation_m;
use mesh_node::spatial::Grid;
use mesh_node::{Pose, RobotId};
use nalgebra::Vector2;
use std::collections::BTreeSet;

/// The accumulator.
#[derive(Debug, Clone)]
pub struct RunMetrics {
    contact_m: f64,
    segments: Vec<FormationReport>,
    overall: ConvergenceTracker,
    segment: ConvergenceTracker,
    min_separation_m: Option<f64>,
    closest_now_m: Option<f64>,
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
        let closest = min_separation_m(positions, grid);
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
