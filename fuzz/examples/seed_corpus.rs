//! Writes the seed corpus of both fuzz targets into `fuzz/corpus/<target>/`:
//!
//! ```sh
//! cargo run --manifest-path fuzz/Cargo.toml --example seed_corpus
//! ```
//!
//! `wire_decode` gets valid states, formations, stops and external poses (from the
//! encoders, and written by hand the way other CBOR clients write them: integers for
//! numbers, half and single floats, no optional fields), plus a few that each fail one
//! check. `oi_stream` gets emulated stream frames of both models' packet sets, every
//! sensor group, frames with bad checksums, truncated frames, garbage and false headers.
//! Each `oi_stream` file starts with the chunk-size byte the target reads first.

use bridge_create::driver::DriverConfig;
use bridge_create::emu::{Emulator, STREAM_PERIOD_S};
use bridge_create::odometry::Model;
use bridge_create::oi::command;
use bridge_create::oi::packet;
use bridge_create::oi::stream::{HEADER, StreamParser, encode_frame};
use cbor4ii::core::Value;
use cbor4ii::core::enc::Encode;
use cbor4ii::core::utils::BufWriter;
use mesh_node::RobotId;
use mesh_node::control::lineage::{self, Lineage};
use mesh_node::control::spread::{Extent, Extreme};
use mesh_node::control::way_round::{LINKS_MAX, PROBES_MAX, Probe, WayRoundNews};
use mesh_node::control::{Mode, Objective, Pose};
use mesh_node::controller::Formation;
use mesh_node::route::{self, Hops};
use mesh_node::slots::{Offer, SlotNews, Took};
use mesh_node::wire::{self, PoseInMsg, StateMsg, StopMsg};
use nalgebra::Vector2;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::sync::Arc;

type Seeds = Vec<(String, Vec<u8>)>;

fn main() -> std::io::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus");
    let wire_seeds = wire_seeds();
    for (name, bytes) in &wire_seeds {
        // Half floats are accepted (cbor4ii's `half-f16`): encoders that write the shortest
        // exact float (cbor2 canonical, ciborium) send them for values like 0.0 or 1.5.
        let expected = !name.starts_with("bad-");
        assert_eq!(accepted(name, bytes), expected, "seed {name}");
    }
    let stream_seeds = stream_seeds();
    for (name, bytes) in &stream_seeds {
        let mut parser = StreamParser::new();
        parser.push(&bytes[1..]);
        while parser.next_frame().is_some() {}
        let frames = parser.counters().frames;
        assert!(
            !name.contains("3-frames") || frames == 3,
            "seed {name}: {frames} frames"
        );
    }
    write(&root.join("wire_decode"), wire_seeds)?;
    write(&root.join("oi_stream"), stream_seeds)?;
    Ok(())
}

/// True when the decoder its name starts with accepts the seed (a state on the key of
/// `r1` or of the long id of `state-limits`).
fn accepted(name: &str, bytes: &[u8]) -> bool {
    let state = |b: &[u8]| wire::decode_state(b, "r1").is_ok() || wire::decode_state(b, &LONG_ID.repeat(8)).is_ok();
    match name.split('-').next() {
        Some("state") | Some("bad") => state(bytes),
        Some("formation") => wire::decode_formation(bytes).is_ok(),
        Some("stop") => wire::decode_stop(bytes).is_ok(),
        _ => wire::decode_pose_in(bytes).is_ok(),
    }
}

/// Eight of these make the longest id the wire allows.
const LONG_ID: &str = "Z9_-";

/// Replaces the seeds in `dir` with `seeds`.
fn write(dir: &PathBuf, seeds: Seeds) -> std::io::Result<()> {
    if dir.exists() {
        std::fs::remove_dir_all(dir)?;
    }
    std::fs::create_dir_all(dir)?;
    let (count, mut bytes) = (seeds.len(), 0);
    for (name, data) in seeds {
        bytes += data.len();
        std::fs::write(dir.join(name), data)?;
    }
    println!("{}: {count} files, {bytes} bytes", dir.display());
    Ok(())
}

fn id(text: &str) -> RobotId {
    RobotId::new(text).unwrap_or_else(|e| panic!("seed id {text:?}: {e}"))
}

