//! Routes along the fleet, **beyond the paper**: on a radio of limited range, a robot
//! whose slot lies farther than twice its reach (`range − margin`) heads for the
//! neighbour one hop nearer, over the radio's links, to the robots that hold the two
//! slots nearest its own, instead of straight at its slot (the law's `route_m`).
//!
//! Straight at its slot, a robot whose slot lies across a gap the fleet does not span
//! (a ring's empty middle, the far side of a crowd) pulls against the links it must
//! keep, and robots hang in taut chains across the gap for the whole run
//! (docs/robustness.md). Along the fleet, it goes the way its links can follow.
//!
//! Within a hop of both holders a robot drives straight at its slot. Within a hop of
//! one only, it does so too until it is stuck ([`Headway`]: no nearer its slot by
//! [`HEADWAY_M`] for [`STUCK_S`]), then heads for the other: a branch of robots of
//! consecutive slots hanging inside a ring, each within a hop of its branch mates,
//! holds the ring open otherwise, and taken at once that way sends the robots of small
//! rings the long way round a ring already formed, where they stick between robots at
//! their slots (docs/control-law.md, "Along the fleet"). A stuck robot goes by no
//! detour of more than [`DETOUR`] times the hops of the way straight to its slot: two
//! robots of neighbouring slots, each stuck beside the other in a closed ring, had
//! their farther holders at the two ends of the gap they leave, one of them the long
//! way round the ring (the gap is unlinked), and pulled apart.
//!
//! Each robot keeps its hop count to the holder of every slot of the formation, by the
//! slot's place in the formation's order ([`Hops`], a distance vector): 0 for the slot it
//! holds, otherwise one more than the fewest any neighbour says, [`UNKNOWN`] when no
//! neighbour knows; it sends them in its state (`hops`, docs/wire.md). A count learnt
//! over a link that broke grows by one a tick until a better way is heard, or until it
//! is more than a way through every other slot's holder could be (the formation's slots
//! less one, at most [`HOPS_MAX`]) and is unknown: a holder gone is forgotten within
//! as many ticks as the formation has slots. Formations of more than [`SLOTS_MAX`]
//! slots are not routed (the counts would not fit a state).

use nalgebra::Vector2;
use std::sync::Arc;

/// A hop count no neighbour knows.
pub const UNKNOWN: u8 = u8::MAX;
/// The largest hop count kept in any formation; one more is [`UNKNOWN`].
pub const HOPS_MAX: u8 = u8::MAX - 1;
/// The most slots a formation may have to be routed.
pub const SLOTS_MAX: usize = 1024;

/// A robot's hop counts to the holder of each slot, by the slot's place in the
/// formation's order. Shared by every robot that heard the same state.
pub type Hops = Arc<[u8]>;

/// This robot's counts for a formation of `slots` slots, holding slot `held`, from the
/// counts its neighbours sent (those of another length, another formation's, are
/// left out).
pub fn update<'a>(slots: usize, held: usize, heard: impl Iterator<Item = &'a [u8]>) -> Hops {
    // Slot by slot the fewest of the neighbours', a whole count at a time (the loops
    // over bytes run in vector registers), then one hop more, up to the most a way
    // through the formation's robots can have.
    let longest = u8::try_from(slots.saturating_sub(1)).map_or(HOPS_MAX, |l| l.min(HOPS_MAX));
    let mut fewest = vec![UNKNOWN; slots];
    for h in heard.filter(|h| h.len() == slots) {
        for (f, &n) in fewest.iter_mut().zip(h) {
            *f = (*f).min(n);
        }
    }
    for f in &mut fewest {
        *f = if *f >= longest { UNKNOWN } else { *f + 1 };
    }
    if let Some(own) = fewest.get_mut(held) {
        *own = 0;
    }
    fewest.into()
}

/// The two slots nearest slot `of` among `offsets_m` (the formation's offsets in its
/// order): the ones whose holders a robot holding `of` is routed towards.
pub fn nearest_slots(offsets_m: &[Vector2<f64>], of: usize) -> Vec<usize> {
    let Some(own) = offsets_m.get(of) else {
        return Vec::new();
    };
    let mut others: Vec<(f64, usize)> = (offsets_m.iter().enumerate())
        .filter(|&(k, _)| k != of)
        .map(|(k, o)| ((o - own).norm(), k))
        .collect();
    others.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    others.into_iter().take(2).map(|(_, k)| k).collect()
}

/// How many times the hops of the way straight to its slot (its distance over its
/// reach) a stuck robot's way to a farther holder may take ([`next_hop`]).
pub const DETOUR: f64 = 2.0;

