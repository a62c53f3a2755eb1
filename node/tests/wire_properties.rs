//! The wire decoder never panics and round-trips what the encoder writes.
//!
//! These are the proptest equivalents of the `wire_decode` fuzz target (`fuzz/`): any bytes,
//! and CBOR maps with the right field names and random values, into every `decode_*`
//! function (and the [`Inbox`]); whatever is accepted has finite numbers, coordinates in
//! range, a wrapped heading, and re-encodes to an equal message.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use cbor4ii::core::Value;
use cbor4ii::core::enc::Encode;
use cbor4ii::core::utils::BufWriter;
use mesh_node::RobotId;
use mesh_node::control::lineage::Lineage;
use mesh_node::control::spread::{Extent, Extreme};
use mesh_node::control::way_round::{LINKS_MAX, PROBES_MAX, Probe, WayRoundNews};
use mesh_node::control::{Mode, Objective, Pose};
use mesh_node::controller::Formation;
use mesh_node::inbox::Inbox;
use mesh_node::slots::{Offer, SlotNews, Took};
use mesh_node::wire::{
    Halt, MAX_COORDINATE_M, MAX_HEADING_REFERENCE, MAX_PAYLOAD_BYTES, PoseInMsg, RejectReason, StateMsg, StopMsg,
    decode_digest, decode_formation, decode_pose_in, decode_state, decode_stop, encode_digest, encode_formation,
    encode_pose_in, encode_state, encode_stop,
};
use proptest::prelude::*;
use std::f64::consts::PI;
use std::sync::Arc;

fn mode() -> impl Strategy<Value = Mode> {
    prop_oneof![
        Just(Mode::Formation),
        Just(Mode::Heading),
        Just(Mode::Avoid),
        Just(Mode::Hold),
        Just(Mode::Stopped)
    ]
}

/// What the `wire_decode` fuzz target checks, for one input.
fn check_every_decoder(bytes: &[u8]) {
    check_state(bytes, "r1");
    if let Some(id) = id_field(bytes) {
        check_state(bytes, &id);
    }
    if let Ok(f) = decode_formation(bytes) {
        for o in f.offsets_m.values() {
            assert!(o.x.is_finite() && o.y.is_finite(), "{f:?}");
            assert!(o.x.abs() <= MAX_COORDINATE_M && o.y.abs() <= MAX_COORDINATE_M, "{f:?}");
        }
        let again = encode_formation(&f);
        match decode_formation(&again) {
            Ok(g) => assert_eq!(g, f),
            // The encoder writes every number as a 9-byte float, so a formation sent with
            // small integers can grow past the limit.
            Err(r) => assert!(
                r.reason == RejectReason::Oversized && again.len() > MAX_PAYLOAD_BYTES,
                "{r}"
            ),
        }
    }
    if let Ok(m) = decode_stop(bytes) {
        assert_eq!(decode_stop(&encode_stop(&m)).unwrap(), m);
    }
    if let Ok(d) = decode_digest(bytes, "r1") {
        for e in &d.robots {
            assert!(e.age_s.is_finite() && e.age_s >= 0.0, "{d:?}");
            check_pose(&e.pose);
        }
        let again = encode_digest(&d);
        match decode_digest(&again, "r1") {
            Ok(e) => assert_eq!(e, d),
            // As for formations: compact numbers re-encoded as 9-byte floats may grow.
            Err(r) => assert!(
                r.reason == RejectReason::Oversized && again.len() > MAX_PAYLOAD_BYTES,
                "{r}"
            ),
        }
    }
    if let Ok(m) = decode_pose_in(bytes) {
        assert!(m.t_s.is_finite(), "{m:?}");
        check_pose(&m.pose);
        assert_eq!(decode_pose_in(&encode_pose_in(&m)).unwrap(), m);
    }
}

fn check_state(bytes: &[u8], key_id: &str) {
    if let Ok(m) = decode_state(bytes, key_id) {
        assert_eq!(m.id.as_str(), key_id);
        assert!(
            m.t_s.is_finite() && m.cmd_v_mps.is_finite() && m.cmd_w_radps.is_finite(),
            "{m:?}"
        );
        assert!(m.bump_s.is_none_or(f64::is_finite), "{m:?}");
        assert!(
            m.heading_reference.is_none_or(|z| z.norm() <= MAX_HEADING_REFERENCE),
            "{m:?}"
        );
        assert!(
            m.extent
                .is_none_or(|e| e.0.iter().all(|x| x.ahead_m.is_finite() && x.ahead_m >= 0.0)),
            "{m:?}"
        );
        assert!(
            m.formation_reference_m
                .is_none_or(|c| c.x.abs() <= MAX_COORDINATE_M && c.y.abs() <= MAX_COORDINATE_M),
            "{m:?}"
        );
        check_pose(&m.pose);
        assert_eq!(decode_state(&encode_state(&m), key_id).unwrap(), m);
    }
}

