//! The wire format: CBOR maps with text keys (RFC 8949), as `docs/wire.md` specifies.
//!
//! Encoding goes through the serde types below with `cbor4ii`. Decoding first reads a
//! generic CBOR value and checks it field by field, so every rejection has a precise
//! reason ([`RejectReason`]): too large, undecodable, unknown version, missing field,
//! wrong type, id not matching the key, non-finite number, coordinate out of range.
//! (Replays are judged by the receiver, which knows the last sequence number.) Nothing
//! here panics on any input. Integers are accepted where a number is expected, so a
//! client that writes `0` for `0.0` (Python's `cbor2` does) is understood.

use crate::control::lineage::Lineage;
use crate::control::spread::{Extent, Extreme};
use crate::control::way_round::{LINKS_MAX, PROBES_MAX, Probe, WayRoundNews};
use crate::control::{Mode, Objective, Pose};
use crate::controller::Formation;
use crate::id::RobotId;
use crate::route::{self, Hops};
use crate::slots::{Offer, SlotNews, Took};
use cbor4ii::core::Value;
use cbor4ii::core::dec::{Decode, Read};
use cbor4ii::core::utils::SliceReader;
use nalgebra::Vector2;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The schema version this node writes and accepts.
pub const SCHEMA_VERSION: u64 = 1;
/// Largest payload accepted, bytes.
pub const MAX_PAYLOAD_BYTES: usize = 4096;
/// Largest coordinate accepted, m (either sign).
pub const MAX_COORDINATE_M: f64 = 1e6;
/// Longest heading reference accepted (`href`): a robot's starts shorter than 2 and
/// consensus only mixes references.
pub const MAX_HEADING_REFERENCE: f64 = 2.0;

/// Why a message was rejected; each is counted per sender.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum RejectReason {
    /// Larger than [`MAX_PAYLOAD_BYTES`].
    Oversized,
    /// Not one well-formed CBOR value.
    Undecodable,
    /// `v` is not [`SCHEMA_VERSION`].
    UnknownVersion,
    /// A required field is absent.
    MissingField,
    /// A field has the wrong type or shape.
    WrongType,
    /// `id` differs from the id in the key expression (or the key's id is invalid).
    IdMismatch,
    /// A number is NaN or infinite.
    NonFinite,
    /// A coordinate is beyond [`MAX_COORDINATE_M`], an `ext` distance is negative, or a
    /// state's `href` is longer than [`MAX_HEADING_REFERENCE`].
    OutOfRange,
    /// `seq` is not above the last one from that sender (replay or reorder).
    Replay,
    /// A command without a valid operator signature where the fleet's access policy
    /// requires one (`crate::authority`).
    Unauthorized,
}

impl RejectReason {
    /// Every reason, in a fixed order (for counters and reports).
    pub const ALL: [RejectReason; 10] = [
        RejectReason::Oversized,
        RejectReason::Undecodable,
        RejectReason::UnknownVersion,
        RejectReason::MissingField,
        RejectReason::WrongType,
        RejectReason::IdMismatch,
        RejectReason::NonFinite,
        RejectReason::OutOfRange,
        RejectReason::Replay,
        RejectReason::Unauthorized,
    ];

    /// A stable snake_case name.
    pub fn as_str(self) -> &'static str {
        match self {
            RejectReason::Oversized => "oversized",
            RejectReason::Undecodable => "undecodable",
            RejectReason::UnknownVersion => "unknown_version",
            RejectReason::MissingField => "missing_field",
            RejectReason::WrongType => "wrong_type",
            RejectReason::IdMismatch => "id_mismatch",
            RejectReason::NonFinite => "non_finite",
            RejectReason::OutOfRange => "out_of_range",
            RejectReason::Replay => "replay",
            RejectReason::Unauthorized => "unauthorized",
        }
    }

    /// Position in [`RejectReason::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// A rejection: the reason and a human-readable detail.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {detail}", reason.as_str())]
pub struct Reject {
    /// Why.
    pub reason: RejectReason,
    /// What exactly (field name, value).
    pub detail: String,
}

/// Builds a rejection.
pub(crate) fn reject(reason: RejectReason, detail: impl Into<String>) -> Reject {
    Reject {
        reason,
        detail: detail.into(),
    }
}

/// A robot's state, as published on `mesh/<fleet>/state/<id>`.
#[derive(Debug, Clone, PartialEq)]
pub struct StateMsg {
    /// Sender id (must match the key).
    pub id: RobotId,
    /// Strictly increasing per sender session.
    pub seq: u64,
    /// Sender's clock, s.
    pub t_s: f64,
    /// Pose, world frame.
    pub pose: Pose,
    /// Last commanded linear speed, m/s.
    pub cmd_v_mps: f64,
    /// Last commanded angular speed, rad/s.
    pub cmd_w_radps: f64,
    /// Mode.
    pub mode: Mode,
    /// Formation revision held.
    pub rev: u64,
    /// How many neighbours the robot used on this tick (optional on the wire).
    pub neighbours: Option<u32>,
    /// How many messages the robot has rejected so far (optional on the wire).
    pub rejected: Option<u64>,
    /// How far into its feed-forward bump the robot is, s: negative while its start is
    /// still ahead (while it drives at the peak with no start set: minus the delay it
    /// would wait; optional on the wire; sent while the robot regulates to the
    /// formation).
    pub bump_s: Option<f64>,
    /// The tag of the robot that set that bump start (optional on the wire; sent with
    /// `bump`).
    pub bump_origin: Option<u32>,
    /// The robot's heading reference, the vector its heading consensus runs on
    /// (optional on the wire; `mesh_node::control::heading_reference`).
    pub heading_reference: Option<Vector2<f64>>,
    /// The lineage of the heading reference (optional on the wire;
    /// `mesh_node::control::lineage`).
    pub heading_lineage: Option<Lineage>,
    /// The fleet's extent as the robot sees it (optional on the wire; sent while the
    /// robot regulates to the formation; `mesh_node::control::spread`).
    pub extent: Option<Extent>,
    /// The robot's formation reference, the point its position consensus runs on, in
    /// the frame of virtual positions (optional on the wire; sent while the robot
    /// regulates to the formation; `mesh_node::control::formation_reference`).
    pub formation_reference_m: Option<Vector2<f64>>,
    /// The lineage of the formation reference (optional on the wire; sent with it).
    pub formation_lineage: Option<Lineage>,
    /// The probes the robot sends and relays, the links it holds locked and those it is
    /// ready to let open (optional on the wire: `way`, with the scouts in `scout`; sent
    /// while it regulates to the formation on a radio of limited range;
    /// `mesh_node::control::way_round`).
    pub way_round: Option<Arc<WayRoundNews>>,
    /// The formation slot the robot holds when not its own, and the trade it is in
    /// (optional on the wire: `slot`, `offer` and `took`; `mesh_node::slots`); `None`
    /// when it says none of them (boxed: most robots never trade, and it is about 150
    /// bytes a state).
    pub slots: Option<Box<SlotNews>>,
    /// The robot's hop counts to the holder of each formation slot, by the slot's place
    /// in the formation's order (optional on the wire: `hops`; sent while it regulates
    /// to the formation on a radio of limited range; `crate::route`).
    pub hops: Option<Hops>,
    /// The sender's session epoch: a robot restarted takes a higher one, so its new
    /// states are not replays of the old session's (optional on the wire; absent
    /// counts as 0).
    pub session: Option<u64>,
    /// The newest stop or resume the robot holds (optional on the wire): a robot that
    /// hears a newer one from a neighbour takes it and passes it on.
    pub halt: Option<Halt>,
    /// States this robot's receive queue dropped so far (optional on the wire).
    pub dropped: Option<u64>,
}

impl StateMsg {
    /// A state with only the required fields: command zero, formation revision 0, every
    /// optional field absent (what an older client sends).
    pub fn new(id: RobotId, seq: u64, t_s: f64, pose: Pose, mode: Mode) -> Self {
        Self {
            id,
            seq,
            t_s,
            pose,
            cmd_v_mps: 0.0,
            cmd_w_radps: 0.0,
            mode,
            rev: 0,
            neighbours: None,
            rejected: None,
            bump_s: None,
            bump_origin: None,
            heading_reference: None,
            heading_lineage: None,
            extent: None,
            formation_reference_m: None,
            formation_lineage: None,
            way_round: None,
            slots: None,
            hops: None,
            session: None,
            halt: None,
            dropped: None,
        }
    }
}

