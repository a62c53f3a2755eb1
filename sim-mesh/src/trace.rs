//! The per-tick CSV trace: one row per robot per control tick,
//! `t,id,x,y,theta,v,w,mode` (s, m, m, rad, m/s, rad/s, wire mode name).

use crate::run::{ObserverError, TickObserver, TickView};
use std::io::Write;

/// Writes the trace to any writer (buffer it: one row per robot per tick).
pub struct TraceWriter<W: Write> {
    out: W,
}

impl<W: Write> TraceWriter<W> {
    /// Writes the header and returns the writer.
    pub fn new(mut out: W) -> std::io::Result<Self> {
        writeln!(out, "t,id,x,y,theta,v,w,mode")?;
        Ok(Self { out })
    }

    /// Flushes and returns the inner writer.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

impl<W: Write> TickObserver for TraceWriter<W> {
    fn on_tick(&mut self, view: &TickView<'_>) -> Result<(), ObserverError> {
        for ((id, pose), cmd) in view.ids.iter().zip(view.poses).zip(view.commands) {
            writeln!(
                self.out,
                "{:.3},{},{},{},{},{},{},{}",
                view.t_s,
                id,
                pose.position_m.x,
                pose.position_m.y,
                pose.heading_rad,
                cmd.v_mps,
                cmd.w_radps,
                cmd.mode.as_str()
            )?;
        }
        Ok(())
    }
}
