//! One robot's command: heading reference, fleet extent, feed-forward, formation
//! reference, regulation, avoidance, and the safety and link limits, in that order.

use super::angle::wrap;
use super::avoidance::{self, Decision};
use super::connectivity::{self, Links, NeededLink};
use super::consensus::virtual_position;
use super::feed_forward::{self, BumpStart, Progress};
use super::formation_reference;
use super::gains::Gains;
use super::heading_reference;
use super::lineage::{Claim, Source};
use super::regulation::{pose_error, regulate};
use super::safety::limit_speed;
use super::spread;
use super::state::LawState;
use super::types::{Command, Facing, Mode, Neighbour, Objective, Obstacle, Pose};
use super::way_round::{self, WayRoundNews};
use nalgebra::Vector2;
use std::sync::Arc;

/// Everything the law reads on one tick.
#[derive(Debug, Clone, Copy)]
pub struct LawInput<'a> {
    /// The robot's pose, world frame, with its heading's unit vector (worked out once
    /// by the caller, which needs it too: for its own speed checks and the state it
    /// sends, as a neighbour's comes worked out by its sender).
    pub facing: Facing,
    /// The robot's formation offset `o_i`, m, world frame.
    pub offset_m: Vector2<f64>,
    /// The robot's tag ([`heading_reference::tag_of`] of its id): its tie-breaker
    /// weight and the origin its fleet extent names.
    pub tag: u32,
    /// The graph neighbours `N_i` with their offsets, speeds and shared state.
    pub neighbours: &'a [Neighbour],
    /// What each of `neighbours` said of the links a way round frees
    /// ([`super::way_round`]), in the same order (`None`: it said nothing; a shorter
    /// slice leaves the rest saying nothing). Shared by every robot that heard the
    /// same state.
    pub way_round: &'a [Option<Arc<WayRoundNews>>],
    /// Peers that were neighbours until their states stopped coming, within
    /// [`Gains::link_memory_s`]: only the links to keep read them
    /// ([`super::connectivity`]).
    pub lately: &'a [Neighbour],
    /// Every robot heard and every static obstacle (any order).
    pub obstacles: &'a [Obstacle],
    /// Formation or heading-only consensus.
    pub objective: Objective,
    /// The robot's linear speed now (its last command), m/s.
    pub speed_mps: f64,
    /// Time now, s, on the clock that drives the bump.
    pub t_s: f64,
    /// Control period `T`, s: how long this command will be held.
    pub period_s: f64,
    /// A neighbour whose link is kept whatever else the links to keep say
    /// ([`Links::held`]): the robot trading slots with this one.
    pub held: Option<u32>,
    /// Where to head instead of straight at the slot while approaching it, world frame,
    /// m: the neighbour one hop nearer, along the fleet, to the robots holding the two
    /// slots nearest this robot's (the node's routes, `mesh_node::route`; `None`:
    /// straight at the slot).
    pub route_m: Option<Vector2<f64>>,
}