/// A stop or resume with its epoch, as a robot holds and announces it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Halt {
    /// The epoch the operator gave it: a higher one replaces a lower one.
    pub epoch: u64,
    /// True: stopped; false: running.
    pub stopped: bool,
}

/// Stop all robots, or resume, as published on `mesh/<fleet>/stop` by an operator and
/// passed on robot to robot on `mesh/<fleet>/relay/stop/<id>`.
#[derive(Debug, Clone, PartialEq)]
pub struct StopMsg {
    /// True: stop; false: resume.
    pub stop: bool,
    /// Why (free text, for logs).
    pub reason: String,
    /// Its epoch (optional on the wire): a higher one replaces a lower one, and only a
    /// message with an epoch travels beyond the robots that hear the operator.
    pub epoch: Option<u64>,
}

/// Most robots one digest may carry.
pub const MAX_DIGEST_ROBOTS: usize = 64;

/// What a robot knows of another robot of its fleet, as a digest carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DigestEntry {
    /// The robot.
    pub id: RobotId,
    /// Radio hops from the digest's sender (0: the sender itself).
    pub hops: u32,
    /// How old the information is at the sender, s.
    pub age_s: f64,
    /// Pose, world frame.
    pub pose: Pose,
    /// Mode.
    pub mode: Mode,
    /// Formation revision held.
    pub rev: u64,
    /// Stop or resume held.
    pub halt: Halt,
    /// Neighbours it used.
    pub neighbours: u32,
    /// States its receive queue dropped.
    pub dropped: u64,
}

/// A robot's digest of its fleet, as published on `mesh/<fleet>/digest/<id>`: itself
/// and a rotating share of the robots it knows of, so robots, `mesh-node list` and
/// `mesh-viz` see robots they cannot hear.
#[derive(Debug, Clone, PartialEq)]
pub struct DigestMsg {
    /// Sender id (must match the key).
    pub id: RobotId,
    /// Sender's clock, s.
    pub t_s: f64,
    /// The robots, the sender first.
    pub robots: Vec<DigestEntry>,
}

/// An external pose for one robot, as published on `mesh/<fleet>/pose_in/<id>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseInMsg {
    /// The source's clock, s.
    pub t_s: f64,
    /// Pose, world frame.
    pub pose: Pose,
}

#[derive(Serialize)]
struct StateWire<'a> {
    v: u64,
    id: &'a str,
    seq: u64,
    t: f64,
    pose: [f64; 3],
    cmd: [f64; 2],
    mode: &'static str,
    rev: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    neighbours: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    rejected: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    bump: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    bori: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    href: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hlin: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ext: Option<[(f64, u32, u32); 4]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    fref: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    flin: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    way: Option<WayWire>,
    #[serde(skip_serializing_if = "Option::is_none")]
    scout: Option<Vec<ProbeWire>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    slot: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    offer: Option<(u32, &'a str, &'a str)>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hand: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    took: Option<(u32, &'a str)>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hops: Option<HopsWire<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sess: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    halt: Option<(u64, bool)>,
    #[serde(skip_serializing_if = "Option::is_none")]
    dropped: Option<u64>,
}

/// `hops`: the counts as one CBOR byte string, not an array of integers.
struct HopsWire<'a>(&'a [u8]);

impl Serialize for HopsWire<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_bytes(self.0)
    }
}

/// A probe `[origin, target, length_m, age_s, weight_m]`.
type ProbeWire = (u32, u32, f64, f64, f64);

/// `way`: the round probes, the locked links' tags and the tags of the links ready to open.
type WayWire = (Vec<ProbeWire>, Vec<u32>, Vec<u32>);

/// The probes of `news` that are round (`way`) or scouts (`scout`), as written.
fn probes_wire(news: &WayRoundNews, round: bool) -> Vec<ProbeWire> {
    news.probes()
        .iter()
        .filter(|p| p.round == round)
        .map(|p| {
            (
                p.origin,
                p.target,
                p.length_m,
                p.age_s,
                p.weight_m.min(2.0 * MAX_COORDINATE_M),
            )
        })
        .collect()
}

#[derive(Serialize)]
struct FormationWire<'a> {
    v: u64,
    rev: u64,
    mode: &'static str,
    offsets: BTreeMap<&'a str, [f64; 2]>,
}

#[derive(Serialize)]
struct StopWire<'a> {
    v: u64,
    stop: bool,
    reason: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    epoch: Option<u64>,
}

type DigestEntryWire<'a> = (&'a str, u32, f64, [f64; 3], &'static str, u64, (u64, bool), u32, u64);

#[derive(Serialize)]
struct DigestWire<'a> {
    v: u64,
    id: &'a str,
    t: f64,
    robots: Vec<DigestEntryWire<'a>>,
}

#[derive(Serialize)]
struct PoseInWire {
    v: u64,
    t: f64,
    pose: [f64; 3],
}

fn to_cbor<T: Serialize>(value: &T) -> Vec<u8> {
    // Serialising these plain structs into a Vec cannot fail short of running out of
    // memory, which aborts anyway.
    cbor4ii::serde::to_vec(Vec::new(), value).unwrap_or_default()
}

/// Encodes a state message.
pub fn encode_state(m: &StateMsg) -> Vec<u8> {
    to_cbor(&StateWire {
        v: SCHEMA_VERSION,
        id: m.id.as_str(),
        seq: m.seq,
        t: m.t_s,
        pose: [m.pose.position_m.x, m.pose.position_m.y, m.pose.heading_rad],
        cmd: [m.cmd_v_mps, m.cmd_w_radps],
        mode: m.mode.as_str(),
        rev: m.rev,
        neighbours: m.neighbours,
        rejected: m.rejected,
        bump: m.bump_s,
        bori: m.bump_origin,
        href: m.heading_reference.map(|z| [z.x, z.y]),
        hlin: m.heading_lineage.map(|l| l.0),
        ext: m.extent.map(|e| e.0.map(|x| (x.ahead_m, x.hops, x.origin))),
        fref: m.formation_reference_m.map(|c| [c.x, c.y]),
        flin: m.formation_lineage.map(|l| l.0),
        way: m
            .way_round
            .as_deref()
            .map(|w| (probes_wire(w, true), w.locked().to_vec(), w.ready().to_vec())),
        // Written with `way` even when empty: it says the robot sends scouts.
        scout: m.way_round.as_deref().map(|w| probes_wire(w, false)),
        slot: m.slots.as_ref().and_then(|n| n.slot.as_ref()).map(RobotId::as_str),
        offer: (m.slots.as_ref().and_then(|n| n.offer.as_ref())).map(|o| (o.to, o.give.as_str(), o.take.as_str())),
        hand: (m.slots.as_ref().and_then(|n| n.offer.as_ref())).and_then(|o| o.handed_down.then_some(true)),
        took: (m.slots.as_ref().and_then(|n| n.took.as_ref())).map(|t| (t.from, t.left.as_str())),
        hops: m.hops.as_deref().map(HopsWire),
        sess: m.session,
        halt: m.halt.map(|h| (h.epoch, h.stopped)),
        dropped: m.dropped,
    })
}

/// Encodes a formation message.
pub fn encode_formation(f: &Formation) -> Vec<u8> {
    to_cbor(&FormationWire {
        v: SCHEMA_VERSION,
        rev: f.rev,
        mode: f.objective.as_str(),
        offsets: f.offsets_m.iter().map(|(id, o)| (id.as_str(), [o.x, o.y])).collect(),
    })
}

/// Encodes a stop (or resume) message.
pub fn encode_stop(m: &StopMsg) -> Vec<u8> {
    to_cbor(&StopWire {
        v: SCHEMA_VERSION,
        stop: m.stop,
        reason: &m.reason,
        epoch: m.epoch,
    })
}

