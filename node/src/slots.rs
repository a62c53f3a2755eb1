//! Slots that change hands, **beyond the paper**: with [`Gains::trade_slots`], two
//! neighbours trade the formation slots they hold when the trade brings both nearer on
//! the whole, so that a robot whose slot lies across the fleet does not have to pass
//! every robot in between (on a short radio, one by one along a file of links). This is
//! the decentralised assignment of D-CAPT (Turpin, Michael & Kumar 2014): a trade
//! between robots at `p_i` and `p_j` holding offsets `o_i` and `o_j` shortens their
//! summed squared distances to their slots by `2 (p_i − p_j) · (o_j − o_i)`, about any
//! centre, so each end judges it from its own pose and the other's state, and two robots
//! at their slots never trade.
//!
//! A trade must move both slots or neither, across lost states. The robot of the lower
//! tag offers; the other takes the offered slot at once and says so; the offerer, hearing
//! that, takes the slot left. An offer lasts [`OFFER_S`]: one whose taking was not heard
//! by then is over, and the robot that took it, hearing the offerer no longer offer,
//! takes its own slot back. Each end is in one trade at a time, so a slot only ever
//! moves between the two robots of a trade and comes back to the one that left it: two
//! robots hold one slot for the ticks between a taking and its being heard. A trade
//! whose two robots lose each other for good in those ticks leaves a slot held twice
//! (docs/control-law.md, known limits). An offerer trades again only once it hears the
//! other no longer say it took; after an offer that ended untaken, also once the other
//! is no longer its neighbour (it still holds the slot it offered, so the other, if it
//! took and comes back, hears it no longer offer and takes its own back).
//!
//! Pairwise trades that each shorten the distances can leave a robot **left out**: on
//! a short radio a ring of robots closes round all but one, which hangs inside it from
//! one robot of the ring and holds the one free slot, across the ring. Handing that
//! slot along the ring to the gap would shorten the distances by far, but its first
//! trade, between the robot left out and the one it hangs from, lengthens them, so it
//! is never made. So a robot beyond its reach of its slot that has come no nearer to it
//! for [`LEFT_OUT_S`], with one neighbour alone within reach that holds its own slot
//! (within [`HOLDING_M`] of it), offers that neighbour its slot **handed down** (`hand`
//! on the wire): the neighbour takes it whatever it gains. The trades on from there
//! shorten the distances as any other. The robot that handed a slot down takes no
//! trade that gives it back for [`HOLD_BACK_S`].
//!
//! [`Gains::trade_slots`]: crate::control::Gains::trade_slots

use crate::RobotId;
use nalgebra::Vector2;

/// How long an offer lasts, s.
pub const OFFER_S: f64 = 1.0;
/// The least a trade must shorten the two robots' summed squared distances to their
/// slots by, m²: below it a trade is not worth the disturbance of the consensus, whose
/// virtual positions move with the slots.
pub const GAIN_MIN_M2: f64 = 0.05;
/// How long a robot beyond its reach of its slot may come no nearer to it before it
/// counts as left out and hands its slot down to the one robot it hangs from, s.
pub const LEFT_OUT_S: f64 = 10.0;
/// How much nearer to its slot a robot must come to count as coming nearer, m.
pub const PROGRESS_M: f64 = 0.1;
/// How near its slot a robot must be to take a slot handed down, m: one that holds its
/// own place in the formation, not one still on its way.
pub const HOLDING_M: f64 = 0.5;
/// How long a robot that handed its slot down takes no trade that gives it back, s.
pub const HOLD_BACK_S: f64 = 20.0;

/// An offer of the offerer's slot for the slot of the robot tagged `to`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Offer {
    /// The tag of the robot it is made to.
    pub to: u32,
    /// The slot offered (the offerer's).
    pub give: RobotId,
    /// The slot asked for (the other robot's).
    pub take: RobotId,
    /// Handed down by a robot left out: taken whatever it gains.
    pub handed_down: bool,
}

