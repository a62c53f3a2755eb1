//! The receiving side of the wire: decode, check the session and sequence number, and
//! count every rejection per sender and reason (the counters `mesh-node` logs and `list`
//! shows).
//!
//! A state is in order when its session epoch is above the last one heard from that
//! sender (the robot restarted: its sequence numbers start again), or equal to it with
//! a higher sequence number. So a robot restarted while its old session is still
//! within its lease, or frozen rather than gone, is heard at once, and an old state
//! replayed is still refused.

use crate::authority::{Authority, CommandKind};
use crate::controller::Formation;
use crate::id::RobotId;
use crate::wire::{self, DigestMsg, PoseInMsg, Reject, RejectReason, Signature, StateMsg, StopMsg};
use foldhash::HashMap as FastMap;
use std::collections::BTreeMap;

/// At most this many distinct senders get their own counters; the rest share one.
pub const MAX_TRACKED_SENDERS: usize = 1024;
/// The sender name counters use once [`MAX_TRACKED_SENDERS`] is reached.
pub const OTHER_SENDERS: &str = "(other)";
/// Rejections from one sender are logged at most this often, s.
pub const LOG_INTERVAL_S: f64 = 1.0;

/// Rejection counts of one sender, by [`RejectReason::index`].
pub type Counts = [u64; RejectReason::ALL.len()];

/// A command as it arrived: decoded, and, if it came signed, the bytes the signature
/// covers with the signature (checked by [`Inbox::authorize`] once the command is
/// known to be new, so a flood of stale copies costs no signature checks).
#[derive(Debug, Clone, PartialEq)]
pub struct Arrived<T> {
    /// The command.
    pub command: T,
    /// The command's own bytes and its signature.
    pub signed: Option<(Vec<u8>, Signature)>,
}

/// Decoder state for one node.
#[derive(Debug, Default, Clone)]
pub struct Inbox {
    // Looked up for every state heard: a fast hash, not an ordered map.
    last_seq: FastMap<RobotId, (u64, u64)>,
    rejects: BTreeMap<String, Counts>,
    last_logged_s: BTreeMap<String, f64>,
}

/// What to do with a rejection after it was counted.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejected {
    /// Who sent it (the key's id segment, or [`OTHER_SENDERS`]).
    pub sender: String,
    /// Why.
    pub reject: Reject,
    /// True when this sender's rejections were not logged within the last second.
    pub log_now: bool,
}

impl Inbox {
    /// A fresh inbox.
    pub fn new() -> Self {
        Self::default()
    }

    fn count(&mut self, sender: &str, reject: Reject, now_s: f64) -> Rejected {
        let name = if self.rejects.contains_key(sender) || self.rejects.len() < MAX_TRACKED_SENDERS {
            sender.chars().take(64).collect::<String>()
        } else {
            OTHER_SENDERS.to_owned()
        };
        self.rejects.entry(name.clone()).or_insert([0; RejectReason::ALL.len()])[reject.reason.index()] += 1;
        let last = self.last_logged_s.get(&name).copied();
        let log_now = last.is_none_or(|t| now_s - t >= LOG_INTERVAL_S || now_s < t);
        if log_now {
            self.last_logged_s.insert(name.clone(), now_s);
        }
        Rejected {
            sender: name,
            reject,
            log_now,
        }
    }

    /// Decodes a state published on the key whose id segment is `key_id`, at `now_s`.
    pub fn state(&mut self, key_id: &str, bytes: &[u8], now_s: f64) -> Result<StateMsg, Rejected> {
        let m = wire::decode_state(bytes, key_id).map_err(|r| self.count(key_id, r, now_s))?;
        self.in_order(&m, now_s)?;
        Ok(m)
    }

    /// Checks the order of a state already decoded (a simulator passing typed
    /// messages): its session and sequence number against the sender's last.
    fn in_order(&mut self, m: &StateMsg, now_s: f64) -> Result<(), Rejected> {
        let now = (m.session.unwrap_or(0), m.seq);
        let last = match self.last_seq.entry(m.id) {
            std::collections::hash_map::Entry::Vacant(v) => {
                v.insert(now);
                return Ok(());
            }
            std::collections::hash_map::Entry::Occupied(mut o) => {
                if now > *o.get() {
                    o.insert(now);
                    return Ok(());
                }
                *o.get()
            }
        };
        let detail = if now.0 < last.0 {
            format!("session {} after {}", now.0, last.0)
        } else {
            format!("seq {} after {}", m.seq, last.1)
        };
        let reject = Reject {
            reason: RejectReason::Replay,
            detail,
        };
        Err(self.count(m.id.as_str(), reject, now_s))
    }

    /// Forgets a sender's last sequence number (its session ended; a new one starts
    /// counting again).
    pub fn forget(&mut self, id: &RobotId) {
        self.last_seq.remove(id);
    }

    /// Decodes a formation, signed or not, from `sender` (for the counters).
    pub fn formation(&mut self, sender: &str, bytes: &[u8], now_s: f64) -> Result<Arrived<Formation>, Rejected> {
        Self::command(bytes, wire::decode_formation).map_err(|r| self.count(sender, r, now_s))
    }

    /// Decodes a stop message, signed or not, from `sender`.
    pub fn stop(&mut self, sender: &str, bytes: &[u8], now_s: f64) -> Result<Arrived<StopMsg>, Rejected> {
        Self::command(bytes, wire::decode_stop).map_err(|r| self.count(sender, r, now_s))
    }

