//! `sim-mesh sweep`: a stress sweep over seeded random scenarios.
//!
//! Every [`ScenarioClass`] has a small generator ([`generators`]) that draws a scenario
//! for a fleet size from a seed derived from the sweep's seed, the class, the size and
//! the scenario's index ([`class::plan`]), so any scenario can be regenerated alone.
//! Each is run in lockstep with default gains and drive while a [`watch::Watch`]
//! counts graph splits and turn-rate reversals; the report and the watch give one
//! [`Outcome`]. Scenarios run on several threads but the results are ordered by their
//! place in the plan, so a sweep's JSON is the same for any thread count. Generated
//! scenarios can be dumped as scenario files ([`dump`]) and rerun with `sim-mesh run`;
//! two sets of results are set side by side, scenario by scenario, by [`compare`].

pub mod class;
pub mod compare;
pub mod dump;
pub mod generators;
pub mod graphs;
pub mod layout;
pub mod outcome;
pub mod shapes;
pub mod summary;
pub mod watch;

pub use class::{Draw, ScenarioClass};
pub use compare::Comparison;
pub use outcome::Outcome;
pub use summary::{Cell, Failures, Table};

use crate::run::{ObserverError, run};
use crate::scenario::{Scenario, ScenarioError, ScenarioFile};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// What to sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepOptions {
    /// The sweep's seed, from which every scenario's is derived.
    pub seed: u64,
    /// Scenarios per class and fleet size.
    pub count: usize,
    /// Fleet sizes.
    pub robots: Vec<usize>,
    /// Classes, in the order they are run and reported.
    pub classes: Vec<ScenarioClass>,
    /// Simulated time of every scenario, s.
    pub duration_s: f64,
    /// Worker threads (does not change the results).
    pub threads: usize,
    /// Whether the robots may trade formation slots (`Gains::trade_slots`; every other
    /// gain stays at its default).
    pub trade_slots: bool,
}

impl Default for SweepOptions {
    /// The full sweep: 6 scenarios of every class for 5, 10, 20, 50 and 100 robots
    /// (210 scenarios) of 300 s each, on 2 threads.
    fn default() -> Self {
        Self {
            seed: 1,
            count: 6,
            robots: vec![5, 10, 20, 50, 100],
            classes: ScenarioClass::ALL.to_vec(),
            duration_s: 300.0,
            threads: 2,
            trade_slots: false,
        }
    }
}

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// An option out of range.
    #[error("{0}")]
    Options(String),
    /// A generated scenario did not validate (a generator bug).
    #[error("generated scenario {name} is invalid: {source}")]
    Invalid {
        /// The scenario.
        name: String,
        /// Why.
        source: ScenarioError,
    },
    /// A run failed.
    #[error("scenario {name}: {source}")]
    Run {
        /// The scenario.
        name: String,
        /// Why.
        source: ObserverError,
    },
    /// A scenario could not be written as TOML.
    #[error("cannot write scenario {name} as TOML: {source}")]
    Toml {
        /// The scenario.
        name: String,
        /// Why.
        source: toml::ser::Error,
    },
    /// A dump file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A worker thread panicked.
    #[error("a sweep worker thread panicked")]
    Worker,
}

/// A whole sweep's results. Deterministic: the same options give the same bytes when
/// serialised, whatever the thread count (which it does not record).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepReport {
    /// The sweep's seed.
    pub seed: u64,
    /// Scenarios per class and size.
    pub count: usize,
    /// Simulated time of every scenario, s.
    pub duration_s: f64,
    /// Whether the robots traded slots (`--trade-slots`).
    pub trade_slots: bool,
    /// Fleet sizes.
    pub robots: Vec<usize>,
    /// Classes.
    pub classes: Vec<ScenarioClass>,
    /// Everything together.
    pub totals: Cell,
    /// One per class and size.
    pub cells: Vec<Cell>,
    /// Every scenario, in the plan's order.
    pub scenarios: Vec<Outcome>,
}

impl SweepReport {
    /// The table of cells and totals.
    pub fn table(&self) -> Table<'_> {
        Table {
            cells: &self.cells,
            totals: &self.totals,
        }
    }

    /// The failed scenarios, a line each.
    pub fn failures(&self) -> Failures<'_> {
        Failures(&self.scenarios)
    }
}

impl SweepOptions {
    fn check(&self) -> Result<(), SweepError> {
        let bad = |text: &str| Err(SweepError::Options(text.to_owned()));
        if self.count == 0 {
            return bad("--count must be positive");
        }
        if self.threads == 0 {
            return bad("--threads must be positive");
        }
        if self.robots.is_empty() || self.robots.iter().any(|n| *n < 2) {
            return bad("--robots sizes must be at least 2");
        }
        if self.classes.is_empty() {
            return bad("--classes needs at least one class");
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(SweepError::Options(format!(
                "--duration-s must be positive, got {}",
                self.duration_s
            )));
        }
        Ok(())
    }