/// An offer taken: the robot now holds the offerer's slot and left `left`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Took {
    /// The offerer's tag.
    pub from: u32,
    /// The slot the robot left, the offerer's to take.
    pub left: RobotId,
}

/// What a robot says of its slot: the state's `slot`, `offer` and `took`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SlotNews {
    /// The slot it holds, when not its own.
    pub slot: Option<RobotId>,
    /// The offer it makes.
    pub offer: Option<Offer>,
    /// The offer it took and waits to hear taken up.
    pub took: Option<Took>,
}

impl SlotNews {
    /// The slot held by robot `id` that says this.
    pub fn slot_of(&self, id: RobotId) -> RobotId {
        self.slot.unwrap_or(id)
    }
}

/// A neighbour as the trades see it.
#[derive(Debug, Clone, Copy)]
pub struct Peer {
    /// Its tag.
    pub tag: u32,
    /// Its id.
    pub id: RobotId,
    /// Where it is now, m (world frame).
    pub position_m: Vector2<f64>,
    /// What its last state said of its slot.
    pub news: SlotNews,
    /// How far it is from the slot it holds by its state, m (`way_round::error_m`).
    pub error_m: f64,
}

impl Peer {
    fn slot(&self) -> RobotId {
        self.news.slot_of(self.id)
    }
}

/// The robot itself, as the trades see it.
#[derive(Debug, Clone, Copy)]
pub struct Me {
    /// Its tag.
    pub tag: u32,
    /// Its id.
    pub id: RobotId,
    /// Where it is, m (world frame).
    pub position_m: Vector2<f64>,
    /// How far a neighbour may be to trade with, m: on a radio of limited range, the
    /// distance within which the link to it is kept while they trade (`range − margin`).
    pub reach_m: f64,
    /// How far it is from the slot it holds, m (by its formation reference).
    pub error_m: f64,
}

/// A robot's slot and the trade it is in.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Slots {
    news: SlotNews,
    /// When the offer made was first made, s.
    offered_at_s: f64,
    /// The tag of the robot its last offer went to, until that robot is heard no longer
    /// saying it took it: till then this robot's slot stays as that robot will judge it.
    /// With whether that offer was taken (this robot holds the slot it asked for).
    settling: Option<(u32, bool)>,
    /// The slot it last handed down, and when: not taken back for [`HOLD_BACK_S`].
    handed: Option<(RobotId, f64)>,
    /// The slot it holds, the nearest it came to it, m, and when, s.
    progress: Option<(RobotId, f64, f64)>,
}

impl Slots {
    /// The slot held by robot `id`.
    pub fn slot(&self, id: RobotId) -> RobotId {
        self.news.slot_of(id)
    }

    /// What the robot says of its slot, `None` while it holds its own in no trade.
    pub fn news(&self) -> Option<SlotNews> {
        let said = self.news.slot.is_some() || self.news.offer.is_some() || self.news.took.is_some();
        said.then_some(self.news)
    }

    /// The slot it holds when not its own.
    pub fn held(&self) -> Option<RobotId> {
        self.news.slot
    }

    /// The tag of the robot this one is trading with (offering to, having taken from,
    /// or settling with), whose link it keeps on a radio of limited range.
    pub fn partner(&self) -> Option<u32> {
        (self.news.offer.map(|o| o.to))
            .or(self.news.took.map(|t| t.from))
            .or(self.settling.map(|(to, _)| to))
    }