    fn command<T>(bytes: &[u8], decode: fn(&[u8]) -> Result<T, Reject>) -> Result<Arrived<T>, Reject> {
        let (own, signature) = wire::open_signed(bytes)?;
        let command = decode(&own)?;
        Ok(Arrived {
            command,
            signed: signature.map(|s| (own.into_owned(), s)),
        })
    }

    /// Checks a command's signature against `authority` (counted as
    /// [`RejectReason::Unauthorized`] when it fails); returns the operator who signed.
    pub fn authorize<T>(
        &mut self,
        sender: &str,
        authority: &Authority,
        kind: CommandKind,
        arrived: &Arrived<T>,
        now_s: f64,
    ) -> Result<RobotId, Rejected> {
        let (own, signature) = match &arrived.signed {
            Some((own, signature)) => (own.as_slice(), Some(signature)),
            None => (&[][..], None),
        };
        authority
            .verify(kind, own, signature)
            .map_err(|e| self.count(sender, wire::reject(RejectReason::Unauthorized, e.to_string()), now_s))
    }

    /// Decodes a digest published on the key whose id segment is `key_id`.
    pub fn digest(&mut self, key_id: &str, bytes: &[u8], now_s: f64) -> Result<DigestMsg, Rejected> {
        wire::decode_digest(bytes, key_id).map_err(|r| self.count(key_id, r, now_s))
    }

    /// Decodes an external pose from `sender`.
    pub fn pose_in(&mut self, sender: &str, bytes: &[u8], now_s: f64) -> Result<PoseInMsg, Rejected> {
        wire::decode_pose_in(bytes).map_err(|r| self.count(sender, r, now_s))
    }

    /// Rejection counts per sender.
    pub fn rejects(&self) -> &BTreeMap<String, Counts> {
        &self.rejects
    }

    /// Rejections by reason, over all senders.
    pub fn rejected_by_reason(&self) -> Counts {
        let mut by_reason: Counts = Default::default();
        for counts in self.rejects.values() {
            for (total, n) in by_reason.iter_mut().zip(counts) {
                *total += n;
            }
        }
        by_reason
    }

    /// Rejections over all senders and reasons.
    pub fn rejected(&self) -> u64 {
        self.rejects.values().flat_map(|c| c.iter()).sum()
    }

    /// Rejections counted for `reason`, over all senders.
    pub fn total(&self, reason: RejectReason) -> u64 {
        self.rejects.values().map(|c| c[reason.index()]).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Mode, Pose};
    use crate::wire::encode_state;

    fn state(seq: u64) -> Vec<u8> {
        encode_state(&StateMsg::new(
            RobotId::new("r1").unwrap(),
            seq,
            0.0,
            Pose::new(0.0, 0.0, 0.0),
            Mode::Hold,
        ))
    }

    fn state_of(session: u64, seq: u64) -> Vec<u8> {
        let mut m = wire::decode_state(&state(seq), "r1").unwrap();
        m.session = Some(session);
        encode_state(&m)
    }

    #[test]
    fn a_new_session_is_heard_at_once_and_an_old_one_is_refused() {
        let mut inbox = Inbox::new();
        assert!(inbox.state("r1", &state_of(100, 4000), 0.0).is_ok());
        assert!(
            inbox.state("r1", &state_of(200, 1), 0.1).is_ok(),
            "restarted: seq 1 of a newer session"
        );
        let r = inbox.state("r1", &state_of(100, 4001), 0.2).unwrap_err();
        assert_eq!(r.reject.reason, RejectReason::Replay);
        assert_eq!(r.reject.detail, "session 100 after 200");
        assert!(inbox.state("r1", &state_of(200, 2), 0.3).is_ok());
    }

    #[test]
    fn replays_are_rejected_until_the_sender_is_forgotten() {
        let mut inbox = Inbox::new();
        assert!(inbox.state("r1", &state(5), 0.0).is_ok());
        let r = inbox.state("r1", &state(5), 0.1).unwrap_err();
        assert_eq!(r.reject.reason, RejectReason::Replay);
        assert!(inbox.state("r1", &state(4), 0.2).is_err());
        assert!(inbox.state("r1", &state(6), 0.3).is_ok());
        inbox.forget(&RobotId::new("r1").unwrap());
        assert!(
            inbox.state("r1", &state(0), 0.4).is_ok(),
            "a new session counts from 0 again"
        );
        assert_eq!(inbox.total(RejectReason::Replay), 2);
        assert_eq!(inbox.rejects()["r1"][RejectReason::Replay.index()], 2);
    }

    #[test]
    fn logging_is_rate_limited_per_sender() {
        let mut inbox = Inbox::new();
        let first = inbox.state("x", b"garbage", 10.0).unwrap_err();
        let second = inbox.state("x", b"garbage", 10.5).unwrap_err();
        let third = inbox.state("x", b"garbage", 11.0).unwrap_err();
        assert!(first.log_now && !second.log_now && third.log_now);
        assert_eq!(inbox.total(RejectReason::Undecodable), 3);
    }

    #[test]
    fn senders_beyond_the_cap_share_one_counter() {
        let mut inbox = Inbox::new();
        for k in 0..MAX_TRACKED_SENDERS + 10 {
            let _ = inbox.state(&format!("s{k}"), b"x", 0.0);
        }
        assert_eq!(inbox.rejects().len(), MAX_TRACKED_SENDERS + 1);
        assert_eq!(inbox.rejects()[OTHER_SENDERS][RejectReason::Undecodable.index()], 10);
    }
}
