//! How far the whole fleet is from formed: the spread of its virtual positions,
//! estimated robot to robot.
//!
//! **Decision (beyond the paper and the design page, where each robot started its bump
//! on its own error):** a robot's own error `‖p_id − p_i*‖` is a discrete Laplacian of
//! the virtual positions; along a line of `n` robots errors below `ε_tol` each can add
//! up to a spread of `n² ε_tol`, and 30 robots came to rest 0.12 m from formed. So the
//! bump waits for the fleet: every robot estimates, along each of the four directions
//! `±x`, `±y`, how far ahead of its own virtual position the farthest virtual position
//! in the fleet lies, and shares those four [`Extreme`]s in its state (the `ext` field).
//! The fleet's spread is the diagonal of the box they span ([`Extent::spread_m`]), and
//! with all virtual positions equal when formed, it is zero exactly then.
//!
//! The estimate is a max-consensus on *relative* positions, so the fleet's common
//! motion (it drives on at the feed-forward speed while it forms) cancels out:
//!
//! ```text
//! candidates of robot i along u:  itself (0, 0 hops);
//!     each neighbour j directly  (⟨p_j* − p_i*, u⟩, 1 hop);
//!     what j relays              (e_j + ⟨p_j* − p_i*, u⟩, hops_j + 1)
//! e_i = the largest candidate, of those that are the freshest (fewest hops) of their origin
//! ```
//!
//! Each value names the robot it measures (its origin, a 32-bit tag of the id), and of
//! two candidates for one origin only the one over fewer hops counts: without that, a
//! value that went round a cycle and came back would pick up every tick's noise as if
//! it were spread, and grow without end. A robot ignores what is relayed about itself
//! (it knows its own position) and a relay over more than
//! [`Gains::formed_window_hops`](super::gains::Gains::formed_window_hops) hops, which
//! bounds how long the value of a robot that is no longer the farthest can go round a
//! cycle: a state is relayed once a tick, so hops are ticks of age. The window must
//! exceed the fleet's diameter in hops for the farthest robot to count everywhere.
//!
//! **Decision (a memory, for graphs that are only jointly connected):** on a switching
//! graph the way to the farthest robot comes and goes, and an estimate from the
//! neighbours of the moment forgot it: a robot alone for a slot saw a spread of 0, and
//! pairs of robots that met only each other for most of a sequence started their bumps
//! while the fleet drove on without them, fell behind, went back to the peak, and did
//! it again for the whole run. So a robot keeps its last [`Estimate`]: an extreme whose
//! way here is no longer heard (neither the neighbour it came through nor the robot it
//! measures) stays a candidate, a hop older each tick, so the window bounds it as it
//! bounds a relay, its robot taken to have driven on with the fleet. While its way is
//! heard, what that neighbour says now replaces it, so on a fixed graph the memory
//! changes nothing.

use super::consensus::virtual_position;
use super::types::Neighbour;
use nalgebra::Vector2;

/// The four directions along which the fleet's extent is estimated: `+x, −x, +y, −y`.
pub const DIRECTIONS: [Vector2<f64>; 4] = [
    Vector2::new(1.0, 0.0),
    Vector2::new(-1.0, 0.0),
    Vector2::new(0.0, 1.0),
    Vector2::new(0.0, -1.0),
];

/// How far ahead of a robot's virtual position the farthest one known lies along one
/// direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extreme {
    /// Distance ahead along the direction, m, ≥ 0.
    pub ahead_m: f64,
    /// Over how many hops it was relayed (0: the robot itself).
    pub hops: u32,
    /// The tag of the robot it measures.
    pub origin: u32,
}

/// A robot's view of the fleet's extent: one [`Extreme`] per entry of [`DIRECTIONS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extent(pub [Extreme; 4]);

impl Extent {
    /// A robot that knows only itself.
    pub fn alone(tag: u32) -> Self {
        Self(
            [Extreme {
                ahead_m: 0.0,
                hops: 0,
                origin: tag,
            }; 4],
        )
    }