/// The command for one tick. `state` is this robot's memory between ticks (the bump
/// timer, the avoidance latch, the heading and formation references, the fleet extent),
/// updated here.
///
/// - Both objectives first move the heading reference towards the neighbours'
///   ([`heading_reference`]); `θ_id` is its argument.
/// - Heading objective (Remark 3.3): `v = 0`, `w = k_θ wrap(θ_id − θ_i)`.
/// - Formation objective: regulate (30) to the slot around the formation reference
///   with heading `θ_id`, or track the avoidance velocity ([`avoidance`]).
/// - No neighbours: under the formation objective, for [`Gains::alone_drift_s`] after
///   the last one the robot drives on as if its own pose were the reference (the
///   consensus term is zero); then it holds (`v = w = 0`), unless an obstacle demands
///   avoidance. Under the heading objective it holds at once.
/// - Non-finite pose, offset or time, or a control period that is not positive: hold.
///   The caller keeps non-finite neighbour and obstacle data out.
///
/// The linear speed then passes the [`super::safety`] layer.
pub fn command(input: &LawInput<'_>, state: &mut LawState, gains: &Gains) -> Command {
    let me = &input.facing.pose;
    let offset_finite = input.offset_m.x.is_finite() && input.offset_m.y.is_finite();
    let period_ok = input.period_s.is_finite() && input.period_s > 0.0;
    if !(me.is_finite() && offset_finite && input.t_s.is_finite() && period_ok) {
        return Command::still(Mode::Hold);
    }
    let mut claim = state.heading_claim.unwrap_or_else(|| Claim::fresh(input.tag));
    let own_reference = match claim.step(
        input.neighbours.iter().map(|n| n.heading_lineage),
        input.period_s,
        gains.reference_settle_s,
    ) {
        Source::Neighbour(k) => input.neighbours[k].heading_reference,
        Source::Own => state.heading_reference.unwrap_or_else(|| {
            heading_reference::initial(me.heading_rad, heading_reference::tie_break_weight(input.tag))
        }),
    };
    let reference = heading_reference::update(
        own_reference,
        input
            .neighbours
            .iter()
            .filter(|n| claim.mixes_with(n.heading_lineage))
            .map(|n| n.heading_reference),
        gains.reference_mix,
    );
    state.heading_reference = Some(reference);
    state.heading_claim = Some(claim);
    match input.objective {
        Objective::Heading => {
            state.avoidance = avoidance::AvoidanceState::default();
            state.extent = None;
            if input.neighbours.is_empty() {
                return Command::still(Mode::Hold);
            }
            let heading_rad = heading_reference::heading_rad(reference, me.heading_rad);
            Command {
                v_mps: 0.0,
                w_radps: gains.k_theta * wrap(heading_rad - me.heading_rad),
                mode: Mode::Heading,
            }
        }
        Objective::Formation => formation(input, reference, state, gains),
    }
}

