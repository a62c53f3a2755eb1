//! Links that a way round of other links makes redundant, freed by probes: **beyond
//! the paper and [`super::connectivity`]**, for fleets on short radios.
//!
//! [`super::connectivity`] keeps every link of the relative neighbourhood graph, which
//! holds the fleet's minimum spanning tree and so keeps it connected. That graph has
//! cycles, and a cycle whose links are all pulled taut can freeze a fleet: two robots
//! inside a ring, each with its slot beyond the other, pull their link open from both
//! ends, and the ring already joins them (docs/control-law.md, "Short radios"). The
//! highest link of a cycle, in any order of the links, is in no minimum spanning tree
//! of that order, but neither end can tell that from its neighbours' positions. So each
//! robot asks, with links in the order [`rank`] gives:
//!
//! ```text
//! for each kept link (i, j) within TAUT_BAND_M of where it holds its ends back
//!         (held_slack_m short of range − margin):
//!     i sends a probe (origin i, target j, the link's length d_ij and weight w_ij, age 0),
//!     a scout, or a round probe while j's probe came round to i on the tick before
//! a robot relays each probe it hears over a kept link of lower rank (never the probed
//!     link itself), aging it by the state's age, up to PROBE_AGE_MAX_S
//! i is ready to let (i, j) open when j's round probe reaches i and neither end has it
//!     locked; it says so in its state
//! the link (i, j) is released at i when i is ready and j says it is ready too
//! ```
//!
//! Slack links rank below taut ones. Taut links rank by their **weight**, the summed
//! distances of their two ends from their slots, in bins of [`WEIGHT_BIN_M`], then by
//! length, then by their ends' tags. All taut links are about as long, so ranking by
//! length alone lets open whichever link of a taut cycle happens to be a millimetre
//! longer: in a ring forming on a short radio with a file of robots across it, as often
//! a link of the ring (its robots at their slots) as one of the file (its robots metres
//! from theirs). By weight, the link that opens is one whose robots are far from where
//! they belong, and they can go there. A probe that reaches its target went round by
//! links each of lower rank than the probed one, so the probed link is the highest of a
//! cycle and the fleet stays connected without it, as long as the way round stays.
//! The relative neighbourhood test ([`super::connectivity`]) ranks links the same way,
//! so the links it drops and the links the probes free are each the highest of a cycle
//! in one order. A link opens only when both its ends are ready
//! ([`WayRoundNews::ready`]): one end alone cannot hold a link the other drives away
//! from, and the two ends judge a weight from states of different ages, so they need
//! not rank a link alike. Robots decide from states a tick or more old, so a link of
//! the way round might itself be freed by another probe at the same time. So every
//! link a round probe crosses is **locked** at both ends for
//! [`LOCK_HOLD_S`]: the sender locks the links over which it sends a probe the other
//! end may take on, the receiver the link over which it took one. Neither end releases
//! a locked link, and each end's state lists the links it holds locked
//! ([`WayRoundNews::locked`]), so one end does not release a link the other holds. A
//! probe of age `a` that frees a link now crossed each link of its way round `a` or
//! less ago; since the hold outlasts the oldest probe taken ([`PROBE_AGE_MAX_S`]),
//! every link of that way round is still locked when the link it freed opens.
//!
//! **Decision (scouts, twenty-third session):** only a round probe locks. A taut link
//! that closes no cycle (a file of robots hanging off a fleet, each pulled towards its
//! slot) sends probes that never come round, and when every probe locked what it
//! crossed, such probes held every link below them locked for as long as their links
//! stayed taut: a ring forming on a short radio with a file across it froze, the file's
//! links locked by the probes of the branches off it. So a link's ends first send
//! *scouts*, which lock nothing and ready nothing; once an end has heard the other
//! end's probe come round (scout or round probe, on the last tick), its probes are
//! *round*, and only round probes lock the links they cross and make an end ready. The
//! argument above is unchanged, since a link opens only on round probes that came
//! round, and those locked their way round. It takes one more trip round the cycle to
//! free a link, and the probes of a fleet's trees no longer hold the links below them. The probes a state
//! carries are those of the highest links it heard (`WayRoundNews::offer`), not the
//! youngest: the youngest 16 were those of the nearest taut links, and a probe round a
//! cycle of 50 links never got through a crowd of nearer ones. With both, probes go up
//! to 6 s (60 hops) where 3 s did better without them.
//!
//! A robot with more neighbours than [`LINKS_MAX`], or one whose neighbour sent no news
//! (an older client, a robot not regulating to a formation), takes no part: it releases
//! none of those links, relays nothing, and its neighbours release no link to it.
//! Measured on the sweep's radio class (docs/robustness.md), not proved: states a tick
//! apart, ranks that change as robots move, and links that a third robot bypasses while
//! a probe is on its way, are outside the argument above. One way of the last kind is
//! closed: no link is bypassed by way of a link whose two ends both say they are ready
//! to let it open ([`Links::witnesses_not_freed`]); such a link may open while the link
//! it bypasses is what is left of its way round, and a fleet parted so.