    /// The diagonal of the box the extremes span, m: the spread of the fleet's virtual
    /// positions as far as this robot knows.
    pub fn spread_m(&self) -> f64 {
        let [px, nx, py, ny] = self.0;
        // Extents are far below where squaring overflows: no need for `hypot`'s care.
        Vector2::new(px.ahead_m + nx.ahead_m, py.ahead_m + ny.ahead_m).norm()
    }

    /// Where the centre of the box the extremes span lies from the robot's own virtual
    /// position, m.
    pub fn centre_from_me_m(&self) -> Vector2<f64> {
        let [px, nx, py, ny] = self.0;
        Vector2::new(px.ahead_m - nx.ahead_m, py.ahead_m - ny.ahead_m) * 0.5
    }

    /// The most hops any extreme came over: the ticks the news of the fleet's farthest
    /// robots took to reach this one.
    pub fn hops(&self) -> u32 {
        self.0.iter().map(|e| e.hops).max().unwrap_or(0)
    }
}

/// What a robot keeps of its extent from one tick to the next: the extent, the virtual
/// position it was measured from, and the neighbour each extreme was heard through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The extent.
    pub extent: Extent,
    /// The robot's virtual position when it was measured, m.
    pub from_m: Vector2<f64>,
    /// The tag of the neighbour each extreme came through (the robot's own for itself).
    pub via: [u32; 4],
}

/// Robot `tag` at virtual position `me_m`: its extent from its neighbours' and from
/// what it kept of its last one (`last`), in a fleet that drove on by `fleet_moved_m`
/// since.
pub fn update(
    tag: u32,
    me_m: Vector2<f64>,
    last: Option<&Estimate>,
    fleet_moved_m: Vector2<f64>,
    neighbours: &[Neighbour],
    window_hops: u32,
) -> Estimate {
    // How far each neighbour is ahead along each of DIRECTIONS.
    let steps = |n: &Neighbour| along(virtual_position(n.pose.position_m, n.offset_m) - me_m);
    let mut out = Estimate {
        extent: Extent::alone(tag),
        from_m: me_m,
        via: [tag; 4],
    };
    for n in neighbours {
        for ((best, via), step_m) in out.extent.0.iter_mut().zip(&mut out.via).zip(steps(n)) {
            if step_m > best.ahead_m {
                *best = Extreme {
                    ahead_m: step_m,
                    hops: 1,
                    origin: n.tag,
                };
                *via = n.tag;
            }
        }
    }
    // What is kept of the last tick, along each direction: an extreme whose way here is
    // gone (its neighbour is no longer heard), aged a hop, its robot taken to have
    // driven on with the fleet; with the neighbour it came through.
    let kept: [Option<(Extreme, u32)>; 4] = match last {
        None => [None; 4],
        Some(last) => {
            // Whether each direction's way here is heard, in one pass over the neighbours.
            let mut way_heard = [false; 4];
            for n in neighbours {
                for (heard, (e, via)) in way_heard.iter_mut().zip(last.extent.0.iter().zip(&last.via)) {
                    *heard |= (n.tag == *via) | (n.tag == e.origin);
                }
            }
            let moved = along(last.from_m + fleet_moved_m - me_m);
            std::array::from_fn(|d| {
                let e = last.extent.0[d];
                let hops = e.hops.saturating_add(1);
                let ahead_m = e.ahead_m + moved[d];
                let kept = Extreme {
                    ahead_m,
                    hops,
                    origin: e.origin,
                };
                (e.origin != tag && !way_heard[d] && hops <= window_hops && ahead_m.is_finite())
                    .then_some((kept, last.via[d]))
            })
        }
    };
    for n in neighbours {
        let Some(relayed) = n.extent.as_ref() else { continue };
        for (d, step_m) in steps(n).into_iter().enumerate() {
            let e = &relayed.0[d];
            let hops = e.hops.saturating_add(1);
            let ahead_m = e.ahead_m + step_m;
            if hops > window_hops || ahead_m <= out.extent.0[d].ahead_m || !ahead_m.is_finite() || e.origin == tag {
                continue;
            }
            let fresher_kept = kept[d].is_some_and(|(x, _)| x.origin == e.origin && x.hops < hops);
            // Each neighbour's two tests are taken together, not one after the other:
            // which of them answers is a coin toss in a crowd, and its branches were
            // mispredicted more often than any other of a lockstep step. The neighbour
            // that relays it has no fresher copy than its own, so it need not be left out.
            let fresher_elsewhere = neighbours.iter().any(|m| {
                let copy = m.extent.as_ref().map(|x| x.0[d]);
                (m.tag == e.origin) | copy.is_some_and(|x| (x.origin == e.origin) & (x.hops < e.hops))
            });
            if !(fresher_kept || fresher_elsewhere) {
                out.extent.0[d] = Extreme {
                    ahead_m,
                    hops,
                    origin: e.origin,
                };
                out.via[d] = n.tag;
            }
        }
    }
    if kept.iter().any(Option::is_some) {
        // Whether a neighbour relays each kept extreme's robot over fewer hops, in one
        // pass over the neighbours.
        let mut fresher_relayed = [false; 4];
        for x in neighbours.iter().filter_map(|m| m.extent.as_ref()) {
            for ((fresher, kept), relayed) in fresher_relayed.iter_mut().zip(&kept).zip(&x.0) {
                *fresher |=
                    kept.is_some_and(|(e, _)| relayed.origin == e.origin && relayed.hops.saturating_add(1) < e.hops);
            }
        }
        for (d, kept) in kept.into_iter().enumerate() {
            let Some((e, via)) = kept else { continue };
            if e.ahead_m > out.extent.0[d].ahead_m && !fresher_relayed[d] {
                out.extent.0[d] = e;
                out.via[d] = via;
            }
        }
    }
    out
}

