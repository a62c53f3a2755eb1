//! The scenario classes of the sweep, and which scenarios a sweep runs: one [`Draw`]
//! per class, fleet size and index, each with its own seed derived from the sweep's.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A family of generated scenarios, each stressing one thing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioClass {
    /// Robots evenly on a circle, each facing outward, on the fixed ring graph: the
    /// headings start wound once around the circle (the twisted state of heading
    /// consensus on a cycle).
    RingOutward,
    /// Fixed graphs with cycles (rings with chords, random connected graphs of degree at
    /// most six) from random start poses, half of them with headings straddling ±180°.
    FixedCycles,
    /// A sequence of graphs, none of which need be connected, whose union is connected,
    /// switched every 0.1–1 s.
    Switching,
    /// A radio graph whose range connects the fleet at the start; half the scenarios
    /// lose 10–30 % of the state messages.
    Radio,
    /// Static circular obstacles between the robots' starts and their slots.
    Obstacles,
    /// Robots on a grid, each robot's slot the grid position mirrored through the
    /// centre: every path crosses the crowd.
    Swap,
    /// A second formation, of another shape, commanded a fifth to a third into the run.
    Reform,
}

impl ScenarioClass {
    /// Every class, in the order the sweep runs and reports them.
    pub const ALL: [ScenarioClass; 7] = [
        ScenarioClass::RingOutward,
        ScenarioClass::FixedCycles,
        ScenarioClass::Switching,
        ScenarioClass::Radio,
        ScenarioClass::Obstacles,
        ScenarioClass::Swap,
        ScenarioClass::Reform,
    ];

    /// The class's name on the command line, in reports and in scenario names.
    pub fn as_str(self) -> &'static str {
        match self {
            ScenarioClass::RingOutward => "ring-outward",
            ScenarioClass::FixedCycles => "fixed-cycles",
            ScenarioClass::Switching => "switching",
            ScenarioClass::Radio => "radio",
            ScenarioClass::Obstacles => "obstacles",
            ScenarioClass::Swap => "swap",
            ScenarioClass::Reform => "reform",
        }
    }

    /// Its position in [`ScenarioClass::ALL`].
    fn number(self) -> u64 {
        ScenarioClass::ALL.iter().position(|c| *c == self).unwrap_or_default() as u64
    }
}

impl fmt::Display for ScenarioClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One scenario of a sweep, before it is generated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Draw {
    /// Its class.
    pub class: ScenarioClass,
    /// Fleet size.
    pub robots: usize,
    /// Index among the scenarios of this class and size, from 0.
    pub index: usize,
    /// Seed of the generator and of the run (radio loss), below 2⁶³ so that a scenario
    /// file can hold it.
    pub seed: u64,
    /// Whether its robots may trade formation slots (`Gains::trade_slots`).
    pub trade_slots: bool,
}

impl Draw {
    /// The scenario's name, e.g. `sweep-radio-10-003`: also its dump file's stem.
    pub fn name(&self) -> String {
        format!("sweep-{}-{}-{:03}", self.class, self.robots, self.index)
    }
}

/// SplitMix64's finaliser: a well-mixed 64-bit value from any input.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of scenario `index` of `class` with `robots`, in the sweep of `sweep_seed`.
pub fn scenario_seed(sweep_seed: u64, class: ScenarioClass, robots: usize, index: usize) -> u64 {
    let s = mix(sweep_seed);
    let s = mix(s ^ class.number());
    let s = mix(s ^ robots as u64);
    mix(s ^ index as u64) >> 1
}

/// Every scenario of a sweep, in its order: class by class (in the order given), size
/// by size, then by index.
pub fn plan(sweep_seed: u64, classes: &[ScenarioClass], sizes: &[usize], count: usize, trade_slots: bool) -> Vec<Draw> {
    let mut draws = Vec::with_capacity(classes.len() * sizes.len() * count);
    for &class in classes {
        for &robots in sizes {
            for index in 0..count {
                draws.push(Draw {
                    class,
                    robots,
                    index,
                    seed: scenario_seed(sweep_seed, class, robots, index),
                    trade_slots,
                });
            }
        }
    }
    draws
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn names_agree_with_the_command_line() {
        for class in ScenarioClass::ALL {
            let value = class.to_possible_value().map(|v| v.get_name().to_owned());
            assert_eq!(value.as_deref(), Some(class.as_str()));
        }
    }

    #[test]
    fn seeds_differ_and_fit_a_toml_integer() {
        let draws = plan(7, &ScenarioClass::ALL, &[5, 10], 3, false);
        let mut seeds: Vec<u64> = draws.iter().map(|d| d.seed).collect();
        assert!(seeds.iter().all(|s| *s < 1 << 63));
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), draws.len());
    }
}
