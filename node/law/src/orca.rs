//! Optimal reciprocal collision avoidance (ORCA; van den Berg, Guy, Lin & Manocha
//! 2011), as in the authors' RVO2 library: each obstacle gives a half-plane of the
//! velocities that keep clear of it for a time horizon, and a small linear program
//! picks the velocity in all of them closest to the preferred one (or, when there is
//! none, the one that violates them least).
//!
//! Between two robots the effort is shared: each takes half of the change that the
//! pair needs, so two robots running this never both swerve the same way. A static
//! obstacle does not move, and the robot takes all of it.

use nalgebra::Vector2;

const EPSILON: f64 = 1e-9;

/// A half-plane of allowed velocities: those to the left of `direction` through
/// `point`, m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// A point on the boundary, m/s.
    pub point: Vector2<f64>,
    /// The boundary's direction, a unit vector; allowed velocities lie to its left.
    pub direction: Vector2<f64>,
}

/// Something to keep clear of, relative to the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Other {
    /// Where it is, relative to the robot, m.
    pub relative_position_m: Vector2<f64>,
    /// Its velocity, m/s, world frame.
    pub velocity_mps: Vector2<f64>,
    /// The distance between centres at which the two touch, m.
    pub combined_radius_m: f64,
    /// The robot's share of the avoidance: 0.5 for another robot, 1 for a static one.
    pub share: f64,
}

