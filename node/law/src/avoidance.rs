//! Collision avoidance, (41)-(50): the temporary goal `q_ic` and the switch `γ`.
//!
//! Obstacles are every other robot this node hears of or senses (not only graph
//! neighbours) and the static circles of the environment, within the sensing radius
//! `R`. For a circle, `p_o` is the point of its boundary nearest the robot.
//!
//! ```text
//! p_io = p_i − p_o                              (41), from obstacle to robot
//! θ_io = atan2(−p_io.y, −p_io.x)                (42), bearing of the obstacle
//! θ̃_io = wrap(θ_i − θ_io)                       (43)
//! γ = 1  iff  |θ̃_io| < π/2  and  ‖p_io‖ ≤ min(R, r / sin|θ̃_io|)      (45)
//! ```
//!
//! The geometric part of `γ = 1` means the robot's straight path passes within `r` of an
//! obstacle ahead. The avoidance vector `p_io⊥` is perpendicular to `p_io` (46), on the
//! side of the attractive vector `p_ia` (47) (on the side of the heading when `p_ia` is
//! square to both), of length [`Gains::avoidance_vector_length_m`] `> r`
//! (Assumption 3.2).
//!
//! **Decision (moving obstacles):** (45) treats obstacles as fixed points. Taken
//! literally it switches a robot into avoidance whenever a formation-mate sits ahead
//! within `R` on its line of travel, also when the two drive side by side in formation
//! at the same speed, or stand still at the end: a formation whose slots line up along
//! the common heading could never settle. So an obstacle also has to be *closing*: the
//! robot's intended velocity (the formation command's `v` along its heading) minus the
//! obstacle's velocity, projected on the direction to the obstacle, must exceed `κ`
//! ([`Gains::kappa_mps`], the bound under which speeds count as equal). The nearest
//! obstacle that passes all three tests is the one avoided.
//!
//! **Decision (reach):** an obstacle counts only within `min(R, ‖p_ia‖ + r)`. The
//! attractive vector `p_ia` (44) is also the way from the robot to its own formation
//! slot (`p_id + o_i − p_i = p_id − p_i*`), so an obstacle farther than the slot plus
//! `r` is not on the robot's way. Without this, a robot whose slot is straight behind a
//! formation-mate (a line, or a hexagon seen along its axis) keeps switching into
//! avoidance as it closes the last metre and never settles; with it, (45) is unchanged
//! for a robot whose goal lies past the obstacle.
//!
//! **Decision (hysteresis):** once avoiding, the robot keeps avoiding while any
//! obstacle still passes the geometric test with the bearing at least
//! [`EXIT_MARGIN_RAD`] inside the half-plane ahead (`|θ̃_io| < π/2 − margin`), closing
//! or not; it returns to the formation when none does. Without this latch, the robot
//! slowing down in avoidance stops "closing", falls back to the formation command,
//! speeds up toward the obstacle again, and chatters between the two modes. The margin
//! matters: the avoidance heading `θ_ic` puts the obstacle exactly square to the robot,
//! which the heading approaches from inside, so without it a robot that cannot move
//! (boxed in by a second obstacle) would never leave avoidance.
//!
//! **Decision (side):** of the two perpendiculars, the one on the attractive side is
//! taken unless travel along it is blocked (the [`super::safety`] layer allows no
//! speed at all that way: another obstacle at or inside the clearance) while the other
//! side is not; in a crowd the paper's rule otherwise boxes a robot in.
//!
//! **Decision (frames):** `q_ic = (p_i + p_io⊥, atan2(p_io⊥))` is a real-world pose,
//! so the error in avoidance mode is taken against the robot's real pose `q_i`, not the
//! virtual `q_i*` that (51) writes (that would offset the goal by `o_i`).

use super::angle::wrap;
use super::gains::Gains;
use super::safety::limit_speed;
use super::types::{Obstacle, Pose};

/// How far inside the half-plane ahead an obstacle's bearing must stay to keep a
/// latched avoidance on, rad (5 degrees).
pub const EXIT_MARGIN_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;
use nalgebra::Vector2;

/// The temporary avoidance goal `q_ic` of (48), world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AvoidanceGoal {
    /// `p_ic`, m.
    pub position_m: Vector2<f64>,
    /// `θ_ic`, rad.
    pub heading_rad: f64,
}

/// `p_io` of (41) from `o`'s nearest boundary point to the robot, and its length.
fn from_obstacle(me: &Pose, o: &Obstacle) -> (Vector2<f64>, f64) {
    let from_centre = me.position_m - o.centre_m;
    let centre_distance = from_centre.norm();
    let distance = (centre_distance - o.radius_m).max(0.0);
    if centre_distance <= 1e-9 {
        // At the very centre there is no direction: treat the obstacle as dead ahead.
        (-me.heading_unit() * 1e-9, 0.0)
    } else if distance <= 1e-9 {
        // On (or inside) the boundary: keep the direction from the centre.
        (from_centre * (1e-9 / centre_distance), 0.0)
    } else {
        (from_centre * (distance / centre_distance), distance)
    }
}

