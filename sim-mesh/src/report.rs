//! The run report: the metrics of `mesh_node::metrics` over a run, as JSON and as a
//! short table.

use mesh_node::control::Objective;
use mesh_node::metrics::{CONVERGED_FORMATION_ERROR_M, CONVERGED_HEADING_SPREAD_RAD};
use serde::Serialize;
use std::fmt;

/// Everything a run measured. Deterministic: the same scenario and seed give the same
/// bytes when serialised.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Scenario name.
    pub scenario: String,
    /// Seed used for noise and loss.
    pub seed: u64,
    /// Number of robots.
    pub robots: usize,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Control period, s.
    pub control_period_s: f64,
    /// Control ticks run.
    pub ticks: u64,
    /// First time after which the fleet stays converged to the end, s; `null` if it
    /// never does. Converged: formation error below 0.05 m (formation objective) and
    /// heading spread below 2 degrees, against the formation in force.
    pub converged_at_s: Option<f64>,
    /// Formation error at the end, m; `null` under the heading objective.
    pub final_formation_error_m: Option<f64>,
    /// Heading spread at the end, rad.
    pub final_heading_spread_rad: f64,
    /// Smallest centre-to-centre distance over the run (at every integration step: those
    /// skipped could not change it), m; `null` with one robot.
    pub min_separation_m: Option<f64>,
    /// Times two bodies came closer than two body radii (each pair counted once per
    /// contact).
    pub collisions: u64,
    /// Fraction of robot-ticks spent in avoidance mode.
    pub avoidance_time_fraction: f64,
    /// Each formation of the run and when the fleet converged to it.
    pub formations: Vec<FormationReport>,
    /// Each robot's pose at the end.
    pub final_poses: Vec<FinalPose>,
}

/// One formation's part of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FormationReport {
    /// Revision (1 for the first).
    pub rev: u64,
    /// Objective.
    pub objective: Objective,
    /// When it was commanded, s.
    pub from_s: f64,
    /// First time after which the fleet stayed converged until the next formation (or
    /// the end), s; `null` if it did not.
    pub converged_at_s: Option<f64>,
}

/// A robot's final pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FinalPose {
    /// Robot id.
    pub id: String,
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Heading, rad.
    pub theta_rad: f64,
}

/// Tracks when the fleet last was not converged.
#[derive(Debug, Clone, Default)]
pub struct ConvergenceTracker {
    /// Time of the first sample after the last unconverged one, if the latest sample
    /// is converged.
    since_s: Option<f64>,
}

impl ConvergenceTracker {
    /// Whether one sample counts as converged.
    pub fn is_converged(formation_error_m: Option<f64>, heading_spread_rad: f64) -> bool {
        formation_error_m.is_none_or(|e| e < CONVERGED_FORMATION_ERROR_M)
            && heading_spread_rad < CONVERGED_HEADING_SPREAD_RAD
    }

    /// Feeds the sample at `t_s`.
    pub fn observe(&mut self, t_s: f64, converged: bool) {
        self.since_s = if converged { self.since_s.or(Some(t_s)) } else { None };
    }

    /// Converged since this time, if converged now.
    pub fn since_s(&self) -> Option<f64> {
        self.since_s
    }
}

impl Report {
    /// The objective of the last formation (what the final metrics refer to).
    fn final_objective(&self) -> Objective {
        self.formations.last().map_or(Objective::Formation, |f| f.objective)
    }
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.4} {unit}"))
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "scenario                {} (seed {})", self.scenario, self.seed)?;
        writeln!(f, "robots                  {}", self.robots)?;
        writeln!(
            f,
            "simulated               {:.1} s, {} ticks of {} s",
            self.duration_s, self.ticks, self.control_period_s
        )?;
        writeln!(f, "converged at            {}", opt(self.converged_at_s, "s"))?;
        if self.final_objective() == Objective::Formation {
            writeln!(f, "final formation error   {}", opt(self.final_formation_error_m, "m"))?;
        }
        writeln!(
            f,
            "final heading spread    {:.4} rad ({:.2} deg)",
            self.final_heading_spread_rad,
            self.final_heading_spread_rad.to_degrees()
        )?;
        writeln!(f, "min separation          {}", opt(self.min_separation_m, "m"))?;
        writeln!(f, "collisions              {}", self.collisions)?;
        writeln!(
            f,
            "time in avoidance       {:.1} %",
            100.0 * self.avoidance_time_fraction
        )?;
        if self.formations.len() > 1 {
            for fr in &self.formations {
                writeln!(
                    f,
                    "formation rev {:<3}       from {:.1} s, converged at {}",
                    fr.rev,
                    fr.from_s,
                    opt(fr.converged_at_s, "s")
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convergence_must_hold_to_the_end() {
        let mut t = ConvergenceTracker::default();
        t.observe(0.0, false);
        t.observe(1.0, true);
        t.observe(2.0, false);
        t.observe(3.0, true);
        t.observe(4.0, true);
        assert_eq!(t.since_s(), Some(3.0));
        t.observe(5.0, false);
        assert_eq!(t.since_s(), None);
    }
}