use super::connectivity::Links;
use super::consensus::virtual_position;
use super::gains::Gains;
use super::types::Neighbour;
use nalgebra::Vector2;
use std::sync::Arc;

/// How far short of where a link holds its ends back (its slack at the fleet's peak
/// drift, [`super::connectivity::held_slack_m`], short of `range − margin`) it counts
/// as taut and is probed, m.
pub const TAUT_BAND_M: f64 = 0.02;
/// The bins in which a taut link's weight (its ends' summed distances from their
/// slots) ranks it, m: coarse, so that robots judging the weight from states of
/// different ages rank the link alike.
pub const WEIGHT_BIN_M: f64 = 1.0;
/// The oldest probe a robot takes, s: bounds how far round a way may go (60 ticks of
/// 0.1 s).
pub const PROBE_AGE_MAX_S: f64 = 6.0;
/// How long a link a round probe crossed stays locked, s: longer than
/// [`PROBE_AGE_MAX_S`].
pub const LOCK_HOLD_S: f64 = 7.0;
/// The most probes a state carries; those of the highest links are kept.
pub const PROBES_MAX: usize = 16;
/// The most neighbours a robot takes part with.
pub const LINKS_MAX: usize = 16;
/// Slack on comparing ages summed tick by tick, s.
const AGE_TOLERANCE_S: f64 = 1e-6;

/// A probe: is there a way from `origin` round to `target` whose every link ranks below
/// the probed link ([`rank`])?
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Probe {
    /// The tag of the robot that sent it: one end of the probed link.
    pub origin: u32,
    /// The tag of the other end.
    pub target: u32,
    /// The probed link's length as its origin measured it, m.
    pub length_m: f64,
    /// The probed link's weight as its origin judged it: its two ends' summed distances
    /// from their slots, m.
    pub weight_m: f64,
    /// How long ago its origin sent it, s, summed over the states that carried it.
    pub age_s: f64,
    /// Whether it is a round probe, not a scout: its origin had heard the other end's
    /// probe come round on the tick before it sent it. Only a round probe locks the
    /// links it crosses and readies its link.
    pub round: bool,
}

impl Probe {
    /// Whether it probes the link between `a` and `b`.
    fn probes(&self, a: u32, b: u32) -> bool {
        (self.origin == a && self.target == b) || (self.origin == b && self.target == a)
    }

    /// The probed link's rank: a link may carry the probe if it ranks below it.
    fn rank(&self) -> Rank {
        rank(true, self.length_m, self.weight_m, self.origin, self.target)
    }
}