/// Encodes a digest.
pub fn encode_digest(m: &DigestMsg) -> Vec<u8> {
    to_cbor(&DigestWire {
        v: SCHEMA_VERSION,
        id: m.id.as_str(),
        t: m.t_s,
        robots: m
            .robots
            .iter()
            .map(|e| {
                (
                    e.id.as_str(),
                    e.hops,
                    e.age_s,
                    [e.pose.position_m.x, e.pose.position_m.y, e.pose.heading_rad],
                    e.mode.as_str(),
                    e.rev,
                    (e.halt.epoch, e.halt.stopped),
                    e.neighbours,
                    e.dropped,
                )
            })
            .collect(),
    })
}

/// Encodes an external pose.
pub fn encode_pose_in(m: &PoseInMsg) -> Vec<u8> {
    to_cbor(&PoseInWire {
        v: SCHEMA_VERSION,
        t: m.t_s,
        pose: [m.pose.position_m.x, m.pose.position_m.y, m.pose.heading_rad],
    })
}

/// The fields of a decoded CBOR map with text keys.
struct Fields(Vec<(Value, Value)>);

fn open(bytes: &[u8]) -> Result<Fields, Reject> {
    if bytes.len() > MAX_PAYLOAD_BYTES {
        return Err(reject(
            RejectReason::Oversized,
            format!("{} bytes > {MAX_PAYLOAD_BYTES}", bytes.len()),
        ));
    }
    let mut reader = SliceReader::new(bytes);
    let value = Value::decode(&mut reader).map_err(|e| reject(RejectReason::Undecodable, format!("{e:?}")))?;
    let rest = reader.fill(1).map(|r| !r.as_ref().is_empty()).unwrap_or(false);
    if rest {
        return Err(reject(RejectReason::Undecodable, "trailing bytes after the CBOR value"));
    }
    let Value::Map(entries) = value else {
        return Err(reject(RejectReason::WrongType, "the payload is not a CBOR map"));
    };
    let fields = Fields(entries);
    let v = fields.u64("v")?;
    if v != SCHEMA_VERSION {
        return Err(reject(
            RejectReason::UnknownVersion,
            format!("v = {v}, this node knows {SCHEMA_VERSION}"),
        ));
    }
    Ok(fields)
}

impl Fields {
    fn get(&self, name: &str) -> Result<&Value, Reject> {
        self.0
            .iter()
            .find_map(|(k, v)| matches!(k, Value::Text(t) if t == name).then_some(v))
            .ok_or_else(|| reject(RejectReason::MissingField, format!("no field {name:?}")))
    }

    fn u64(&self, name: &str) -> Result<u64, Reject> {
        match self.get(name)? {
            Value::Integer(i) => u64::try_from(*i).map_err(|_| {
                reject(
                    RejectReason::WrongType,
                    format!("{name:?} = {i} is not an unsigned 64-bit integer"),
                )
            }),
            _ => Err(reject(RejectReason::WrongType, format!("{name:?} is not an integer"))),
        }
    }

    /// Field `name` read with `read`, or `None` when the message leaves it out.
    fn optional<T>(
        &self,
        name: &str,
        read: impl FnOnce(&Self, &str) -> Result<T, Reject>,
    ) -> Result<Option<T>, Reject> {
        match self.get(name) {
            Ok(_) => read(self, name).map(Some),
            Err(_) => Ok(None),
        }
    }

    fn bool(&self, name: &str) -> Result<bool, Reject> {
        match self.get(name)? {
            Value::Bool(b) => Ok(*b),
            _ => Err(reject(RejectReason::WrongType, format!("{name:?} is not a boolean"))),
        }
    }

    fn text(&self, name: &str) -> Result<&str, Reject> {
        match self.get(name)? {
            Value::Text(t) => Ok(t),
            _ => Err(reject(RejectReason::WrongType, format!("{name:?} is not text"))),
        }
    }

    fn number(&self, name: &str) -> Result<f64, Reject> {
        number(self.get(name)?, name)
    }

    fn numbers<const N: usize>(&self, name: &str) -> Result<[f64; N], Reject> {
        numbers(self.get(name)?, name)
    }
}

fn number(v: &Value, name: &str) -> Result<f64, Reject> {
    let x = match v {
        Value::Float(f) => *f,
        Value::Integer(i) => *i as f64,
        _ => return Err(reject(RejectReason::WrongType, format!("{name:?} is not a number"))),
    };
    if x.is_finite() {
        Ok(x)
    } else {
        Err(reject(RejectReason::NonFinite, format!("{name:?} = {x}")))
    }
}

fn numbers<const N: usize>(v: &Value, name: &str) -> Result<[f64; N], Reject> {
    let Value::Array(items) = v else {
        return Err(reject(RejectReason::WrongType, format!("{name:?} is not an array")));
    };
    if items.len() != N {
        return Err(reject(
            RejectReason::WrongType,
            format!("{name:?} has {} items, not {N}", items.len()),
        ));
    }
    let mut out = [0.0; N];
    for (slot, item) in out.iter_mut().zip(items) {
        *slot = number(item, name)?;
    }
    Ok(out)
}

fn coordinate(x: f64, name: &str) -> Result<f64, Reject> {
    if x.abs() <= MAX_COORDINATE_M {
        Ok(x)
    } else {
        Err(reject(
            RejectReason::OutOfRange,
            format!("{name:?} coordinate {x} beyond {MAX_COORDINATE_M} m"),
        ))
    }
}

fn heading_reference(fields: &Fields, name: &str) -> Result<Vector2<f64>, Reject> {
    let z = Vector2::from(fields.numbers::<2>(name)?);
    if z.norm() <= MAX_HEADING_REFERENCE {
        Ok(z)
    } else {
        Err(reject(
            RejectReason::OutOfRange,
            format!("{name:?} is {} long, more than {MAX_HEADING_REFERENCE}", z.norm()),
        ))
    }
}

/// `hlin`, `flin`: a lineage (`mesh_node::control::lineage`), read by `from_wire`, which
/// allows `flags` above the 32-bit tag.
fn lineage(fields: &Fields, name: &str, from_wire: fn(u64) -> Option<Lineage>, flags: &str) -> Result<Lineage, Reject> {
    let raw = fields.u64(name)?;
    from_wire(raw).ok_or_else(|| {
        reject(
            RejectReason::OutOfRange,
            format!("{name:?} is {raw}: not a 32-bit tag with {flags}"),
        )
    })
}

fn small_integer(v: &Value, name: &str) -> Result<u32, Reject> {
    match v {
        Value::Integer(i) => u32::try_from(*i).map_err(|_| {
            reject(
                RejectReason::WrongType,
                format!("{name:?}: {i} is not an unsigned 32-bit integer"),
            )
        }),
        _ => Err(reject(RejectReason::WrongType, format!("{name:?}: not an integer"))),
    }
}

/// `ext`: four `[ahead_m, hops, origin]` triples.
fn extent(fields: &Fields, name: &str) -> Result<Extent, Reject> {
    let items = match fields.get(name)? {
        Value::Array(items) if items.len() == 4 => items,
        _ => {
            return Err(reject(
                RejectReason::WrongType,
                format!("{name:?} is not an array of 4"),
            ));
        }
    };
    let mut out = Extent::alone(0);
    for (slot, item) in out.0.iter_mut().zip(items) {
        let triple = match item {
            Value::Array(t) if t.len() == 3 => t,
            _ => {
                return Err(reject(
                    RejectReason::WrongType,
                    format!("{name:?}: an item is not [m, hops, origin]"),
                ));
            }
        };
        let ahead_m = number(&triple[0], name)?;
        if !(0.0..=2.0 * MAX_COORDINATE_M).contains(&ahead_m) {
            return Err(reject(
                RejectReason::OutOfRange,
                format!("{name:?}: {ahead_m} m is negative or beyond the coordinates"),
            ));
        }
        *slot = Extreme {
            ahead_m,
            hops: small_integer(&triple[1], name)?,
            origin: small_integer(&triple[2], name)?,
        };
    }
    Ok(out)
}

/// What a probe that is not one is told.
const NOT_A_PROBE: &str =
    "a probe is not [origin, target, length_m, age_s] or [origin, target, length_m, age_s, weight_m]";