/// The formation objective, towards the heading of the heading reference `reference`.
fn formation(input: &LawInput<'_>, reference: Vector2<f64>, state: &mut LawState, gains: &Gains) -> Command {
    let (me, facing) = (&input.facing.pose, input.facing);
    let heading_unit = heading_reference::heading_unit(reference, me.heading_rad);
    let virtual_me = Pose {
        position_m: virtual_position(me.position_m, input.offset_m),
        ..*me
    };
    let estimate = spread::update(
        input.tag,
        virtual_me.position_m,
        state.extent.as_ref(),
        state.drift_mps() * input.period_s,
        input.neighbours,
        gains.formed_window_hops,
    );
    state.extent = Some(estimate);
    // How far this robot is from its slot, by the reference of its last tick.
    let own_error_m = way_round::slot_error_m(virtual_me.position_m, state.formation_reference.map(|r| r.point_m));
    // The links to keep on a radio of limited range, worked out once for the tick.
    let links = Links::new(
        input.tag,
        me.position_m,
        own_error_m,
        input.neighbours,
        input.lately,
        gains,
        input.period_s,
    )
    .witnesses_not_freed(input.way_round);
    state
        .way_round
        .update(input.tag, &links, input.way_round, gains, input.t_s);
    let links = links.released(state.way_round.released()).held(input.held);
    let extent = estimate.extent;
    // How old the news of the fleet's farthest robots is: a hop a tick.
    let news_age_s = f64::from(extent.hops()) * input.period_s;
    let window_age_s = f64::from(gains.formed_window_hops) * input.period_s;
    // Alone for a moment (a switching graph, a lost state): the consensus term is
    // zero and the robot drives on with the fleet's feed-forward; alone for longer, it
    // holds.
    if input.neighbours.is_empty() {
        state.last_alone_s = Some(input.t_s);
    } else {
        state.last_neighbour_s = Some(input.t_s);
    }
    let drifting = state
        .last_neighbour_s
        .is_some_and(|heard_s| input.t_s - heard_s <= gains.alone_drift_s);
    let progress = (!input.neighbours.is_empty()).then(|| Progress {
        spread_m: extent.spread_m(),
        speed_gap_mps: input
            .neighbours
            .iter()
            .map(|n| (n.commanded_speed_mps - n.own_speed_when_heard_mps).abs())
            .fold(0.0, f64::max),
        tag: input.tag,
        news_age_s: feed_forward::news_age_s(news_age_s, state.last_alone_s.map(|s| input.t_s - s), window_age_s),
        window_age_s,
    });
    let peak_mps = gains.peak_feed_forward_mps();
    let v_d = state
        .feed_forward
        .speed_mps(progress, neighbour_starts(input.neighbours), input.t_s, peak_mps, gains);
    let drift_mps = heading_unit * v_d;
    let target = if input.neighbours.is_empty() && !drifting {
        // Holding: the robot waits, and its reference drives on at its last drift, where
        // the fleet it lost is taken to be (so that, back, it is not the one behind).
        if let Some(r) = state.formation_reference.as_mut() {
            *r = r.carried(input.t_s, drift_mps);
        }
        None
    } else {
        // A neighbour's reference carried over its state's age at this robot's drift;
        // one without a reference counts with its virtual position.
        let carried = |n: &Neighbour| {
            n.formation_reference_m
                .map_or(virtual_position(n.pose.position_m, n.offset_m), |c| {
                    c + drift_mps * n.age_s
                })
        };
        let mut claim = state
            .formation_claim
            .unwrap_or_else(|| Claim::fresh_formation(input.tag));
        let own = match claim.step(
            input.neighbours.iter().map(|n| n.formation_lineage),
            input.period_s,
            gains.reference_settle_s,
        ) {
            Source::Neighbour(k) => Some(formation_reference::FormationReference {
                point_m: carried(&input.neighbours[k]),
                t_s: input.t_s,
                drift_mps,
            }),
            Source::Own => state.formation_reference,
        };
        let r = formation_reference::update(
            own,
            virtual_me.position_m,
            input
                .neighbours
                .iter()
                .filter(|n| claim.mixes_with(n.formation_lineage))
                .map(carried),
            gains.reference_mix,
            input.t_s,
            drift_mps,
        );
        // The origin of the lineage centres the reference on the fleet's box of virtual
        // positions once it has held it settled for twice the age of its news of the
        // fleet's farthest robots; the centred lineage then floods the fleet
        // ([`super::lineage`]).
        let r = if !claim.lineage.is_centred()
            && claim.lineage.origin() == input.tag
            && claim.lineage.is_settled()
            && claim.held_s >= gains.reference_settle_s + 2.0 * news_age_s
        {
            claim.centre();
            formation_reference::FormationReference {
                point_m: virtual_me.position_m + extent.centre_from_me_m(),
                ..r
            }
        } else {
            r
        };
        state.formation_reference = Some(r);
        state.formation_claim = Some(claim);
        Some(r.point_m)
    };
    let attractive_m = target.map_or(Vector2::zeros(), |p| p - virtual_me.position_m);

    let wish_mps = target.map_or(Vector2::zeros(), |_| drift_mps + attractive_m * gains.k_x);
    // The drift of the reference as it stands (zero if the robot never had one).
    let reference_drift_mps = state.drift_mps();
    let max_speed_mps = peak_mps.max(wish_mps.norm().min(2.0 * peak_mps));
    // Far from its slot the robot drives straight at it; near it, (30) regulates. The
    // two thresholds are apart so that the switch does not chatter.
    let distance_m = attractive_m.norm();
    state.approaching = target.is_some()
        && distance_m
            > if state.approaching {
                gains.regulation_radius_m()
            } else {
                gains.approach_m
            };
    // Routed, the robot heads for the neighbour on its way as fast as for the slot.
    let wish_mps = match input.route_m.and_then(|r| (r - me.position_m).try_normalize(1e-9)) {
        Some(way) if state.approaching => drift_mps + way * (distance_m * gains.k_x),
        _ => wish_mps,
    };
    let formation_command = target.map(|p| {
        if state.approaching {
            avoidance::track(me, wish_mps.cap_magnitude(max_speed_mps))
        } else {
            // The heading's angle only here: near the slot (30) regulates to it.
            let heading_rad = heading_reference::heading_rad(reference, me.heading_rad);
            let virtual_facing = Facing {
                pose: virtual_me,
                ..facing
            };
            regulate(&pose_error(&virtual_facing, p, heading_rad), v_d, gains)
        }
    });
    // The links the robot must keep, worked out once for avoidance and the speed limit.
    let needed = connectivity::needed_links(me.position_m, reference_drift_mps, &links, gains, input.period_s);
    let decision = avoidance::decide(
        &facing,
        &needed,
        input.speed_mps,
        formation_command.map_or(0.0, |(v, _)| v),
        wish_mps,
        reference_drift_mps,
        max_speed_mps,
        input.obstacles,
        &mut state.avoidance,
        gains,
        input.t_s,
        input.period_s,
    );
    let ((v, w_radps), mode) = match (decision, formation_command) {
        (Decision::Avoid(u), _) => (avoidance::track(me, u), Mode::Avoid),
        (Decision::Keep, Some(command)) => (command, Mode::Formation),
        (Decision::Keep, None) => return Command::still(Mode::Hold),
    };
    let v_mps = speed_limit(&facing, v, w_radps, input, &needed, gains);
    Command { v_mps, w_radps, mode }
}