/// A link's place in the order links are let open by, lowest first: whether it is
/// taut, its weight's bin (0 when slack), its length, its ends' tags. Kept as integers
/// that compare in that order (a length's bits order as the length does, lengths being
/// finite and not negative), since links are compared for every pair of neighbours.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord)]
pub struct Rank {
    /// Whether the link is taut (the top bit), and its weight's bin.
    taut_bin: u64,
    /// The bits of its length, m.
    length_bits: u64,
    /// Its ends' tags, the lower first.
    tags: u64,
}

impl Rank {
    /// Whether the link is taut.
    pub fn taut(&self) -> bool {
        self.taut_bin >> 63 == 1
    }
}

/// The rank of the link between `a` and `b`, `d_m` long (finite, not negative) and of
/// weight `weight_m` (not negative): slack links by length, below every taut link; taut
/// links by their weight's bin ([`WEIGHT_BIN_M`]), then by length; then by the ends'
/// tags, so that no two links tie.
pub fn rank(taut: bool, d_m: f64, weight_m: f64, a: u32, b: u32) -> Rank {
    // The bin, `floor(weight_m / WEIGHT_BIN_M)` for a weight not negative (saturating
    // at 2³² bins, 4·10⁹ m).
    let bin = if taut {
        u64::from((weight_m / WEIGHT_BIN_M) as u32)
    } else {
        0
    };
    Rank {
        taut_bin: (u64::from(taut) << 63) | bin,
        // `+ 0.0` makes a length of −0 the same as 0.
        length_bits: (d_m + 0.0).to_bits(),
        tags: (u64::from(a.min(b)) << 32) | u64::from(a.max(b)),
    }
}

/// How far a neighbour is from its slot by its state, m: its virtual position's distance
/// from the formation reference it said (0 when it said none).
pub fn error_m(n: &Neighbour) -> f64 {
    slot_error_m(virtual_position(n.pose.position_m, n.offset_m), n.formation_reference_m)
}

/// How far a robot of virtual position `virtual_m` is from its slot, m: that position's
/// distance from its formation reference `reference_m` (0 without one).
pub fn slot_error_m(virtual_m: Vector2<f64>, reference_m: Option<Vector2<f64>>) -> f64 {
    reference_m.map_or(0.0, |c| (virtual_m - c).norm())
}

/// At most `N` values in place (nothing allocated a tick); a push beyond `N` is dropped.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bounded<T: Copy + Default, const N: usize> {
    items: [T; N],
    len: usize,
}

impl<T: Copy + Default, const N: usize> Default for Bounded<T, N> {
    fn default() -> Self {
        Self {
            items: [T::default(); N],
            len: 0,
        }
    }
}

impl<T: Copy + Default, const N: usize> Bounded<T, N> {
    /// The first `N` of `values`.
    fn of(values: &[T]) -> Self {
        let mut out = Self::default();
        for &v in values {
            out.push(v);
        }
        out
    }

    fn push(&mut self, v: T) {
        if self.len < N {
            self.items[self.len] = v;
            self.len += 1;
        }
    }

    fn as_slice(&self) -> &[T] {
        &self.items[..self.len]
    }

    fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.items[..self.len]
    }
}

/// What a robot tells its neighbours: the probes it sends and relays, the links it
/// holds locked, and the links it is ready to let open (by its neighbours' tags).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WayRoundNews {
    probes: Bounded<Probe, PROBES_MAX>,
    locked: Bounded<u32, LINKS_MAX>,
    ready: Bounded<u32, LINKS_MAX>,
}

impl WayRoundNews {
    /// News of `probes` (the first [`PROBES_MAX`]), `locked` links and links `ready` to
    /// open (the first [`LINKS_MAX`] of each).
    pub fn new(probes: &[Probe], locked: &[u32], ready: &[u32]) -> Self {
        Self {
            probes: Bounded::of(probes),
            locked: Bounded::of(locked),
            ready: Bounded::of(ready),
        }
    }

    /// The tags of the neighbours whose links it is ready to let open: each heard the
    /// other's round probe come round, and neither end holds the link locked.
    pub fn ready(&self) -> &[u32] {
        self.ready.as_slice()
    }