/// `way`: `[probes, locked, ready]` (`ready` absent from an older client: none), with the
/// scouts of `scout`. An older client writes no `scout`, and its probes are read as
/// scouts: it locks a link for less time than this release's probes may take to come
/// round (4 s against 6 s), so no way round through it readies a link. At most
/// [`PROBES_MAX`] probes `[origin, target, length_m, age_s, weight_m]` in the two
/// together (lengths and weights within the coordinates, ages not negative; an older
/// client's probe, without the weight, weighs nothing) and at most [`LINKS_MAX`] tags in
/// each list. A `scout` without a `way` is not read.
fn way_round(fields: &Fields, name: &str) -> Result<WayRoundNews, Reject> {
    let wrong = |what: &str| reject(RejectReason::WrongType, format!("{name:?}: {what}"));
    let none = Vec::new();
    let (probes, locked, ready) = match fields.get(name)? {
        Value::Array(parts) => match parts.as_slice() {
            [Value::Array(p), Value::Array(l)] => (p, l, &none),
            [Value::Array(p), Value::Array(l), Value::Array(r)] => (p, l, r),
            _ => return Err(wrong("not [probes, locked] or [probes, locked, ready]")),
        },
        _ => return Err(wrong("not an array")),
    };
    // Beside `scout`, the probes in `way` are round; without it (an older client), scouts.
    let (scouts, way_is_round) = match fields.get("scout") {
        Err(_) => (&none, false),
        Ok(Value::Array(scouts)) => (scouts, true),
        Ok(_) => return Err(reject(RejectReason::WrongType, "\"scout\": not an array")),
    };
    if probes.len() + scouts.len() > PROBES_MAX || locked.len() > LINKS_MAX || ready.len() > LINKS_MAX {
        return Err(reject(
            RejectReason::OutOfRange,
            format!(
                "{name:?}: {} probes and scouts, {} locked links and {} ready, above {PROBES_MAX}, {LINKS_MAX} and {LINKS_MAX}",
                probes.len() + scouts.len(),
                locked.len(),
                ready.len()
            ),
        ));
    }
    let mut read = Vec::with_capacity(probes.len() + scouts.len());
    // Each probe with whether it is round and the field it came in, for a bad one's reason.
    for (item, round, field) in probes
        .iter()
        .map(|p| (p, way_is_round, name))
        .chain(scouts.iter().map(|p| (p, false, "scout")))
    {
        read.push(probe(item, round, field)?);
    }
    let tags = |list: &[Value]| {
        list.iter()
            .map(|t| small_integer(t, name))
            .collect::<Result<Vec<_>, _>>()
    };
    Ok(WayRoundNews::new(&read, &tags(locked)?, &tags(ready)?))
}

/// One probe of the field `name`, a round one or a scout.
fn probe(item: &Value, round: bool, name: &str) -> Result<Probe, Reject> {
    let Value::Array(q) = item else {
        return Err(reject(RejectReason::WrongType, format!("{name:?}: {NOT_A_PROBE}")));
    };
    let (origin, target, length, age, weight) = match q.as_slice() {
        [origin, target, length, age] => (origin, target, length, age, None),
        [origin, target, length, age, weight] => (origin, target, length, age, Some(weight)),
        _ => return Err(reject(RejectReason::WrongType, format!("{name:?}: {NOT_A_PROBE}"))),
    };
    let (length_m, age_s) = (number(length, name)?, number(age, name)?);
    let weight_m = weight.map_or(Ok(0.0), |w| number(w, name))?;
    let within = |x: f64| (0.0..=2.0 * MAX_COORDINATE_M).contains(&x);
    if !within(length_m) || !within(weight_m) || age_s < 0.0 {
        return Err(reject(
            RejectReason::OutOfRange,
            format!("{name:?}: a probe of a link {length_m} m long weighing {weight_m} m, {age_s} s old"),
        ));
    }
    Ok(Probe {
        origin: small_integer(origin, name)?,
        target: small_integer(target, name)?,
        length_m,
        weight_m,
        age_s,
        round,
    })
}

/// A formation slot: the id of the robot whose offset it is.
fn slot_id(v: &Value, name: &str) -> Result<RobotId, Reject> {
    match v {
        Value::Text(t) => RobotId::new(t).map_err(|e| reject(RejectReason::WrongType, format!("{name:?}: {e}"))),
        _ => Err(reject(RejectReason::WrongType, format!("{name:?}: a slot is not text"))),
    }
}

/// `offer`: `[to, give, take]`, a tag and two slots, handed down if the state says `hand`.
fn offer(fields: &Fields, name: &str) -> Result<Offer, Reject> {
    match fields.get(name)? {
        Value::Array(items) if items.len() == 3 => Ok(Offer {
            to: small_integer(&items[0], name)?,
            give: slot_id(&items[1], name)?,
            take: slot_id(&items[2], name)?,
            handed_down: fields.optional("hand", Fields::bool)?.unwrap_or(false),
        }),
        _ => Err(reject(
            RejectReason::WrongType,
            format!("{name:?} is not [to, give, take]"),
        )),
    }
}

/// `took`: `[from, left]`, a tag and a slot.
fn took(fields: &Fields, name: &str) -> Result<Took, Reject> {
    match fields.get(name)? {
        Value::Array(items) if items.len() == 2 => Ok(Took {
            from: small_integer(&items[0], name)?,
            left: slot_id(&items[1], name)?,
        }),
        _ => Err(reject(RejectReason::WrongType, format!("{name:?} is not [from, left]"))),
    }
}

/// `hops`: a byte string of one to [`route::SLOTS_MAX`] hop counts.
fn hops(fields: &Fields, name: &str) -> Result<Hops, Reject> {
    match fields.get(name)? {
        Value::Bytes(b) if !b.is_empty() && b.len() <= route::SLOTS_MAX => Ok(Hops::from(&b[..])),
        Value::Bytes(b) => Err(reject(
            RejectReason::OutOfRange,
            format!("{name:?} holds {} counts, not 1 to {}", b.len(), route::SLOTS_MAX),
        )),
        _ => Err(reject(
            RejectReason::WrongType,
            format!("{name:?} is not a byte string"),
        )),
    }
}

/// `halt`: `[epoch, stopped]`.
fn halt(fields: &Fields, name: &str) -> Result<Halt, Reject> {
    match fields.get(name)? {
        Value::Array(items) if items.len() == 2 => {
            let epoch = match &items[0] {
                Value::Integer(i) => u64::try_from(*i).ok(),
                _ => None,
            };
            match (epoch, &items[1]) {
                (Some(epoch), Value::Bool(stopped)) => Ok(Halt {
                    epoch,
                    stopped: *stopped,
                }),
                _ => Err(reject(
                    RejectReason::WrongType,
                    format!("{name:?} is not [epoch, stopped]"),
                )),
            }
        }
        _ => Err(reject(
            RejectReason::WrongType,
            format!("{name:?} is not an array of 2"),
        )),
    }
}

/// A point within the coordinate range.
fn point(fields: &Fields, name: &str) -> Result<Vector2<f64>, Reject> {
    let [x, y] = fields.numbers::<2>(name)?;
    Ok(Vector2::new(coordinate(x, name)?, coordinate(y, name)?))
}

fn pose(fields: &Fields) -> Result<Pose, Reject> {
    let [x, y, theta] = fields.numbers::<3>("pose")?;
    Ok(Pose::new(coordinate(x, "pose")?, coordinate(y, "pose")?, theta))
}

fn mode(name: &str) -> Result<Mode, Reject> {
    Mode::from_name(name).ok_or_else(|| reject(RejectReason::WrongType, format!("mode {name:?} is not a known mode")))
}

/// The `id` of a message published on the key of robot `key_id`: it must be that id.
fn sender(f: &Fields, key_id: &str) -> Result<RobotId, Reject> {
    let id_text = f.text("id")?;
    if id_text != key_id {
        return Err(reject(
            RejectReason::IdMismatch,
            format!("id {id_text:?} published on the key of {key_id:?}"),
        ));
    }
    RobotId::new(id_text).map_err(|e| reject(RejectReason::IdMismatch, e.to_string()))
}