    /// One tick at `t_s`: the trade under way moves on, or a new one is taken or offered
    /// among `peers` (the robot's neighbours), with the formation's offsets by slot from
    /// `offset_of`.
    pub fn step(&mut self, me: Me, peers: &[Peer], offset_of: impl Fn(RobotId) -> Option<Vector2<f64>>, t_s: f64) {
        let mine = self.slot(me.id);
        self.progress = match self.progress {
            Some((slot, nearest_m, at_s)) if slot == mine && me.error_m > nearest_m - PROGRESS_M => {
                Some((slot, nearest_m, at_s))
            }
            _ => Some((mine, me.error_m, t_s)),
        };
        let left_out = me.error_m > me.reach_m && self.progress.is_some_and(|(_, _, at_s)| t_s - at_s >= LEFT_OUT_S);
        let find = |tag: u32| peers.iter().find(|p| p.tag == tag);
        if let Some(took) = self.news.took {
            if let Some(p) = find(took.from) {
                if p.slot() == took.left {
                    self.news.took = None;
                } else if p.news.offer.is_none_or(|o| o.to != me.tag) {
                    self.hold(me.id, took.left);
                    self.news.took = None;
                }
            }
            return;
        }
        if let Some(offer) = self.news.offer {
            let taken = find(offer.to).is_some_and(|p| {
                p.slot() == offer.give
                    && p.news.took
                        == Some(Took {
                            from: me.tag,
                            left: offer.take,
                        })
            });
            if taken {
                if offer.handed_down {
                    self.handed = Some((offer.give, t_s));
                }
                self.hold(me.id, offer.take);
                self.news.offer = None;
                self.settling = Some((offer.to, true));
            } else if t_s - self.offered_at_s >= OFFER_S {
                self.news.offer = None;
                self.settling = Some((offer.to, false));
            }
            return;
        }
        if let Some((to, taken)) = self.settling {
            match find(to) {
                Some(p) if p.news.took.is_none_or(|t| t.from != me.tag) => self.settling = None,
                // Gone (no longer a neighbour) after an offer that ended untaken: this
                // robot still holds the slot it offered, so whatever it trades now, the
                // other, if it took and comes back, hears it no longer offer and takes
                // its own slot back. After a taken offer it waits: trading on the slot
                // taken would make the other, back, take its own again.
                None if !taken => self.settling = None,
                _ => return,
            }
        }
        // What trading `mine` for `theirs` with a robot at `p_m` shortens the two robots'
        // summed squared distances by, m².
        let gain = |p_m: Vector2<f64>, theirs: RobotId| {
            let (o_me, o_them) = (offset_of(mine)?, offset_of(theirs)?);
            Some(2.0 * (me.position_m - p_m).dot(&(o_them - o_me)))
        };
        let within = |p: &Peer| (p.position_m - me.position_m).norm() <= me.reach_m;
        let handed_back = |slot: RobotId| {
            self.handed
                .is_some_and(|(h, at_s)| h == slot && t_s - at_s < HOLD_BACK_S)
        };
        let offered = peers
            .iter()
            .filter(|p| within(p))
            .filter_map(|p| {
                p.news
                    .offer
                    .filter(|o| o.to == me.tag && o.take == mine && o.give == p.slot())
                    .map(|o| (p, o))
            })
            .min_by_key(|(p, _)| p.tag);
        if let Some((p, offer)) = offered
            && (offer.handed_down || gain(p.position_m, offer.give).is_some_and(|g| g > 0.0))
            && !handed_back(offer.give)
        {
            self.hold(me.id, offer.give);
            self.news.took = Some(Took {
                from: p.tag,
                left: mine,
            });
            return;
        }
        let best = peers
            .iter()
            .filter(|p| p.tag > me.tag && within(p) && p.news.offer.is_none() && p.news.took.is_none())
            .filter(|p| !handed_back(p.slot()))
            .filter_map(|p| Some((p, gain(p.position_m, p.slot())?)))
            .filter(|&(_, g)| g >= GAIN_MIN_M2)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        // A robot left out that hangs from one robot alone hands its slot down to it:
        // a trade that lengthens their distances, for the trades from there on to
        // shorten them (a slot held across a ring of robots passes along the ring).
        let mut reached = peers.iter().filter(|p| within(p));
        let handed_to = match (best, reached.next(), reached.next()) {
            (None, Some(p), None)
                if left_out
                    && p.error_m <= HOLDING_M
                    && !handed_back(p.slot())
                    && p.news.offer.is_none()
                    && p.news.took.is_none() =>
            {
                Some(p)
            }
            _ => None,
        };
        if let Some((p, handed_down)) = best.map(|(p, _)| (p, false)).or(handed_to.map(|p| (p, true))) {
            self.news.offer = Some(Offer {
                to: p.tag,
                give: mine,
                take: p.slot(),
                handed_down,
            });
            self.offered_at_s = t_s;
        }
    }

