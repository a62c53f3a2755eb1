//! Collision avoidance for crowds: reciprocal velocity obstacles (ORCA) for unicycles,
//! in place of the paper's switch `γ` and temporary goal `q_ic` (41)-(50).
//!
//! **Decision (replaces (41)-(50)):** the paper's rule takes a robot round the nearest
//! obstacle ahead along a perpendicular, on the side of its goal. Between two robots
//! that is reciprocal only by chance, and in a crowd every perpendicular points at
//! another robot: 50 robots from random starts were still avoiding after 4 minutes,
//! moving at 5 cm/s, and a robot boxed in switched between avoiding and forming on
//! every other tick without moving (paper-fig4 with the heading consensus of
//! [`super::heading_reference`]). ORCA (van den Berg et al. 2011) was shown deadlock-
//! free in practice for crowds of hundreds and, with the unicycle tracking of NH-ORCA
//! (Alonso-Mora et al. 2010), on differential-drive robots; HRVO and ORCA-DD ran on
//! iRobot Creates. Here, on every tick:
//!
//! 1. Every obstacle within the sensing radius `R` gives an ORCA half-plane of the
//!    velocities that keep clear of it for [`Gains::avoidance_horizon_s`]
//!    ([`super::orca`]): another robot (heard or sensed, with its velocity) shares the
//!    effort half and half, a static circle does not. Bodies keep
//!    `2 · (body + margin)` apart, a margin more than the safety layer's clearance, for
//!    the error of a unicycle tracking a velocity it cannot take at once.
//! 2. The formation command `(v, w)` stands while the velocity it drives at, `v` along
//!    the heading, keeps to every half-plane.
//! 3. Otherwise the robot avoids (mode `avoid`): of the velocities in every half-plane
//!    (or, boxed in, the one that breaks them least) it takes the one nearest to where
//!    the formation wants it, `v_d` along `θ_id` plus `k_x` times the way to its slot,
//!    and tracks it: it turns towards the velocity at [`TRACK_TURN_RATE_PER_S`] times
//!    the heading error and drives at its length times the cosine of that error, not
//!    at all when the velocity points behind (a robot that backed away ended facing
//!    backwards, and its formation command and avoidance turned it to and fro).
//! 4. **Hysteresis:** it keeps avoiding until the formation command keeps to every
//!    half-plane with a margin of `κ` ([`Gains::kappa_mps`]); it starts avoiding
//!    when the command breaks one by more than `κ`.
//! 5. **Deadlock:** ORCA alone can leave a symmetric crowd at rest, each robot's
//!    preferred velocity blocked by the others'. A robot that has avoided for
//!    [`STUCK_AFTER_S`] at under `κ` prefers its wish turned to the right by
//!    [`RIGHT_TURN_RAD`] until it stops avoiding, the same rule for every robot, so that robots that face each
//!    other all give way to their right, like traffic, and a jam turns into a
//!    roundabout. It turns only while something ahead of it, along its wish, does not
//!    go its way (stands, comes towards it or crosses it at no more than `κ` along the
//!    wish) or is avoiding too (its state says so): behind formed robots that all
//!    drive its way, such as a fleet drifting with the robot's slot inside it, there
//!    is no one to give way to, and the turn took the robot round and round its slot
//!    at the wheels' full speed (a swap of 100 ended with robots over 70 s stuck 2 m
//!    from their slots; the sweep of 630 went from 95.9 % to 97.0 %). While stuck it also keeps other robots only at the safety layer's
//!    clearance `2 · body + margin` instead of `2 · (body + margin)`: two robots
//!    `d` apart leave a gap a robot can pass only for `d ≥ 2 × 2 (body + margin)`
//!    (0.88 m for a Create), and formations are drawn with slots down to 0.8 m apart, so
//!    a robot whose slot lay behind a formed row of them was carried along beside it
//!    for whole runs (a ring of 20, swaps of 50 and 100: the sweep of 630 went from
//!    92.1 % to 94.9 %). A stuck robot makes little way against the robots around it,
//!    so the tracking error the margin is for matters little, and the safety layer
//!    still keeps the clearance.
//!
//! The [`super::safety`] layer still limits the linear speed afterwards.

use super::angle::wrap;
use super::connectivity::{self, NeededLink};
use super::gains::Gains;
use super::orca::{self, Line, Other};
use super::types::{Facing, Obstacle, ObstacleKind, Pose};
use nalgebra::Vector2;