/// Whether `o` switches avoidance on (`γ = 1`) for a robot at `me`, `reach_m` from
/// the obstacles that count, about to drive at `travel_speed_mps` along its heading;
/// returns `p_io` and its length if so. With `latched` (the robot was avoiding on the
/// last tick) the closing test is skipped and the half-plane narrowed by the margin.
pub fn threat(
    me: &Pose,
    reach_m: f64,
    travel_speed_mps: f64,
    latched: bool,
    o: &Obstacle,
    gains: &Gains,
) -> Option<(Vector2<f64>, f64)> {
    let (p_io, distance) = from_obstacle(me, o);
    if !distance.is_finite() || distance > reach_m {
        return None;
    }
    let bearing_rad = (-p_io.y).atan2(-p_io.x);
    let relative_rad = wrap(me.heading_rad - bearing_rad).abs();
    let half_plane_rad = std::f64::consts::FRAC_PI_2 - if latched { EXIT_MARGIN_RAD } else { 0.0 };
    let ahead = relative_rad < half_plane_rad;
    let passes_within_r = distance * relative_rad.sin() <= gains.avoidance_radius_m;
    let toward = -p_io / p_io.norm();
    let closing_mps = (me.heading_unit() * travel_speed_mps - o.velocity_mps).dot(&toward);
    (ahead && passes_within_r && (latched || closing_mps > gains.kappa_mps)).then_some((p_io, distance))
}