fn state(mode: Mode) -> StateMsg {
    StateMsg {
        id: id("r1"),
        seq: 1234,
        t_s: 12.345,
        pose: Pose::new(1.5, -2.0, 0.25),
        cmd_v_mps: 0.3,
        cmd_w_radps: -0.1,
        mode,
        rev: 7,
        neighbours: Some(3),
        rejected: Some(0),
        bump_s: Some(1.5),
        bump_origin: Some(31337),
        heading_reference: Some(Vector2::new(0.6, -0.8)),
        extent: Some(Extent([0.4, 0.0, 1.1, 0.2].map(|ahead_m| Extreme {
            ahead_m,
            hops: 2,
            origin: 31337,
        }))),
        formation_reference_m: Some(Vector2::new(0.4, -1.6)),
        heading_lineage: Some(Lineage::fresh(31337)),
        formation_lineage: Some(Lineage(31337)),
        way_round: Some(Arc::new(WayRoundNews::new(
            &[Probe {
                origin: 31337,
                target: 90210,
                length_m: 1.579,
                weight_m: 2.5,
                age_s: 0.3,
                round: true,
            }],
            &[90210],
            &[4242],
        ))),
        slots: Some(Box::new(SlotNews {
            slot: Some(id("r2")),
            offer: Some(Offer {
                to: 90210,
                give: id("r2"),
                take: id("r5"),
                handed_down: true,
            }),
            took: Some(Took {
                from: 31337,
                left: id("r1"),
            }),
        })),
        hops: Some(Hops::from(&[0u8, 1, 2, 3][..])),
        session: Some(3),
        halt: Some(wire::Halt {
            epoch: 2,
            stopped: false,
        }),
        dropped: Some(0),
    }
}

fn cbor(value: &Value) -> Vec<u8> {
    let mut w = BufWriter::new(Vec::new());
    value
        .encode(&mut w)
        .unwrap_or_else(|e| panic!("encoding a seed: {e:?}"));
    w.into_inner()
}

fn text(s: &str) -> Value {
    Value::Text(s.into())
}

fn int(i: i128) -> Value {
    Value::Integer(i)
}

fn float(x: f64) -> Value {
    Value::Float(x)
}

fn map(entries: Vec<(&str, Value)>) -> Value {
    Value::Map(entries.into_iter().map(|(k, v)| (text(k), v)).collect())
}

/// A state as a client writing integers for numbers and no optional fields sends it.
fn state_value(replace: Option<(&str, Value)>) -> Value {
    let mut entries = vec![
        ("v", int(1)),
        ("id", text("r1")),
        ("seq", int(5)),
        ("t", int(3)),
        ("pose", Value::Array(vec![int(1), int(-2), float(0.5)])),
        ("cmd", Value::Array(vec![float(0.1), int(0)])),
        ("mode", text("formation")),
        ("rev", int(2)),
    ];
    if let Some((name, v)) = replace {
        for e in &mut entries {
            if e.0 == name {
                e.1 = v.clone();
            }
        }
    }
    map(entries)
}

/// `{ "v": 1, "id": "r1", "seq": 1, "t": 1.0, "pose": [1.5, 2.0, 0.0], "cmd": [0.0, -0.5],
/// "mode": "hold", "rev": 0 }` with every number a half (`f9`) or single (`fa`) float, as
/// encoders that write the shortest exact float (ciborium, serde_cbor, cbor2 with canonical=True)
/// send it.
fn small_float_state(half: bool) -> Vec<u8> {
    let num = |x: f32, f16_bits: u16| {
        if half {
            [&[0xf9][..], &f16_bits.to_be_bytes()].concat()
        } else {
            [&[0xfa][..], &x.to_be_bytes()].concat()
        }
    };
    let key = |k: &str| [&[0x60 + k.len() as u8][..], k.as_bytes()].concat();
    [
        vec![0xa8],
        key("v"),
        vec![0x01],
        key("id"),
        key("r1"),
        key("seq"),
        vec![0x01],
        key("t"),
        num(1.0, 0x3c00),
        key("pose"),
        vec![0x83],
        num(1.5, 0x3e00),
        num(2.0, 0x4000),
        num(0.0, 0x0000),
        key("cmd"),
        vec![0x82],
        num(0.0, 0x0000),
        num(-0.5, 0xb800),
        key("mode"),
        key("hold"),
        key("rev"),
        vec![0x00],
    ]
    .concat()
}

