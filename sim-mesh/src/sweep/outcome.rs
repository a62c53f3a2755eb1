//! One scenario's result in the sweep: the report's figures and the [`Watched`] ones,
//! and whether it succeeded.

use super::class::{Draw, ScenarioClass};
use super::watch::Watched;
use crate::report::Report;
use serde::{Deserialize, Serialize};

/// What one generated scenario did (read back by [`super::compare`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Scenario name, also the stem of its dump file.
    pub name: String,
    /// Its class.
    pub class: ScenarioClass,
    /// Fleet size.
    pub robots: usize,
    /// Index among the scenarios of this class and size.
    pub index: usize,
    /// Its seed (generator and run).
    pub seed: u64,
    /// The generator's words for it: shape, headings, graph (the dump's description
    /// after the class, size and index).
    pub layout: String,
    /// Whether the fleet ended converged to the last formation (formation error below
    /// 0.05 m and heading spread below 2°).
    pub converged: bool,
    /// When the fleet converged to the last formation for good, s from the start;
    /// `null` when it did not.
    pub converged_at_s: Option<f64>,
    /// How long that took after the last formation was commanded, s.
    pub convergence_time_s: Option<f64>,
    /// Body contacts.
    pub collisions: u64,
    /// Whether the links were connected at the first tick.
    pub connected_at_start: bool,
    /// Whether a graph connected at the start later fell apart.
    pub split: bool,
    /// Ticks at which it was split.
    pub ticks_split: u64,
    /// Most components at any tick.
    pub max_components: usize,
    /// Turn-rate reversals summed over robots.
    pub turn_reversals: u64,
    /// Formation error at the end, m.
    pub final_formation_error_m: Option<f64>,
    /// Heading spread at the end, rad (JSON writes a NaN as `null`, read back as NaN).
    #[serde(deserialize_with = "nan_if_null")]
    pub final_heading_spread_rad: f64,
    /// Smallest centre distance over the run, m.
    pub min_separation_m: Option<f64>,
    /// Converged within the run with no collision.
    pub success: bool,
    /// Why not, when it did not succeed.
    pub failure: Option<String>,
}

impl Outcome {
    /// The outcome of `draw`, generated as `layout` says, from its run's report and what
    /// was watched.
    pub fn new(draw: &Draw, layout: String, report: &Report, watched: Watched) -> Self {
        let last = report.formations.last();
        let converged_at_s = last.and_then(|f| f.converged_at_s);
        let convergence_time_s = last.and_then(|f| f.converged_at_s.map(|t| t - f.from_s));
        let converged = converged_at_s.is_some();
        let mut reasons = Vec::new();
        if !converged {
            reasons.push(format!(
                "not converged (error {}, spread {:.1} deg)",
                report
                    .final_formation_error_m
                    .map_or_else(|| "-".to_owned(), |e| format!("{e:.3} m")),
                report.final_heading_spread_rad.to_degrees()
            ));
        }
        if report.collisions > 0 {
            reasons.push(format!("{} collisions", report.collisions));
        }
        Self {
            name: draw.name(),
            class: draw.class,
            robots: draw.robots,
            index: draw.index,
            seed: draw.seed,
            layout,
            converged,
            converged_at_s,
            convergence_time_s,
            collisions: report.collisions,
            connected_at_start: watched.connected_at_start,
            split: watched.ticks_split > 0,
            ticks_split: watched.ticks_split,
            max_components: watched.max_components,
            turn_reversals: watched.turn_reversals,
            final_formation_error_m: report.final_formation_error_m,
            final_heading_spread_rad: report.final_heading_spread_rad,
            min_separation_m: report.min_separation_m,
            success: reasons.is_empty(),
            failure: (!reasons.is_empty()).then(|| reasons.join(", ")),
        }
    }
}

/// A number that JSON may have written as `null` (a NaN), read back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}
