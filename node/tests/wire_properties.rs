//! The wire decoder never panics and round-trips what the encoder writes.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::RobotId;
use mesh_node::control::{Mode, Pose};
use mesh_node::wire::{StateMsg, decode_formation, decode_pose_in, decode_state, decode_stop, encode_state};
use proptest::prelude::*;

fn mode() -> impl Strategy<Value = Mode> {
    prop_oneof![
        Just(Mode::Formation),
        Just(Mode::Heading),
        Just(Mode::Avoid),
        Just(Mode::Hold),
        Just(Mode::Stopped)
    ]
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let _ = decode_state(&bytes, "r1");
        let _ = decode_formation(&bytes);
        let _ = decode_stop(&bytes);
        let _ = decode_pose_in(&bytes);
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
        };
        let mut bytes = encode_state(&m);
        for (at, value) in flips {
            let n = bytes.len();
            bytes[at % n] = value;
        }
        if let Ok(decoded) = decode_state(&bytes, "r1") {
            prop_assert!(decoded.pose.is_finite() && decoded.cmd_v_mps.is_finite() && decoded.cmd_w_radps.is_finite());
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
    ) {
        let m = StateMsg { id: RobotId::new(&id).unwrap(), seq, t_s: t, pose: Pose::new(x, y, th), cmd_v_mps: v, cmd_w_radps: w, mode, rev, neighbours: Some(2), rejected: None };
        prop_assert_eq!(decode_state(&encode_state(&m), &id).unwrap(), m);
    }
}
