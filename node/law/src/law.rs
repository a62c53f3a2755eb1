//! One robot's command: consensus target, feed-forward, avoidance switch, regulation
//! and the safety layer, in that order.

use super::angle::wrap;
use super::avoidance::avoidance_goal;
use super::consensus::{reference, reference_heading, virtual_position};
use super::feed_forward::Progress;
use super::gains::Gains;
use super::regulation::{pose_error, regulate};
use super::safety::limit_speed;
use super::state::LawState;
use super::types::{Command, Mode, Neighbour, Objective, Obstacle, Pose};
use nalgebra::Vector2;

/// Everything the law reads on one tick.
#[derive(Debug, Clone, Copy)]
pub struct LawInput<'a> {
    /// The robot's pose, world frame.
    pub pose: Pose,
    /// The robot's formation offset `o_i`, m, world frame.
    pub offset_m: Vector2<f64>,
    /// The graph neighbours `N_i` with their offsets and commanded speeds.
    pub neighbours: &'a [Neighbour],
    /// Every robot heard and every static obstacle (any order).
    pub obstacles: &'a [Obstacle],
    /// Formation or heading-only consensus.
    pub objective: Objective,
    /// Time now, s, on the clock that drives the bump.
    pub t_s: f64,
    /// Control period `T`, s: how long this command will be held.
    pub period_s: f64,
}

/// The command for one tick. `state` is this robot's memory between ticks (the bump
/// timer and the avoidance latch), updated here.
///
/// - Heading objective (Remark 3.3): `v = 0`, `w = k_θ wrap(θ_id − θ_i)`.
/// - Formation objective: regulate (30) to `q_id`, or to `q_ic` when `γ = 1`.
/// - No neighbours: hold (`v = w = 0`), unless an obstacle demands avoidance.
/// - Non-finite pose, offset or time, or a control period that is not positive: hold.
///   The caller keeps non-finite neighbour and obstacle data out.
///
/// The linear speed then passes the [`super::safety`] layer.
pub fn command(input: &LawInput<'_>, state: &mut LawState, gains: &Gains) -> Command {
    let me = &input.pose;
    let offset_finite = input.offset_m.x.is_finite() && input.offset_m.y.is_finite();
    let period_ok = input.period_s.is_finite() && input.period_s > 0.0;
    if !(me.is_finite() && offset_finite && input.t_s.is_finite() && period_ok) {
        return Command::still(Mode::Hold);
    }
    match input.objective {
        Objective::Heading => {
            state.avoiding = false;
            let Some(target) = reference_heading(me.heading_rad, input.neighbours.iter().map(|n| n.pose.heading_rad))
            else {
                return Command::still(Mode::Hold);
            };
            Command {
                v_mps: 0.0,
                w_radps: gains.k_theta * wrap(target - me.heading_rad),
                mode: Mode::Heading,
            }
        }
        Objective::Formation => formation(input, state, gains),
    }
}

fn formation(input: &LawInput<'_>, state: &mut LawState, gains: &Gains) -> Command {
    let me = &input.pose;
    let virtual_me = Pose {
        position_m: virtual_position(me.position_m, input.offset_m),
        ..*me
    };
    let target = reference(me, input.neighbours);
    let attractive_m = target.map_or(Vector2::zeros(), |r| r.virtual_position_m - virtual_me.position_m);
    let progress = target.map(|_| Progress {
        position_error_m: attractive_m.norm(),
        speed_gap_mps: input
            .neighbours
            .iter()
            .map(|n| (n.commanded_speed_mps - n.own_speed_when_heard_mps).abs())
            .fold(0.0, f64::max),
        latest_neighbour_start_s: input
            .neighbours
            .iter()
            .filter_map(|n| n.bump_started_s)
            .reduce(f64::max),
    });
    let v_d = state.feed_forward.speed_mps(progress, input.t_s, gains);

    let formation_command = target.map(|r| {
        regulate(
            &pose_error(&virtual_me, r.virtual_position_m, r.heading_rad),
            v_d,
            gains,
        )
    });
    let travel_speed_mps = formation_command.map_or(0.0, |(v, _)| v);
    let goal = avoidance_goal(
        me,
        attractive_m,
        travel_speed_mps,
        state.avoiding,
        input.obstacles,
        gains,
        input.period_s,
    );
    state.avoiding = goal.is_some();
    let ((v, w_radps), mode) = match (goal, formation_command) {
        (Some(goal), _) => (
            regulate(&pose_error(me, goal.position_m, goal.heading_rad), v_d, gains),
            Mode::Avoid,
        ),
        (None, Some(command)) => (command, Mode::Formation),
        (None, None) => return Command::still(Mode::Hold),
    };
    let v_mps = limit_speed(me, v, w_radps, input.obstacles, gains, input.period_s);
    Command { v_mps, w_radps, mode }
}

