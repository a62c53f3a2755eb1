//! `sim-mesh compare`: two sets of sweep results side by side, scenario by scenario, the
//! way a change to the law is judged (docs/robustness.md, "Judging a change"). The
//! scenarios of the `before` files are matched to those of the `after` files by name
//! and seed, so a set may span several sweeps (seeds, classes, `--count`s); the
//! comparison gives the totals of both over the matched scenarios, the cells whose
//! failures changed, and every scenario that succeeded on one side only.

use super::class::ScenarioClass;
use super::outcome::Outcome;
use super::summary::Cell;
use serde::Deserialize;
use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// Why two sets of results cannot be compared.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file is not the JSON `sim-mesh sweep --json` writes.
    #[error("{path} is not a sweep's results (`sim-mesh sweep --json`): {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Why.
        source: serde_json::Error,
    },
    /// One side holds a scenario twice (the same sweep's file given twice, or two
    /// builds' results on one side).
    #[error("scenario {name} (seed {seed}) is twice among the {side} files")]
    Twice {
        /// The scenario's name.
        name: String,
        /// Its seed.
        seed: u64,
        /// `before` or `after`.
        side: &'static str,
    },
    /// No scenario is on both sides.
    #[error("no scenario of the before files is among the after files (name and seed)")]
    Disjoint,
    /// A scenario ran for another simulated time on the other side.
    #[error("scenario {name} ran {before_s} s before and {after_s} s after: compare sweeps of one --duration-s")]
    Durations {
        /// The scenario's name.
        name: String,
        /// Its simulated time before, s.
        before_s: f64,
        /// And after, s.
        after_s: f64,
    },
}

/// The part of a sweep's JSON read back.
#[derive(Deserialize)]
struct SweepFile {
    seed: u64,
    duration_s: f64,
    /// Absent in the files of builds before it was written: unknown.
    #[serde(default)]
    trade_slots: Option<bool>,
    scenarios: Vec<Outcome>,
}

/// One scenario's outcome, with how the sweep it came from ran: its seed (`sweep
/// --seed`, to regenerate it with `--dump`), simulated time and slot trades.
#[derive(Debug, Clone, PartialEq)]
pub struct Swept {
    /// The sweep's seed.
    pub sweep_seed: u64,
    /// The sweep's simulated time of every scenario, s.
    pub duration_s: f64,
    /// Whether its robots traded slots (`None`: the file does not say).
    pub trade_slots: Option<bool>,
    /// What the scenario did.
    pub outcome: Outcome,
}

/// Every scenario of the sweep results in `paths`, in order.
pub fn load(paths: &[PathBuf]) -> Result<Vec<Swept>, CompareError> {
    let mut out = Vec::new();
    for path in paths {
        out.extend(load_one(path)?);
    }
    Ok(out)
}

fn load_one(path: &Path) -> Result<Vec<Swept>, CompareError> {
    let text = std::fs::read_to_string(path).map_err(|source| CompareError::Read {
        path: path.to_owned(),
        source,
    })?;
    let file: SweepFile = serde_json::from_str(&text).map_err(|source| CompareError::Parse {
        path: path.to_owned(),
        source,
    })?;
    let (sweep_seed, duration_s, trade_slots) = (file.seed, file.duration_s, file.trade_slots);
    Ok(file
        .scenarios
        .into_iter()
        .map(|outcome| Swept {
            sweep_seed,
            duration_s,
            trade_slots,
            outcome,
        })
        .collect())
}

/// One scenario on both sides.
#[derive(Debug, Clone, PartialEq)]
pub struct Pair {
    /// The seed of the sweep it came from, after the change.
    pub sweep_seed: u64,
    /// What it did before.
    pub before: Outcome,
    /// What it did after.
    pub after: Outcome,
    /// Whether its robots traded slots before and after (`None`: the file does not say).
    pub trade_slots: (Option<bool>, Option<bool>),
}

/// The scenarios of two sets matched by name and seed, in the `after` set's order.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Each scenario on both sides.
    pub pairs: Vec<Pair>,
    /// Scenarios of the `before` set only.
    pub only_before: usize,
    /// Scenarios of the `after` set only.
    pub only_after: usize,
}