fn check_pose(pose: &Pose) {
    assert!(pose.is_finite(), "{pose:?}");
    assert!(pose.position_m.x.abs() <= MAX_COORDINATE_M && pose.position_m.y.abs() <= MAX_COORDINATE_M);
    assert!(pose.heading_rad > -PI && pose.heading_rad <= PI, "{pose:?}");
}

/// The text of the top-level `id` field, if `bytes` are a CBOR map that has one.
fn id_field(bytes: &[u8]) -> Option<String> {
    let mut reader = cbor4ii::core::utils::SliceReader::new(bytes);
    let Ok(Value::Map(entries)) = <Value as cbor4ii::core::dec::Decode>::decode(&mut reader) else {
        return None;
    };
    entries.into_iter().find_map(|(k, v)| match (k, v) {
        (Value::Text(k), Value::Text(v)) if k == "id" => Some(v),
        _ => None,
    })
}

fn cbor(value: &Value) -> Vec<u8> {
    let mut w = BufWriter::new(Vec::new());
    value.encode(&mut w).unwrap();
    w.into_inner()
}

/// A number as any CBOR client might write it, finite or not, in range or not.
fn number() -> impl Strategy<Value = Value> + Clone {
    prop_oneof![
        12 => (-10.0..10.0f64).prop_map(Value::Float),
        1 => (-2e6..2e6f64).prop_map(Value::Float),
        1 => any::<f64>().prop_map(Value::Float),
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), Just(-0.0), Just(PI), Just(-PI)]
            .prop_map(Value::Float),
        2 => (-3_000_000i128..3_000_000).prop_map(Value::Integer),
        1 => (-(1i128 << 64)..(1i128 << 64)).prop_map(Value::Integer),
    ]
}

fn numbers(n: usize) -> impl Strategy<Value = Value> + Clone {
    prop::collection::vec(number(), n).prop_map(Value::Array)
}

fn unsigned() -> impl Strategy<Value = Value> + Clone {
    prop_oneof![
        12 => any::<u64>().prop_map(|u| Value::Integer(u.into())),
        1 => (-(1i128 << 64)..0).prop_map(Value::Integer),
    ]
}

fn id_text() -> impl Strategy<Value = String> + Clone {
    prop_oneof![4 => Just("r1".to_owned()), 2 => "[A-Za-z0-9_-]{1,32}", 1 => ".{0,40}"]
}

/// Any small CBOR value, nested a little.
fn any_value() -> impl Strategy<Value = Value> + Clone {
    let leaf = prop_oneof![
        number(),
        any::<bool>().prop_map(Value::Bool),
        Just(Value::Null),
        ".{0,8}".prop_map(Value::Text),
        prop::collection::vec(any::<u8>(), 0..8).prop_map(Value::Bytes),
    ];
    leaf.prop_recursive(3, 16, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
            prop::collection::vec((".{0,4}".prop_map(Value::Text), inner.clone()), 0..4).prop_map(Value::Map),
            (any::<u64>(), inner).prop_map(|(t, v)| Value::Tag(t, Box::new(v))),
        ]
    })
}

/// A field that is mostly there with the right shape, sometimes absent or anything.
fn field(
    name: &'static str,
    good: impl Strategy<Value = Value> + Clone + 'static,
) -> BoxedStrategy<Option<(Value, Value)>> {
    prop_oneof![
        1 => Just(None),
        30 => good.prop_map(move |v| Some((Value::Text(name.into()), v))),
        1 => any_value().prop_map(move |v| Some((Value::Text(name.into()), v))),
    ]
    .boxed()
}