    /// The probes it carries.
    pub fn probes(&self) -> &[Probe] {
        self.probes.as_slice()
    }

    /// The tags of the neighbours whose links it holds locked.
    pub fn locked(&self) -> &[u32] {
        self.locked.as_slice()
    }

    /// Adds `p` unless a probe of the same link is as young; when full, in place of the
    /// probe of the lowest link, if `p`'s link ranks higher: a probe travels only over
    /// links below its own, so the highest links' probes are those that can go far.
    fn offer(&mut self, p: Probe) {
        let held = self.probes.as_mut_slice();
        if let Some(q) = held.iter_mut().find(|q| q.origin == p.origin && q.target == p.target) {
            if p.age_s < q.age_s {
                *q = p;
            }
            return;
        }
        if held.len() < PROBES_MAX {
            self.probes.push(p);
        } else if let Some(lowest) = held.iter_mut().min_by_key(|q| q.rank())
            && p.rank() > lowest.rank()
        {
            *lowest = p;
        }
    }
}

/// A robot's part in freeing links, kept apart (boxed) once it has taken part: most
/// robots never do (no link range), and it is about 1.2 kB.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WayRound {
    part: Option<Box<Part>>,
}

/// What a robot last told its neighbours, the links it released, when it last locked
/// each locked link, and whose probes came round to it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Part {
    news: Option<WayRoundNews>,
    released: Bounded<u32, LINKS_MAX>,
    locks: Bounded<(u32, f64), LINKS_MAX>,
    /// The neighbours whose probes (scouts or round) came round to this robot on the
    /// tick: its own probes of their links are round on the next.
    scouted: Bounded<u32, LINKS_MAX>,
}

impl WayRound {
    /// The tags of the neighbours (and peers lost lately) whose links may open.
    pub fn released(&self) -> &[u32] {
        self.part.as_ref().map_or(&[], |p| p.released.as_slice())
    }

    /// What the robot tells its neighbours, `None` when it takes no part.
    pub fn news(&self) -> Option<&WayRoundNews> {
        self.part.as_ref().and_then(|p| p.news.as_ref())
    }

