//! Relayed commands keep their operator's authority (`mesh_node::authority`,
//! `docs/security.md`): robots with an access policy take a formation or a stop only
//! signed by an operator, pass it on as the bytes that arrived, and cannot forge one.
//! Node cores in a chain, driven by hand, with certificates issued at test time by
//! `scripts/fleet-certs.sh`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::RobotId;
use mesh_node::authority::{Authority, CommandKind, Signer};
use mesh_node::control::{Mode, Objective, Pose};
use mesh_node::controller::Formation;
use mesh_node::core::{NodeCore, NodeOptions, Output, TypedState};
use mesh_node::keys::Fleet;
use mesh_node::mesh::Incoming;
use mesh_node::tls::TlsIdentity;
use mesh_node::wire::{self, Halt, RejectReason, StateMsg, StopMsg};
use mesh_tests::{Scratch, fleet_certs};
use std::collections::BTreeMap;
use std::path::Path;

const ROBOTS: [&str; 4] = ["r0", "r1", "r2", "r3"];

fn fleet() -> Fleet {
    Fleet::new("auth").unwrap()
}

fn id(name: &str) -> RobotId {
    RobotId::new(name).unwrap()
}

fn signer(certs: &Path, name: &str) -> Signer {
    Signer::from_identity(&TlsIdentity::in_dir(certs, name)).unwrap()
}

fn signed(signer: &Signer, kind: CommandKind, command: &[u8]) -> Vec<u8> {
    wire::encode_signed(command, &signer.sign(fleet(), kind, command))
}

fn stop_bytes(stop: bool, epoch: u64) -> Vec<u8> {
    wire::encode_stop(&StopMsg {
        stop,
        reason: "test".into(),
        epoch: Some(epoch),
    })
}

/// Robots r0..r3 in a chain, each trusting the CA in `certs` and the operator `operator`.
fn chain(certs: &Path) -> Vec<NodeCore> {
    let authority = Authority::new(fleet(), &certs.join("ca.crt"), vec![id("operator")]).unwrap();
    ROBOTS
        .iter()
        .map(|name| {
            let options = NodeOptions {
                authority: Some(authority.clone()),
                ..NodeOptions::new(fleet(), id(name))
            };
            NodeCore::new(options, 1)
        })
        .collect()
}

/// Delivers every relayed stop to the chain neighbours until nothing is left to pass on;
/// returns how many relays went out.
fn settle(cores: &mut [NodeCore], now_s: f64) -> usize {
    let mut relays = 0;
    loop {
        let mut sent = Vec::new();
        for (k, core) in cores.iter_mut().enumerate() {
            while let Some(out) = core.poll_output() {
                if let Output::RelayStop(bytes) = out {
                    sent.push((k, bytes));
                }
            }
        }
        if sent.is_empty() {
            return relays;
        }
        relays += sent.len();
        for (k, bytes) in sent {
            for j in [k.wrapping_sub(1), k + 1] {
                if let Some(core) = cores.get_mut(j) {
                    let key_id = ROBOTS[k].to_owned();
                    core.handle(
                        now_s,
                        Incoming::RelayStop {
                            key_id,
                            bytes: bytes.clone(),
                        },
                    );
                }
            }
        }
    }
}

fn unauthorized(core: &NodeCore) -> u64 {
    core.inbox()
        .rejects()
        .values()
        .map(|c| c[RejectReason::Unauthorized.index()])
        .sum()
}

/// A state of robot `name` announcing `halt` and formation revision `rev`.
fn state(name: &str, seq: u64, halt: Halt, rev: u64) -> StateMsg {
    StateMsg {
        rev,
        session: Some(1),
        halt: Some(halt),
        ..StateMsg::new(id(name), seq, 0.0, Pose::new(0.0, 0.0, 0.0), Mode::Hold)
    }
}

