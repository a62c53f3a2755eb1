//! The sweep's tick observer: what the report does not measure, from every tick's
//! [`TickView`]: whether the graph split, and how often turn rates reversed.

use super::graphs::components;
use crate::run::{ObserverError, TickObserver, TickView};

/// A turn-rate change larger than this, rad/s, with a change of sign, is a reversal.
pub const REVERSAL_STEP_RADPS: f64 = 1.0;

/// What a [`Watch`] saw over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Watched {
    /// Whether the links formed one connected graph at the first tick.
    pub connected_at_start: bool,
    /// Later ticks at which a graph connected at the start had more than one component.
    pub ticks_split: u64,
    /// Most components at any tick (1 when it never split).
    pub max_components: usize,
    /// Turn-rate reversals summed over robots: consecutive ticks whose commanded turn
    /// rates have opposite signs and differ by more than [`REVERSAL_STEP_RADPS`].
    pub turn_reversals: u64,
}

/// Watches a run tick by tick (see [`Watched`]).
#[derive(Debug, Default)]
pub struct Watch {
    seen: Watched,
    ticks: u64,
    last_turn_radps: Vec<f64>,
}

impl Watch {
    /// What it saw.
    pub fn watched(&self) -> Watched {
        self.seen
    }
}

impl TickObserver for Watch {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        let parts = components(view.links);
        if self.ticks == 0 {
            self.seen.connected_at_start = parts == 1;
            self.last_turn_radps = vec![0.0; view.commands.len()];
        } else if self.seen.connected_at_start && parts > 1 {
            self.seen.ticks_split += 1;
        }
        self.seen.max_components = self.seen.max_components.max(parts);
        for (last, cmd) in self.last_turn_radps.iter_mut().zip(view.commands) {
            let w = cmd.w_radps;
            if *last * w < 0.0 && (w - *last).abs() > REVERSAL_STEP_RADPS {
                self.seen.turn_reversals += 1;
            }
            *last = w;
        }
        self.ticks += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mesh_node::control::{Command, Mode, Objective};
    use mesh_node::fleet::{FormationView, Measures};
    use mesh_node::{Pose, RobotId};
    use nalgebra::Vector2;

    fn tick(watch: &mut Watch, step: u64, turns_radps: [f64; 2], links: &[Vec<usize>]) {
        let ids = [RobotId::new("a").unwrap(), RobotId::new("b").unwrap()];
        let poses = [Pose::new(0.0, 0.0, 0.0), Pose::new(1.0, 0.0, 0.0)];
        let commands = turns_radps.map(|w| Command {
            v_mps: 0.1,
            w_radps: w,
            mode: Mode::Formation,
        });
        let offsets_m = [Vector2::zeros(); 2];
        let view = TickView {
            step,
            t_s: step as f64 * 0.1,
            ids: &ids,
            poses: &poses,
            commands: &commands,
            links,
            formation: FormationView {
                rev: 1,
                objective: Objective::Formation,
                offsets_m: &offsets_m,
            },
            measures: Measures::default(),
        };
        watch.on_tick(&view).unwrap();
    }

    #[test]
    fn counts_reversals_and_splits() {
        let joined = [vec![1], vec![0]];
        let apart = [vec![], vec![]];
        let mut w = Watch::default();
        tick(&mut w, 0, [0.6, 0.3], &joined);
        tick(&mut w, 1, [-0.6, -0.3], &apart); // robot a: a step of 1.2 rad/s; b: 0.6
        tick(&mut w, 2, [0.6, 0.0], &apart);
        tick(&mut w, 3, [0.7, 2.0], &joined);
        let seen = w.watched();
        assert_eq!(seen.turn_reversals, 2);
        assert!(seen.connected_at_start);
        assert_eq!(seen.ticks_split, 2);
        assert_eq!(seen.max_components, 2);
    }
}