/// The seven slots of the paper's heptagon (scenarios/paper-fig4.toml), 1 m radius.
fn heptagon() -> Formation {
    let offsets_m = (0..7)
        .map(|k| {
            let a = 2.0 * PI * f64::from(k) / 7.0;
            (id(&format!("r{}", k + 1)), Vector2::new(a.cos(), a.sin()))
        })
        .collect();
    Formation {
        rev: 1_700_000_000_000,
        objective: Objective::Formation,
        offsets_m,
    }
}

fn wire_seeds() -> Seeds {
    let mut s: Seeds = Vec::new();
    for (name, mode) in [
        ("formation", Mode::Formation),
        ("heading", Mode::Heading),
        ("avoid", Mode::Avoid),
        ("hold", Mode::Hold),
        ("stopped", Mode::Stopped),
    ] {
        s.push((format!("state-{name}.cbor"), wire::encode_state(&state(mode))));
    }
    let bare = StateMsg {
        neighbours: None,
        rejected: None,
        bump_s: None,
        bump_origin: None,
        heading_reference: None,
        extent: None,
        formation_reference_m: None,
        heading_lineage: None,
        formation_lineage: None,
        way_round: None,
        slots: None,
        hops: None,
        session: None,
        halt: None,
        dropped: None,
        ..state(Mode::Hold)
    };
    s.push(("state-no-optional-fields.cbor".into(), wire::encode_state(&bare)));
    let limits = StateMsg {
        id: id(&LONG_ID.repeat(8)),
        seq: u64::MAX,
        t_s: -1e300,
        pose: Pose::new(1e6, -1e6, PI),
        cmd_v_mps: -0.0,
        cmd_w_radps: f64::MIN_POSITIVE,
        mode: Mode::Avoid,
        rev: u64::MAX,
        neighbours: Some(u32::MAX),
        rejected: Some(u64::MAX),
        bump_s: Some(f64::MAX),
        bump_origin: Some(u32::MAX),
        heading_reference: Some(Vector2::new(0.0, wire::MAX_HEADING_REFERENCE)),
        extent: Some(Extent([0.0, 2.0 * wire::MAX_COORDINATE_M, 1.0, 0.5].map(|ahead_m| {
            Extreme {
                ahead_m,
                hops: u32::MAX,
                origin: u32::MAX,
            }
        }))),
        formation_reference_m: Some(Vector2::new(-1e6, 1e6)),
        heading_lineage: Some(Lineage(lineage::UNSETTLED | u64::from(u32::MAX))),
        formation_lineage: Some(Lineage(lineage::UNCENTRED | lineage::UNSETTLED | u64::from(u32::MAX))),
        way_round: Some(Arc::new(WayRoundNews::new(
            &[Probe {
                origin: u32::MAX,
                target: u32::MAX,
                length_m: 2.0 * wire::MAX_COORDINATE_M,
                weight_m: 2.0 * wire::MAX_COORDINATE_M,
                age_s: f64::MAX,
                round: false,
            }; PROBES_MAX],
            &[u32::MAX; LINKS_MAX],
            &[u32::MAX; LINKS_MAX],
        ))),
        slots: Some(Box::new(SlotNews {
            slot: Some(id(&LONG_ID.repeat(8))),
            offer: Some(Offer {
                to: u32::MAX,
                give: id(&LONG_ID.repeat(8)),
                take: id(&LONG_ID.repeat(8)),
                handed_down: false,
            }),
            took: Some(Took {
                from: u32::MAX,
                left: id(&LONG_ID.repeat(8)),
            }),
        })),
        hops: Some(Hops::from(vec![route::UNKNOWN; route::SLOTS_MAX])),
        session: Some(u64::MAX),
        halt: Some(wire::Halt {
            epoch: u64::MAX,
            stopped: true,
        }),
        dropped: Some(u64::MAX),
    };
    s.push(("state-limits.cbor".into(), wire::encode_state(&limits)));
    s.push(("state-integers.cbor".into(), cbor(&state_value(None))));
    s.push(("state-half-floats.cbor".into(), small_float_state(true)));
    s.push(("state-single-floats.cbor".into(), small_float_state(false)));

    s.push(("formation-heptagon.cbor".into(), wire::encode_formation(&heptagon())));
    let heading = Formation {
        rev: 2,
        objective: Objective::Heading,
        offsets_m: Default::default(),
    };
    s.push(("formation-heading-empty.cbor".into(), wire::encode_formation(&heading)));
    let one = Formation {
        rev: 3,
        objective: Objective::Formation,
        offsets_m: [(id("r1"), Vector2::new(-1e6, 1e6))].into_iter().collect(),
    };
    s.push(("formation-one-robot.cbor".into(), wire::encode_formation(&one)));
    let ints = map(vec![
        ("v", int(1)),
        ("rev", int(9)),
        ("mode", text("formation")),
        (
            "offsets",
            map(vec![
                ("a", Value::Array(vec![int(0), int(0)])),
                ("b", Value::Array(vec![int(1), int(0)])),
                ("c", Value::Array(vec![float(0.5), float(0.87)])),
            ]),
        ),
    ]);
    s.push(("formation-integers.cbor".into(), cbor(&ints)));

    for (name, stop, reason, epoch) in [("stop", true, "operator", Some(4)), ("resume", false, "", None)] {
        let m = StopMsg {
            stop,
            reason: reason.into(),
            epoch,
        };
        s.push((format!("stop-{name}.cbor"), wire::encode_stop(&m)));
    }
    let no_reason = map(vec![("v", int(1)), ("stop", Value::Bool(true))]);
    s.push(("stop-no-reason.cbor".into(), cbor(&no_reason)));

    let pose_in = PoseInMsg {
        t_s: 3.0,
        pose: Pose::new(1.0, 2.0, -1.0),
    };
    s.push(("pose_in.cbor".into(), wire::encode_pose_in(&pose_in)));
    let pose_in_ints = map(vec![
        ("v", int(1)),
        ("t", int(0)),
        ("pose", Value::Array(vec![int(-3), int(4), int(7)])),
    ]);
    s.push(("pose_in-integers.cbor".into(), cbor(&pose_in_ints)));

    // Each fails exactly one check.
    let mut trailing = wire::encode_state(&state(Mode::Formation));
    trailing.push(0);
    s.push(("bad-trailing-byte.cbor".into(), trailing));
    s.push(("bad-version.cbor".into(), cbor(&state_value(Some(("v", int(2)))))));
    let nan = Value::Array(vec![float(f64::NAN), float(0.0), float(0.0)]);
    s.push(("bad-nan-pose.cbor".into(), cbor(&state_value(Some(("pose", nan))))));
    let far = Value::Array(vec![float(2e6), float(0.0), float(0.0)]);
    s.push(("bad-out-of-range.cbor".into(), cbor(&state_value(Some(("pose", far))))));
    s.push((
        "bad-negative-seq.cbor".into(),
        cbor(&state_value(Some(("seq", int(-1))))),
    ));
    s.push((
        "bad-mode.cbor".into(),
        cbor(&state_value(Some(("mode", text("dance"))))),
    ));
    s.push(("bad-id.cbor".into(), cbor(&state_value(Some(("id", text("a/b")))))));
    s.push(("bad-not-a-map.cbor".into(), cbor(&Value::Array(vec![int(1)]))));
    s.push((
        "bad-tagged.cbor".into(),
        cbor(&Value::Tag(55799, Box::new(state_value(None)))),
    ));
    s
}

