//! What can watch a run: a recorder (Rerun, MCAP), a progress bar, an interrupt flag, and
//! a fan-out that feeds several at once.

use crate::run::{ObserverError, TickObserver, TickView};
use mesh_viz::ViewSink;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Feeds every tick to each observer in turn; the first error ends the run.
pub struct Fanout<'a>(pub Vec<&'a mut dyn TickObserver>);

impl TickObserver for Fanout<'_> {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        for o in &mut self.0 {
            o.on_tick(view)?;
        }
        Ok(())
    }

    fn on_finish(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        for o in &mut self.0 {
            o.on_finish(view)?;
        }
        Ok(())
    }
}

/// Records every tick into a [`ViewSink`]: Rerun ([`mesh_viz::MeshLogger`]) or an MCAP
/// file of ROS 2 messages ([`mesh_viz::mcap_log::McapLog`]).
pub struct Recorder<S>(pub S);

impl<S: ViewSink> TickObserver for Recorder<S> {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        Ok(self.0.log(view)?)
    }

    fn on_finish(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        Ok(self.0.log(view)?)
    }
}

/// Ends the run at the next tick once the flag is set (Ctrl-C, SIGTERM).
pub struct Interrupt(pub Arc<AtomicBool>);

/// The error a run ends with when interrupted.
#[derive(Debug, thiserror::Error)]
#[error("interrupted at {t_s:.1} s")]
pub struct Interrupted {
    /// Simulated time reached, s.
    pub t_s: f64,
}

impl TickObserver for Interrupt {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        if self.0.load(Ordering::SeqCst) {
            return Err(Box::new(Interrupted { t_s: view.t_s }));
        }
        Ok(())
    }
}

/// A progress bar over the run's ticks (use only when stdout is a terminal).
pub struct Progress(pub indicatif::ProgressBar);

impl Progress {
    /// A bar for `ticks` ticks.
    pub fn new(ticks: u64) -> Self {
        let bar = indicatif::ProgressBar::new(ticks);
        if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} ticks  {msg}") {
            bar.set_style(style);
        }
        Self(bar)
    }
}

impl TickObserver for Progress {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        self.0.set_position(view.step + 1);
        if view.step.is_multiple_of(10) {
            let e = view
                .measures
                .formation_error_m
                .map_or(String::new(), |e| format!("formation error {e:.3} m, "));
            self.0.set_message(format!(
                "t {:.1} s, {e}heading spread {:.1} deg",
                view.t_s,
                view.measures.heading_spread_rad.to_degrees()
            ));
        }
        Ok(())
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}
