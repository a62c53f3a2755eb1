//! Sweep results by class and fleet size, and the printed table.

use super::class::ScenarioClass;
use super::outcome::Outcome;
use serde::Serialize;
use std::fmt;

/// The scenarios of one class and size, or of the whole sweep, summed up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cell {
    /// The class; `null` for the totals.
    pub class: Option<ScenarioClass>,
    /// Fleet size; `null` for the totals.
    pub robots: Option<usize>,
    /// Scenarios.
    pub scenarios: usize,
    /// Scenarios that succeeded (converged with no collision).
    pub successes: usize,
    /// `successes / scenarios` (1 with no scenarios).
    pub success_rate: f64,
    /// Median convergence time of the converged scenarios, s.
    pub median_convergence_time_s: Option<f64>,
    /// Longest convergence time of the converged scenarios, s.
    pub worst_convergence_time_s: Option<f64>,
    /// Scenarios that did not converge.
    pub not_converged: usize,
    /// Collisions, summed.
    pub collisions: u64,
    /// Scenarios whose graph split.
    pub splits: usize,
    /// Turn-rate reversals, summed.
    pub turn_reversals: u64,
}

impl Cell {
    /// The summary of `outcomes` (labelled with `class` and `robots`).
    pub fn of<'a>(
        class: Option<ScenarioClass>,
        robots: Option<usize>,
        outcomes: impl IntoIterator<Item = &'a Outcome>,
    ) -> Self {
        let outcomes: Vec<&Outcome> = outcomes.into_iter().collect();
        let mut times_s: Vec<f64> = outcomes.iter().filter_map(|o| o.convergence_time_s).collect();
        times_s.sort_by(f64::total_cmp);
        let median_convergence_time_s = match times_s.len() {
            0 => None,
            k if k % 2 == 1 => Some(times_s[k / 2]),
            k => Some((times_s[k / 2 - 1] + times_s[k / 2]) / 2.0),
        };
        let scenarios = outcomes.len();
        let successes = outcomes.iter().filter(|o| o.success).count();
        Self {
            class,
            robots,
            scenarios,
            successes,
            success_rate: if scenarios == 0 {
                1.0
            } else {
                successes as f64 / scenarios as f64
            },
            median_convergence_time_s,
            worst_convergence_time_s: times_s.last().copied(),
            not_converged: outcomes.iter().filter(|o| !o.converged).count(),
            collisions: outcomes.iter().map(|o| o.collisions).sum(),
            splits: outcomes.iter().filter(|o| o.split).count(),
            turn_reversals: outcomes.iter().map(|o| o.turn_reversals).sum(),
        }
    }
}

/// One cell per class and size, in the sweep's order, each over the outcomes with that
/// class and size.
pub fn cells(classes: &[ScenarioClass], sizes: &[usize], outcomes: &[Outcome]) -> Vec<Cell> {
    let mut out = Vec::with_capacity(classes.len() * sizes.len());
    for &class in classes {
        for &robots in sizes {
            let matching = outcomes.iter().filter(|o| o.class == class && o.robots == robots);
            out.push(Cell::of(Some(class), Some(robots), matching));
        }
    }
    out
}

fn seconds(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.1}"))
}

/// The table: a row per cell, then the totals.
pub struct Table<'a> {
    /// The rows.
    pub cells: &'a [Cell],
    /// The last row.
    pub totals: &'a Cell,
}

impl fmt::Display for Table<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<13} {:>6} {:>5} {:>8} {:>9} {:>8} {:>7} {:>10} {:>6} {:>9}",
            "class", "robots", "n", "success", "median s", "worst s", "unconv", "collisions", "splits", "reversals"
        )?;
        for cell in self.cells.iter().chain([self.totals]) {
            writeln!(
                f,
                "{:<13} {:>6} {:>5} {:>7.1}% {:>9} {:>8} {:>7} {:>10} {:>6} {:>9}",
                cell.class.map_or("total", ScenarioClass::as_str),
                cell.robots.map_or_else(|| "all".to_owned(), |n| n.to_string()),
                cell.scenarios,
                100.0 * cell.success_rate,
                seconds(cell.median_convergence_time_s),
                seconds(cell.worst_convergence_time_s),
                cell.not_converged,
                cell.collisions,
                cell.splits,
                cell.turn_reversals
            )?;
        }
        Ok(())
    }
}

/// The failed scenarios, one line each: name, class, size, seed and why.
pub struct Failures<'a>(pub &'a [Outcome]);

impl fmt::Display for Failures<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for o in self.0.iter().filter(|o| !o.success) {
            writeln!(
                f,
                "{:<28} {:<13} {:>4} robots  seed {:<20} {}\n{:<30}{}",
                o.name,
                o.class.as_str(),
                o.robots,
                o.seed,
                o.failure.as_deref().unwrap_or_default(),
                "",
                o.layout
            )?;
        }
        Ok(())
    }
}