    /// Every scenario of the sweep, in order.
    pub fn plan(&self) -> Vec<Draw> {
        class::plan(self.seed, &self.classes, &self.robots, self.count, self.trade_slots)
    }
}

/// What the generator makes of `draw`'s seed.
fn layout(draw: &Draw, duration_s: f64) -> layout::Layout {
    let mut rng = ChaCha8Rng::seed_from_u64(draw.seed);
    generators::generate(draw.class, &mut rng, draw.robots, draw.index, duration_s)
}

/// The scenario file of `draw` with its `layout`, lasting `duration_s`.
fn file_of(draw: &Draw, layout: layout::Layout, duration_s: f64) -> ScenarioFile {
    let description = format!(
        "sweep class {}, {} robots, scenario {}: {}",
        draw.class, draw.robots, draw.index, layout.detail
    );
    layout.into_file(draw.name(), description, duration_s, draw.seed, draw.trade_slots)
}

/// The scenario file of `draw` (what a dump writes), lasting `duration_s`.
pub fn scenario_file(draw: &Draw, duration_s: f64) -> ScenarioFile {
    file_of(draw, layout(draw, duration_s), duration_s)
}

/// `file`, the scenario file of `draw`, validated as `sim-mesh run` would load its dump.
fn validated(draw: &Draw, file: ScenarioFile) -> Result<Scenario, SweepError> {
    let name = draw.name();
    file.validate(&name)
        .map_err(|source| SweepError::Invalid { name, source })
}

/// The validated scenario of `draw`, as `sim-mesh run` would load its dump.
pub fn scenario(draw: &Draw, duration_s: f64) -> Result<Scenario, SweepError> {
    validated(draw, scenario_file(draw, duration_s))
}

/// Generates and runs one scenario.
pub fn run_one(draw: &Draw, duration_s: f64) -> Result<Outcome, SweepError> {
    let layout = layout(draw, duration_s);
    let detail = layout.detail.clone();
    let sc = validated(draw, file_of(draw, layout, duration_s))?;
    let mut watch = watch::Watch::default();
    let report = run(&sc, &mut watch).map_err(|source| SweepError::Run {
        name: draw.name(),
        source,
    })?;
    Ok(Outcome::new(draw, detail, &report, watch.watched()))
}

/// Runs the sweep on `options.threads` threads, calling `done` after each scenario (in
/// the order they finish).
pub fn sweep(options: &SweepOptions, done: &(dyn Fn(&Outcome) + Sync)) -> Result<SweepReport, SweepError> {
    options.check()?;
    let draws = options.plan();
    let next = AtomicUsize::new(0);
    let worker = || -> Result<Vec<(usize, Outcome)>, SweepError> {
        let mut mine = Vec::new();
        loop {
            let k = next.fetch_add(1, Ordering::Relaxed);
            let Some(draw) = draws.get(k) else {
                return Ok(mine);
            };
            let outcome = run_one(draw, options.duration_s)?;
            done(&outcome);
            mine.push((k, outcome));
        }
    };
    let parts: Vec<Result<Vec<(usize, Outcome)>, SweepError>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..options.threads.min(draws.len())).map(|_| s.spawn(worker)).collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(Err(SweepError::Worker)))
            .collect()
    });
    let mut numbered = Vec::with_capacity(draws.len());
    for part in parts {
        numbered.extend(part?);
    }
    numbered.sort_by_key(|(k, _)| *k);
    let scenarios: Vec<Outcome> = numbered.into_iter().map(|(_, o)| o).collect();
    Ok(SweepReport {
        seed: options.seed,
        count: options.count,
        duration_s: options.duration_s,
        trade_slots: options.trade_slots,
        robots: options.robots.clone(),
        classes: options.classes.clone(),
        totals: Cell::of(None, None, &scenarios),
        cells: summary::cells(&options.classes, &options.robots, &scenarios),
        scenarios,
    })
}

/// Writes every scenario of the sweep into `dir` as `<name>.toml` (creating `dir`), and
/// returns the paths in the plan's order.
pub fn dump_all(options: &SweepOptions, dir: &Path) -> Result<Vec<PathBuf>, SweepError> {
    options.check()?;
    let write_error = |path: &Path, source| SweepError::Write {
        path: path.display().to_string(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(|e| write_error(dir, e))?;
    let mut paths = Vec::new();
    for draw in options.plan() {
        let name = draw.name();
        let text = dump::to_toml(&scenario_file(&draw, options.duration_s)).map_err(|source| SweepError::Toml {
            name: name.clone(),
            source,
        })?;
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).map_err(|e| write_error(&path, e))?;
        paths.push(path);
    }
    Ok(paths)
}