#[test]
fn a_signed_stop_crosses_the_chain_verbatim_and_nothing_forged_does() {
    let dir = Scratch::new("authority");
    let certs = dir.path("certs");
    fleet_certs(&certs, &["operator", "r9"]);
    let mut cores = chain(&certs);
    let operator = signer(&certs, "operator");

    // Forgeries, at r0: an unsigned stop, a stop signed by a robot identity the CA
    // issued (r9), an operator's signature over another command, and, on r0's relay key
    // from r1, a robot's unsigned stop with the highest epoch.
    let forged_by_r9 = signed(&signer(&certs, "r9"), CommandKind::Stop, &stop_bytes(true, 10));
    let mut tampered = signed(&operator, CommandKind::Stop, &stop_bytes(true, 10));
    let at = tampered.windows(4).position(|w| w == b"test").unwrap();
    tampered[at] = b'b';
    let as_formation = signed(&operator, CommandKind::Formation, &stop_bytes(true, 10));
    for bytes in [stop_bytes(true, 10), forged_by_r9, tampered, as_formation] {
        cores[0].handle(0.0, Incoming::Stop { bytes });
    }
    cores[0].handle(
        0.0,
        Incoming::RelayStop {
            key_id: "r1".into(),
            bytes: stop_bytes(true, u64::MAX),
        },
    );
    // A neighbour's state announcing a halt is not a command either.
    cores[0].handle_state(
        0.0,
        &TypedState::new(state(
            "r1",
            1,
            Halt {
                epoch: u64::MAX,
                stopped: true,
            },
            0,
        )),
    );
    assert_eq!(settle(&mut cores, 0.0), 0, "a forgery was passed on");
    assert_eq!(cores[0].halt(), Halt::default(), "r0 took a forged stop");
    assert_eq!(unauthorized(&cores[0]), 5, "{:?}", cores[0].inbox().rejects());

    // The operator's signed stop, at r0 only, reaches r3 three hops on, each robot
    // passing on the exact bytes it took.
    let stop = signed(&operator, CommandKind::Stop, &stop_bytes(true, 20));
    cores[0].handle(0.1, Incoming::Stop { bytes: stop.clone() });
    let mut relayed = Vec::new();
    while let Some(out) = cores[0].poll_output() {
        if let Output::RelayStop(bytes) = out {
            relayed.push(bytes);
        }
    }
    assert_eq!(
        relayed,
        vec![stop.clone()],
        "r0 did not pass the signed stop on verbatim"
    );
    cores[1].handle(
        0.1,
        Incoming::RelayStop {
            key_id: "r0".into(),
            bytes: stop,
        },
    );
    settle(&mut cores, 0.1);
    for (name, core) in ROBOTS.iter().zip(&cores) {
        assert_eq!(
            core.halt(),
            Halt {
                epoch: 20,
                stopped: true
            },
            "{name}"
        );
    }

    // A robot that missed it (r3 restarted) announces an older epoch: its neighbour puts
    // the signed stop again, once per repeat period, and r3 takes it.
    cores[3] = chain(&certs).swap_remove(3);
    cores[2].handle_state(1.2, &TypedState::new(state("r3", 1, Halt::default(), 0)));
    cores[2].handle_state(1.3, &TypedState::new(state("r3", 2, Halt::default(), 0)));
    let repeats: Vec<Vec<u8>> = std::iter::from_fn(|| cores[2].poll_output())
        .filter_map(|o| match o {
            Output::RelayStop(bytes) => Some(bytes),
            _ => None,
        })
        .collect();
    assert_eq!(repeats.len(), 1, "not exactly one repeat within the period");
    cores[3].handle(
        1.1,
        Incoming::RelayStop {
            key_id: "r2".into(),
            bytes: repeats[0].clone(),
        },
    );
    assert!(
        cores[3].halt().stopped,
        "the restarted robot did not take the repeated stop"
    );
}

#[test]
fn only_an_operators_formation_is_applied_and_replies_carry_its_signature() {
    let dir = Scratch::new("authority-formation");
    let certs = dir.path("certs");
    fleet_certs(&certs, &["operator", "r9"]);
    let mut cores = chain(&certs);
    let formation = |rev| {
        wire::encode_formation(&Formation {
            rev,
            objective: Objective::Heading,
            offsets_m: BTreeMap::new(),
        })
    };
    let held = |core: &NodeCore| core.controller().formation().rev;

    // A robot's reply with a huge revision, unsigned or signed by itself: refused.
    cores[0].handle(
        0.0,
        Incoming::Formation {
            bytes: formation(u64::MAX),
        },
    );
    let by_r9 = signed(&signer(&certs, "r9"), CommandKind::Formation, &formation(u64::MAX));
    cores[0].handle(0.0, Incoming::Formation { bytes: by_r9 });
    assert_eq!(held(&cores[0]), 0);
    assert_eq!(unauthorized(&cores[0]), 2);

    // The operator's, applied; r0 answers queries with the signed bytes, which r1 takes.
    let bytes = signed(&signer(&certs, "operator"), CommandKind::Formation, &formation(7));
    cores[0].handle(0.1, Incoming::Formation { bytes: bytes.clone() });
    assert_eq!(held(&cores[0]), 7);
    let reply = std::iter::from_fn(|| cores[0].poll_output())
        .find_map(|o| match o {
            Output::FormationReply(b) => Some(b),
            _ => None,
        })
        .expect("no formation reply");
    assert_eq!(reply, bytes, "the reply is not the signed formation as it arrived");
    cores[1].handle(0.2, Incoming::Formation { bytes: reply });
    assert_eq!(held(&cores[1]), 7);
    // An old revision is dropped before its signature is checked: nothing is counted.
    let before = unauthorized(&cores[1]);
    cores[1].handle(0.3, Incoming::Formation { bytes: formation(3) });
    assert_eq!((held(&cores[1]), unauthorized(&cores[1])), (7, before));
}