/// The most hops a stuck robot `error_m` from its slot, on a radio of reach `reach_m`,
/// goes by to a farther holder ([`DETOUR`]).
pub fn detour_hops(error_m: f64, reach_m: f64) -> u8 {
    let hops = (DETOUR * error_m / reach_m).clamp(0.0, f64::from(HOPS_MAX));
    // In range and whole after the clamp and floor.
    hops.floor() as u8
}

/// The fewest hops `hops` says to any of `targets`.
fn fewest(hops: &[u8], targets: &[usize]) -> u8 {
    targets
        .iter()
        .filter_map(|&k| hops.get(k))
        .copied()
        .min()
        .unwrap_or(UNKNOWN)
}

/// How long a robot routed to its slot may make no way to it before it is routed to
/// the farther of its nearest slots' holders, s ([`next_hop`]).
pub const STUCK_S: f64 = 10.0;
/// How much nearer its slot a routed robot must come to have made way, m.
pub const HEADWAY_M: f64 = 0.1;

/// Whether a robot routed to its slot makes way to it: the nearest it has come while
/// routed, and when it last came [`HEADWAY_M`] nearer.
#[derive(Debug, Clone, Copy)]
pub struct Headway {
    nearest_m: f64,
    nearer_at_s: f64,
}

impl Default for Headway {
    fn default() -> Self {
        Self {
            nearest_m: f64::INFINITY,
            nearer_at_s: f64::NEG_INFINITY,
        }
    }
}

impl Headway {
    /// Records the robot `error_m` from its slot at `now_s`, `routed` or not, and says
    /// whether it is stuck: routed, and no nearer by [`HEADWAY_M`] for [`STUCK_S`]. A
    /// robot not routed is never stuck, and its time starts again when it is routed.
    pub fn stuck(&mut self, error_m: f64, routed: bool, now_s: f64) -> bool {
        if !routed || error_m < self.nearest_m - HEADWAY_M {
            (self.nearest_m, self.nearer_at_s) = (error_m, now_s);
        }
        now_s - self.nearer_at_s >= STUCK_S
    }
}