#[cfg(test)]
mod tests {
    use super::*;
    fn neighbour(x: f64, y: f64, heading_rad: f64) -> Neighbour {
        Neighbour {
            pose: Pose::new(x, y, heading_rad),
            offset_m: Vector2::zeros(),
            commanded_speed_mps: 0.0,
            own_speed_when_heard_mps: 0.0,
            bump_started_s: None,
        }
    }

    fn input<'a>(
        pose: Pose,
        neighbours: &'a [Neighbour],
        obstacles: &'a [Obstacle],
        objective: Objective,
    ) -> LawInput<'a> {
        LawInput {
            pose,
            offset_m: Vector2::zeros(),
            neighbours,
            obstacles,
            objective,
            t_s: 0.0,
            period_s: 0.1,
        }
    }

    #[test]
    fn no_neighbours_holds() {
        let g = Gains::default();
        let mut ff = LawState::default();
        for objective in [Objective::Formation, Objective::Heading] {
            let c = command(&input(Pose::new(0.0, 0.0, 0.0), &[], &[], objective), &mut ff, &g);
            assert_eq!(c, Command::still(Mode::Hold));
        }
    }

    #[test]
    fn heading_only_turns_the_short_way_across_pi() {
        let g = Gains::default();
        let mut ff = LawState::default();
        let ns = [neighbour(1.0, 0.0, -170f64.to_radians())];
        let c = command(
            &input(Pose::new(0.0, 0.0, 170f64.to_radians()), &ns, &[], Objective::Heading),
            &mut ff,
            &g,
        );
        assert_eq!(c.v_mps, 0.0);
        assert!(
            c.w_radps > 0.0,
            "from 170 deg to -170 deg the short way is counter-clockwise"
        );
        assert!((c.w_radps - g.k_theta * 20f64.to_radians()).abs() < 1e-9);
        assert_eq!(c.mode, Mode::Heading);
    }

    #[test]
    fn bad_own_numbers_hold() {
        let g = Gains::default();
        let ns = [neighbour(3.0, 0.0, 0.0)];
        let mut i = input(Pose::new(0.0, 0.0, 0.0), &ns, &[], Objective::Formation);
        i.offset_m.x = f64::NAN;
        assert_eq!(command(&i, &mut LawState::default(), &g), Command::still(Mode::Hold));
        let mut i = input(Pose::new(0.0, 0.0, 0.0), &ns, &[], Objective::Formation);
        i.period_s = -0.1;
        assert_eq!(command(&i, &mut LawState::default(), &g), Command::still(Mode::Hold));
    }

    #[test]
    fn formation_drives_toward_the_reference() {
        let g = Gains::default();
        let mut ff = LawState::default();
        let ns = [neighbour(3.0, 0.0, 0.0)];
        let c = command(
            &input(Pose::new(0.0, 0.0, 0.0), &ns, &[], Objective::Formation),
            &mut ff,
            &g,
        );
        assert_eq!(c.mode, Mode::Formation);
        assert!(c.v_mps > 0.0 && c.w_radps.abs() < 1e-12);
    }

    #[test]
    fn obstacle_ahead_switches_to_avoidance() {
        let g = Gains::default();
        let mut ff = LawState::default();
        let ns = [neighbour(3.0, 0.1, 0.0)];
        let obstacles = [Obstacle::robot(Vector2::new(1.0, 0.0), Vector2::zeros())];
        let c = command(
            &input(Pose::new(0.0, 0.0, 0.0), &ns, &obstacles, Objective::Formation),
            &mut ff,
            &g,
        );
        assert_eq!(c.mode, Mode::Avoid);
        assert!(c.w_radps > 0.0, "detour to the side of the goal (left)");
    }
}