/// How fast the heading turns towards the velocity being tracked, per second of
/// heading error: 2 rad/s at one radian off.
pub const TRACK_TURN_RATE_PER_S: f64 = 2.0;
/// How long a robot may avoid at under `κ` before it counts as stuck, s.
pub const STUCK_AFTER_S: f64 = 3.0;
/// How far a stuck robot turns its wish to the right, rad (60 degrees).
pub const RIGHT_TURN_RAD: f64 = 60.0 * std::f64::consts::PI / 180.0;

/// What avoidance remembers between ticks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AvoidanceState {
    /// Whether the robot avoided on the last tick.
    pub avoiding: bool,
    /// Since when it has avoided at under `κ`, s, if it has.
    pub slow_since_s: Option<f64>,
}

/// The half-planes avoidance chooses within, for a robot at `me` moving at
/// `velocity_mps`, and how many of them come first as hard ones: the links it must
/// keep ([`super::connectivity`]) and the static obstacles within the sensing radius,
/// then the other robots within it (ORCA, [`super::orca`]), kept `2 · (body + margin)`
/// apart, or only the safety layer's `2 · body + margin` when the robot is `stuck`.
#[allow(clippy::too_many_arguments)]
pub fn lines(
    me: &Pose,
    velocity_mps: Vector2<f64>,
    obstacles: &[Obstacle],
    needed: &[NeededLink],
    gains: &Gains,
    period_s: f64,
    stuck: bool,
) -> (Vec<Line>, usize) {
    let spacing_m = gains.body_radius_m + gains.safety_margin_m;
    let robot_radius_m = if stuck {
        // The safety layer's clearance: stuck, the robot squeezes through.
        2.0 * gains.body_radius_m + gains.safety_margin_m
    } else {
        2.0 * spacing_m
    };
    let near = |o: &&Obstacle| (o.centre_m - me.position_m).norm() - o.radius_m <= gains.sensing_radius_m;
    let orca_line = |o: &Obstacle| {
        let (combined_radius_m, share) = match o.kind {
            ObstacleKind::Robot => (robot_radius_m, 0.5),
            ObstacleKind::Static => (spacing_m + gains.safety_margin_m + o.radius_m, 1.0),
        };
        orca::line(
            velocity_mps,
            &Other {
                relative_position_m: o.centre_m - me.position_m,
                velocity_mps: o.velocity_mps,
                combined_radius_m,
                share,
            },
            gains.avoidance_horizon_s,
            period_s,
        )
    };
    // At most one line per link and one per obstacle: allocated once.
    let mut lines: Vec<Line> = Vec::with_capacity(needed.len() + obstacles.len());
    lines.extend(connectivity::lines(needed));
    lines.extend(
        obstacles
            .iter()
            .filter(|o| o.kind == ObstacleKind::Static)
            .filter(near)
            .map(orca_line),
    );
    let hard = lines.len();
    lines.extend(
        obstacles
            .iter()
            .filter(|o| o.kind == ObstacleKind::Robot)
            .filter(near)
            .map(orca_line),
    );
    (lines, hard)
}

/// The unicycle command that tracks the world velocity `u_mps`: `(v, w)`.
pub fn track(me: &Pose, u_mps: Vector2<f64>) -> (f64, f64) {
    let speed = u_mps.norm();
    if speed < 1e-9 {
        return (0.0, 0.0);
    }
    let error = wrap(u_mps.y.atan2(u_mps.x) - me.heading_rad);
    ((speed * error.cos()).max(0.0), TRACK_TURN_RATE_PER_S * error)
}

/// Whether an obstacle ahead of `me` along the unit `ahead` does not go its way: it
/// stands, moves along `ahead` at no more than `κ` (it comes towards the robot, or
/// crosses its way), or said it was avoiding itself. Only such a meeting is a deadlock
/// that giving way to the right breaks.
fn meets_head_on(me: &Pose, ahead: Vector2<f64>, obstacles: &[Obstacle], gains: &Gains) -> bool {
    obstacles.iter().any(|o| {
        (o.centre_m - me.position_m).dot(&ahead) > 0.0 && (o.avoiding || o.velocity_mps.dot(&ahead) <= gains.kappa_mps)
    })
}