    /// One tick of robot `tag` at `t_s` on its clock, with its `links` (to its neighbours
    /// and the peers it lost lately, ranked with its own distance from its slot) and the news each
    /// neighbour's state carried (`said`, in the neighbours' order). Takes no part (and
    /// releases nothing) without a link range or with more than [`LINKS_MAX`] neighbours.
    pub fn update(&mut self, tag: u32, links: &Links<'_>, said: &[Option<Arc<WayRoundNews>>], gains: &Gains, t_s: f64) {
        let (neighbours, lately) = (links.neighbours(), links.lately());
        let news_of = |k: usize| said.get(k).and_then(|n| n.as_deref());
        if gains.link_range_m.is_none() || neighbours.len() > LINKS_MAX {
            // Taking no part; cleared only when it took part (most robots never do).
            if let Some(part) = self.part.as_deref_mut()
                && (part.news.is_some() || !part.released.as_slice().is_empty())
            {
                *part = Part::default();
            }
            return;
        }
        // The news is written in place (it is about 0.8 kB); the locks and releases of
        // the last tick are read as this tick's are worked out.
        let part: &mut Part = self.part.get_or_insert_default();
        let (last_locks, last_released, last_scouted) = (part.locks, part.released, part.scouted);
        let out = part.news.insert(WayRoundNews::default());
        for (k, n) in neighbours.iter().enumerate() {
            if links.kept(k) && links.taut(k) {
                out.offer(Probe {
                    origin: tag,
                    target: n.tag,
                    length_m: links.distance_m(k),
                    weight_m: links.weight_m(k),
                    age_s: 0.0,
                    round: last_scouted.as_slice().contains(&n.tag),
                });
            }
        }
        // The links that carry a probe this tick, and the neighbours whose probes came
        // round to this one (by neighbour index).
        let mut carrying = [false; LINKS_MAX];
        // (`round_from`: round probes, which ready a link; `scouted_from`: any.)
        let mut round_from = [false; LINKS_MAX];
        let mut scouted_from = [false; LINKS_MAX];
        for (k, n) in neighbours.iter().enumerate() {
            let Some(news) = news_of(k) else { continue };
            if !links.kept(k) {
                continue;
            }
            for p in news.probes() {
                let age_s = p.age_s + n.age_s;
                if p.probes(tag, n.tag) || links.rank(k) >= p.rank() || age_s > PROBE_AGE_MAX_S + AGE_TOLERANCE_S {
                    continue;
                }
                carrying[k] |= p.round;
                if p.target == tag {
                    for ((from, scouted), m) in round_from.iter_mut().zip(&mut scouted_from).zip(neighbours) {
                        *from |= p.round & (m.tag == p.origin);
                        *scouted |= m.tag == p.origin;
                    }
                } else if p.origin != tag {
                    out.offer(Probe { age_s, ..*p });
                }
            }
        }
        // The links over which this robot sends a round probe the other end may take on.
        for p in out.probes().iter().filter(|p| p.round) {
            let probed = p.rank();
            for (k, n) in neighbours.iter().enumerate() {
                if links.kept(k) && links.rank(k) < probed && !p.probes(tag, n.tag) {
                    carrying[k] = true;
                }
            }
        }
        let mut locks = Bounded::<(u32, f64), LINKS_MAX>::default();
        for (k, n) in neighbours.iter().enumerate() {
            let since_s = if carrying[k] {
                Some(t_s)
            } else {
                last_locks
                    .as_slice()
                    .iter()
                    .find(|&&(x, at_s)| x == n.tag && t_s - at_s < LOCK_HOLD_S)
                    .map(|&(_, at_s)| at_s)
            };
            if let Some(since_s) = since_s {
                locks.push((n.tag, since_s));
                out.locked.push(n.tag);
            }
        }
        let mut released = Bounded::<u32, LINKS_MAX>::default();
        for (k, n) in neighbours.iter().enumerate() {
            let came_round = links.taut(k) && round_from[k];
            let locked_there = news_of(k).is_none_or(|news| news.locked().contains(&tag));
            if came_round && !out.locked().contains(&n.tag) && !locked_there {
                out.ready.push(n.tag);
                // Both ends let it open, or neither: one end alone cannot hold a link
                // the other drives away from.
                if news_of(k).is_some_and(|news| news.ready().contains(&tag)) {
                    released.push(n.tag);
                }
            }
        }
        // A released link that has broken stays released while the peer is remembered.
        for n in lately {
            if last_released.as_slice().contains(&n.tag) {
                released.push(n.tag);
            }
        }
        let mut scouted = Bounded::<u32, LINKS_MAX>::default();
        for (k, n) in neighbours.iter().enumerate() {
            if scouted_from[k] {
                scouted.push(n.tag);
            }
        }
        (part.released, part.locks, part.scouted) = (released, locks, scouted);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Neighbour;
    use crate::types::Pose;
    use nalgebra::Vector2;

    /// A radio of 1.7 m, links kept within 1.6 m: taut from 1.541 m (2 cm within the
    /// 3.9 cm by which a link holds its ends back).
    fn ranged() -> Gains {
        Gains {
            link_range_m: Some(1.7),
            link_margin_m: 0.1,
            ..Gains::default()
        }
    }

    /// Robots standing at `at` (tags 1, 2, ...), `errors_m` from their slots, each tick
    /// hearing the last tick's news of those in range; what each has released after
    /// `ticks`, by tag.
    fn run(at: &[Vector2<f64>], errors_m: &[f64], ticks: usize, mute: Option<u32>) -> Vec<Vec<u32>> {
        let robots = after(at, errors_m, ticks, mute);
        robots.iter().map(|r| r.released().to_vec()).collect()
    }

    /// What each robot of [`run`] last told its neighbours, with none muted.
    fn run_news(at: &[Vector2<f64>], errors_m: &[f64], ticks: usize) -> Vec<WayRoundNews> {
        let robots = after(at, errors_m, ticks, None);
        robots.iter().map(|r| r.news().copied().unwrap_or_default()).collect()
    }

    /// The robots of [`run`] after `ticks`.
    fn after(at: &[Vector2<f64>], errors_m: &[f64], ticks: usize, mute: Option<u32>) -> Vec<WayRound> {
        let gains = ranged();
        let mut robots = vec![WayRound::default(); at.len()];
        for tick in 0..ticks {
            let news: Vec<_> = robots.iter().map(|r| r.news().copied().map(Arc::new)).collect();
            for (i, robot) in robots.iter_mut().enumerate() {
                let heard: Vec<usize> = (0..at.len())
                    .filter(|&j| j != i && (at[j] - at[i]).norm() <= 1.7)
                    .collect();
                let neighbours: Vec<_> = heard
                    .iter()
                    .map(|&j| neighbour(at[j], j as u32 + 1, errors_m[j]))
                    .collect();
                let said: Vec<_> = heard
                    .iter()
                    .map(|&j| {
                        if mute == Some(j as u32 + 1) {
                            None
                        } else {
                            news[j].clone()
                        }
                    })
                    .collect();
                let links = Links::new(i as u32 + 1, at[i], errors_m[i], &neighbours, &[], &gains, 0.1);
                robot.update(i as u32 + 1, &links, &said, &gains, tick as f64 * 0.1);
            }
        }
        robots
    }

    /// A neighbour tagged `tag` at `at`, heard 0.1 s ago, that says it is `error_m` from
    /// its slot.
    fn neighbour(at: Vector2<f64>, tag: u32, error_m: f64) -> Neighbour {
        let mut n = Neighbour::new(Pose::new(at.x, at.y, 0.0), Vector2::zeros());
        n.tag = tag;
        n.age_s = 0.1;
        n.formation_reference_m = Some(at - Vector2::new(error_m, 0.0));
        n
    }

    /// Four robots on a ring of taut links, 1.600, 1.595, 1.590 and 1.585 m from 1-2 on,
    /// its diagonals out of range.
    fn taut_ring() -> Vec<Vector2<f64>> {
        let a = Vector2::new(0.0, 0.0);
        let b = Vector2::new(1.6, 0.0);
        // C at 1.595 from B and D at 1.585 from A, C and D 1.590 apart.
        let d = Vector2::new(0.0, 1.585);
        let c = (0..200_000)
            .map(|k| {
                let angle = std::f64::consts::FRAC_PI_2 + (k as f64 - 100_000.0) * 1e-6;
                b + 1.595 * Vector2::new(angle.cos(), angle.sin())
            })
            .min_by(|p, q| ((p - d).norm() - 1.59).abs().total_cmp(&((q - d).norm() - 1.59).abs()))
            .unwrap();
        vec![a, b, c, d]
    }

    #[test]
    fn the_longest_link_of_a_taut_ring_is_released_at_both_ends_and_no_other() {
        let ring = taut_ring();
        assert!((ring[2] - ring[3]).norm() > 1.589 && (ring[2] - ring[3]).norm() < 1.591);
        let released = run(&ring, &[0.0; 4], 10, None);
        assert_eq!(released, vec![vec![2], vec![1], vec![], vec![]]);
    }

    #[test]
    fn of_a_taut_ring_the_link_whose_robots_are_farthest_from_their_slots_is_released() {
        // Robots 3 and 4 three metres from their slots: their link, the ring's shortest
        // but one, weighs 6 m, the links 2-3 and 4-1 3 m, the link 1-2 nothing.
        let released = run(&taut_ring(), &[0.0, 0.0, 3.0, 3.0], 10, None);
        assert_eq!(released, vec![vec![], vec![], vec![4], vec![3]]);
    }

    #[test]
    fn a_link_with_no_way_round_is_never_released() {
        // The ring without the link 3-4: a path 4-1-2-3, every link taut.
        let mut path = taut_ring();
        path[3] += Vector2::new(-0.3, 0.0);
        assert!((path[3] - path[2]).norm() > 1.7 && (path[3] - path[0]).norm() < 1.7);
        assert_eq!(run(&path, &[0.0; 4], 40, None), vec![Vec::<u32>::new(); 4]);
    }

    #[test]
    fn no_link_to_a_robot_that_sends_no_news_is_released() {
        // Robot 2 hears robot 1's probe come round, but robot 1 cannot hear that robot 2
        // is ready: neither end lets the link open.
        let released = run(&taut_ring(), &[0.0; 4], 10, Some(2));
        assert_eq!(released, vec![Vec::<u32>::new(); 4]);
        assert_eq!(run(&taut_ring(), &[0.0; 4], 10, None)[1], vec![1]);
    }

    /// Robot 1's probe of its link to robot 2 of the taut ring, 0.2 s old, round or a
    /// scout.
    fn of_1_2(round: bool) -> Probe {
        Probe {
            origin: 1,
            target: 2,
            length_m: 1.6,
            weight_m: 0.0,
            age_s: 0.2,
            round,
        }
    }

    /// One tick of robot 2 of the taut ring at `t_s`, hearing robots 1 and 3 say `said`.
    fn tick_2(robot: &mut WayRound, said: &[Option<Arc<WayRoundNews>>; 2], t_s: f64) {
        let ring = taut_ring();
        let neighbours = [neighbour(ring[0], 1, 0.0), neighbour(ring[2], 3, 0.0)];
        let gains = ranged();
        let links = Links::new(2, ring[1], 0.0, &neighbours, &[], &gains, 0.1);
        robot.update(2, &links, said, &gains, t_s);
    }

    #[test]
    fn a_link_opens_when_both_ends_are_ready_and_neither_holds_it_locked() {
        // Robot 2 hears robot 1's round probe come round through 3; robot 1 says it holds
        // their link locked, or that it is ready to let it open, or neither.
        let probe = of_1_2(true);
        let cases = [
            (vec![], vec![2], vec![1], vec![1]),
            (vec![], vec![], vec![1], vec![]),
            (vec![2], vec![], vec![], vec![]),
        ];
        for (locked, ready, says_ready, released) in cases {
            let said = [
                Some(Arc::new(WayRoundNews::new(&[], &locked, &ready))),
                Some(Arc::new(WayRoundNews::new(&[probe], &[], &[]))),
            ];
            let mut robot = WayRound::default();
            tick_2(&mut robot, &said, 1.0);
            let told = robot.news().map(|n| n.ready().to_vec());
            assert_eq!(
                (robot.released(), told),
                (released.as_slice(), Some(says_ready)),
                "robot 1 locks {locked:?}, is ready for {ready:?}"
            );
        }
    }

    #[test]
    fn nothing_is_released_or_sent_without_a_link_range() {
        let mut robot = WayRound::default();
        let n = Neighbour::new(Pose::new(1.59, 0.0, 0.0), Vector2::zeros());
        let neighbours = [n];
        let links = Links::new(1, Vector2::zeros(), 0.0, &neighbours, &[], &Gains::default(), 0.1);
        robot.update(1, &links, &[], &Gains::default(), 0.0);
        assert_eq!((robot.released(), robot.news()), (&[][..], None));
    }

    #[test]
    fn a_scout_locks_nothing_and_readies_nothing_and_makes_the_next_probe_round() {
        // Robot 2 hears robot 1's probe come round through 3, a scout or a round probe.
        for round in [false, true] {
            let probe = of_1_2(round);
            let said = [
                Some(Arc::new(WayRoundNews::new(&[], &[], &[2]))),
                Some(Arc::new(WayRoundNews::new(&[probe], &[], &[]))),
            ];
            let mut robot = WayRound::default();
            tick_2(&mut robot, &said, 1.0);
            let news = robot.news().copied().unwrap_or_default();
            let (ready, locked): (&[u32], &[u32]) = if round { (&[1], &[3]) } else { (&[], &[]) };
            assert_eq!((news.ready(), news.locked()), (ready, locked), "round {round}");
            // Either way it came round: robot 2's own probe of the link is round on the next
            // tick, a scout again on the tick after one without it, and round once it came
            // round again.
            let own = |robot: &WayRound| {
                robot
                    .news()
                    .and_then(|n| n.probes().iter().find(|p| p.origin == 2 && p.target == 1).copied())
                    .map(|p| p.round)
            };
            let unheard = [said[0].clone(), Some(Arc::new(WayRoundNews::default()))];
            tick_2(&mut robot, &unheard, 1.1);
            assert_eq!(own(&robot), Some(true), "round {round}");
            tick_2(&mut robot, &unheard, 1.2);
            assert_eq!(own(&robot), Some(false), "round {round}");
            tick_2(&mut robot, &said, 1.3);
            tick_2(&mut robot, &said, 1.4);
            assert_eq!(own(&robot), Some(true), "round {round}");
        }
    }

    #[test]
    fn a_round_probe_relayed_locks_the_link_it_came_by_and_the_links_it_goes_on_by() {
        // Robot 2 hears, from robot 1, a probe of a link elsewhere that outranks its own
        // (weighing 10 m): it takes it on from 1 and relays it to 3.
        for round in [false, true] {
            let probe = Probe {
                origin: 5,
                target: 6,
                weight_m: 10.0,
                ..of_1_2(round)
            };
            let said = [Some(Arc::new(WayRoundNews::new(&[probe], &[], &[]))), None];
            let mut robot = WayRound::default();
            tick_2(&mut robot, &said, 1.0);
            let news = robot.news().copied().unwrap_or_default();
            assert!(news.probes().iter().any(|p| p.origin == 5), "relayed");
            let locked: &[u32] = if round { &[1, 3] } else { &[] };
            assert_eq!(news.locked(), locked, "round {round}");
        }
    }

    #[test]
    fn the_probes_of_a_link_with_no_way_round_lock_nothing() {
        // The taut path 4-1-2-3: its probes never come round, so they stay scouts.
        let mut path = taut_ring();
        path[3] += Vector2::new(-0.3, 0.0);
        for locked in run_news(&path, &[0.0; 4], 40).iter().map(WayRoundNews::locked) {
            assert_eq!(locked, &[] as &[u32]);
        }
    }

    #[test]
    fn a_full_list_keeps_the_probes_of_the_highest_links() {
        let mut news = WayRoundNews::default();
        let probe = |k: u32| Probe {
            origin: k,
            target: 100,
            length_m: f64::from((k * 7) % 20),
            weight_m: 0.0,
            age_s: 0.0,
            round: false,
        };
        for k in 0..PROBES_MAX as u32 + 4 {
            news.offer(probe(k));
        }
        let mut kept: Vec<Rank> = news.probes().iter().map(Probe::rank).collect();
        kept.sort();
        let mut all: Vec<Rank> = (0..PROBES_MAX as u32 + 4).map(|k| probe(k).rank()).collect();
        all.sort();
        assert_eq!(kept, all[4..]);
        // A younger copy of a probe held replaces it; an older one does not.
        let held = news.probes()[0];
        news.offer(Probe {
            age_s: held.age_s + 1.0,
            ..held
        });
        assert_eq!(news.probes()[0], held);
        news.offer(Probe { age_s: -1.0, ..held });
        assert_eq!(news.probes()[0].age_s, -1.0);
    }
}
