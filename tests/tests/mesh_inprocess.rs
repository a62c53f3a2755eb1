//! Nodes in this process, each with its own real zenoh session on loopback: a rogue
//! session's bad messages are rejected and counted by reason, stop halts within two
//! control periods, and two fleets on one network do not see each other.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::RobotId;
use mesh_node::base::SimBase;
use mesh_node::clock::MonotonicClock;
use mesh_node::control::{Mode, Objective, Pose};
use mesh_node::controller::Formation;
use mesh_node::keys::Fleet;
use mesh_node::mesh::MeshSettings;
use mesh_node::metrics::{formation_error_m, heading_spread_rad};
use mesh_node::runtime::{Node, NodeOptions, NodeStatus, StatusHandle};
use mesh_node::wire::{self, RejectReason, StateMsg, StopMsg};
use mesh_tests::{Watcher, endpoint, free_port, wait_for};
use nalgebra::Vector2;
use std::time::Duration;
use tokio::sync::oneshot;

/// The flood test takes the machine's two cores: it runs alone, the others side by side.
static CORES: tokio::sync::RwLock<()> = tokio::sync::RwLock::const_new(());

struct Running {
    id: RobotId,
    port: u16,
    status: StatusHandle,
    base: SimBase<MonotonicClock>,
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl Running {
    fn status(&self) -> NodeStatus {
        self.status.lock().map(|s| s.clone()).unwrap_or_default()
    }

    async fn shut_down(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(task) = self.task.take() {
            let _ = tokio::time::timeout(Duration::from_secs(5), task).await;
        }
    }
}

async fn start(fleet: &str, id: &str, start: Pose, connect: Vec<String>) -> Running {
    let options = NodeOptions::new(Fleet::new(fleet).unwrap(), RobotId::new(id).unwrap());
    start_with(options, start, connect).await
}

/// A robot with `options` at `start`, connected to `connect`.
async fn start_with(options: NodeOptions, start: Pose, connect: Vec<String>) -> Running {
    let port = free_port();
    let settings = MeshSettings::explicit(vec![endpoint(port)], connect);
    let clock = MonotonicClock::new();
    let base = SimBase::new(clock.clone(), start);
    let id = options.id;
    let node = Node::start(options, &settings, base.clone(), clock).await.unwrap();
    let status = node.status_handle();
    let (tx, rx) = oneshot::channel();
    let task = tokio::spawn(async move {
        node.run_until(async {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    Running {
        id,
        port,
        status,
        base,
        stop: Some(tx),
        task: Some(task),
    }
}

/// `ids` at `starts`, each connected to every one started before it (a full mesh).
async fn start_fleet(fleet: &str, ids: &[&str], starts: &[Pose]) -> Vec<Running> {
    let mut nodes: Vec<Running> = Vec::new();
    for (id, pose) in ids.iter().zip(starts) {
        let connect = nodes.iter().map(|n| endpoint(n.port)).collect();
        nodes.push(start(fleet, id, *pose, connect).await);
    }
    nodes
}

fn triangle() -> Formation {
    Formation {
        rev: 3,
        objective: Objective::Formation,
        offsets_m: [("r0", (0.0, 0.0)), ("r1", (1.0, 0.0)), ("r2", (0.5, 0.9))]
            .into_iter()
            .map(|(id, (x, y))| (RobotId::new(id).unwrap(), Vector2::new(x, y)))
            .collect(),
    }
}

fn starts() -> Vec<Pose> {
    vec![
        Pose::new(-1.0, -0.5, 0.3),
        Pose::new(2.0, 0.5, 2.0),
        Pose::new(0.0, 2.0, -1.0),
    ]
}

/// An operator session linked to every one of `nodes`, once each holds the triangle it
/// commanded.
async fn triangle_commanded(fleet: Fleet, nodes: &[Running]) -> Watcher {
    let operator = Watcher::new(fleet, nodes.iter().map(|n| endpoint(n.port)).collect()).await;
    assert!(
        command(
            &operator,
            fleet.formation(),
            wire::encode_formation(&triangle()),
            || nodes.iter().all(|n| n.status().formation_rev == 3)
        )
        .await
    );
    operator
}

/// Fleet `name` of three robots, an operator session linked to all, the triangle
/// commanded and every robot driving.
async fn driving_triangle(name: &str) -> (Fleet, Vec<Running>, Watcher) {
    let fleet = Fleet::new(name).unwrap();
    let nodes = start_fleet(name, &["r0", "r1", "r2"], &starts()).await;
    let operator = triangle_commanded(fleet, &nodes).await;
    let moving = |nodes: &[Running]| nodes.iter().all(|n| n.base.held_command() != (0.0, 0.0));
    assert!(
        wait_for(Duration::from_secs(10), || moving(&nodes)).await,
        "robots must be driving before the stop"
    );
    (fleet, nodes, operator)
}

async fn command(watcher: &Watcher, key: String, bytes: Vec<u8>, until: impl Fn() -> bool) -> bool {
    // Repeat the put until it has taken effect (a new session's links take a moment).
    for _ in 0..50 {
        watcher.session.put(&key, bytes.clone()).await.unwrap();
        if wait_for(Duration::from_millis(100), &until).await {
            return true;
        }
    }
    false
}

fn converged(nodes: &[Running], f: &Formation) -> bool {
    let mut poses = Vec::new();
    let mut offsets = Vec::new();
    for n in nodes {
        poses.push(n.base.true_pose());
        offsets.push(f.offsets_m[&n.id]);
    }
    formation_error_m(&poses, &offsets).is_some_and(|e| e < 0.05) && heading_spread_rad(&poses) < 2f64.to_radians()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_rogue_session_changes_nothing_and_every_rejection_is_counted() {
    let _cores = CORES.read().await;
    let fleet = Fleet::new("rogue").unwrap();
    let mut nodes = start_fleet("rogue", &["r0", "r1", "r2"], &starts()).await;
    let rogue = Watcher::new(fleet, nodes.iter().map(|n| endpoint(n.port)).collect()).await;
    let f = triangle();
    assert!(
        command(&rogue, fleet.formation(), wire::encode_formation(&f), || nodes
            .iter()
            .all(|n| n.status().formation_rev == 3))
        .await
    );
    assert!(
        wait_for(Duration::from_secs(10), || nodes.iter().all(|n| n
            .status()
            .neighbours
            .len()
            == 2))
        .await
    );

    let ghost = RobotId::new("ghost").unwrap();
    let real = RobotId::new("r0").unwrap();
    let valid = |id: RobotId, seq: u64, x: f64| StateMsg {
        rev: 3,
        ..StateMsg::new(
            id,
            seq,
            0.0,
            Pose::new(x, 0.0, 0.0),
            mesh_node::control::Mode::Formation,
        )
    };
    let nan = wire::encode_state(&valid(ghost, 1, f64::NAN));
    let mismatch = wire::encode_state(&valid(real, 1_000_000, 0.5));
    let replay = wire::encode_state(&valid(real, 1, 0.5));
    let far = wire::encode_state(&valid(ghost, 2, 5e6));
    let reasons = [
        (
            RejectReason::Undecodable,
            fleet.state(&ghost),
            b"\xff\xfe garbage".to_vec(),
        ),
        (RejectReason::NonFinite, fleet.state(&ghost), nan),
        (RejectReason::IdMismatch, fleet.state(&ghost), mismatch),
        (RejectReason::Replay, fleet.state(&real), replay),
        (
            RejectReason::Oversized,
            fleet.state(&ghost),
            vec![0xa0; wire::MAX_PAYLOAD_BYTES + 1],
        ),
        (RejectReason::OutOfRange, fleet.state(&ghost), far),
    ];
    for round in 0..20 {
        for (_, key, bytes) in &reasons {
            rogue.session.put(key, bytes.clone()).await.unwrap();
        }
        rogue
            .session
            .put(fleet.formation(), b"not a formation".to_vec())
            .await
            .unwrap();
        rogue.session.put(fleet.stop(), vec![0x01]).await.unwrap();
        if round % 5 == 4 {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    let counted = wait_for(Duration::from_secs(10), || {
        nodes.iter().all(|n| {
            let st = n.status();
            // r0 does not judge its own key's replays: it ignores its own state.
            reasons
                .iter()
                .all(|(r, key, _)| st.rejected[r.index()] > 0 || (n.id == real && key == &fleet.state(&real)))
        })
    })
    .await;
    assert!(
        counted,
        "{:?}",
        nodes.iter().map(|n| n.status().rejected).collect::<Vec<_>>()
    );
    for n in &nodes {
        let st = n.status();
        assert!(!st.heard.contains(&ghost), "{} heard the rogue", n.id);
        assert_eq!(st.neighbours.len(), 2, "{}", n.id);
        assert!(
            st.mode != Some(Mode::Stopped),
            "a bad stop message must not stop {}",
            n.id
        );
        assert!(
            st.rejected[RejectReason::Undecodable.index()] > 0
                && st.rejected[RejectReason::WrongType.index()] + st.rejected[RejectReason::Undecodable.index()] > 0
        );
    }
    assert!(
        wait_for(Duration::from_secs(60), || converged(&nodes, &f)).await,
        "the formation must still converge"
    );
    for n in &mut nodes {
        n.shut_down().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_halts_within_two_periods_and_resume_continues() {
    let _cores = CORES.read().await;
    let (fleet, mut nodes, operator) = driving_triangle("halt").await;
    let f = triangle();

    let stop = wire::encode_stop(&StopMsg {
        stop: true,
        reason: "test".into(),
        epoch: Some(1),
    });
    operator.session.put(fleet.stop(), stop).await.unwrap();
    let two_periods = Duration::from_millis(200);
    let halted = wait_for(two_periods, || {
        nodes.iter().all(|n| n.base.held_command() == (0.0, 0.0))
    })
    .await;
    assert!(
        halted,
        "{:?}",
        nodes.iter().map(|n| n.base.held_command()).collect::<Vec<_>>()
    );
    // Held: several ticks later every robot is still stopped.
    let ticks: Vec<u64> = nodes.iter().map(|n| n.status().ticks).collect();
    assert!(
        wait_for(Duration::from_secs(5), || nodes
            .iter()
            .zip(&ticks)
            .all(|(n, t)| n.status().ticks >= t + 3))
        .await
    );
    for n in &nodes {
        assert_eq!(n.base.held_command(), (0.0, 0.0), "{} moved while stopped", n.id);
        assert_eq!(n.status().mode, Some(Mode::Stopped));
    }
    // A stopped robot says nothing of a feed-forward bump, the fleet's extent or its
    // formation reference; one that regulates to the formation says all three
    // (docs/wire.md, `bump`, `ext`, `fref`). Both say their heading reference (`href`).
    let states_say = |mode: Mode, regulating: bool| {
        let states = operator.snapshot();
        states.len() == nodes.len()
            && states.values().all(|m| {
                m.mode == mode
                    && m.heading_reference.is_some()
                    && m.bump_s.is_some() == regulating
                    && m.extent.is_some() == regulating
                    && m.formation_reference_m.is_some() == regulating
            })
    };
    assert!(
        wait_for(Duration::from_secs(2), || states_say(Mode::Stopped, false)).await,
        "{:?}",
        operator.snapshot()
    );

    let resume = wire::encode_stop(&StopMsg {
        stop: false,
        reason: "test".into(),
        epoch: Some(2),
    });
    operator.session.put(fleet.stop(), resume).await.unwrap();
    assert!(
        wait_for(Duration::from_secs(2), || nodes
            .iter()
            .any(|n| n.base.held_command() != (0.0, 0.0)))
        .await,
        "resume must continue"
    );
    assert!(wait_for(Duration::from_secs(60), || converged(&nodes, &f)).await);
    assert!(
        wait_for(Duration::from_secs(2), || states_say(Mode::Formation, true)).await,
        "{:?}",
        operator.snapshot()
    );
    for n in &mut nodes {
        n.shut_down().await;
    }
}

/// On a radio of limited range (`link_range_m` in `[gains]`) every robot that regulates
/// to the formation says, on the wire, which links it holds locked and which probes it
/// sends round (docs/wire.md, `way`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn on_a_radio_of_limited_range_every_robot_sends_its_way_round_news() {
    let fleet = Fleet::new("way-round").unwrap();
    let mut nodes: Vec<Running> = Vec::new();
    for (id, pose) in ["r0", "r1", "r2"].into_iter().zip(starts()) {
        let mut options = NodeOptions::new(fleet, RobotId::new(id).unwrap());
        std::sync::Arc::make_mut(&mut options.controller).gains.link_range_m = Some(3.5);
        let connect = nodes.iter().map(|n| endpoint(n.port)).collect();
        nodes.push(start_with(options, pose, connect).await);
    }
    let operator = triangle_commanded(fleet, &nodes).await;
    let all_say_it = || {
        let states = operator.snapshot();
        states.len() == nodes.len()
            && states
                .values()
                .all(|m| matches!(m.mode, Mode::Formation | Mode::Avoid) && m.way_round.is_some())
    };
    assert!(
        wait_for(Duration::from_secs(10), all_say_it).await,
        "{:?}",
        operator.snapshot()
    );
    for n in &mut nodes {
        n.shut_down().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_fleets_on_one_network_do_not_see_each_other() {
    let _cores = CORES.read().await;
    let a0 = start("alpha", "a0", Pose::new(0.0, 0.0, 0.0), vec![]).await;
    let a1 = start("alpha", "a1", Pose::new(1.0, 0.0, 0.0), vec![endpoint(a0.port)]).await;
    let b0 = start(
        "beta",
        "b0",
        Pose::new(0.0, 1.0, 0.0),
        vec![endpoint(a0.port), endpoint(a1.port)],
    )
    .await;
    let b1 = start(
        "beta",
        "b1",
        Pose::new(1.0, 1.0, 0.0),
        vec![endpoint(a0.port), endpoint(a1.port), endpoint(b0.port)],
    )
    .await;
    let mut all = [a0, a1, b0, b1];
    // Holding no formation, they still hear each other and count neighbours.
    assert!(
        wait_for(Duration::from_secs(10), || all
            .iter()
            .all(|n| n.status().heard.len() == 1))
        .await
    );
    let deadline = tokio::time::Instant::now() + Duration::from_secs(1);
    while tokio::time::Instant::now() < deadline {
        for n in &all {
            let st = n.status();
            let own = &n.id.as_str()[..1];
            assert!(
                st.heard.iter().all(|p| p.as_str().starts_with(own)),
                "{} heard {:?}",
                n.id,
                st.heard
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    for n in &mut all {
        n.shut_down().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_external_pose_replaces_the_bases_own() {
    let _cores = CORES.read().await;
    let fleet = Fleet::new("posein").unwrap();
    let mut node = start("posein", "p0", Pose::new(0.0, 0.0, 0.0), vec![]).await;
    let source = Watcher::new(fleet, vec![endpoint(node.port)]).await;
    let mocap = wire::encode_pose_in(&wire::PoseInMsg {
        t_s: 0.0,
        pose: Pose::new(3.0, -2.0, 1.0),
    });
    let key = fleet.pose_in(&node.id);
    let used = command(&source, key, mocap, || {
        node.status()
            .pose
            .is_some_and(|p| (p.position_m - Vector2::new(3.0, -2.0)).norm() < 1e-9)
    })
    .await;
    assert!(used, "{:?}", node.status().pose);
    // Once it goes stale (0.5 s), the base's own pose is used again.
    assert!(
        wait_for(Duration::from_secs(3), || node
            .status()
            .pose
            .is_some_and(|p| p.position_m.norm() < 1e-9))
        .await
    );
    node.shut_down().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_late_joiner_gets_the_formation_as_it_was_sent() {
    let _cores = CORES.read().await;
    use cbor4ii::core::Value;
    // 400 offsets written compactly, as small integers: 3.6 kB, under the 4 kB limit.
    // Re-encoded with 9-byte floats it would be about 10 kB, refused by every receiver.
    let text = |s: &str| Value::Text(s.to_owned());
    let offsets = (0..400)
        .map(|k: i128| {
            (
                Value::Text(format!("r{k}")),
                Value::Array(vec![Value::Integer(k % 20), Value::Integer(k / 20)]),
            )
        })
        .collect();
    let msg = Value::Map(vec![
        (text("v"), Value::Integer(1)),
        (text("rev"), Value::Integer(77)),
        (text("mode"), text("formation")),
        (text("offsets"), Value::Map(offsets)),
    ]);
    let bytes = cbor4ii::serde::to_vec(Vec::new(), &msg).unwrap();
    assert!(bytes.len() <= wire::MAX_PAYLOAD_BYTES, "{} bytes", bytes.len());
    let sent = wire::decode_formation(&bytes).unwrap();
    assert!(wire::encode_formation(&sent).len() > wire::MAX_PAYLOAD_BYTES);

    let fleet = Fleet::new("compact").unwrap();
    let mut node = start("compact", "r3", Pose::new(0.0, 0.0, 0.0), vec![]).await;
    let operator = Watcher::new(fleet, vec![endpoint(node.port)]).await;
    assert!(
        command(&operator, fleet.formation(), bytes.clone(), || node
            .status()
            .formation_rev
            == 77)
        .await
    );
    // What a late joiner's query gets back: the bytes as the operator sent them.
    let replies = operator.session.get(fleet.formation()).await.unwrap();
    let reply = tokio::time::timeout(Duration::from_secs(5), replies.recv_async())
        .await
        .unwrap()
        .unwrap();
    let got = reply.result().unwrap().payload().to_bytes().into_owned();
    assert_eq!(got, bytes);
    assert_eq!(wire::decode_formation(&got).unwrap(), sent);
    node.shut_down().await;
}

/// A session floods robot r0's state queue (heavy malformed states on the keys of 300
/// made-up ids, as fast as it can put them, a bounded number) while the fleet drives; a
/// stop put in the middle of the flood must still halt r0 within two control periods,
/// because stops do not wait in the state queue. The flood must really fill it: r0
/// counts drops.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stop_is_applied_while_the_state_queue_is_flooded() {
    let _cores = CORES.write().await;
    let (fleet, mut nodes, operator) = driving_triangle("flood").await;

    let flooder = mesh_node::mesh::open(&MeshSettings::explicit(
        vec![endpoint(free_port())],
        vec![endpoint(nodes[0].port)],
    ))
    .await
    .unwrap();
    // Each a CBOR map of about 3 kB that a robot must parse whole before it can say
    // what is wrong with it (no `seq`, ...), so the flood outpaces the robot.
    let mut heavy = vec![0xa3, 0x61, b'v', 0x01, 0x62, b'i', b'd', 0x62, b'f', b'0', 0x64];
    heavy.extend_from_slice(b"junk");
    heavy.extend_from_slice(&[0x99, 0x0b, 0xb8]);
    heavy.extend(std::iter::repeat_n(0u8, 3000));
    assert!(wire::decode_state(&heavy, "f0").is_err_and(|r| r.reason == RejectReason::MissingField));
    let payloads: Vec<(String, Vec<u8>)> = (0..300u64)
        .map(|k| (fleet.state(&RobotId::new(&format!("f{k}")).unwrap()), heavy.clone()))
        .collect();
    let flood = tokio::spawn(async move {
        for _ in 0..2000 {
            for (key, bytes) in &payloads {
                let _ = flooder.put(key, bytes.clone()).await;
            }
        }
        flooder.close().await.unwrap();
    });
    assert!(
        wait_for(Duration::from_secs(20), || nodes[0].status().dropped_states > 0).await,
        "the flood never filled r0's state queue: {:?}",
        nodes[0].status()
    );
    let stop = wire::encode_stop(&StopMsg {
        stop: true,
        reason: "flood".into(),
        epoch: Some(1),
    });
    operator.session.put(fleet.stop(), stop).await.unwrap();
    // The flooded robot halts within two control periods, its queue full as it is.
    let halted = wait_for(Duration::from_millis(200), || {
        nodes[0].base.held_command() == (0.0, 0.0)
    })
    .await;
    let flooding = !flood.is_finished();
    assert!(halted, "r0 under the flood: {:?}", nodes[0].base.held_command());
    assert!(flooding, "the flood ended before the stop was checked");
    // The others share this process's two cores with the flood: they halt too.
    assert!(
        wait_for(Duration::from_secs(2), || nodes
            .iter()
            .all(|n| n.base.held_command() == (0.0, 0.0)))
        .await,
        "{:?}",
        nodes.iter().map(|n| n.base.held_command()).collect::<Vec<_>>()
    );
    flood.abort();
    for n in &mut nodes {
        n.shut_down().await;
    }
}