impl Comparison {
    /// Matches `before` to `after`.
    pub fn new(before: Vec<Swept>, after: Vec<Swept>) -> Result<Self, CompareError> {
        let keyed = |swept: Vec<Swept>, side| {
            let mut map = HashMap::with_capacity(swept.len());
            let mut order = Vec::with_capacity(swept.len());
            for s in swept {
                let key = (s.outcome.name.clone(), s.outcome.seed);
                if map.contains_key(&key) {
                    return Err(CompareError::Twice {
                        name: s.outcome.name,
                        seed: s.outcome.seed,
                        side,
                    });
                }
                order.push(key.clone());
                map.insert(key, s);
            }
            Ok((map, order))
        };
        let (mut before, _) = keyed(before, "before")?;
        let (mut after, order) = keyed(after, "after")?;
        let mut pairs = Vec::new();
        for key in &order {
            // Taken out of `after` only when it is on both sides: the rest are counted.
            let Some(b) = before.remove(key) else { continue };
            let Some(a) = after.remove(key) else { continue };
            if b.duration_s != a.duration_s {
                return Err(CompareError::Durations {
                    name: a.outcome.name,
                    before_s: b.duration_s,
                    after_s: a.duration_s,
                });
            }
            pairs.push(Pair {
                sweep_seed: a.sweep_seed,
                before: b.outcome,
                after: a.outcome,
                trade_slots: (b.trade_slots, a.trade_slots),
            });
        }
        if pairs.is_empty() {
            return Err(CompareError::Disjoint);
        }
        Ok(Self {
            pairs,
            only_before: before.len(),
            only_after: after.len(),
        })
    }

    /// The summary of each side over the matched scenarios: before, after.
    pub fn totals(&self) -> (Cell, Cell) {
        (
            Cell::of(None, None, self.pairs.iter().map(|p| &p.before)),
            Cell::of(None, None, self.pairs.iter().map(|p| &p.after)),
        )
    }

    /// Failures before and after in each class and size where they differ, in the
    /// `after` set's order.
    pub fn changed_cells(&self) -> Vec<(ScenarioClass, usize, usize, usize)> {
        let mut cells: Vec<(ScenarioClass, usize, usize, usize)> = Vec::new();
        for Pair {
            before: b, after: a, ..
        } in &self.pairs
        {
            let at = match cells.iter().position(|c| c.0 == a.class && c.1 == a.robots) {
                Some(at) => at,
                None => {
                    cells.push((a.class, a.robots, 0, 0));
                    cells.len() - 1
                }
            };
            cells[at].2 += usize::from(!b.success);
            cells[at].3 += usize::from(!a.success);
        }
        cells.retain(|c| c.2 != c.3);
        cells
    }

    /// Scenarios that succeeded before and not after.
    pub fn lost(&self) -> impl Iterator<Item = &Pair> {
        self.pairs.iter().filter(|p| p.before.success && !p.after.success)
    }

    /// Scenarios that succeed after and did not before.
    pub fn gained(&self) -> impl Iterator<Item = &Pair> {
        self.pairs.iter().filter(|p| !p.before.success && p.after.success)
    }

    /// The median convergence time of each side over the scenarios that converged on
    /// both, s, and how many those are.
    pub fn median_convergence_both_s(&self) -> (Option<f64>, Option<f64>, usize) {
        let both: Vec<&Pair> = self
            .pairs
            .iter()
            .filter(|p| p.before.converged && p.after.converged)
            .collect();
        let before = Cell::of(None, None, both.iter().map(|p| &p.before));
        let after = Cell::of(None, None, both.iter().map(|p| &p.after));
        (
            before.median_convergence_time_s,
            after.median_convergence_time_s,
            both.len(),
        )
    }
}

