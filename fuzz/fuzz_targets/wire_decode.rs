//! Fuzz target: any bytes into every `mesh_node::wire::decode_*` function.
//!
//! Checks what `docs/wire.md` promises of a decoded message: no panic on any input; every
//! number finite, coordinates within `MAX_COORDINATE_M`, headings wrapped into (-pi, pi];
//! a state's id equal to the key's id; and an accepted message re-encodes to bytes that
//! decode to an equal message. (A formation written with small CBOR integers can re-encode
//! to more than `MAX_PAYLOAD_BYTES`, since the encoder writes every number as a 9-byte
//! float; the decoder must then reject the re-encoding as `oversized`, never misread it.)
//! The same bytes also go through an `Inbox`, which adds the replay check and counters.

#![no_main]

use cbor4ii::core::Value;
use cbor4ii::core::dec::Decode;
use cbor4ii::core::utils::SliceReader;
use libfuzzer_sys::fuzz_target;
use mesh_node::control::Pose;
use mesh_node::inbox::Inbox;
use mesh_node::wire::{
    MAX_COORDINATE_M, MAX_HEADING_REFERENCE, MAX_PAYLOAD_BYTES, RejectReason, decode_formation, decode_pose_in,
    decode_state, decode_stop, encode_formation, encode_pose_in, encode_state, encode_stop,
};
use std::f64::consts::PI;

fuzz_target!(|data: &[u8]| {
    check_state(data, "r1");
    if let Some(id) = id_field(data) {
        check_state(data, &id);
    }
    check_formation(data);
    check_stop(data);
    check_pose_in(data);
    check_inbox(data);
});

/// The text of the top-level `id` field, if the input is a CBOR map that has one.
fn id_field(data: &[u8]) -> Option<String> {
    let mut reader = SliceReader::new(data);
    let Ok(Value::Map(entries)) = Value::decode(&mut reader) else {
        return None;
    };
    entries.into_iter().find_map(|(k, v)| match (k, v) {
        (Value::Text(k), Value::Text(v)) if k == "id" => Some(v),
        _ => None,
    })
}

fn check_pose(pose: &Pose) {
    assert!(pose.is_finite(), "non-finite pose {pose:?}");
    assert!(pose.position_m.x.abs() <= MAX_COORDINATE_M && pose.position_m.y.abs() <= MAX_COORDINATE_M);
    assert!(
        pose.heading_rad > -PI && pose.heading_rad <= PI,
        "heading {} not wrapped",
        pose.heading_rad
    );
}

fn check_state(data: &[u8], key_id: &str) {
    let Ok(m) = decode_state(data, key_id) else { return };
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
    assert!(
        m.way_round.as_deref().is_none_or(|w| w.probes().iter().all(|p| {
            (0.0..=2.0 * MAX_COORDINATE_M).contains(&p.length_m)
                && (0.0..=2.0 * MAX_COORDINATE_M).contains(&p.weight_m)
                && p.age_s.is_finite()
                && p.age_s >= 0.0
        })),
        "{m:?}"
    );
    check_pose(&m.pose);
    let again = decode_state(&encode_state(&m), key_id).expect("a re-encoded state decodes");
    assert_eq!(again, m);
}

fn check_formation(data: &[u8]) {
    let Ok(f) = decode_formation(data) else { return };
    for (id, o) in &f.offsets_m {
        assert!(o.x.is_finite() && o.y.is_finite(), "offset of {id} {o:?}");
        assert!(o.x.abs() <= MAX_COORDINATE_M && o.y.abs() <= MAX_COORDINATE_M);
    }
    let bytes = encode_formation(&f);
    match decode_formation(&bytes) {
        Ok(again) => assert_eq!(again, f),
        Err(r) => assert!(
            r.reason == RejectReason::Oversized && bytes.len() > MAX_PAYLOAD_BYTES,
            "a re-encoded formation of {} bytes is rejected: {r}",
            bytes.len()
        ),
    }
}

fn check_stop(data: &[u8]) {
    let Ok(m) = decode_stop(data) else { return };
    let again = decode_stop(&encode_stop(&m)).expect("a re-encoded stop decodes");
    assert_eq!(again, m);
}

fn check_pose_in(data: &[u8]) {
    let Ok(m) = decode_pose_in(data) else { return };
    assert!(m.t_s.is_finite());
    check_pose(&m.pose);
    let again = decode_pose_in(&encode_pose_in(&m)).expect("a re-encoded pose_in decodes");
    assert_eq!(again, m);
}

/// The inbox agrees with the decoder, counts each rejection once, and rejects a replay.
fn check_inbox(data: &[u8]) {
    let mut inbox = Inbox::new();
    let total = |inbox: &Inbox| RejectReason::ALL.iter().map(|r| inbox.total(*r)).sum::<u64>();
    let mut expected = 0;
    match inbox.state("r1", data, 0.0) {
        Ok(m) => {
            assert_eq!(Ok(m), decode_state(data, "r1"));
            let replay = inbox
                .state("r1", data, 0.1)
                .expect_err("the same seq again is a replay");
            assert_eq!(replay.reject.reason, RejectReason::Replay);
            expected += 1;
        }
        Err(_) => expected += 1,
    }
    expected += u64::from(inbox.formation("formation", data, 0.0).is_err());
    expected += u64::from(inbox.stop("stop", data, 0.0).is_err());
    expected += u64::from(inbox.pose_in("pose_in", data, 0.0).is_err());
    assert_eq!(total(&inbox), expected);
}