/// A CBOR map of `fields`, plus a version and a few unknown fields, in any order.
fn message(fields: Vec<BoxedStrategy<Option<(Value, Value)>>>) -> impl Strategy<Value = Vec<u8>> {
    let version = field("v", prop_oneof![9 => Just(Value::Integer(1)), 1 => unsigned()]);
    let extra = prop::collection::vec(("[a-z]{1,3}".prop_map(Value::Text), any_value()), 0..2);
    (version, fields, extra)
        .prop_map(|(v, fields, extra)| v.into_iter().chain(fields.into_iter().flatten()).chain(extra).collect())
        .prop_shuffle()
        .prop_map(|entries: Vec<(Value, Value)>| cbor(&Value::Map(entries)))
}

fn state_map() -> impl Strategy<Value = Vec<u8>> {
    let mode_name = prop_oneof![
        Just("formation"),
        Just("heading"),
        Just("avoid"),
        Just("hold"),
        Just("stopped"),
        Just("formation"),
        Just("dance")
    ];
    message(vec![
        field("id", id_text().prop_map(Value::Text)),
        field("seq", unsigned()),
        field("t", number()),
        field("pose", numbers(3)),
        field("cmd", numbers(2)),
        field("mode", mode_name.prop_map(|m| Value::Text(m.into()))),
        field("rev", unsigned()),
        field("neighbours", unsigned()),
        field("rejected", unsigned()),
        field(
            "bump",
            prop_oneof![8 => (0.0..10.0f64).prop_map(Value::Float), 1 => number()],
        ),
        field(
            "href",
            prop_oneof![8 => prop::collection::vec((-1.4..1.4f64).prop_map(Value::Float), 2).prop_map(Value::Array), 1 => numbers(2)],
        ),
        field("fref", numbers(2)),
        field(
            "ext",
            prop::collection::vec(
                (number(), unsigned(), unsigned()).prop_map(|(a, h, o)| Value::Array(vec![a, h, o])),
                4,
            )
            .prop_map(Value::Array),
        ),
    ])
}

fn formation_map() -> impl Strategy<Value = Vec<u8>> {
    let mode_name = prop_oneof![Just("formation"), Just("heading"), Just("avoid")];
    let offsets = prop::collection::vec((id_text().prop_map(Value::Text), numbers(2)), 0..6).prop_map(Value::Map);
    message(vec![
        field("rev", unsigned()),
        field("mode", mode_name.prop_map(|m| Value::Text(m.into()))),
        field("offsets", offsets),
    ])
}

fn stop_map() -> impl Strategy<Value = Vec<u8>> {
    message(vec![
        field("stop", any::<bool>().prop_map(Value::Bool)),
        field("reason", ".{0,20}".prop_map(Value::Text)),
    ])
}