impl fmt::Display for Comparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (before, after) = self.totals();
        writeln!(
            f,
            "scenarios compared  {} (only before: {}, only after: {})",
            self.pairs.len(),
            self.only_before,
            self.only_after
        )?;
        writeln!(f, "{:<28}{:>10}{:>10}", "", "before", "after")?;
        let traded = |on: bool| {
            self.pairs
                .iter()
                .filter(|p| p.trade_slots == (Some(!on), Some(on)))
                .count()
        };
        for (on, what) in [
            (true, "without trades before, with them after"),
            (false, "with trades before, without them after"),
        ] {
            let n = traded(on);
            if n > 0 {
                writeln!(f, "{:<28}{n:>20}  ({what})", "slots traded")?;
            }
        }
        let failures = |c: &Cell| c.scenarios - c.successes;
        writeln!(f, "{:<28}{:>10}{:>10}", "failures", failures(&before), failures(&after))?;
        writeln!(
            f,
            "{:<28}{:>9.1}%{:>9.1}%",
            "success rate",
            100.0 * before.success_rate,
            100.0 * after.success_rate
        )?;
        writeln!(
            f,
            "{:<28}{:>10}{:>10}",
            "collisions", before.collisions, after.collisions
        )?;
        writeln!(f, "{:<28}{:>10}{:>10}", "splits", before.splits, after.splits)?;
        writeln!(
            f,
            "{:<28}{:>10}{:>10}",
            "turn-rate reversals", before.turn_reversals, after.turn_reversals
        )?;
        let seconds = |t: Option<f64>| t.map_or_else(|| "-".to_owned(), |t| format!("{t:.1}"));
        let (median_before_s, median_after_s, both) = self.median_convergence_both_s();
        writeln!(
            f,
            "{:<28}{:>10}{:>10}  (of the {both} converged on both sides)",
            "median convergence, s",
            seconds(median_before_s),
            seconds(median_after_s)
        )?;
        let cells = self.changed_cells();
        if !cells.is_empty() {
            writeln!(f, "failures by class and size, where they changed:")?;
            for (class, robots, b, a) in cells {
                writeln!(f, "  {:<14}{robots:>5} robots{b:>10}{a:>10}", class.as_str())?;
            }
        }
        // Each flip with when it converged on the side it succeeded and why it failed on
        // the other.
        let mut flips = |title: &str, pairs: Vec<&Pair>, after_formed: bool| {
            if pairs.is_empty() {
                return Ok(());
            }
            writeln!(f, "{title} ({}):", pairs.len())?;
            let (formed, failed) = if after_formed {
                ("after", "before")
            } else {
                ("before", "after")
            };
            for p in pairs {
                let (ok, bad) = if after_formed {
                    (&p.after, &p.before)
                } else {
                    (&p.before, &p.after)
                };
                writeln!(
                    f,
                    "  {:<28} of seed {:<4} {formed} {:>6} s; {failed} {}",
                    p.after.name,
                    p.sweep_seed,
                    seconds(ok.convergence_time_s),
                    bad.failure.as_deref().unwrap_or("")
                )?;
            }
            Ok(())
        };
        flips("succeeded before, not after", self.lost().collect(), false)?;
        flips("succeed after, not before", self.gained().collect(), true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(name: &str, seed: u64, class: ScenarioClass, robots: usize, time_s: Option<f64>) -> Swept {
        let outcome = Outcome {
            name: name.to_owned(),
            class,
            robots,
            index: 0,
            seed,
            layout: String::new(),
            converged: time_s.is_some(),
            converged_at_s: time_s,
            convergence_time_s: time_s,
            collisions: 0,
            connected_at_start: true,
            split: false,
            ticks_split: 0,
            max_components: 1,
            turn_reversals: 0,
            final_formation_error_m: Some(if time_s.is_some() { 0.01 } else { 1.0 }),
            final_heading_spread_rad: 0.0,
            min_separation_m: Some(0.5),
            success: time_s.is_some(),
            failure: time_s.is_none().then(|| "not converged".to_owned()),
        };
        Swept {
            sweep_seed: 7,
            duration_s: 300.0,
            trade_slots: Some(false),
            outcome,
        }
    }

    #[test]
    fn scenarios_are_matched_by_name_and_seed_and_the_flips_listed() {
        let radio = ScenarioClass::Radio;
        let before = vec![
            outcome("a", 1, radio, 5, Some(10.0)),
            outcome("b", 2, radio, 5, None),
            outcome("c", 3, radio, 10, Some(30.0)),
            outcome("gone", 4, radio, 10, Some(5.0)),
        ];
        let after = vec![
            outcome("c", 3, radio, 10, None),
            outcome("b", 2, radio, 5, Some(20.0)),
            outcome("a", 1, radio, 5, Some(12.0)),
            // Same name, another seed: another scenario.
            outcome("gone", 5, radio, 10, Some(5.0)),
        ];
        let c = Comparison::new(before, after).unwrap();
        assert_eq!(c.pairs.len(), 3);
        assert_eq!((c.only_before, c.only_after), (1, 1));
        assert_eq!(c.pairs[0].after.name, "c", "in the after set's order");
        let names = |it: Vec<&Pair>| it.into_iter().map(|p| p.after.name.clone()).collect::<Vec<_>>();
        assert_eq!(names(c.lost().collect()), ["c"]);
        assert_eq!(names(c.gained().collect()), ["b"]);
        let (before, after) = c.totals();
        assert_eq!((before.successes, after.successes), (2, 2));
        // Only `a` converged on both sides.
        assert_eq!(c.median_convergence_both_s(), (Some(10.0), Some(12.0), 1));
        // Size 5: 1 failure before (b), none after; size 10: none before, 1 after (c).
        assert_eq!(c.changed_cells(), vec![(radio, 10, 0, 1), (radio, 5, 1, 0)]);
        let text = c.to_string();
        assert!(text.contains("succeeded before, not after (1):\n  c "), "{text}");
        assert!(text.contains("succeed after, not before (1):\n  b "), "{text}");
        assert!(text.contains(" of seed 7 "), "{text}");
    }

    #[test]
    fn a_scenario_twice_on_one_side_or_no_scenario_in_common_is_an_error() {
        let swap = ScenarioClass::Swap;
        let twice = vec![outcome("a", 1, swap, 5, None), outcome("a", 1, swap, 5, None)];
        assert!(matches!(
            Comparison::new(twice, vec![outcome("a", 1, swap, 5, None)]),
            Err(CompareError::Twice { side: "before", .. })
        ));
        assert!(matches!(
            Comparison::new(
                vec![outcome("a", 1, swap, 5, None)],
                vec![outcome("a", 2, swap, 5, None)]
            ),
            Err(CompareError::Disjoint)
        ));
        let shorter = Swept {
            duration_s: 100.0,
            ..outcome("a", 1, swap, 5, None)
        };
        assert!(matches!(
            Comparison::new(vec![outcome("a", 1, swap, 5, None)], vec![shorter]),
            Err(CompareError::Durations { .. })
        ));
    }

    #[test]
    fn a_nan_written_as_null_reads_back_and_an_older_file_says_nothing_of_trades() {
        let mut o = outcome("a", 1, ScenarioClass::Radio, 5, None).outcome;
        o.final_heading_spread_rad = f64::NAN;
        let json = serde_json::json!({ "seed": 3, "duration_s": 300.0, "scenarios": [o] });
        let file: SweepFile = serde_json::from_value(json).unwrap();
        assert!(file.scenarios[0].final_heading_spread_rad.is_nan());
        assert_eq!(file.trade_slots, None);
    }

    #[test]
    fn pairs_across_slot_trades_are_counted_in_the_table() {
        let radio = ScenarioClass::Radio;
        let traded = Swept {
            trade_slots: Some(true),
            ..outcome("a", 1, radio, 5, Some(10.0))
        };
        let c = Comparison::new(vec![outcome("a", 1, radio, 5, Some(12.0))], vec![traded]).unwrap();
        let text = c.to_string();
        assert!(text.contains("(without trades before, with them after)"), "{text}");
        let same = Comparison::new(
            vec![outcome("a", 1, radio, 5, None)],
            vec![outcome("a", 1, radio, 5, None)],
        )
        .unwrap();
        assert!(!same.to_string().contains("slots traded"));
    }
}