/// The neighbours' bump starts, of those that say where their bump is.
fn neighbour_starts(neighbours: &[Neighbour]) -> impl Iterator<Item = BumpStart> + '_ {
    neighbours.iter().filter_map(|n| {
        n.bump_started_s.map(|start_s| BumpStart {
            start_s,
            origin: n.bump_origin,
        })
    })
}

/// `v_mps` limited by the [`super::safety`] layer for `input`'s obstacles and by
/// [`connectivity`] for its `needed` links: what the robot may drive at with `w_radps`.
fn speed_limit(
    me: &Facing,
    v_mps: f64,
    w_radps: f64,
    input: &LawInput<'_>,
    needed: &[NeededLink],
    gains: &Gains,
) -> f64 {
    let safe_mps = limit_speed(me, v_mps, w_radps, input.obstacles, gains, input.period_s);
    connectivity::limit_speed(me, safe_mps, w_radps, needed, gains, input.period_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    fn neighbour(x: f64, y: f64, heading_rad: f64) -> Neighbour {
        Neighbour {
            tag: 1,
            ..Neighbour::new(Pose::new(x, y, heading_rad), Vector2::zeros())
        }
    }

    fn input<'a>(
        pose: Pose,
        neighbours: &'a [Neighbour],
        obstacles: &'a [Obstacle],
        objective: Objective,
    ) -> LawInput<'a> {
        LawInput {
            facing: Facing::new(pose),
            offset_m: Vector2::zeros(),
            tag: 0,
            neighbours,
            way_round: &[],
            lately: &[],
            obstacles,
            objective,
            speed_mps: 0.0,
            t_s: 0.0,
            period_s: 0.1,
            held: None,
            route_m: None,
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
    fn holding_its_reference_drives_on_at_its_last_drift() {
        let g = Gains::default();
        let mut state = LawState::default();
        let ns = [neighbour(3.0, 0.0, 0.0)];
        command(
            &input(Pose::new(0.0, 0.0, 0.0), &ns, &[], Objective::Formation),
            &mut state,
            &g,
        );
        let with = state.formation_reference.expect("a reference with a neighbour");
        assert!(with.drift_mps.norm() > 0.0);
        // Alone past `alone_drift_s`: the robot holds, its reference goes on where the
        // fleet it lost is taken to be.
        let t_s = g.alone_drift_s + 1.0;
        let alone = LawInput {
            t_s,
            ..input(Pose::new(0.0, 0.0, 0.0), &[], &[], Objective::Formation)
        };
        command(&alone, &mut state, &g);
        let held = state.formation_reference.unwrap();
        assert!((held.drift_mps - with.drift_mps).norm() < 1e-12, "{held:?} vs {with:?}");
        assert!((held.at(t_s) - with.at(t_s)).norm() < 1e-9, "{held:?} vs {with:?}");
    }

    #[test]
    fn routed_while_approaching_its_slot_it_heads_for_the_route_point_instead() {
        let g = Gains::default();
        // Its slot lies ahead along +x, metres away: it approaches it.
        let ns = [neighbour(6.0, 0.0, 0.0)];
        let turn = |route_m| {
            let i = LawInput {
                route_m,
                ..input(Pose::new(0.0, 0.0, 0.0), &ns, &[], Objective::Formation)
            };
            command(&i, &mut LawState::default(), &g).w_radps
        };
        assert!(turn(None).abs() < 1e-9, "straight at the slot: {}", turn(None));
        assert!(
            turn(Some(Vector2::new(0.0, 5.0))) > 0.5,
            "a route to its left turns it left"
        );
        assert!(turn(Some(Vector2::new(0.0, -5.0))) < -0.5, "and to its right, right");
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
        // Tag 0 weighs 1: the reference moves half way, to 180 degrees.
        assert!(
            (c.w_radps - g.k_theta * 10f64.to_radians()).abs() < 1e-9,
            "{}",
            c.w_radps
        );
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
    fn far_from_its_slot_a_robot_turns_to_it_and_drives_at_it() {
        let g = Gains::default();
        // The neighbour's reference, of a lower lineage, is taken over: the robot's slot
        // is at `slot`.
        let at = |slot: Vector2<f64>| Neighbour {
            formation_reference_m: Some(slot),
            formation_lineage: Some(crate::lineage::Lineage::fresh(1)),
            ..neighbour(0.0, 0.5, 0.0)
        };
        let step = |heading_rad: f64, ns: &[Neighbour], state: &mut LawState| {
            let i = LawInput {
                tag: 5,
                ..input(Pose::new(0.0, 0.0, heading_rad), ns, &[], Objective::Formation)
            };
            command(&i, state, &g)
        };
        let behind = [at(Vector2::new(-20.0, 0.0))];
        let mut s = LawState::default();
        let c = step(0.0, &behind, &mut s);
        assert!(s.approaching);
        assert_eq!(c.v_mps, 0.0, "facing away, it turns in place");
        assert!(c.w_radps.abs() > 1.0, "{c:?}");
        let c = step(std::f64::consts::PI, &behind, &mut s);
        assert!(
            c.v_mps > 0.3 && c.w_radps.abs() < 1e-6,
            "facing it, straight at it: {c:?}"
        );
        // Between half of `approach_m` and all of it, the robot keeps what it did.
        let after = |approaching: bool, slot_x_m: f64| {
            let mut s = LawState {
                approaching,
                ..LawState::default()
            };
            step(std::f64::consts::PI, &[at(Vector2::new(slot_x_m, 0.0))], &mut s);
            s.approaching
        };
        assert!(after(true, -0.8), "still approaching at 0.8 m");
        assert!(!after(false, -0.8), "still regulating at 0.8 m");
        assert!(!after(true, -0.4), "regulating again within half of approach_m");
        assert!(after(false, -1.2), "approaching beyond approach_m");
    }

    #[test]
    fn the_origin_centres_the_reference_on_the_fleet_once_it_has_heard_it() {
        use crate::lineage::Lineage;
        use crate::spread::{Extent, Extreme};
        let g = Gains::default();
        // The neighbour 1 m along +x relays a robot 8 m beyond it, 2 hops from it: the
        // fleet's virtual positions span 0 to 9 m along x, and the news of the far end
        // is 3 hops old here.
        let itself = Extreme {
            ahead_m: 0.0,
            hops: 0,
            origin: 1,
        };
        let beyond = Extreme {
            ahead_m: 8.0,
            hops: 2,
            origin: 7,
        };
        let ns = [Neighbour {
            extent: Some(Extent([beyond, itself, itself, itself])),
            formation_lineage: Some(Lineage::fresh_formation(1)),
            ..neighbour(1.0, 0.0, 0.0)
        }];
        let mut s = LawState::default();
        let centred_at_s = (0..100).map(|k| f64::from(k) * 0.1).find(|&t_s| {
            let i = LawInput {
                t_s,
                ..input(Pose::new(0.0, 0.0, 0.0), &ns, &[], Objective::Formation)
            };
            command(&i, &mut s, &g);
            s.formation_claim.is_some_and(|c| c.lineage.is_centred())
        });
        // Settled after 2 s, then twice the news's 0.3 s; the tick's 0.1 s is the
        // first held.
        let centred_at_s = centred_at_s.expect("the lowest tag centres its reference");
        assert!((centred_at_s - 2.5).abs() < 0.15, "{centred_at_s}");
        let r = s.formation_reference.expect("a reference");
        assert!((r.point_m - Vector2::new(4.5, 0.0)).norm() < 1e-9, "{}", r.point_m);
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