fn pose_in_map() -> impl Strategy<Value = Vec<u8>> {
    message(vec![field("t", number()), field("pose", numbers(3))])
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        check_every_decoder(&bytes);
    }

    #[test]
    fn mutated_messages_of_every_kind_never_panic(
        kind in 0..4usize,
        flips in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        cut in any::<usize>(),
    ) {
        let mut bytes = match kind {
            0 => encode_state(&StateMsg {
                id: RobotId::new("r1").unwrap(),
                seq: 9,
                t_s: 1.0,
                pose: Pose::new(0.5, -0.5, 3.0),
                cmd_v_mps: 0.1,
                cmd_w_radps: 0.2,
                mode: Mode::Avoid,
                rev: 3,
                neighbours: Some(4),
                rejected: Some(1),
                bump_s: Some(0.5),
                bump_origin: Some(12),
                heading_reference: Some(nalgebra::Vector2::new(0.6, -0.8)),
                heading_lineage: Some(Lineage::fresh(9)),
                extent: Some(Extent::alone(7)),
                formation_reference_m: Some(nalgebra::Vector2::new(1.0, -2.0)),
                formation_lineage: Some(Lineage(9)),
                way_round: Some(Arc::new(WayRoundNews::new(
                    &[Probe { origin: 3, target: 4, length_m: 2.4, weight_m: 5.5, age_s: 0.3, round: true }],
                    &[4],
                    &[5],
                ))),
                slots: Some(Box::new(SlotNews {
                    slot: Some(RobotId::new("r2").unwrap()),
                    offer: Some(Offer { to: 5, give: RobotId::new("r2").unwrap(), take: RobotId::new("r7").unwrap(), handed_down: false }),
                    took: Some(Took { from: 6, left: RobotId::new("r1").unwrap() }),
                })),
                hops: None,
                session: Some(77),
                halt: Some(Halt { epoch: 5, stopped: true }),
                dropped: Some(2),
            }),
            1 => encode_formation(&Formation {
                rev: 5,
                objective: Objective::Formation,
                offsets_m: [("r1", 0.0, 0.0), ("r2", 1.0, 0.0), ("r3", 0.5, 0.87)]
                    .into_iter()
                    .map(|(id, x, y)| (RobotId::new(id).unwrap(), nalgebra::Vector2::new(x, y)))
                    .collect(),
            }),
            2 => encode_stop(&StopMsg { stop: true, reason: "operator".into(), epoch: Some(3) }),
            _ => encode_pose_in(&PoseInMsg { t_s: 2.0, pose: Pose::new(1.0, 2.0, -1.0) }),
        };
        for (at, value) in flips {
            let n = bytes.len();
            bytes[at % n] = value;
        }
        bytes.truncate(bytes.len() - cut % 3);
        check_every_decoder(&bytes);
    }

    #[test]
    fn the_inbox_counts_each_rejection_once(
        bytes in prop_oneof![prop::collection::vec(any::<u8>(), 0..200), state_map(), formation_map(), stop_map(), pose_in_map()],
    ) {
        let mut inbox = Inbox::new();
        let mut rejected = 0;
        match inbox.state("r1", &bytes, 0.0) {
            Ok(m) => {
                prop_assert_eq!(Ok(m), decode_state(&bytes, "r1"));
                let replay = inbox.state("r1", &bytes, 0.1).unwrap_err();
                prop_assert_eq!(replay.reject.reason, RejectReason::Replay);
                rejected += 1;
            }
            Err(_) => rejected += 1,
        }
        rejected += u64::from(inbox.formation("formation", &bytes, 0.0).is_err());
        rejected += u64::from(inbox.stop("stop", &bytes, 0.0).is_err());
        rejected += u64::from(inbox.pose_in("pose_in", &bytes, 0.0).is_err());
        prop_assert_eq!(RejectReason::ALL.iter().map(|r| inbox.total(*r)).sum::<u64>(), rejected);
    }

    #[test]
    fn mutated_valid_messages_never_panic(seq in any::<u64>(), flips in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6)) {
        let m = StateMsg {
            id: RobotId::new("r1").unwrap(),
            seq,
            t_s: 1.0,
            pose: Pose::new(0.5, 0.5, 0.5),
            cmd_v_mps: 0.1,
            cmd_w_radps: 0.2,
            mode: Mode::Formation,
            rev: 1,
            neighbours: None,
            rejected: None,
            bump_s: Some(2.0),
            bump_origin: None,
            heading_reference: Some(nalgebra::Vector2::new(1.0, 0.5)),
            heading_lineage: None,
            extent: Some(Extent::alone(3)),
            formation_reference_m: None,
            formation_lineage: None,
            way_round: Some(Arc::new(WayRoundNews::new(
                &[Probe { origin: 1, target: 2, length_m: 1.5, weight_m: 0.0, age_s: 0.0, round: true }],
                &[2, 3],
                &[],
            ))),
            slots: Some(Box::new(SlotNews { slot: Some(RobotId::new("r4").unwrap()), offer: None, took: None })),
            hops: None,
            session: Some(seq / 2),
            halt: None,
            dropped: None,
        };
        let mut bytes = encode_state(&m);
        for (at, value) in flips {
            let n = bytes.len();
            bytes[at % n] = value;
        }
        if let Ok(decoded) = decode_state(&bytes, "r1") {
            prop_assert!(decoded.pose.is_finite() && decoded.cmd_v_mps.is_finite() && decoded.cmd_w_radps.is_finite());
            prop_assert!(decoded.bump_s.is_none_or(f64::is_finite));
        }
    }

    #[test]
    fn states_round_trip(
        id in "[A-Za-z0-9_-]{1,32}",
        seq in any::<u64>(),
        t in -1e9..1e9f64,
        x in -1e6..1e6f64,
        y in -1e6..1e6f64,
        th in -3.0..3.0f64,
        v in -10.0..10.0f64,
        w in -10.0..10.0f64,
        mode in mode(),
        rev in any::<u64>(),
        bump_s in proptest::option::of(0.0..1e9f64),
        href in proptest::option::of((-1.4..1.4f64, -1.4..1.4f64)),
        ext in proptest::option::of(prop::array::uniform4((0.0..1e6f64, any::<u32>(), any::<u32>()))),
        lin in proptest::option::of(0..(1u64 << 33)),
        way in proptest::option::of((
            prop::collection::vec(((any::<u32>(), any::<u32>(), 0.0..2e6f64, 0.0..1e9f64, 0.0..2e6f64), any::<bool>()), 0..=PROBES_MAX),
            prop::collection::vec(any::<u32>(), 0..=LINKS_MAX),
        )),
        hops in proptest::option::of(prop::collection::vec(any::<u8>(), 1..=mesh_node::route::SLOTS_MAX)),
    ) {
        let hops = hops.map(mesh_node::route::Hops::from);
        let heading_reference = href.map(|(x, y)| nalgebra::Vector2::new(x, y));
        let extent = ext.map(|e| Extent(e.map(|(ahead_m, hops, origin)| Extreme { ahead_m, hops, origin })));
        let formation_reference_m = heading_reference.map(|z| z * 1000.0);
        let heading_lineage = lin.map(Lineage);
        let formation_lineage = lin.map(|l| Lineage(l ^ 1));
        let way_round = way.map(|(probes, locked)| {
            let mut probes: Vec<_> = probes.into_iter().map(|((origin, target, length_m, age_s, weight_m), round)| Probe { origin, target, length_m, weight_m, age_s, round }).collect();
            // Round probes go in `way`, scouts in `scout`: they are read back in that order.
            probes.sort_by_key(|p| !p.round);
            Arc::new(WayRoundNews::new(&probes, &locked, &locked[..locked.len() / 2]))
        });
        let slot = RobotId::new(&id).unwrap();
        let slots = Some(Box::new(SlotNews {
            slot: (seq % 3 == 0).then_some(slot),
            offer: (seq % 5 == 0).then_some(Offer { to: rev as u32, give: slot, take: slot, handed_down: seq % 2 == 1 }),
            took: (seq % 7 == 0).then_some(Took { from: seq as u32, left: slot }),
        }))
        .filter(|n| **n != SlotNews::default());
        let m = StateMsg { id: RobotId::new(&id).unwrap(), seq, t_s: t, pose: Pose::new(x, y, th), cmd_v_mps: v, cmd_w_radps: w, mode, rev, neighbours: Some(2), rejected: None, bump_s, bump_origin: bump_s.map(|_| seq as u32), heading_reference, heading_lineage, extent, formation_reference_m, formation_lineage, way_round, slots, hops, session: Some(seq), halt: Some(Halt { epoch: rev, stopped: seq % 2 == 0 }), dropped: None };
        prop_assert_eq!(decode_state(&encode_state(&m), &id).unwrap(), m);
    }
}