/// Decodes and validates a state message published on the key of robot `key_id`.
pub fn decode_state(bytes: &[u8], key_id: &str) -> Result<StateMsg, Reject> {
    let f = open(bytes)?;
    let id = sender(&f, key_id)?;
    let [cmd_v_mps, cmd_w_radps] = f.numbers::<2>("cmd")?;
    Ok(StateMsg {
        id,
        seq: f.u64("seq")?,
        t_s: f.number("t")?,
        pose: pose(&f)?,
        cmd_v_mps,
        cmd_w_radps,
        mode: mode(f.text("mode")?)?,
        rev: f.u64("rev")?,
        neighbours: f
            .optional("neighbours", Fields::u64)?
            .map(|n| n.min(u64::from(u32::MAX)) as u32),
        rejected: f.optional("rejected", Fields::u64)?,
        bump_s: f.optional("bump", Fields::number)?,
        bump_origin: f.optional("bori", |f, name| small_integer(f.get(name)?, name))?,
        heading_reference: f.optional("href", heading_reference)?,
        heading_lineage: f.optional("hlin", |f, name| {
            lineage(f, name, Lineage::heading_from_wire, "the unsettled flag (2^32)")
        })?,
        extent: f.optional("ext", extent)?,
        formation_reference_m: f.optional("fref", point)?,
        formation_lineage: f.optional("flin", |f, name| {
            lineage(
                f,
                name,
                Lineage::formation_from_wire,
                "the unsettled (2^32) and uncentred (2^33) flags",
            )
        })?,
        way_round: f.optional("way", way_round)?.map(Arc::new),
        slots: Some(Box::new(SlotNews {
            slot: f.optional("slot", |f, name| slot_id(f.get(name)?, name))?,
            offer: f.optional("offer", offer)?,
            took: f.optional("took", took)?,
        }))
        .filter(|n| **n != SlotNews::default()),
        hops: f.optional("hops", hops)?,
        session: f.optional("sess", Fields::u64)?,
        halt: f.optional("halt", halt)?,
        dropped: f.optional("dropped", Fields::u64)?,
    })
}

/// An operator's signature on a command (`crate::authority`): the signer's
/// certificate and the ECDSA signature, both DER.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Signature {
    /// The signer's X.509 certificate.
    pub cert_der: Vec<u8>,
    /// The ECDSA P-256 SHA-256 signature (ASN.1 DER).
    pub sig_der: Vec<u8>,
}

/// A signed command: `{v, signed: <the command's bytes>, cert, sig}`.
pub fn encode_signed(command: &[u8], signature: &Signature) -> Vec<u8> {
    use cbor4ii::core::enc::Encode;
    let text = |t: &str| Value::Text(t.to_owned());
    let envelope = Value::Map(vec![
        (text("v"), Value::Integer(i128::from(SCHEMA_VERSION))),
        (text("signed"), Value::Bytes(command.to_vec())),
        (text("cert"), Value::Bytes(signature.cert_der.clone())),
        (text("sig"), Value::Bytes(signature.sig_der.clone())),
    ]);
    let mut out = cbor4ii::core::utils::BufWriter::new(Vec::new());
    // Writing into a Vec cannot fail short of running out of memory.
    let _ = envelope.encode(&mut out);
    out.into_inner()
}

/// A command as it arrived: its own bytes and, if it came signed, the signature. An
/// unsigned command is its own bytes; a signed one is the envelope of
/// [`encode_signed`].
pub fn open_signed(bytes: &[u8]) -> Result<(std::borrow::Cow<'_, [u8]>, Option<Signature>), Reject> {
    let f = open(bytes)?;
    let Ok(signed) = f.get("signed") else {
        return Ok((std::borrow::Cow::Borrowed(bytes), None));
    };
    let field = |v: &Value, name: &str| match v {
        Value::Bytes(b) => Ok(b.clone()),
        _ => Err(reject(
            RejectReason::WrongType,
            format!("{name:?} is not a byte string"),
        )),
    };
    let command = field(signed, "signed")?;
    let signature = Signature {
        cert_der: field(f.get("cert")?, "cert")?,
        sig_der: field(f.get("sig")?, "sig")?,
    };
    Ok((std::borrow::Cow::Owned(command), Some(signature)))
}

/// Decodes and validates a formation message.
pub fn decode_formation(bytes: &[u8]) -> Result<Formation, Reject> {
    let f = open(bytes)?;
    let name = f.text("mode")?;
    let objective = Objective::from_name(name)
        .ok_or_else(|| reject(RejectReason::WrongType, format!("formation mode {name:?} is not known")))?;
    let Value::Map(entries) = f.get("offsets")? else {
        return Err(reject(RejectReason::WrongType, "\"offsets\" is not a map"));
    };
    let mut offsets_m = BTreeMap::new();
    for (k, v) in entries {
        let Value::Text(name) = k else {
            return Err(reject(RejectReason::WrongType, "an offsets key is not text"));
        };
        let id = RobotId::new(name).map_err(|e| reject(RejectReason::WrongType, format!("offsets key: {e}")))?;
        let [x, y] = numbers::<2>(v, "offsets")?;
        offsets_m.insert(id, Vector2::new(coordinate(x, "offsets")?, coordinate(y, "offsets")?));
    }
    Ok(Formation {
        rev: f.u64("rev")?,
        objective,
        offsets_m,
    })
}

/// Decodes and validates a stop message.
pub fn decode_stop(bytes: &[u8]) -> Result<StopMsg, Reject> {
    let f = open(bytes)?;
    let reason = match f.get("reason") {
        Ok(Value::Text(t)) => t.clone(),
        Ok(_) => return Err(reject(RejectReason::WrongType, "\"reason\" is not text")),
        Err(_) => String::new(),
    };
    Ok(StopMsg {
        stop: f.bool("stop")?,
        reason,
        epoch: f.optional("epoch", Fields::u64)?,
    })
}

fn digest_entry(v: &Value) -> Result<DigestEntry, Reject> {
    const NAME: &str = "robots";
    let shape = || {
        reject(
            RejectReason::WrongType,
            "a \"robots\" item is not [id, hops, age, pose, mode, rev, halt, neighbours, dropped]",
        )
    };
    let Value::Array(items) = v else { return Err(shape()) };
    let [id, hops, age, pose, mode_name, rev, halt_value, neighbours, dropped] = items.as_slice() else {
        return Err(shape());
    };
    let Value::Text(id) = id else { return Err(shape()) };
    let id = RobotId::new(id).map_err(|e| reject(RejectReason::WrongType, format!("{NAME}: {e}")))?;
    let [x, y, theta] = numbers::<3>(pose, NAME)?;
    let Value::Text(mode_name) = mode_name else {
        return Err(shape());
    };
    let integer = |v: &Value| match v {
        Value::Integer(i) => u64::try_from(*i).map_err(|_| shape()),
        _ => Err(shape()),
    };
    let halt = match halt_value {
        Value::Array(h) => match h.as_slice() {
            [epoch, Value::Bool(stopped)] => Halt {
                epoch: integer(epoch)?,
                stopped: *stopped,
            },
            _ => return Err(shape()),
        },
        _ => return Err(shape()),
    };
    let age_s = number(age, NAME)?;
    if !(0.0..=MAX_COORDINATE_M).contains(&age_s) {
        return Err(reject(RejectReason::OutOfRange, format!("{NAME}: age {age_s} s")));
    }
    Ok(DigestEntry {
        id,
        hops: small_integer(hops, NAME)?,
        age_s,
        pose: Pose::new(coordinate(x, NAME)?, coordinate(y, NAME)?, theta),
        mode: mode(mode_name)?,
        rev: integer(rev)?,
        halt,
        neighbours: small_integer(neighbours, NAME)?,
        dropped: integer(dropped)?,
    })
}