/// Which of `neighbours` (their counts, of this formation's length, and where they are)
/// is one hop nearer to `targets` than this robot (`own`): the nearest to them by hops,
/// of those the one nearest `slot_m`; `None` when this robot is within a hop of them or
/// no neighbour is nearer. A robot stuck ([`Headway`]; `detour_hops` is then the most
/// hops it goes by, [`detour_hops`]) within a hop of one of the targets' holders is
/// routed to the others, those two or more hops away but no more than `detour_hops`.
pub fn next_hop<'a>(
    own: &[u8],
    targets: &[usize],
    slot_m: Vector2<f64>,
    neighbours: impl Iterator<Item = (&'a [u8], Vector2<f64>)>,
    detour_hops: Option<u8>,
) -> Option<Vector2<f64>> {
    let far: Vec<usize>;
    let targets = match detour_hops {
        Some(most) if fewest(own, targets) < 2 => {
            far = (targets.iter().copied())
                .filter(|&k| own.get(k).is_some_and(|h| (2..=most).contains(h)))
                .collect();
            &far[..]
        }
        _ => targets,
    };
    let mine = fewest(own, targets);
    if mine < 2 || mine == UNKNOWN {
        return None;
    }
    neighbours
        .filter(|(h, _)| h.len() == own.len())
        .map(|(h, at_m)| (fewest(h, targets), (at_m - slot_m).norm(), at_m))
        .filter(|&(hops, _, _)| hops < mine)
        .min_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)))
        .map(|(_, _, at_m)| at_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Counts along a path of `n` robots, robot `i` holding slot `i`, after `ticks`
    /// ticks of each robot updating from its path neighbours' last counts.
    fn path(n: usize, ticks: usize) -> Vec<Hops> {
        let mut hops: Vec<Hops> = (0..n).map(|_| Hops::from(vec![UNKNOWN; n])).collect();
        for _ in 0..ticks {
            hops = (0..n)
                .map(|i| {
                    let heard: Vec<&[u8]> = [i.wrapping_sub(1), i + 1]
                        .into_iter()
                        .filter(|&j| j < n)
                        .map(|j| &hops[j][..])
                        .collect();
                    update(n, i, heard.into_iter())
                })
                .collect();
        }
        hops
    }

    #[test]
    fn counts_flood_a_hop_a_tick_and_end_as_the_path_lengths() {
        // A robot knows its own slot after one tick, its neighbour's after two.
        let after_three = path(5, 3);
        assert_eq!(&after_three[0][..], [0, 1, 2, UNKNOWN, UNKNOWN]);
        let settled = path(5, 5);
        for (i, h) in settled.iter().enumerate() {
            let expected: Vec<u8> = (0..5).map(|k| i.abs_diff(k) as u8).collect();
            assert_eq!(&h[..], &expected[..], "robot {i}");
        }
    }

    #[test]
    fn counts_of_another_formation_are_left_out_and_one_past_any_way_is_unknown() {
        let other: &[u8] = &[0, 0, 0, 0];
        assert_eq!(&update(3, 1, [other].into_iter())[..], [UNKNOWN, 0, UNKNOWN]);
        // Of 4 slots, no way has more than 3 hops: a neighbour's 2 is 3 here, its 3 is
        // a way that is gone (a holder left, its count growing a hop a tick).
        let stale: &[u8] = &[2, 3, UNKNOWN, 0];
        assert_eq!(&update(4, 2, [stale].into_iter())[..], [3, UNKNOWN, 0, 1]);
        // In a formation of more than 255 slots, the byte's own limit.
        let mut big = vec![0u8; 300];
        big[0] = HOPS_MAX - 1;
        big[1] = HOPS_MAX;
        let counts = update(300, 2, [&big[..]].into_iter());
        assert_eq!((counts[0], counts[1], counts[2]), (HOPS_MAX, UNKNOWN, 0));
    }

    #[test]
    fn the_next_hop_is_the_neighbour_nearer_the_slots_nearest_ones_by_hops_then_by_place() {
        // A ring's slots, 1 m apart on a line for the test: slot 4's nearest are 3 and 5.
        let offsets: Vec<Vector2<f64>> = (0..8).map(|k| Vector2::new(f64::from(k), 0.0)).collect();
        assert_eq!(nearest_slots(&offsets, 4), [3, 5]);
        assert_eq!(nearest_slots(&offsets, 0), [1, 2]);
        let targets = nearest_slots(&offsets, 4);
        let slot_m = Vector2::new(10.0, 0.0);
        let own: Vec<u8> = vec![9, 9, 9, 4, 9, 5, 9, 9];
        let far: Vec<u8> = vec![9, 9, 9, 5, 9, 6, 9, 9];
        let nearer: Vec<u8> = vec![9, 9, 9, 3, 9, 3, 9, 9];
        let as_near_nearer_the_slot: Vec<u8> = vec![9, 9, 9, 7, 9, 3, 9, 9];
        let short: Vec<u8> = vec![0, 0];
        let (a, b, c) = (Vector2::new(0.0, 0.0), Vector2::new(1.0, 0.0), Vector2::new(2.0, 0.0));
        let neighbours = || {
            [
                (&far[..], a),
                (&nearer[..], a),
                (&as_near_nearer_the_slot[..], b),
                (&short[..], c),
            ]
            .into_iter()
        };
        // Stuck or not, the way to the nearer of the two holders.
        for stuck in [false, true] {
            assert_eq!(
                next_hop(&own, &targets, slot_m, neighbours(), stuck.then_some(20)),
                Some(b)
            );
        }
        let holder: Vec<u8> = vec![9, 9, 9, 0, 9, 1, 9, 9];
        let with_holder = || neighbours().chain([(&holder[..], c)]);
        let two_hops: Vec<u8> = vec![9, 9, 9, 2, 9, 5, 9, 9];
        assert_eq!(next_hop(&two_hops, &targets, slot_m, with_holder(), None), Some(c));
        // Within a hop of one of the nearest slots' holders, not of the other: straight
        // on, though a neighbour holds one of them; once stuck, the way to the other
        // (the neighbour a hop from slot 5's holder, or else the one nearer it by hops).
        let close: Vec<u8> = vec![9, 9, 9, 1, 9, 5, 9, 9];
        assert_eq!(next_hop(&close, &targets, slot_m, with_holder(), None), None);
        assert_eq!(next_hop(&close, &targets, slot_m, with_holder(), Some(20)), Some(c));
        assert_eq!(next_hop(&close, &targets, slot_m, neighbours(), Some(20)), Some(b));
        // Within a hop of both, or of one with the other unknown: straight on, stuck or
        // not.
        let between: Vec<u8> = vec![9, 9, 9, 1, 9, 1, 9, 9];
        let one_known: Vec<u8> = vec![9, 9, 9, 1, 9, UNKNOWN, 9, 9];
        for stuck in [false, true] {
            assert_eq!(
                next_hop(&between, &targets, slot_m, with_holder(), stuck.then_some(20)),
                None
            );
            assert_eq!(
                next_hop(&one_known, &targets, slot_m, with_holder(), stuck.then_some(20)),
                None
            );
        }
        // With no one nearer, or nothing known: straight on.
        let lost = vec![UNKNOWN; 8];
        assert_eq!(next_hop(&lost, &targets, slot_m, neighbours(), None), None);
        let nearest: Vec<u8> = vec![9, 9, 9, 2, 9, 3, 9, 9];
        assert_eq!(next_hop(&nearest, &targets, slot_m, neighbours(), None), None);
    }

    #[test]
    fn a_stuck_robot_goes_by_no_detour_of_more_than_twice_the_hops_straight_to_its_slot() {
        // Slot 4's holder, stuck beside slot 3's holder, slot 5's holder 30 hops away
        // (the long way round a ring whose gap is unlinked).
        let offsets: Vec<Vector2<f64>> = (0..8).map(|k| Vector2::new(f64::from(k), 0.0)).collect();
        let targets = nearest_slots(&offsets, 4);
        let slot_m = Vector2::new(10.0, 0.0);
        let towards_5: Vec<u8> = vec![9, 9, 9, 2, 9, 29, 9, 9];
        let e = Vector2::new(5.0, 0.0);
        let neighbours = || [(&towards_5[..], e)].into_iter();
        let beside: Vec<u8> = vec![9, 9, 9, 1, 9, 30, 9, 9];
        assert_eq!(next_hop(&beside, &targets, slot_m, neighbours(), Some(30)), Some(e));
        assert_eq!(next_hop(&beside, &targets, slot_m, neighbours(), Some(29)), None);
        // 10 m from its slot on a reach of 1.5 m: 13 hops at most.
        assert_eq!(detour_hops(10.0, 1.5), 13);
        assert_eq!(
            next_hop(&beside, &targets, slot_m, neighbours(), Some(detour_hops(10.0, 1.5))),
            None
        );
        assert_eq!(
            next_hop(&beside, &targets, slot_m, neighbours(), Some(detour_hops(22.5, 1.5))),
            Some(e)
        );
        assert_eq!(detour_hops(0.0, 1.5), 0);
        assert_eq!(detour_hops(1e6, 1.5), HOPS_MAX);
        // Not stuck: straight on, whatever the detour.
        assert_eq!(next_hop(&beside, &targets, slot_m, neighbours(), None), None);
    }

    #[test]
    fn a_routed_robot_is_stuck_after_ten_seconds_without_coming_a_tenth_of_a_metre_nearer() {
        let mut headway = Headway::default();
        // Routed at 30 m from its slot, it creeps nearer by less than 0.1 m in 10 s.
        let creeping = |t_s: f64| 30.0 - 0.009 * t_s;
        let stuck_at = |headway: &mut Headway, from_s: f64, error_m: &dyn Fn(f64) -> f64| {
            (0..400)
                .map(|k| from_s + 0.1 * f64::from(k))
                .find(|&t_s| headway.stuck(error_m(t_s), true, t_s))
        };
        let t_s = stuck_at(&mut headway, 0.0, &creeping).expect("stuck");
        assert!((t_s - STUCK_S).abs() < 1e-9, "stuck at {t_s} s");
        assert!(headway.stuck(creeping(t_s + 0.1), true, t_s + 0.1), "still stuck");
        // A tenth of a metre nearer: making way again, for another 10 s.
        let nearer_s = t_s + 0.2;
        assert!(!headway.stuck(29.5, true, nearer_s));
        assert!(!headway.stuck(29.5, true, nearer_s + STUCK_S - 0.1));
        assert!(headway.stuck(29.5, true, nearer_s + STUCK_S));
        // One making way at 0.1 m/s: never stuck. One driven back: stuck 10 s after it
        // was nearest.
        let mut headway = Headway::default();
        assert_eq!(stuck_at(&mut headway, 0.0, &|t_s| 30.0 - 0.1 * t_s), None);
        let mut headway = Headway::default();
        let back = stuck_at(&mut headway, 0.0, &|t_s| 30.0 + 0.1 * t_s).expect("stuck");
        assert!((back - STUCK_S).abs() < 1e-9);
        // Not routed (at its slot's reach): never stuck, and its time starts again when
        // it is routed once more.
        assert!(!headway.stuck(30.0, false, 50.0));
        assert!(!headway.stuck(30.0, true, 50.1));
        assert!(!headway.stuck(30.0, true, 50.0 + STUCK_S - 0.1));
        assert!(headway.stuck(30.0, true, 50.0 + STUCK_S));
    }
}
