//! Properties of the pure law that must hold for any input.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::control::avoidance::AvoidanceState;
use mesh_node::control::lineage::Lineage;
use mesh_node::control::{
    Command, DriveLimits, Extent, Facing, Gains, LawInput, LawState, Mode, Neighbour, Objective, Obstacle, Pose,
    command, wheels::WheelSpeeds,
};
use nalgebra::Vector2;
use proptest::prelude::*;

const SPAN_M: f64 = 50.0;

fn pose() -> impl Strategy<Value = Pose> {
    (-SPAN_M..SPAN_M, -SPAN_M..SPAN_M, -10.0..10.0f64).prop_map(|(x, y, h)| Pose::new(x, y, h))
}

fn neighbour() -> impl Strategy<Value = Neighbour> {
    (
        pose(),
        (-5.0..5.0f64, -5.0..5.0f64),
        (-1.0..1.0f64, -1.0..1.0f64),
        proptest::option::of(-10.0..10.0f64),
        (any::<u32>(), (-2.0..2.0f64, -2.0..2.0f64)),
    )
        .prop_map(
            |(pose, (ox, oy), (v, own), bump_started_s, (tag, (zx, zy)))| Neighbour {
                pose,
                stopped_position_m: pose.position_m,
                offset_m: Vector2::new(ox, oy),
                commanded_speed_mps: v,
                own_speed_when_heard_mps: own,
                bump_started_s,
                bump_origin: tag ^ 1,
                tag,
                heading_reference: Vector2::new(zx, zy),
                heading_lineage: Some(Lineage::fresh(tag)),
                extent: Some(Extent::alone(tag)),
                formation_reference_m: Some(Vector2::new(zy, zx)),
                formation_lineage: None,
                age_s: 0.1,
            },
        )
}

fn obstacle() -> impl Strategy<Value = Obstacle> {
    (pose(), -1.0..1.0f64, 0.0..2.0f64, any::<bool>()).prop_map(|(p, v, radius, is_robot)| {
        if is_robot {
            Obstacle::robot_at(&p, v)
        } else {
            Obstacle::circle(p.position_m, radius + 0.01)
        }
    })
}

fn objective() -> impl Strategy<Value = Objective> {
    prop_oneof![Just(Objective::Formation), Just(Objective::Heading)]
}

fn run(
    me: Pose,
    neighbours: &[Neighbour],
    obstacles: &[Obstacle],
    objective: Objective,
    t_s: f64,
    state: &mut LawState,
) -> Command {
    let input = LawInput {
        facing: Facing::new(me),
        offset_m: Vector2::new(0.5, -0.5),
        tag: 3,
        neighbours,
        way_round: &[],
        lately: &[],
        obstacles,
        objective,
        speed_mps: 0.2,
        t_s,
        period_s: 0.1,
        held: None,
        route_m: None,
    };
    command(&input, state, &Gains::default())
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

proptest! {
    #[test]
    fn finite_inputs_give_finite_commands(
        me in pose(),
        neighbours in prop::collection::vec(neighbour(), 0..8),
        obstacles in prop::collection::vec(obstacle(), 0..8),
        objective in objective(),
        t_s in 0.0..1000.0f64,
        latched in any::<bool>(),
    ) {
        let mut state = LawState { avoidance: AvoidanceState { avoiding: latched, slow_since_s: None }, ..LawState::default() };
        let c = run(me, &neighbours, &obstacles, objective, t_s, &mut state);
        prop_assert!(c.v_mps.is_finite() && c.w_radps.is_finite(), "{c:?}");
    }

    #[test]
    fn no_neighbours_and_nothing_around_gives_hold(
        me in pose(),
        objective in objective(),
        t_s in 0.0..1000.0f64,
    ) {
        let c = run(me, &[], &[], objective, t_s, &mut LawState::default());
        prop_assert_eq!(c, Command::still(Mode::Hold));
    }

    #[test]
    fn the_order_of_neighbours_and_obstacles_does_not_change_the_command(
        me in pose(),
        neighbours in prop::collection::vec(neighbour(), 1..8),
        obstacles in prop::collection::vec(obstacle(), 0..8),
        objective in objective(),
        t_s in 0.0..1000.0f64,
        rotate in 0usize..8,
    ) {
        let a = run(me, &neighbours, &obstacles, objective, t_s, &mut LawState::default());
        let mut n2 = neighbours.clone();
        n2.reverse();
        let k = rotate % n2.len();
        n2.rotate_left(k);
        let mut o2 = obstacles.clone();
        o2.reverse();
        let b = run(me, &n2, &o2, objective, t_s, &mut LawState::default());
        prop_assert_eq!(a.mode, b.mode);
        // Sums of floats differ in the last bits with their order; nothing more may.
        prop_assert!(close(a.v_mps, b.v_mps) && close(a.w_radps, b.w_radps), "{a:?} vs {b:?}");
    }

    #[test]
    fn saturation_keeps_curvature_and_the_limit(
        v in -5.0..5.0f64,
        w in -20.0..20.0f64,
        base in 0.1..0.6f64,
        limit in 0.05..1.0f64,
    ) {
        let drive = DriveLimits { wheel_base_m: base, max_wheel_speed_mps: limit, ..DriveLimits::default() };
        let wheels = WheelSpeeds::saturated(v, w, &drive);
        prop_assert!(wheels.left_mps.abs() <= limit * (1.0 + 1e-12));
        prop_assert!(wheels.right_mps.abs() <= limit * (1.0 + 1e-12));
        let (v2, w2) = wheels.to_unicycle(&drive);
        // Same curvature: (v, w) and (v2, w2) are parallel, and scaled down, never up.
        prop_assert!((v * w2 - w * v2).abs() <= 1e-9 * (1.0 + v.abs() * w.abs()));
        prop_assert!(v2.abs() <= v.abs() + 1e-12 && w2.abs() <= w.abs() + 1e-12);
        prop_assert!(v2 * v >= 0.0 && w2 * w >= 0.0, "no sign flips");
        let unsaturated = WheelSpeeds::from_unicycle(v, w, &drive);
        if unsaturated.left_mps.abs() <= limit && unsaturated.right_mps.abs() <= limit {
            prop_assert!(close(v2, v) && close(w2, w), "within limits nothing changes");
        }
    }
}