/// Decodes and validates a digest published on the key of robot `key_id`.
pub fn decode_digest(bytes: &[u8], key_id: &str) -> Result<DigestMsg, Reject> {
    let f = open(bytes)?;
    let id = sender(&f, key_id)?;
    let Value::Array(items) = f.get("robots")? else {
        return Err(reject(RejectReason::WrongType, "\"robots\" is not an array"));
    };
    if items.len() > MAX_DIGEST_ROBOTS {
        return Err(reject(
            RejectReason::OutOfRange,
            format!("{} robots in a digest, more than {MAX_DIGEST_ROBOTS}", items.len()),
        ));
    }
    Ok(DigestMsg {
        id,
        t_s: f.number("t")?,
        robots: items.iter().map(digest_entry).collect::<Result<_, _>>()?,
    })
}

/// Decodes and validates an external pose.
pub fn decode_pose_in(bytes: &[u8]) -> Result<PoseInMsg, Reject> {
    let f = open(bytes)?;
    Ok(PoseInMsg {
        t_s: f.number("t")?,
        pose: pose(&f)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> StateMsg {
        StateMsg {
            id: RobotId::new("r3").unwrap(),
            seq: 1234,
            t_s: 12.345,
            pose: Pose::new(1.5, -2.0, 0.25),
            cmd_v_mps: 0.3,
            cmd_w_radps: -0.1,
            mode: Mode::Avoid,
            rev: 7,
            neighbours: Some(3),
            rejected: Some(0),
            bump_s: Some(1.25),
            bump_origin: Some(31337),
            heading_reference: Some(Vector2::new(0.5, -1.25)),
            heading_lineage: Some(Lineage::fresh(0xdead_beef)),
            extent: Some(Extent([
                Extreme {
                    ahead_m: 0.5,
                    hops: 3,
                    origin: 77,
                },
                Extreme {
                    ahead_m: 0.0,
                    hops: 0,
                    origin: 9,
                },
                Extreme {
                    ahead_m: 1.5,
                    hops: 1,
                    origin: u32::MAX,
                },
                Extreme {
                    ahead_m: 0.25,
                    hops: 40,
                    origin: 5,
                },
            ])),
            formation_reference_m: Some(Vector2::new(-3.5, 12.0)),
            formation_lineage: Some(Lineage(42)),
            way_round: Some(Arc::new(WayRoundNews::new(
                &[
                    Probe {
                        origin: 7,
                        target: u32::MAX,
                        length_m: 2.479,
                        weight_m: 7.25,
                        age_s: 0.0,
                        round: true,
                    },
                    Probe {
                        origin: 8,
                        target: 9,
                        length_m: 0.5,
                        weight_m: 0.0,
                        age_s: 2.9000000000000004,
                        round: false,
                    },
                ],
                &[9, 31337],
                &[9],
            ))),
            slots: Some(Box::new(SlotNews {
                slot: Some(RobotId::new("r9").unwrap()),
                offer: Some(Offer {
                    to: 77,
                    give: RobotId::new("r9").unwrap(),
                    take: RobotId::new("r1").unwrap(),
                    handed_down: true,
                }),
                took: Some(Took {
                    from: u32::MAX,
                    left: RobotId::new("r3").unwrap(),
                }),
            })),
            hops: Some(Hops::from(&[0, 1, 7, route::HOPS_MAX, route::UNKNOWN][..])),
            session: Some(1_765_000_000_123_456),
            halt: Some(Halt {
                epoch: 42,
                stopped: true,
            }),
            dropped: Some(3),
        }
    }

    fn map(entries: Vec<(&str, Value)>) -> Vec<u8> {
        let value = Value::Map(entries.into_iter().map(|(k, v)| (Value::Text(k.into()), v)).collect());
        to_cbor(&value)
    }

    fn state_value(skip: &str, set: Option<(&str, Value)>) -> Vec<u8> {
        state_fields(skip, set.into_iter().collect())
    }

    /// A state without the field `skip`, with the fields `set` set or added.
    fn state_fields(skip: &str, set: Vec<(&str, Value)>) -> Vec<u8> {
        let mut entries = vec![
            ("v", Value::Integer(1)),
            ("id", Value::Text("r3".into())),
            ("seq", Value::Integer(5)),
            ("t", Value::Float(1.0)),
            (
                "pose",
                Value::Array(vec![Value::Float(1.0), Value::Integer(2), Value::Float(0.5)]),
            ),
            ("cmd", Value::Array(vec![Value::Float(0.1), Value::Float(0.0)])),
            ("mode", Value::Text("formation".into())),
            ("rev", Value::Integer(2)),
        ];
        entries.retain(|(k, _)| *k != skip);
        for (name, v) in set {
            match entries.iter_mut().find(|e| e.0 == name) {
                Some(e) => e.1 = v,
                None => entries.push((name, v)),
            }
        }
        map(entries)
    }

    #[test]
    fn state_round_trips() {
        let m = state();
        assert_eq!(decode_state(&encode_state(&m), "r3").unwrap(), m);
    }

    #[test]
    fn formation_and_stop_and_pose_in_round_trip() {
        let f = Formation {
            rev: 8,
            objective: Objective::Formation,
            offsets_m: [(RobotId::new("r1").unwrap(), Vector2::new(1.0, -0.5))]
                .into_iter()
                .collect(),
        };
        assert_eq!(decode_formation(&encode_formation(&f)).unwrap(), f);
        let s = StopMsg {
            stop: true,
            reason: "operator".into(),
            epoch: Some(9),
        };
        assert_eq!(decode_stop(&encode_stop(&s)).unwrap(), s);
        let legacy = StopMsg { epoch: None, ..s };
        assert_eq!(decode_stop(&encode_stop(&legacy)).unwrap(), legacy);
        let p = PoseInMsg {
            t_s: 3.0,
            pose: Pose::new(1.0, 2.0, -1.0),
        };
        assert_eq!(decode_pose_in(&encode_pose_in(&p)).unwrap(), p);
    }

    #[test]
    fn the_slot_fields_are_optional_and_checked() {
        assert_eq!(decode_state(&state_value("", None), "r3").unwrap().slots, None);
        let with = |name: &str, v: Value| decode_state(&state_value("", Some((name, v))), "r3");
        let text = |s: &str| Value::Text(s.into());
        assert_eq!(
            with("slot", text("r7")).unwrap().slots.unwrap().slot,
            Some(RobotId::new("r7").unwrap())
        );
        assert_eq!(
            with("slot", text("not an id")).unwrap_err().reason,
            RejectReason::WrongType
        );
        assert_eq!(
            with("slot", Value::Integer(7)).unwrap_err().reason,
            RejectReason::WrongType
        );
        let offer = Value::Array(vec![Value::Integer(5), text("r1"), text("r2")]);
        assert_eq!(
            with("offer", offer).unwrap().slots.unwrap().offer,
            Some(Offer {
                to: 5,
                give: RobotId::new("r1").unwrap(),
                take: RobotId::new("r2").unwrap(),
                handed_down: false,
            })
        );
        let short = Value::Array(vec![Value::Integer(5), text("r1")]);
        assert_eq!(with("offer", short).unwrap_err().reason, RejectReason::WrongType);
        let took = Value::Array(vec![Value::Integer(1 << 32), text("r1")]);
        assert_eq!(with("took", took).unwrap_err().reason, RejectReason::WrongType);
    }

    #[test]
    fn the_bump_field_is_optional_and_finite() {
        assert_eq!(decode_state(&state_value("", None), "r3").unwrap().bump_s, None);
        let at = |v: Value| decode_state(&state_value("", Some(("bump", v))), "r3");
        assert_eq!(at(Value::Integer(0)).unwrap().bump_s, Some(0.0));
        assert_eq!(at(Value::Float(-0.5)).unwrap().bump_s, Some(-0.5), "a start ahead");
        assert_eq!(at(Value::Float(f64::NAN)).unwrap_err().reason, RejectReason::NonFinite);
        assert_eq!(at(Value::Text("x".into())).unwrap_err().reason, RejectReason::WrongType);
    }

    #[test]
    fn the_heading_reference_and_extent_are_optional_and_checked() {
        let plain = decode_state(&state_value("", None), "r3").unwrap();
        assert_eq!((plain.heading_reference, plain.extent), (None, None));
        assert_eq!(plain.formation_reference_m, None);
        let fref = |x: f64| {
            let v = Value::Array(vec![Value::Float(x), Value::Integer(1)]);
            decode_state(&state_value("", Some(("fref", v))), "r3")
        };
        assert_eq!(fref(-2.5).unwrap().formation_reference_m, Some(Vector2::new(-2.5, 1.0)));
        assert_eq!(fref(2e6).unwrap_err().reason, RejectReason::OutOfRange);
        let href = |x: f64| {
            let v = Value::Array(vec![Value::Float(x), Value::Integer(0)]);
            decode_state(&state_value("", Some(("href", v))), "r3")
        };
        assert_eq!(href(1.5).unwrap().heading_reference, Some(Vector2::new(1.5, 0.0)));
        assert_eq!(href(2.5).unwrap_err().reason, RejectReason::OutOfRange);
        assert_eq!(href(f64::INFINITY).unwrap_err().reason, RejectReason::NonFinite);
        assert_eq!((plain.heading_lineage, plain.formation_lineage), (None, None));
        assert_eq!(plain.bump_origin, None);
        let bori = |v: Value| decode_state(&state_value("", Some(("bori", v))), "r3");
        assert_eq!(bori(Value::Integer(7)).unwrap().bump_origin, Some(7));
        assert_eq!(
            bori(Value::Integer(1 << 32)).unwrap_err().reason,
            RejectReason::WrongType
        );
        for (name, flags) in [("hlin", 1), ("flin", 2)] {
            let lin = |v: Value| decode_state(&state_value("", Some((name, v))), "r3");
            let l = lin(Value::Integer((1 << 32) | 5)).unwrap();
            assert_eq!(l.heading_lineage.or(l.formation_lineage), Some(Lineage::fresh(5)));
            assert_eq!(
                lin(Value::Integer(1 << (32 + flags))).unwrap_err().reason,
                RejectReason::OutOfRange
            );
            assert_eq!(lin(Value::Integer(-1)).unwrap_err().reason, RejectReason::WrongType);
            assert_eq!(lin(Value::Float(1.0)).unwrap_err().reason, RejectReason::WrongType);
        }
        let triple = |a: Value, h: i128| Value::Array(vec![a, Value::Integer(h), Value::Integer(7)]);
        let ext = |first: Value| {
            let mut items = vec![first];
            items.extend((0..3).map(|_| triple(Value::Float(0.0), 0)));
            decode_state(&state_value("", Some(("ext", Value::Array(items)))), "r3")
        };
        let e = ext(triple(Value::Float(0.5), 2)).unwrap().extent.unwrap();
        assert_eq!((e.0[0].ahead_m, e.0[0].hops, e.0[0].origin), (0.5, 2, 7));
        assert_eq!(
            ext(triple(Value::Float(-0.1), 2)).unwrap_err().reason,
            RejectReason::OutOfRange
        );
        assert_eq!(
            ext(triple(Value::Float(0.1), -2)).unwrap_err().reason,
            RejectReason::WrongType
        );
        assert_eq!(
            ext(Value::Array(vec![Value::Float(0.1)])).unwrap_err().reason,
            RejectReason::WrongType
        );
    }

    #[test]
    fn the_hop_counts_are_an_optional_bounded_byte_string() {
        assert_eq!(decode_state(&state_value("", None), "r3").unwrap().hops, None);
        let hops = |v: Value| decode_state(&state_value("", Some(("hops", v))), "r3");
        let read = hops(Value::Bytes(vec![0, 3, route::UNKNOWN])).unwrap().hops.unwrap();
        assert_eq!(&read[..], [0, 3, route::UNKNOWN]);
        let longest = hops(Value::Bytes(vec![1; route::SLOTS_MAX])).unwrap().hops.unwrap();
        assert_eq!(longest.len(), route::SLOTS_MAX);
        for (bad, why) in [
            (Value::Bytes(vec![]), RejectReason::OutOfRange),
            (Value::Bytes(vec![1; route::SLOTS_MAX + 1]), RejectReason::OutOfRange),
            (Value::Array(vec![Value::Integer(1)]), RejectReason::WrongType),
        ] {
            assert_eq!(hops(bad.clone()).unwrap_err().reason, why, "{bad:?}");
        }
        // On the wire a byte string, a byte a slot, not an array of integers.
        let m = StateMsg {
            hops: Some(Hops::from(&[2u8; 100][..])),
            ..StateMsg::new(
                RobotId::new("r3").unwrap(),
                1,
                0.0,
                Pose::new(0.0, 0.0, 0.0),
                Mode::Hold,
            )
        };
        let bare = StateMsg {
            hops: None,
            ..m.clone()
        };
        assert_eq!(
            encode_state(&m).len() - encode_state(&bare).len(),
            "hops".len() + 1 + 2 + 100
        );
        assert_eq!(decode_state(&encode_state(&m), "r3").unwrap(), m);
    }

    #[test]
    fn the_way_round_news_is_optional_bounded_and_checked() {
        assert_eq!(decode_state(&state_value("", None), "r3").unwrap().way_round, None);
        let probe = |below: f64, age: f64| {
            Value::Array(vec![
                Value::Integer(1),
                Value::Integer(2),
                Value::Float(below),
                Value::Float(age),
            ])
        };
        let way = |probes: Vec<Value>, locked: Vec<Value>| {
            let v = Value::Array(vec![Value::Array(probes), Value::Array(locked)]);
            decode_state(&state_value("", Some(("way", v))), "r3")
        };
        let read = way(vec![probe(1.5, 0.25)], vec![Value::Integer(9)])
            .unwrap()
            .way_round
            .unwrap();
        let want = Probe {
            origin: 1,
            target: 2,
            length_m: 1.5,
            weight_m: 0.0,
            age_s: 0.25,
            round: false,
        };
        // Without `scout` (an older client), its probes are read as scouts.
        assert_eq!((read.probes(), read.locked()), (&[want][..], &[9][..]));
        // With its weight (an older client's probe has none, and weighs nothing).
        let weighed = |weight: Value| {
            let Value::Array(mut q) = probe(1.5, 0.25) else {
                unreachable!()
            };
            q.push(weight);
            Value::Array(q)
        };
        let read = way(vec![weighed(Value::Float(3.5))], vec![])
            .unwrap()
            .way_round
            .unwrap();
        assert_eq!(read.probes(), &[Probe { weight_m: 3.5, ..want }][..]);
        let reason = |m: Result<StateMsg, Reject>| m.unwrap_err().reason;
        assert_eq!(
            reason(way(vec![weighed(Value::Float(-0.5))], vec![])),
            RejectReason::OutOfRange
        );
        let Value::Array(mut six) = weighed(Value::Float(1.0)) else {
            unreachable!()
        };
        six.push(Value::Float(1.0));
        assert_eq!(reason(way(vec![Value::Array(six)], vec![])), RejectReason::WrongType);
        let many = vec![probe(1.0, 0.0); PROBES_MAX + 1];
        assert_eq!(reason(way(many, vec![])), RejectReason::OutOfRange);
        let tags = vec![Value::Integer(3); LINKS_MAX + 1];
        assert_eq!(reason(way(vec![], tags)), RejectReason::OutOfRange);
        assert_eq!(reason(way(vec![probe(1.0, -0.1)], vec![])), RejectReason::OutOfRange);
        assert_eq!(reason(way(vec![probe(-1.0, 0.0)], vec![])), RejectReason::OutOfRange);
        assert_eq!(reason(way(vec![probe(f64::NAN, 0.0)], vec![])), RejectReason::NonFinite);
        assert_eq!(reason(way(vec![Value::Integer(1)], vec![])), RejectReason::WrongType);
        assert_eq!(reason(way(vec![], vec![Value::Integer(-1)])), RejectReason::WrongType);
        // The links ready to open, a third list (none from an older client).
        let ready = |r: Vec<Value>| {
            let v = Value::Array(vec![Value::Array(vec![]), Value::Array(vec![]), Value::Array(r)]);
            decode_state(&state_value("", Some(("way", v))), "r3")
        };
        let read = ready(vec![Value::Integer(4)]).unwrap().way_round.unwrap();
        assert_eq!((read.locked(), read.ready()), (&[][..], &[4][..]));
        assert_eq!(
            way(vec![], vec![Value::Integer(4)]).unwrap().way_round.unwrap().ready(),
            &[] as &[u32]
        );
        assert_eq!(
            reason(ready(vec![Value::Integer(3); LINKS_MAX + 1])),
            RejectReason::OutOfRange
        );
        assert_eq!(reason(ready(vec![Value::Float(0.5)])), RejectReason::WrongType);
        // Scouts, beside `way` (an older client sends none: its probes are all round).
        let scouted = |probes: Vec<Value>, scouts: Value| {
            let way = Value::Array(vec![Value::Array(probes), Value::Array(vec![])]);
            decode_state(&state_fields("", vec![("way", way), ("scout", scouts)]), "r3")
        };
        let read = scouted(vec![probe(1.5, 0.25)], Value::Array(vec![probe(1.0, 0.5)]))
            .unwrap()
            .way_round
            .unwrap();
        let scout = Probe {
            length_m: 1.0,
            age_s: 0.5,
            ..want
        };
        assert_eq!(read.probes(), &[Probe { round: true, ..want }, scout][..]);
        // `scout` without `way` is not read.
        let alone = state_value("", Some(("scout", Value::Array(vec![probe(1.0, 0.5)]))));
        assert_eq!(decode_state(&alone, "r3").unwrap().way_round, None);
        let half = vec![probe(1.0, 0.0); PROBES_MAX / 2 + 1];
        assert_eq!(
            reason(scouted(half.clone(), Value::Array(half))),
            RejectReason::OutOfRange
        );
        assert_eq!(reason(scouted(vec![], Value::Integer(1))), RejectReason::WrongType);
        assert_eq!(
            reason(scouted(vec![], Value::Array(vec![probe(1.0, -1.0)]))),
            RejectReason::OutOfRange
        );
        let v = Value::Array(vec![Value::Array(vec![])]);
        assert_eq!(
            reason(decode_state(&state_value("", Some(("way", v))), "r3")),
            RejectReason::WrongType
        );
    }

    fn digest() -> DigestMsg {
        let entry = |id: &str, hops| DigestEntry {
            id: RobotId::new(id).unwrap(),
            hops,
            age_s: 0.25 * f64::from(hops),
            pose: Pose::new(1.0, -2.5, 0.5),
            mode: Mode::Formation,
            rev: 1_765_000_000_000,
            halt: Halt {
                epoch: 7,
                stopped: hops == 2,
            },
            neighbours: 2,
            dropped: 0,
        };
        DigestMsg {
            id: RobotId::new("r3").unwrap(),
            t_s: 4.5,
            robots: vec![entry("r3", 0), entry("r4", 1), entry("r9", 2)],
        }
    }

    #[test]
    fn a_digest_round_trips_and_is_checked() {
        let d = digest();
        let bytes = encode_digest(&d);
        assert_eq!(decode_digest(&bytes, "r3").unwrap(), d);
        assert_eq!(
            decode_digest(&bytes, "r4").unwrap_err().reason,
            RejectReason::IdMismatch
        );
        let int = |i: i128| Value::Integer(i);
        let small = Value::Array(vec![
            Value::Text("a".into()),
            int(1),
            int(0),
            Value::Array(vec![int(0), int(0), int(0)]),
            Value::Text("hold".into()),
            int(0),
            Value::Array(vec![int(0), Value::Bool(false)]),
            int(0),
            int(0),
        ]);
        let many = |n: usize| {
            map(vec![
                ("v", int(1)),
                ("id", Value::Text("r3".into())),
                ("t", int(0)),
                ("robots", Value::Array(vec![small.clone(); n])),
            ])
        };
        assert_eq!(
            decode_digest(&many(MAX_DIGEST_ROBOTS), "r3").unwrap().robots.len(),
            MAX_DIGEST_ROBOTS
        );
        assert_eq!(
            decode_digest(&many(MAX_DIGEST_ROBOTS + 1), "r3").unwrap_err().reason,
            RejectReason::OutOfRange
        );
        let mut far = d.clone();
        far.robots[1].pose.position_m.x = 2e6;
        assert_eq!(
            decode_digest(&encode_digest(&far), "r3").unwrap_err().reason,
            RejectReason::OutOfRange
        );
        let short = map(vec![
            ("v", Value::Integer(1)),
            ("id", Value::Text("r3".into())),
            ("t", Value::Float(1.0)),
            (
                "robots",
                Value::Array(vec![Value::Array(vec![Value::Text("r4".into())])]),
            ),
        ]);
        assert_eq!(decode_digest(&short, "r3").unwrap_err().reason, RejectReason::WrongType);
    }

    #[test]
    fn the_session_and_halt_are_optional_and_checked() {
        let plain = decode_state(&state_value("", None), "r3").unwrap();
        assert_eq!((plain.session, plain.halt, plain.dropped), (None, None, None));
        let halt = |v: Value| decode_state(&state_value("", Some(("halt", v))), "r3");
        let h = halt(Value::Array(vec![Value::Integer(5), Value::Bool(false)]))
            .unwrap()
            .halt;
        assert_eq!(
            h,
            Some(Halt {
                epoch: 5,
                stopped: false
            })
        );
        for bad in [
            Value::Array(vec![Value::Integer(-5), Value::Bool(true)]),
            Value::Array(vec![Value::Integer(5), Value::Integer(1)]),
            Value::Array(vec![Value::Integer(5)]),
            Value::Bool(true),
        ] {
            assert_eq!(halt(bad).unwrap_err().reason, RejectReason::WrongType);
        }
        let sess = decode_state(&state_value("", Some(("sess", Value::Text("x".into())))), "r3");
        assert_eq!(sess.unwrap_err().reason, RejectReason::WrongType);
    }

    #[test]
    fn integers_are_numbers() {
        let m = decode_state(&state_value("", None), "r3").unwrap();
        assert_eq!(m.pose.position_m.y, 2.0);
    }

    fn reason(bytes: &[u8]) -> RejectReason {
        decode_state(bytes, "r3").unwrap_err().reason
    }

    #[test]
    fn every_bad_input_has_its_reason() {
        assert_eq!(reason(&[0xff, 0x00, 0x13]), RejectReason::Undecodable);
        assert_eq!(reason(&[]), RejectReason::Undecodable);
        assert_eq!(reason(&vec![0u8; MAX_PAYLOAD_BYTES + 1]), RejectReason::Oversized);
        assert_eq!(
            reason(&state_value("", Some(("v", Value::Integer(2))))),
            RejectReason::UnknownVersion
        );
        assert_eq!(reason(&state_value("seq", None)), RejectReason::MissingField);
        assert_eq!(
            reason(&state_value("", Some(("seq", Value::Text("x".into()))))),
            RejectReason::WrongType
        );
        assert_eq!(
            reason(&state_value("", Some(("seq", Value::Integer(-1))))),
            RejectReason::WrongType
        );
        assert_eq!(
            reason(&state_value("", Some(("id", Value::Text("r4".into()))))),
            RejectReason::IdMismatch
        );
        let nan_pose = Value::Array(vec![Value::Float(f64::NAN), Value::Float(0.0), Value::Float(0.0)]);
        assert_eq!(
            reason(&state_value("", Some(("pose", nan_pose)))),
            RejectReason::NonFinite
        );
        let far = Value::Array(vec![Value::Float(2e6), Value::Float(0.0), Value::Float(0.0)]);
        assert_eq!(reason(&state_value("", Some(("pose", far)))), RejectReason::OutOfRange);
        let short = Value::Array(vec![Value::Float(0.0)]);
        assert_eq!(reason(&state_value("", Some(("cmd", short)))), RejectReason::WrongType);
        assert_eq!(
            reason(&state_value("", Some(("mode", Value::Text("dance".into()))))),
            RejectReason::WrongType
        );
        assert_eq!(reason(&to_cbor(&Value::Array(vec![]))), RejectReason::WrongType);
        let mut trailing = encode_state(&state());
        trailing.push(0);
        assert_eq!(reason(&trailing), RejectReason::Undecodable);
    }
}
