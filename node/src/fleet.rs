//! A view of a whole fleet at one instant: what the simulator produces every tick, what
//! the mesh observer assembles from what it hears, and what the viewer draws. Plain
//! borrowed slices, indexed by robot.

use crate::RobotId;
use crate::control::{Command, Objective, Pose};
use nalgebra::Vector2;

/// The fleet at one control tick.
#[derive(Debug, Clone, Copy)]
pub struct FleetView<'a> {
    /// Tick index from 0.
    pub step: u64,
    /// Time, s.
    pub t_s: f64,
    /// Robot ids, by index.
    pub ids: &'a [RobotId],
    /// Poses, world frame, by index.
    pub poses: &'a [Pose],
    /// Commands in force (with their modes), by index.
    pub commands: &'a [Command],
    /// Each robot's neighbours, by index (empty when not known).
    pub links: &'a [Vec<usize>],
    /// The formation revision in force.
    pub formation_rev: u64,
    /// Its objective.
    pub objective: Objective,
    /// Its offsets, by index (zeros under the heading objective).
    pub offsets_m: &'a [Vector2<f64>],
    /// Formation error now (formation objective), m.
    pub formation_error_m: Option<f64>,
    /// Heading spread now, rad.
    pub heading_spread_rad: f64,
    /// Smallest centre distance now, m.
    pub min_separation_m: Option<f64>,
}