proptest! {
    // Accepted states are the rarest (about one state map in seven): more cases, more of them.
    #![proptest_config(ProptestConfig::with_cases(1024))]

    #[test]
    fn random_maps_never_panic_and_what_is_accepted_is_finite_and_round_trips(
        bytes in prop_oneof![state_map(), formation_map(), stop_map(), pose_in_map()],
    ) {
        check_every_decoder(&bytes);
    }
}

/// A state whose numbers are all CBOR half floats (`f9`), as encoders that write the
/// shortest exact float send it, is accepted.
#[test]
fn half_floats_are_accepted() {
    use cbor4ii::core::Value;
    let text = |s: &str| Value::Text(s.to_owned());
    let half = |bits: u16| {
        let mut v = vec![0xf9];
        v.extend(bits.to_be_bytes());
        v
    };
    // { "v": 1, "id": "r1", "seq": 1, "t": 1.5, "pose": [0.0, 1.5, 0.0], "cmd": [0.0, 0.0], "mode": "hold", "rev": 0 }
    let mut bytes = vec![0xa8];
    let mut put = |k: &str, v: Vec<u8>| {
        bytes.extend(cbor4ii::serde::to_vec(Vec::new(), &text(k)).unwrap());
        bytes.extend(v);
    };
    let int = |n: u8| vec![n];
    put("v", int(1));
    put("id", cbor4ii::serde::to_vec(Vec::new(), &text("r1")).unwrap());
    put("seq", int(1));
    put("t", half(0x3e00));
    put("pose", [vec![0x83], half(0), half(0x3e00), half(0)].concat());
    put("cmd", [vec![0x82], half(0), half(0)].concat());
    put("mode", cbor4ii::serde::to_vec(Vec::new(), &text("hold")).unwrap());
    put("rev", int(0));
    let m = mesh_node::wire::decode_state(&bytes, "r1").unwrap();
    assert_eq!((m.t_s, m.pose.position_m.y), (1.5, 1.5));
}