/// The avoidance goal when `γ = 1`, else `None`.
///
/// `attractive_m` is `p_ia = p_id − p_i*` (44), zero when the robot has no neighbours;
/// `travel_speed_mps` the linear speed the robot would drive at without avoidance;
/// `latched` whether it was avoiding on the last tick; `period_s` the control period
/// (for the side choice's safety check). Ties in distance go to the obstacle with the smaller centre `(x, y)`, so the result
/// does not depend on the obstacles' order.
pub fn avoidance_goal(
    me: &Pose,
    attractive_m: Vector2<f64>,
    travel_speed_mps: f64,
    latched: bool,
    obstacles: &[Obstacle],
    gains: &Gains,
    period_s: f64,
) -> Option<AvoidanceGoal> {
    let reach_m = gains
        .sensing_radius_m
        .min(attractive_m.norm() + gains.avoidance_radius_m);
    let mut nearest: Option<(f64, Vector2<f64>, Vector2<f64>)> = None;
    for o in obstacles {
        let Some((p_io, distance)) = threat(me, reach_m, travel_speed_mps, latched, o, gains) else {
            continue;
        };
        let closer = nearest
            .is_none_or(|(d, _, c)| distance < d || (distance == d && (o.centre_m.x, o.centre_m.y) < (c.x, c.y)));
        if closer {
            nearest = Some((distance, p_io, o.centre_m));
        }
    }
    let (_, p_io, _) = nearest?;
    let mut perp = Vector2::new(-p_io.y, p_io.x).normalize();
    let side = attractive_m.dot(&perp);
    if side < 0.0 || (side.abs() < 1e-12 && me.heading_unit().dot(&perp) < 0.0) {
        perp = -perp;
    }
    let probe_mps = gains.avoidance_vector_length_m;
    let free = |dir: Vector2<f64>| {
        let facing = Pose {
            heading_rad: dir.y.atan2(dir.x),
            ..*me
        };
        limit_speed(&facing, probe_mps, 0.0, obstacles, gains, period_s) > 0.1 * probe_mps
    };
    if !free(perp) && free(-perp) {
        perp = -perp;
    }
    let p_perp = perp * gains.avoidance_vector_length_m;
    Some(AvoidanceGoal {
        position_m: me.position_m + p_perp,
        heading_rad: p_perp.y.atan2(p_perp.x),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> Gains {
        Gains {
            sensing_radius_m: 2.0,
            avoidance_radius_m: 0.5,
            kappa_mps: 0.05,
            ..Gains::default()
        }
    }

    fn still_robot(x: f64, y: f64) -> Obstacle {
        Obstacle::robot(Vector2::new(x, y), Vector2::zeros())
    }

    /// The slot is 3 m ahead, past every obstacle of these tests.
    const FAR_GOAL: Vector2<f64> = Vector2::new(3.0, 0.0);

    fn goal(attractive: Vector2<f64>, speed: f64, latched: bool, obstacles: &[Obstacle]) -> Option<AvoidanceGoal> {
        avoidance_goal(
            &Pose::new(0.0, 0.0, 0.0),
            attractive,
            speed,
            latched,
            obstacles,
            &gains(),
            0.1,
        )
    }

    #[test]
    fn obstacle_dead_ahead_triggers_and_goal_is_on_the_attractive_side() {
        let obstacles = [still_robot(1.0, 0.0)];
        let left = goal(Vector2::new(3.0, 0.2), 0.3, false, &obstacles).unwrap();
        assert!(left.position_m.y > 0.0, "p_ia points left, so the detour goes left");
        assert!(left.position_m.x.abs() < 1e-12, "perpendicular to p_io");
        assert!((left.position_m.norm() - 0.75).abs() < 1e-12);
        let right = goal(Vector2::new(3.0, -0.2), 0.3, false, &obstacles).unwrap();
        assert!(right.position_m.y < 0.0);
    }

    #[test]
    fn obstacles_behind_beside_or_far_do_not_trigger() {
        assert!(
            goal(FAR_GOAL, 0.3, false, &[still_robot(-1.0, 0.0)]).is_none(),
            "behind"
        );
        // Ahead-left, but the straight path passes 0.6 m > r from it.
        assert!(goal(FAR_GOAL, 0.3, false, &[still_robot(1.0, 0.6)]).is_none(), "beside");
        assert!(
            goal(FAR_GOAL, 0.3, false, &[still_robot(2.5, 0.0)]).is_none(),
            "beyond R"
        );
    }

    #[test]
    fn an_obstacle_past_the_robots_own_slot_does_not_trigger() {
        let mate_ahead = [still_robot(1.0, 0.0)];
        assert!(
            goal(Vector2::new(0.4, 0.0), 0.3, false, &mate_ahead).is_none(),
            "slot 0.4 m ahead, mate at 1 m"
        );
        assert!(
            goal(Vector2::new(0.6, 0.0), 0.3, false, &mate_ahead).is_some(),
            "slot within r of the mate"
        );
    }

    #[test]
    fn only_a_closing_obstacle_triggers() {
        let ahead_same_speed = [Obstacle::robot(Vector2::new(1.0, 0.0), Vector2::new(0.3, 0.0))];
        assert!(
            goal(FAR_GOAL, 0.3, false, &ahead_same_speed).is_none(),
            "driving in file"
        );
        assert!(
            goal(FAR_GOAL, 0.0, false, &[still_robot(1.0, 0.0)]).is_none(),
            "both still"
        );
        let oncoming = [Obstacle::robot(Vector2::new(1.0, 0.0), Vector2::new(-0.3, 0.0))];
        assert!(goal(FAR_GOAL, 0.0, false, &oncoming).is_some(), "it comes at us");
    }

    #[test]
    fn the_latch_holds_until_the_obstacle_is_nearly_beside() {
        assert!(
            goal(FAR_GOAL, 0.0, true, &[still_robot(1.0, 0.0)]).is_some(),
            "latched: keeps avoiding"
        );
        let a = 87f64.to_radians();
        let nearly_beside = [still_robot(0.3 * a.cos(), 0.3 * a.sin())];
        assert!(
            goal(FAR_GOAL, 0.3, true, &nearly_beside).is_none(),
            "inside the exit margin"
        );
    }

    #[test]
    fn a_blocked_side_gives_way_to_the_free_one() {
        let ahead = still_robot(0.8, 0.0);
        let left = goal(Vector2::new(3.0, 0.1), 0.3, false, &[ahead]).unwrap();
        assert!(left.position_m.y > 0.0);
        let blocker_left = still_robot(0.0, 0.36);
        let right = goal(Vector2::new(3.0, 0.1), 0.3, false, &[ahead, blocker_left]).unwrap();
        assert!(
            right.position_m.y < 0.0,
            "left is blocked at the clearance, so go right"
        );
    }

    #[test]
    fn a_circle_behind_stays_behind_even_at_its_boundary() {
        let touching_behind = Obstacle::circle(Vector2::new(-1.0, 0.0), 1.0);
        assert!(goal(FAR_GOAL, 0.3, false, &[touching_behind]).is_none());
        let inside_behind = Obstacle::circle(Vector2::new(-0.5, 0.0), 1.0);
        assert!(goal(FAR_GOAL, 0.3, false, &[inside_behind]).is_none());
    }

    #[test]
    fn static_circles_count_from_their_boundary() {
        let circle = Obstacle::circle(Vector2::new(3.0, 0.0), 1.5);
        let (p_io, d) = from_obstacle(&Pose::new(0.0, 0.0, 0.0), &circle);
        assert!((p_io - Vector2::new(-1.5, 0.0)).norm() < 1e-12 && (d - 1.5).abs() < 1e-12);
        assert!(goal(Vector2::new(6.0, 0.0), 0.3, false, &[circle]).is_some());
    }

    #[test]
    fn the_choice_ignores_order() {
        let me = Pose::new(0.0, 0.0, 0.3);
        let (a, b) = (still_robot(1.0, 0.2), still_robot(0.9, 0.4));
        let g = gains();
        assert_eq!(
            avoidance_goal(&me, FAR_GOAL, 0.3, false, &[a, b], &g, 0.1),
            avoidance_goal(&me, FAR_GOAL, 0.3, false, &[b, a], &g, 0.1)
        );
    }
}