    /// Holds `slot`, said only when it is not the robot's own.
    fn hold(&mut self, id: RobotId, slot: RobotId) {
        self.news.slot = (slot != id).then_some(slot);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(s: &str) -> RobotId {
        RobotId::new(s).unwrap()
    }

    /// Two robots, each standing at the other's slot: `a` (tag 1) at (1, 0) with slot
    /// offset (0, 0), `b` (tag 2) at (0, 0) with offset (1, 0).
    struct Pair {
        robots: [(Me, Slots); 2],
    }

    impl Pair {
        fn new() -> Self {
            let me = |tag, name, x| Me {
                tag,
                id: id(name),
                position_m: Vector2::new(x, 0.0),
                reach_m: f64::INFINITY,
                error_m: 0.0,
            };
            Self {
                robots: [(me(1, "a", 1.0), Slots::default()), (me(2, "b", 0.0), Slots::default())],
            }
        }

        /// One tick at `t_s`, each robot hearing the other's last news when `heard` says
        /// so for it.
        fn tick(&mut self, t_s: f64, heard: [bool; 2]) {
            let offset_of = |slot: RobotId| Some(Vector2::new(if slot == id("a") { 0.0 } else { 1.0 }, 0.0));
            // Each robot as the other hears it, from the news of the last tick.
            let said = self.robots.map(|(me, slots)| Peer {
                tag: me.tag,
                id: me.id,
                position_m: me.position_m,
                news: slots.news().unwrap_or_default(),
                error_m: 0.0,
            });
            for ((k, (me, slots)), hears) in self.robots.iter_mut().enumerate().zip(heard) {
                let peers: &[Peer] = if hears { &said[1 - k..2 - k] } else { &[] };
                slots.step(*me, peers, offset_of, t_s);
            }
        }

        fn slots(&self) -> [RobotId; 2] {
            [self.robots[0].1.slot(id("a")), self.robots[1].1.slot(id("b"))]
        }

        fn idle(&self) -> bool {
            self.robots
                .iter()
                .all(|(_, s)| s.news().is_none_or(|n| n.offer.is_none() && n.took.is_none()))
        }
    }

    #[test]
    fn two_robots_at_each_others_slots_trade() {
        let mut pair = Pair::new();
        for k in 0..4 {
            pair.tick(0.1 * f64::from(k), [true, true]);
        }
        assert_eq!(pair.slots(), [id("b"), id("a")]);
        assert!(pair.idle());
        // At their slots now, they trade no more.
        for k in 4..20 {
            pair.tick(0.1 * f64::from(k), [true, true]);
        }
        assert_eq!(pair.slots(), [id("b"), id("a")]);
    }

    #[test]
    fn an_offer_whose_taking_is_never_heard_ends_with_both_slots_back() {
        let mut pair = Pair::new();
        pair.tick(0.0, [true, true]); // a offers
        pair.tick(0.1, [true, true]); // b takes
        // a hears nothing until its offer is over; b still hears a.
        let mut t_s = 0.2;
        while t_s < OFFER_S + 0.3 {
            pair.tick(t_s, [false, true]);
            t_s += 0.1;
        }
        assert_eq!(pair.slots()[0], id("a"), "a never took b's slot");
        assert_eq!(pair.slots()[1], id("b"), "b took its own back once a no longer offered");
    }

    #[test]
    fn a_slot_moves_only_in_a_whole_trade_whatever_is_lost() {
        // Every pattern of lost news over the first ticks: the two slots are each held
        // by one robot once the trade is over.
        for pattern in 0u32..(1 << 12) {
            let mut pair = Pair::new();
            for k in 0..40u32 {
                let lost = |bit: u32| k < 6 && pattern & (1 << (2 * k + bit)) != 0;
                pair.tick(0.1 * f64::from(k), [!lost(0), !lost(1)]);
            }
            let [a, b] = pair.slots();
            assert!(pair.idle(), "pattern {pattern:b}");
            assert_ne!(a, b, "pattern {pattern:b}: one slot held twice");
        }
    }

    #[test]
    fn a_robot_left_out_hands_its_slot_down_to_the_robot_it_hangs_from_and_does_not_take_it_back() {
        // `a` (tag 1) at the origin holds a slot 10 m off to the left, beyond its
        // reach; `b` (tag 2), 1 m to its right, is at its own slot. Trading lengthens
        // their summed squared distances (by 22 m²), so no trade is made for a gain.
        let offset_of = |slot: RobotId| Some(Vector2::new(if slot == id("a") { -10.0 } else { 1.0 }, 0.0));
        let me = |tag, name, x| Me {
            tag,
            id: id(name),
            position_m: Vector2::new(x, 0.0),
            reach_m: 1.5,
            error_m: 0.0,
        };
        let (a, b) = (me(1, "a", 0.0), me(2, "b", 1.0));
        // Where they stand, the formation's reference at the origin.
        let error_m = |me: &Me, slots: &Slots| (me.position_m - offset_of(slots.slot(me.id)).unwrap()).norm();
        let slots_at = |until_s: f64, robots: &mut [(Me, Slots); 2]| {
            let mut t_s = 0.0;
            while t_s < until_s {
                let said = robots.map(|(me, slots)| Peer {
                    tag: me.tag,
                    id: me.id,
                    position_m: me.position_m,
                    news: slots.news().unwrap_or_default(),
                    error_m: error_m(&me, &slots),
                });
                for (k, (me, slots)) in robots.iter_mut().enumerate() {
                    let me = Me {
                        error_m: error_m(me, slots),
                        ..*me
                    };
                    slots.step(me, &said[1 - k..2 - k], offset_of, t_s);
                }
                t_s += 0.1;
            }
            [robots[0].1.slot(id("a")), robots[1].1.slot(id("b"))]
        };
        let mut robots = [(a, Slots::default()), (b, Slots::default())];
        assert_eq!(
            slots_at(LEFT_OUT_S - 1.0, &mut robots),
            [id("a"), id("b")],
            "not yet left out"
        );
        let mut robots = [(a, Slots::default()), (b, Slots::default())];
        assert_eq!(
            slots_at(LEFT_OUT_S + 1.0, &mut robots),
            [id("b"), id("a")],
            "handed down"
        );
        let mut robots = [(a, Slots::default()), (b, Slots::default())];
        assert_eq!(
            slots_at(LEFT_OUT_S + HOLD_BACK_S - 1.0, &mut robots),
            [id("b"), id("a")],
            "not taken back"
        );
    }

    #[test]
    fn an_offerer_whose_offer_ended_untaken_waits_for_no_robot_gone() {
        let mut pair = Pair::new();
        pair.tick(0.0, [true, true]); // a offers
        // b never hears the offer, and a hears b no more.
        let mut t_s = 0.1;
        while t_s < OFFER_S + 0.3 {
            pair.tick(t_s, [false, false]);
            t_s += 0.1;
        }
        assert_eq!(pair.robots[0].1.partner(), None, "a waits for no one");
        assert_eq!(pair.slots(), [id("a"), id("b")]);
    }
}