/// `count` frames of an emulated `model` that streams the driver's packets while its
/// wheels turn (a gentle left curve), back to back.
fn emulated(model: Model, count: usize) -> Vec<u8> {
    let packets = DriverConfig::new("", model).stream_packets();
    let mut e = Emulator::new(model);
    for bytes in [
        command::start().0,
        command::safe().0,
        command::stream(&packets).map(|b| b.0).unwrap_or_default(),
        command::drive_direct(220, 180).map(|b| b.0).unwrap_or_default(),
    ] {
        e.feed(&bytes);
    }
    let mut frames = Vec::new();
    while frames.len() < count {
        frames.extend(e.step(STREAM_PERIOD_S));
    }
    frames.truncate(count);
    frames.concat()
}

/// A frame of single packet or group `id`, its data bytes counting up from `start`.
fn group(id: u8, start: u8) -> Vec<u8> {
    let size = packet::size(id).unwrap_or(0);
    let data: Vec<u8> = (0..size).map(|k| start.wrapping_add(k as u8)).collect();
    encode_frame(&[(id, &data)])
}

fn with_chunk(chunk: u8, bytes: &[u8]) -> Vec<u8> {
    let mut out = vec![chunk];
    out.extend_from_slice(bytes);
    out
}

fn stream_seeds() -> Seeds {
    let mut s: Seeds = Vec::new();
    let c1 = emulated(Model::Create1, 3);
    let c2 = emulated(Model::Create2, 3);
    s.push(("create1-3-frames-whole.bin".into(), with_chunk(255, &c1)));
    s.push(("create1-3-frames-1-byte-chunks.bin".into(), with_chunk(0, &c1)));
    s.push(("create2-3-frames-whole.bin".into(), with_chunk(255, &c2)));
    s.push(("create2-3-frames-7-byte-chunks.bin".into(), with_chunk(6, &c2)));
    let one_c2 = emulated(Model::Create2, 1);
    let one_c1 = emulated(Model::Create1, 1);

    for g in [0u8, 1, 2, 3, 4, 5, 6, 100, 101, 106, 107] {
        s.push((format!("group-{g}.bin"), with_chunk(31, &group(g, 1))));
    }
    let singles: Vec<(u8, Vec<u8>)> = (7u8..=58)
        .map(|i| (i, vec![0x80; packet::size(i).unwrap_or(0)]))
        .collect();
    let refs: Vec<(u8, &[u8])> = singles.iter().map(|(i, d)| (*i, d.as_slice())).collect();
    let every_single = encode_frame(&refs[..refs.len().min(40)]);
    s.push(("singles-7-to-46.bin".into(), with_chunk(63, &every_single)));

    let mut bad_sum = one_c2.clone();
    let last = bad_sum.len() - 1;
    bad_sum[last] ^= 0x55;
    s.push((
        "bad-checksum-then-frame.bin".into(),
        with_chunk(9, &[bad_sum, one_c2.clone()].concat()),
    ));
    let mut no_header_sum = one_c1.clone();
    let last = no_header_sum.len() - 1;
    no_header_sum[last] = no_header_sum[last].wrapping_add(HEADER);
    s.push(("checksum-without-header.bin".into(), with_chunk(255, &no_header_sum)));
    let truncated = &one_c2[..one_c2.len() / 2];
    s.push(("truncated.bin".into(), with_chunk(3, truncated)));
    s.push((
        "truncated-then-frame.bin".into(),
        with_chunk(255, &[truncated, one_c2.as_slice()].concat()),
    ));
    s.push((
        "garbage-then-frame.bin".into(),
        with_chunk(2, &[&[0x00, 0xff, 0x42, 0x13][..], &one_c1].concat()),
    ));
    s.push((
        "false-header-then-frames.bin".into(),
        with_chunk(255, &[&[HEADER, 200, 9][..], &c2, &c2].concat()),
    ));
    s.push(("empty-frame.bin".into(), with_chunk(0, &[HEADER, 0, 0])));
    s.push((
        "unknown-packet.bin".into(),
        with_chunk(255, &encode_frame(&[(59, &[0])])),
    ));
    // n = 2 holds packet 19 and one of its two data bytes.
    let overrun = [
        HEADER,
        2,
        packet::id::DISTANCE,
        0,
        0u8.wrapping_sub(HEADER + 2 + packet::id::DISTANCE),
    ];
    s.push(("overrun.bin".into(), with_chunk(255, &overrun)));
    let hazard = encode_frame(&[(7, &[0x0f]), (9, &[1]), (10, &[0]), (11, &[2]), (12, &[1]), (35, &[7])]);
    s.push(("hazards-bad-mode.bin".into(), with_chunk(255, &hazard)));
    let rollover = [
        encode_frame(&[(43, &65_530u16.to_be_bytes()), (44, &65_530u16.to_be_bytes())]),
        encode_frame(&[(43, &4u16.to_be_bytes()), (44, &4u16.to_be_bytes())]),
        encode_frame(&[(43, &30_000u16.to_be_bytes()), (44, &4u16.to_be_bytes())]),
    ]
    .concat();
    s.push((
        "create2-encoder-rollover-and-jump.bin".into(),
        with_chunk(255, &rollover),
    ));
    let jump = encode_frame(&[(19, &i16::MAX.to_be_bytes()), (20, &i16::MIN.to_be_bytes())]);
    s.push(("create1-implausible-step.bin".into(), with_chunk(255, &jump)));
    let battery = encode_frame(&[(3, &[5, 0xff, 0xff, 0x80, 0x00, 0x10, 0xff, 0xff, 0x00, 0x00])]);
    s.push(("battery-extremes.bin".into(), with_chunk(255, &battery)));
    let longest = encode_frame(&[
        (100, &[0x13; 80]),
        (6, &[0x13; 52]),
        (0, &[0x13; 26]),
        (107, &[0x13; 9]),
    ]);
    s.push(("frame-of-headers.bin".into(), with_chunk(17, &longest)));
    s
}