fn det(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// The ORCA half-plane for a robot moving at `velocity_mps` against `other`, for a
/// horizon of `horizon_s`; `period_s` is the control period (used when they already
/// overlap).
pub fn line(velocity_mps: Vector2<f64>, other: &Other, horizon_s: f64, period_s: f64) -> Line {
    let p = other.relative_position_m;
    let relative_velocity = velocity_mps - other.velocity_mps;
    let dist_sq = p.norm_squared();
    let r = other.combined_radius_m;
    let r_sq = r * r;
    let (direction, u) = if dist_sq > r_sq {
        let inv_horizon = 1.0 / horizon_s;
        let w = relative_velocity - p * inv_horizon;
        let w_len_sq = w.norm_squared();
        let dot1 = w.dot(&p);
        if dot1 < 0.0 && dot1 * dot1 > r_sq * w_len_sq {
            // The velocity is nearest the cut-off circle.
            let w_len = w_len_sq.sqrt().max(EPSILON);
            let unit_w = w / w_len;
            (Vector2::new(unit_w.y, -unit_w.x), unit_w * (r * inv_horizon - w_len))
        } else {
            // Nearest one of the legs.
            let leg = (dist_sq - r_sq).sqrt();
            let direction = if det(p, w) > 0.0 {
                Vector2::new(p.x * leg - p.y * r, p.x * r + p.y * leg) / dist_sq
            } else {
                -Vector2::new(p.x * leg + p.y * r, -p.x * r + p.y * leg) / dist_sq
            };
            (
                direction,
                direction * relative_velocity.dot(&direction) - relative_velocity,
            )
        }
    } else {
        // Already overlapping: get apart within one period.
        let inv_period = 1.0 / period_s;
        let w = relative_velocity - p * inv_period;
        let w_len = w.norm().max(EPSILON);
        let unit_w = w / w_len;
        (Vector2::new(unit_w.y, -unit_w.x), unit_w * (r * inv_period - w_len))
    };
    Line {
        point: velocity_mps + u * other.share,
        direction,
    }
}

/// The optimum on line `k` subject to lines `0..k` and the speed disc; `None` when
/// that is infeasible.
fn program_1(
    lines: &[Line],
    k: usize,
    max_speed: f64,
    preferred: Vector2<f64>,
    direction_opt: bool,
) -> Option<Vector2<f64>> {
    let l = lines[k];
    let dot = l.point.dot(&l.direction);
    let discriminant = dot * dot + max_speed * max_speed - l.point.norm_squared();
    // Also refuses NaN, from the velocities of an obstacle that claims an absurd speed.
    if discriminant.is_nan() || discriminant < 0.0 {
        return None;
    }
    let root = discriminant.sqrt();
    let (mut t_left, mut t_right) = (-dot - root, -dot + root);
    for other in &lines[..k] {
        let denominator = det(l.direction, other.direction);
        let numerator = det(other.direction, l.point - other.point);
        if denominator.abs() <= EPSILON {
            if numerator < 0.0 {
                return None;
            }
            continue;
        }
        let t = numerator / denominator;
        if denominator >= 0.0 {
            t_right = t_right.min(t);
        } else {
            t_left = t_left.max(t);
        }
        if t_left > t_right {
            return None;
        }
    }
    let t = if direction_opt {
        if preferred.dot(&l.direction) > 0.0 {
            t_right
        } else {
            t_left
        }
    } else {
        l.direction.dot(&(preferred - l.point)).max(t_left).min(t_right)
    };
    Some(l.point + l.direction * t)
}

/// The velocity in every half-plane and the disc nearest `preferred` (or furthest
/// along it with `direction_opt`); with the index of the first line it could not
/// satisfy, `lines.len()` when it satisfied them all.
fn program_2(lines: &[Line], max_speed: f64, preferred: Vector2<f64>, direction_opt: bool) -> (Vector2<f64>, usize) {
    let mut result = if direction_opt {
        preferred * max_speed
    } else if preferred.norm_squared() > max_speed * max_speed {
        preferred.normalize() * max_speed
    } else {
        preferred
    };
    for (k, l) in lines.iter().enumerate() {
        if det(l.direction, l.point - result) > 0.0 {
            match program_1(lines, k, max_speed, preferred, direction_opt) {
                Some(r) => result = r,
                None => return (result, k),
            }
        }
    }
    (result, lines.len())
}

/// When the half-planes leave no velocity: the one that violates the worst of the
/// soft ones (from `hard` on) least, keeping to the hard ones, from `begin` on.
fn program_3(lines: &[Line], hard: usize, begin: usize, max_speed: f64, mut result: Vector2<f64>) -> Vector2<f64> {
    let mut distance = 0.0;
    let mut projected: Vec<Line> = Vec::with_capacity(lines.len());
    for i in begin.max(hard)..lines.len() {
        let li = lines[i];
        if det(li.direction, li.point - result) <= distance {
            continue;
        }
        projected.clear();
        projected.extend_from_slice(&lines[..hard]);
        for lj in &lines[hard..i] {
            let determinant = det(li.direction, lj.direction);
            let point = if determinant.abs() <= EPSILON {
                if li.direction.dot(&lj.direction) > 0.0 {
                    continue;
                }
                (li.point + lj.point) * 0.5
            } else {
                li.point + li.direction * (det(lj.direction, li.point - lj.point) / determinant)
            };
            let d = lj.direction - li.direction;
            if d.norm() <= EPSILON {
                continue;
            }
            projected.push(Line {
                point,
                direction: d.normalize(),
            });
        }
        let (r, failed) = program_2(
            &projected,
            max_speed,
            Vector2::new(-li.direction.y, li.direction.x),
            true,
        );
        if failed == projected.len() {
            result = r;
        }
        distance = det(li.direction, li.point - result);
    }
    result
}

/// The velocity no faster than `max_speed` that keeps to every half-plane of `lines`
/// and is nearest `preferred`; when no velocity keeps to all, the one that keeps to
/// the first `hard` lines and violates the rest least.
pub fn solve(lines: &[Line], hard: usize, max_speed: f64, preferred: Vector2<f64>) -> Vector2<f64> {
    let (result, failed) = program_2(lines, max_speed, preferred, false);
    if failed < lines.len() {
        program_3(lines, hard, failed, max_speed, result)
    } else {
        result
    }
}

/// Whether `velocity` keeps to `l` within `tolerance_mps`.
pub fn allows(l: &Line, velocity: Vector2<f64>, tolerance_mps: f64) -> bool {
    det(l.direction, l.point - velocity) <= tolerance_mps
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot_at(x: f64, y: f64, vx: f64, vy: f64) -> Other {
        Other {
            relative_position_m: Vector2::new(x, y),
            velocity_mps: Vector2::new(vx, vy),
            combined_radius_m: 0.4,
            share: 0.5,
        }
    }

    #[test]
    fn nothing_near_leaves_the_preferred_velocity() {
        let v = Vector2::new(0.3, 0.0);
        let lines = [line(v, &robot_at(0.0, 5.0, 0.0, 0.0), 2.0, 0.1)];
        assert!(allows(&lines[0], v, 0.0));
        assert_eq!(solve(&lines, 0, 0.5, v), v);
    }

    #[test]
    fn two_robots_head_on_swerve_to_opposite_sides_and_pass() {
        // a at the origin driving +x, b 1.2 m ahead driving -x: they touch in 1.3 s.
        let (va, vb) = (Vector2::new(0.3, 0.0), Vector2::new(-0.3, 0.0));
        let a = solve(&[line(va, &robot_at(1.2, 0.0, -0.3, 0.0), 2.0, 0.1)], 0, 0.5, va);
        let b = solve(&[line(vb, &robot_at(-1.2, 0.0, 0.3, 0.0), 2.0, 0.1)], 0, 0.5, vb);
        let far = solve(&[line(va, &robot_at(2.0, 0.0, -0.3, 0.0), 2.0, 0.1)], 0, 0.5, va);
        assert_eq!(far, va, "they would touch only after the horizon");
        assert!(a.y.abs() > 0.01 && (a.y + b.y).abs() < 1e-9, "{a} {b}: mirror images");
        assert!(
            a.y * b.y < 0.0,
            "opposite world sides: each keeps the other on one side"
        );
    }

    #[test]
    fn a_static_obstacle_ahead_is_avoided_alone() {
        let v = Vector2::new(0.4, 0.0);
        let wall = Other {
            relative_position_m: Vector2::new(1.0, 0.0),
            velocity_mps: Vector2::zeros(),
            combined_radius_m: 0.5,
            share: 1.0,
        };
        let l = line(v, &wall, 2.0, 0.1);
        let u = solve(&[l], 1, 0.5, v);
        assert!(allows(&l, u, 1e-9) && !allows(&l, v, 0.0));
        // Keeping to the half-plane, the straight line over the horizon stays clear.
        let closest = (0..=200)
            .map(|k| (u * (k as f64 * 0.01) - wall.relative_position_m).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(closest >= 0.5 - 1e-6, "{closest}");
    }

    #[test]
    fn boxed_in_it_still_answers_within_the_speed_limit() {
        let v = Vector2::new(0.3, 0.0);
        let lines: Vec<Line> = (0..8)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 8.0;
                line(
                    v,
                    &robot_at(0.45 * a.cos(), 0.45 * a.sin(), -0.2 * a.cos(), -0.2 * a.sin()),
                    2.0,
                    0.1,
                )
            })
            .collect();
        let u = solve(&lines, 0, 0.5, v);
        assert!(u.norm() <= 0.5 + 1e-9 && u.x.is_finite() && u.y.is_finite(), "{u}");
    }
}