/// What the robot should do about the obstacles around it on this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// The formation command is safe: keep it.
    Keep,
    /// Track this world velocity instead, m/s.
    Avoid(Vector2<f64>),
}

/// Decides between the formation command, driving at `command_speed_mps` along the
/// heading, and avoidance, for a robot with its `needed` links
/// ([`connectivity::needed_links`]) among `obstacles`; `wish_mps`
/// is where the formation wants the robot and `drift_mps` the fleet's drift (world
/// velocities), `speed_mps` its speed now, `max_speed_mps` the fastest it may go.
#[allow(clippy::too_many_arguments)]
pub fn decide(
    me: &Facing,
    needed: &[NeededLink],
    speed_mps: f64,
    command_speed_mps: f64,
    wish_mps: Vector2<f64>,
    drift_mps: Vector2<f64>,
    max_speed_mps: f64,
    obstacles: &[Obstacle],
    state: &mut AvoidanceState,
    gains: &Gains,
    t_s: f64,
    period_s: f64,
) -> Decision {
    if obstacles.is_empty() && gains.link_range_m.is_none() {
        // No line to keep to: nothing to avoid and no link to hold.
        *state = AvoidanceState::default();
        return Decision::Keep;
    }
    let (heading, me) = (me.heading_unit, &me.pose);
    let stuck = state.slow_since_s.is_some_and(|since| t_s - since >= STUCK_AFTER_S);
    let (lines, hard) = lines(me, heading * speed_mps, obstacles, needed, gains, period_s, stuck);
    let tolerance_mps = if state.avoiding {
        -gains.kappa_mps
    } else {
        gains.kappa_mps
    };
    let command_mps = heading * command_speed_mps;
    if lines.iter().all(|l| orca::allows(l, command_mps, tolerance_mps)) {
        *state = AvoidanceState::default();
        return Decision::Keep;
    }
    let wish = if stuck && meets_head_on(me, wish_mps.try_normalize(1e-9).unwrap_or(heading), obstacles, gains) {
        let (s, c) = (-RIGHT_TURN_RAD).sin_cos();
        Vector2::new(c * wish_mps.x - s * wish_mps.y, s * wish_mps.x + c * wish_mps.y)
    } else {
        wish_mps
    };
    let u = orca::solve(&lines, hard, max_speed_mps, wish);
    let u = if u.x.is_finite() && u.y.is_finite() {
        u
    } else {
        Vector2::zeros()
    };
    // Away from its slot (beyond the regulation radius, where the formation wishes more
    // than the drift), being carried along with a drifting fleet is no progress: slow is
    // then measured against the drift.
    let away = (wish_mps - drift_mps).norm() > gains.k_x * gains.regulation_radius_m();
    let slow = (if away { u - drift_mps } else { u }).norm() < gains.kappa_mps;
    state.avoiding = true;
    // Once stuck, the robot keeps giving way to its right until it stops avoiding.
    state.slow_since_s = match (stuck, slow, state.slow_since_s) {
        (true, _, since) => since,
        (false, false, _) => None,
        (false, true, None) => Some(t_s),
        (false, true, since) => since,
    };
    Decision::Avoid(u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Neighbour;

    fn decide_now(
        me: &Pose,
        command: f64,
        wish: Vector2<f64>,
        obstacles: &[Obstacle],
        state: &mut AvoidanceState,
    ) -> Decision {
        decide(
            &Facing::new(*me),
            &[],
            command,
            command,
            wish,
            Vector2::zeros(),
            0.5,
            obstacles,
            state,
            &Gains::default(),
            0.0,
            0.1,
        )
    }

    #[test]
    fn a_clear_way_keeps_the_formation_command() {
        let me = Pose::new(0.0, 0.0, 0.0);
        let far = [Obstacle::robot(Vector2::new(5.0, 0.0), Vector2::zeros())];
        let beside = [Obstacle::robot(Vector2::new(0.0, 0.8), Vector2::new(0.3, 0.0))];
        let mut s = AvoidanceState::default();
        assert_eq!(
            decide_now(&me, 0.3, Vector2::new(0.3, 0.0), &far, &mut s),
            Decision::Keep
        );
        assert_eq!(
            decide_now(&me, 0.3, Vector2::new(0.3, 0.0), &beside, &mut s),
            Decision::Keep,
            "in file"
        );
        assert!(!s.avoiding);
    }

    #[test]
    fn a_robot_coming_at_it_makes_it_avoid_and_the_latch_holds() {
        let me = Pose::new(0.0, 0.0, 0.0);
        let oncoming = [Obstacle::robot(Vector2::new(1.2, 0.0), Vector2::new(-0.3, 0.0))];
        let mut s = AvoidanceState::default();
        let Decision::Avoid(u) = decide_now(&me, 0.3, Vector2::new(0.3, 0.0), &oncoming, &mut s) else {
            panic!("must avoid")
        };
        assert!(u.y.abs() > 0.01, "swerves: {u}");
        assert!(s.avoiding);
    }

    #[test]
    fn a_stuck_robot_squeezes_through_a_gap_the_margin_closes() {
        // Two robots at rest 0.82 m apart, the robot before the gap between them
        // driving at it: 0.41 m from each at its narrowest, less than the avoidance's
        // 0.44 m and more than the safety layer's 0.39 m.
        let me = Pose::new(-0.3, 0.0, 0.0);
        let pair = [0.41, -0.41].map(|y| Obstacle::robot(Vector2::new(0.0, y), Vector2::zeros()));
        let through = Vector2::new(0.2, 0.0);
        let keeps_to_all = |stuck: bool| {
            let (lines, _) = lines(&me, through, &pair, &[], &Gains::default(), 0.1, stuck);
            lines.iter().all(|l| orca::allows(l, through, 0.0))
        };
        assert!(!keeps_to_all(false), "the avoidance's margin closes the gap");
        assert!(keeps_to_all(true), "stuck, the robot may pass");
    }

    #[test]
    fn tracking_turns_towards_the_velocity_and_in_place_for_one_behind() {
        let me = Pose::new(0.0, 0.0, 0.0);
        let (v, w) = track(&me, Vector2::new(0.2, 0.2));
        assert!(v > 0.0 && w > 0.0);
        let (v, w) = track(&me, Vector2::new(-0.2, -0.05));
        assert_eq!(v, 0.0, "no driving backwards");
        assert!(w < 0.0, "turns the short way round: {w}");
        assert_eq!(track(&me, Vector2::zeros()), (0.0, 0.0));
    }

    #[test]
    fn carried_along_by_a_drifting_fleet_away_from_its_slot_is_slow() {
        let me = Facing::new(Pose::new(0.0, 0.0, 0.0));
        let drift = Vector2::new(0.1, 0.0);
        // Hemmed in by robots that drive on with the fleet: beside it on both sides and
        // ahead.
        let around = [(0.0, 0.45), (0.0, -0.45), (0.45, 0.0)].map(|(x, y)| Obstacle::robot(Vector2::new(x, y), drift));
        let g = Gains::default();
        let slow_since = |wish: Vector2<f64>| {
            let mut s = AvoidanceState::default();
            let d = decide(&me, &[], 0.1, 0.3, wish, drift, 0.5, &around, &mut s, &g, 0.0, 0.1);
            let Decision::Avoid(u) = d else {
                panic!("must avoid: {d:?}")
            };
            assert!((u - drift).norm() < g.kappa_mps, "it can only go with the fleet: {u}");
            s.slow_since_s
        };
        assert_eq!(
            slow_since(drift + Vector2::new(0.0, 3.0) * g.k_x),
            Some(0.0),
            "3 m from its slot"
        );
        assert_eq!(
            slow_since(drift + Vector2::new(0.0, 0.3) * g.k_x),
            None,
            "0.3 m from it"
        );
    }

    #[test]
    fn a_robot_stuck_long_enough_turns_its_wish_right() {
        let me = Facing::new(Pose::new(0.0, 0.0, 0.0));
        let wall = [Obstacle::circle(Vector2::new(0.9, 0.0), 0.3)];
        let g = Gains::default();
        let mut s = AvoidanceState {
            avoiding: true,
            slow_since_s: Some(0.0),
        };
        let wish = Vector2::new(0.3, 0.0);
        for tick in 0..20 {
            let t_s = STUCK_AFTER_S + 0.1 * tick as f64;
            let Decision::Avoid(u) = decide(
                &me,
                &[],
                0.0,
                0.3,
                wish,
                Vector2::zeros(),
                0.5,
                &wall,
                &mut s,
                &g,
                t_s,
                0.1,
            ) else {
                panic!("must avoid")
            };
            assert!(u.y < 0.0, "to the right, tick {tick}: {u}");
            assert_eq!(s.slow_since_s, Some(0.0), "it stays stuck while it avoids");
        }
    }

    #[test]
    fn a_stuck_robot_behind_robots_going_its_way_keeps_its_wish_straight() {
        // A robot ahead on the robot's way: driving off along it (a formed fleet with
        // the robot's slot beyond), there is no one to give way to; coming at it, or
        // avoiding too (two robots holding each other off), the robot gives way to its
        // right.
        let me = Facing::new(Pose::new(0.0, 0.0, 0.0));
        let g = Gains::default();
        let ahead = |vx: f64| [Obstacle::robot(Vector2::new(0.8, 0.0), Vector2::new(vx, 0.0))];
        let wish = Vector2::new(0.5, 0.0);
        let sideways = |obstacles: &[Obstacle]| {
            let mut s = AvoidanceState {
                avoiding: true,
                slow_since_s: Some(0.0),
            };
            let d = decide(
                &me,
                &[],
                0.2,
                0.5,
                wish,
                Vector2::zeros(),
                0.5,
                obstacles,
                &mut s,
                &g,
                STUCK_AFTER_S,
                0.1,
            );
            match d {
                Decision::Avoid(u) => u.y,
                Decision::Keep => 0.0,
            }
        };
        let (going, coming) = (sideways(&ahead(0.3)), sideways(&ahead(-0.3)));
        let going_but_avoiding = sideways(&ahead(0.3).map(|o| o.said_avoiding(true)));
        assert!(going.abs() < 1e-9, "straight between them");
        assert!(coming < -0.2, "coming at it: to the right, {coming}");
        assert!(
            going_but_avoiding < -0.2,
            "going its way but stuck itself: to the right, {going_but_avoiding}"
        );
    }

    #[test]
    fn an_absurd_obstacle_velocity_gives_a_finite_answer() {
        let me = Pose::new(0.0, 0.0, 0.0);
        let wild = [Obstacle::robot(Vector2::new(1.0, 0.0), Vector2::new(-1e200, 1e200))];
        let mut s = AvoidanceState::default();
        if let Decision::Avoid(u) = decide_now(&me, 0.3, Vector2::new(0.3, 0.0), &wild, &mut s) {
            assert!(u.x.is_finite() && u.y.is_finite(), "{u}");
        }
    }

    #[test]
    fn a_plan_at_a_needed_link_leaves_the_unicycle_a_heading_error() {
        // The only neighbour 2.9 m behind along -x, at range - margin: the link may not
        // open. The robot heads 10 deg outward of square to it; the formation wants it
        // along the square.
        let g = Gains {
            link_range_m: Some(3.0),
            ..Gains::default()
        };
        let link = [Neighbour::new(Pose::new(-2.9, 0.0, 0.0), Vector2::zeros())];
        let me = Pose::new(0.0, 0.0, (80.0f64).to_radians());
        let wish = Vector2::new(0.0, 0.5);
        let mut s = AvoidanceState::default();
        let links = connectivity::Links::new(99, me.position_m, 0.0, &link, &[], &g, 0.1);
        let d = decide(
            &Facing::new(me),
            &connectivity::needed_links(me.position_m, Vector2::zeros(), &links, &g, 0.1),
            0.3,
            0.3,
            wish,
            Vector2::zeros(),
            0.5,
            &[],
            &mut s,
            &g,
            0.0,
            0.1,
        );
        let Decision::Avoid(u) = d else {
            panic!("must avoid: {d:?}")
        };
        assert!(
            u.x <= -connectivity::PLAN_MARGIN_MPS + 1e-9,
            "plans to close the link: {u}"
        );
        // Tracking it 1 deg off, outward, the link limit still lets the robot move (a
        // plan on the boundary itself stopped it there).
        let heading = u.y.atan2(u.x) - (1.0f64).to_radians();
        let tracking = Pose::new(0.0, 0.0, heading);
        let links = connectivity::Links::new(99, tracking.position_m, 0.0, &link, &[], &g, 0.1);
        let needed = connectivity::needed_links(tracking.position_m, Vector2::zeros(), &links, &g, 0.1);
        let v = connectivity::limit_speed(&Facing::new(tracking), u.norm(), 0.0, &needed, &g, 0.1);
        assert!(v > 0.4, "{v}");
    }
}