/// `⟨r, u⟩` for each `u` of [`DIRECTIONS`], without the products by zero.
fn along(r: Vector2<f64>) -> [f64; 4] {
    [r.x, -r.x, r.y, -r.y]
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::types::Pose;

    fn relay(tag: u32, x: f64, y: f64, extent: Option<Extent>) -> Neighbour {
        Neighbour {
            tag,
            extent,
            ..Neighbour::new(Pose::new(x, y, 0.0), Vector2::zeros())
        }
    }

    /// Robots on a path 0-1-…-(n−1) at virtual positions `xs`, all updating `ticks`
    /// times from each other's last extents.
    fn path(xs: &[f64], ticks: usize, window_hops: u32) -> Vec<Extent> {
        let n = xs.len();
        let mut ext: Vec<Option<Estimate>> = vec![None; n];
        for _ in 0..ticks {
            ext = (0..n)
                .map(|i| {
                    let ns: Vec<Neighbour> = [i.wrapping_sub(1), i + 1]
                        .into_iter()
                        .filter(|&j| j < n)
                        .map(|j| relay(j as u32, xs[j], 0.0, ext[j].map(|e| e.extent)))
                        .collect();
                    Some(update(
                        i as u32,
                        Vector2::new(xs[i], 0.0),
                        ext[i].as_ref(),
                        Vector2::zeros(),
                        &ns,
                        window_hops,
                    ))
                })
                .collect();
        }
        ext.into_iter().flatten().map(|e| e.extent).collect()
    }

    #[test]
    fn every_robot_of_a_line_sees_the_whole_spread() {
        // Each robot 0.01 m from the mean of its neighbours, 0.81 m end to end.
        let xs: Vec<f64> = (0..10).map(|i| 0.01 * (i * i) as f64).collect();
        for e in path(&xs, 20, 40) {
            assert!((e.spread_m() - 0.81).abs() < 1e-12, "{}", e.spread_m());
        }
    }

    #[test]
    fn the_window_limits_how_far_a_value_travels() {
        let xs: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let e = path(&xs, 20, 3);
        assert!((e[0].0[0].ahead_m - 3.0).abs() < 1e-12, "{:?}", e[0]);
        assert_eq!(e[0].0[0].hops, 3);
    }

    #[test]
    fn a_value_relayed_back_does_not_count() {
        let me_tag = 7;
        let echo = Extent::alone(1);
        let mut echoed = echo;
        echoed.0[0] = Extreme {
            ahead_m: 5.0,
            hops: 2,
            origin: me_tag,
        };
        let e = update(
            me_tag,
            Vector2::zeros(),
            None,
            Vector2::zeros(),
            &[relay(1, 0.1, 0.0, Some(echoed))],
            40,
        )
        .extent;
        assert!((e.0[0].ahead_m - 0.1).abs() < 1e-12, "{:?}", e.0[0]);
        // Of two relays of one origin, the one over fewer hops counts, even if smaller.
        let via = |hops, ahead_m| {
            let mut x = Extent::alone(2);
            x.0[0] = Extreme {
                ahead_m,
                hops,
                origin: 9,
            };
            Some(x)
        };
        let e = update(
            me_tag,
            Vector2::zeros(),
            None,
            Vector2::zeros(),
            &[relay(1, 0.0, 0.0, via(2, 1.0)), relay(2, 0.0, 0.0, via(4, 1.5))],
            40,
        )
        .extent;
        assert_eq!(e.0[0].ahead_m, 1.0);
        assert_eq!(e.0[0].hops, 3);
    }

    #[test]
    fn along_is_the_dot_product_with_each_direction() {
        let r = Vector2::new(0.3, -1.7);
        for (d, u) in DIRECTIONS.iter().enumerate() {
            assert_eq!(along(r)[d], r.dot(u));
        }
    }

    #[test]
    fn alone_from_the_start_the_spread_is_zero() {
        assert_eq!(
            update(1, Vector2::new(3.0, 4.0), None, Vector2::zeros(), &[], 40)
                .extent
                .spread_m(),
            0.0
        );
    }

    /// A robot at the origin that heard robot 9 at `x_m` along +x through neighbour 2,
    /// `hops` hops away.
    fn heard_through_2(x_m: f64, hops: u32) -> Estimate {
        let mut extent = Extent::alone(1);
        extent.0[0] = Extreme {
            ahead_m: x_m,
            hops,
            origin: 9,
        };
        Estimate {
            extent,
            from_m: Vector2::zeros(),
            via: [2, 1, 1, 1],
        }
    }

    #[test]
    fn an_extreme_outlives_the_link_it_came_by_for_the_window() {
        // On a switching graph the way to the farthest robot comes and goes: alone now,
        // the robot keeps what it heard, from where it has moved to, a hop older a tick.
        // The fleet drove on by 0.3 m along +y meanwhile, and robot 9 with it.
        let last = heard_through_2(2.0, 3);
        let moved = Vector2::new(0.0, 0.3);
        let e = update(1, Vector2::new(0.5, 0.3), Some(&last), moved, &[], 40);
        assert_eq!(
            e.extent.0[0],
            Extreme {
                ahead_m: 1.5,
                hops: 4,
                origin: 9
            }
        );
        assert_eq!(e.via[0], 2);
        let e = update(1, Vector2::zeros(), Some(&last), Vector2::zeros(), &[], 3);
        assert_eq!(e.extent.spread_m(), 0.0, "past the window");
    }

    #[test]
    fn what_the_way_says_now_replaces_what_was_kept() {
        // Neighbour 2 is heard again and no longer relays robot 9: 9 is not the farthest
        // any more, and only 2 itself counts.
        let last = heard_through_2(2.0, 3);
        let e = update(
            1,
            Vector2::zeros(),
            Some(&last),
            Vector2::zeros(),
            &[relay(2, 0.5, 0.0, None)],
            40,
        );
        assert_eq!(
            e.extent.0[0],
            Extreme {
                ahead_m: 0.5,
                hops: 1,
                origin: 2
            }
        );
        // Another neighbour relaying 9 over more hops than kept does not count either;
        // over fewer hops, it replaces the kept value.
        let relaying_9 = |hops: u32| {
            let mut x = Extent::alone(3);
            x.0[0] = Extreme {
                ahead_m: 2.5,
                hops,
                origin: 9,
            };
            let e = update(
                1,
                Vector2::zeros(),
                Some(&last),
                Vector2::zeros(),
                &[relay(3, 0.0, 0.0, Some(x))],
                40,
            );
            (e.extent.0[0].ahead_m, e.extent.0[0].hops)
        };
        assert_eq!(relaying_9(6), (2.0, 4));
        assert_eq!(relaying_9(1), (2.5, 2));
    }
}
