//! A view of a whole fleet at one instant: what the simulator produces every tick, what
//! the mesh observer assembles from what it hears, and what the viewer draws. Plain
//! borrowed slices, indexed by robot, and the measures of them computed in one place.

use crate::RobotId;
use crate::control::{Command, Objective, Pose};
use crate::metrics::{formation_error_m, heading_spread_rad};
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
    /// The formation in force.
    pub formation: FormationView<'a>,
    /// What is measured of the poses now.
    pub measures: Measures,
}

/// The formation in force, as a view draws it.
#[derive(Debug, Clone, Copy)]
pub struct FormationView<'a> {
    /// Its revision (0: none yet).
    pub rev: u64,
    /// Its objective.
    pub objective: Objective,
    /// Its offsets, by robot index; empty when it does not place every robot, zeros under
    /// the heading objective.
    pub offsets_m: &'a [Vector2<f64>],
}

/// The fleet's measures at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measures {
    /// Formation error (formation objective, every robot placed), m.
    pub formation_error_m: Option<f64>,
    /// Heading spread, rad.
    pub heading_spread_rad: f64,
    /// Smallest centre distance, m.
    pub min_separation_m: Option<f64>,
}

impl Measures {
    /// The formation error and heading spread of `poses` against `formation`, with the
    /// smallest separation measured by the caller (it needs a spatial grid).
    pub fn of(poses: &[Pose], formation: &FormationView<'_>, min_separation_m: Option<f64>) -> Self {
        let placed = formation.offsets_m.len() == poses.len();
        Self {
            formation_error_m: match formation.objective {
                Objective::Formation if placed => formation_error_m(poses, formation.offsets_m),
                _ => None,
            },
            heading_spread_rad: heading_spread_rad(poses),
            min_separation_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formation_error_needs_the_objective_and_every_robot_placed() {
        let poses = [Pose::new(0.0, 0.0, 0.0), Pose::new(2.0, 0.0, 0.1)];
        let offsets_m = [Vector2::new(0.0, 0.0), Vector2::new(1.0, 0.0)];
        let formation = |objective, offsets_m| FormationView {
            rev: 1,
            objective,
            offsets_m,
        };
        let m = Measures::of(&poses, &formation(Objective::Formation, &offsets_m), Some(2.0));
        assert!((m.formation_error_m.unwrap() - 0.5).abs() < 1e-12);
        assert!((m.heading_spread_rad - 0.05).abs() < 1e-12);
        assert_eq!(m.min_separation_m, Some(2.0));
        assert_eq!(
            Measures::of(&poses, &formation(Objective::Heading, &offsets_m), None).formation_error_m,
            None
        );
        assert_eq!(
            Measures::of(&poses, &formation(Objective::Formation, &offsets_m[..1]), None).formation_error_m,
            None
        );
    }
}
