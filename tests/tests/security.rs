//! Mutual TLS against a fleet CA and zenoh access control (`docs/security.md`), with
//! real `mesh-node` processes on 127.0.0.1 and real sessions in this process:
//! robots with fleet certificates link over TLS and hear each other; peers without a
//! fleet certificate (plain TCP, TLS without a certificate, a certificate of another CA
//! claiming a robot's name) never get a link, and nothing they send reaches a robot; a
//! robot identity cannot command a formation or a stop, nor speak for another robot,
//! while the operator identity can. Certificates are issued at test time by
//! `scripts/fleet-certs.sh` into a scratch folder.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::RobotId;
use mesh_node::control::{Mode, Pose};
use mesh_node::keys::Fleet;
use mesh_node::mesh::{self, MeshSettings};
use mesh_node::tls::TlsIdentity;
use mesh_node::wire::{self, PoseInMsg, StateMsg, StopMsg};
use mesh_tests::{Child, Scratch, Watcher, fleet_certs, free_port, liveliness_tokens, run, tls_endpoint, wait_for};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// The names every test's CA issues certificates for: three robots that run, a fourth
/// robot identity (`r9`) a test session uses, the operator, an observer, `r7`, a fleet
/// certificate whose name the robots' access policy does not list (revoked), and `rviz`,
/// a ROS 2 participant.
const ROBOTS: [&str; 3] = ["r0", "r1", "r2"];
const NAMES: [&str; 8] = ["r0", "r1", "r2", "r9", "operator", "viz", "r7", "rviz"];

/// The zenoh target whose TRACE lines say what the access control allowed and denied.
const ACL_LOG: &str = "info,zenoh=warn,zenoh::net::routing::interceptor::access_control=trace";

struct Robots {
    ports: Vec<u16>,
    processes: Vec<Child>,
}

impl Robots {
    fn endpoints(&self) -> Vec<String> {
        self.ports.iter().map(|p| tls_endpoint(*p)).collect()
    }

    fn logs(&self) -> Vec<String> {
        self.processes
            .iter()
            .map(|c| std::fs::read_to_string(&c.log).unwrap_or_default())
            .collect()
    }

    /// Lines containing `needle`, summed over the robots' logs.
    fn count(&self, needle: &str) -> usize {
        self.logs()
            .iter()
            .map(|l| l.lines().filter(|x| x.contains(needle)).count())
            .sum()
    }
}

/// Writes `<id>.toml` (TLS files relative to it, under `certs/`) and starts the robots:
/// `r0` listens, the others connect to it and find each other by gossip.
fn start_robots(dir: &Scratch, fleet: &str, env: &[(&str, &str)]) -> Robots {
    start_robots_with(dir, fleet, env, "", "")
}

/// As [`start_robots`], with `acl` added to `[mesh.acl]` and `tail` to the file.
fn start_robots_with(dir: &Scratch, fleet: &str, env: &[(&str, &str)], acl: &str, tail: &str) -> Robots {
    let ports: Vec<u16> = ROBOTS.iter().map(|_| free_port()).collect();
    let mut processes = Vec::new();
    for (k, id) in ROBOTS.iter().enumerate() {
        let connect = if k == 0 {
            String::new()
        } else {
            format!("{:?}", tls_endpoint(ports[0]))
        };
        let toml = format!(
            "fleet = \"{fleet}\"\nid = \"{id}\"\n\n[mesh]\nlisten = [\"{}\"]\nconnect = [{connect}]\nmulticast_scouting = false\n\n\
             [mesh.tls]\nca_file = \"certs/ca.crt\"\ncert_file = \"certs/{id}.crt\"\nkey_file = \"certs/{id}.key\"\n\n\
             [mesh.acl]\nrobots = [\"r0\", \"r1\", \"r2\", \"r9\"]\noperators = [\"operator\"]\nobservers = [\"viz\"]\n{acl}\n\
             [start]\nx_m = {}\ny_m = {}\n{tail}",
            tls_endpoint(ports[k]),
            2.0 * k as f64,
            (k % 2) as f64,
        );
        let config = dir.path(&format!("{id}.toml"));
        std::fs::write(&config, toml).unwrap();
        let args = vec!["run".into(), "--config".into(), config.to_string_lossy().into_owned()];
        processes.push(Child::spawn_env(
            "mesh-node",
            &args,
            env,
            dir.path(&format!("{id}.log")),
            None,
        ));
        if k == 0 {
            // The others connect to r0: let it listen first, so their first connect
            // does not fail into zenoh's retry backoff on a loaded machine.
            let deadline = std::time::Instant::now() + Duration::from_secs(10);
            while std::net::TcpStream::connect(("127.0.0.1", ports[0])).is_err() && std::time::Instant::now() < deadline
            {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    Robots { ports, processes }
}

/// A session with `name`'s certificate from `certs`, connected to `connect`.
fn member_settings(certs: &Path, name: &str, connect: Vec<String>) -> MeshSettings {
    MeshSettings {
        tls: Some(TlsIdentity::in_dir(certs, name)),
        ..MeshSettings::explicit(vec![tls_endpoint(free_port())], connect)
    }
}

fn neighbours(w: &Watcher) -> BTreeMap<String, (Option<u32>, Option<u64>, u64, Mode)> {
    w.snapshot()
        .into_iter()
        .map(|(id, m)| (id, (m.neighbours, m.rejected, m.rev, m.mode)))
        .collect()
}

/// True once every robot's latest state says `n` neighbours.
fn all_have(w: &Watcher, n: u32) -> bool {
    let s = w.snapshot();
    ROBOTS
        .iter()
        .all(|id| s.get(*id).is_some_and(|m| m.neighbours == Some(n)))
}

fn state(id: RobotId, seq: u64, x: f64) -> StateMsg {
    StateMsg::new(id, seq, 0.0, Pose::new(x, -3.0, 0.0), Mode::Hold)
}

/// What a peer without a way in tries: a liveliness token and a valid state for a
/// ghost robot, garbage on a real robot's state key, a stop, a formation and a far-away
/// external pose for `r0`. Returns how many messages it sent (put or declared).
async fn inject(session: &zenoh::Session, fleet: Fleet, rounds: u64) -> u64 {
    let ghost = RobotId::new("ghost").unwrap();
    let r0 = RobotId::new("r0").unwrap();
    let _token = session.liveliness().declare_token(fleet.alive(&ghost)).await.unwrap();
    let mut sent = 1;
    let stop = wire::encode_stop(&StopMsg {
        stop: true,
        reason: "rogue".into(),
        epoch: Some(u64::MAX),
    });
    let far = wire::encode_pose_in(&PoseInMsg {
        t_s: 0.0,
        pose: Pose::new(100.0, 100.0, 0.0),
    });
    for seq in 1..=rounds {
        let puts = [
            (fleet.state(&ghost), wire::encode_state(&state(ghost, seq, 0.5))),
            (fleet.state(&r0), b"\xff\xfe garbage".to_vec()),
            (fleet.stop(), stop.clone()),
            (fleet.formation(), b"not a formation".to_vec()),
            (fleet.pose_in(&r0), far.clone()),
        ];
        for (key, bytes) in puts {
            session.put(key, bytes).await.unwrap();
            sent += 1;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    sent
}

/// How many peers `session` has a link with, right now.
fn peer_count(session: &zenoh::Session) -> usize {
    use zenoh::Wait;
    session.info().peers_zid().wait().count()
}

/// Waits until every robot has published a state computed after this moment (its seq
/// moved on by two), and returns those states.
async fn fresh_states(w: &Watcher) -> BTreeMap<String, StateMsg> {
    let before = w.snapshot();
    let moved = wait_for(Duration::from_secs(5), || {
        let s = w.snapshot();
        ROBOTS.iter().all(|id| {
            s.get(*id)
                .is_some_and(|m| m.seq >= before.get(*id).map_or(0, |b| b.seq) + 2)
        })
    })
    .await;
    assert!(moved, "robots stopped publishing: {:?}", neighbours(w));
    w.snapshot()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fleet_certificates_link_the_robots_and_keep_everyone_else_out() {
    let dir = Scratch::new("sec-tls");
    let certs = dir.path("certs");
    fleet_certs(&certs, &NAMES);
    // Another CA issuing the same names: its "r0" claims to be a fleet robot.
    let other = dir.path("other-ca");
    fleet_certs(&other, &["r0"]);
    let fleet_name = "sectls";
    let fleet = Fleet::new(fleet_name).unwrap();
    let robots = start_robots(&dir, fleet_name, &[]);

    // (a) Over TLS the robots find each other (r1 and r2 through gossip from r0) and
    // hear each other's states; an observer identity hears them all.
    let watcher = Watcher::with_settings(fleet, &member_settings(&certs, "viz", robots.endpoints())).await;
    assert!(
        wait_for(Duration::from_secs(45), || all_have(&watcher, 2)).await,
        "robots did not link over TLS: {:?}\n{}",
        neighbours(&watcher),
        robots.logs().join("\n")
    );
    let locators = watcher.session.info().peers_zid().await.count();
    assert_eq!(locators, 3, "the observer links to the three robots");

    // The operator's `list`, with its certificate, sees the three robots alive.
    let mut args: Vec<String> = ["list", "--fleet", fleet_name, "--no-multicast", "--wait-s", "1.5"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for e in robots.endpoints() {
        args.extend(["--connect".into(), e]);
    }
    let ca = certs.join("ca.crt").to_string_lossy().into_owned();
    args.extend(["--tls-ca".into(), ca.clone()]);
    args.extend([
        "--tls-cert".into(),
        certs.join("operator.crt").to_string_lossy().into_owned(),
    ]);
    args.extend([
        "--tls-key".into(),
        certs.join("operator.key").to_string_lossy().into_owned(),
    ]);
    let out = run("mesh-node", &args.iter().map(String::as_str).collect::<Vec<_>>());
    let listing = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for id in ROBOTS {
        assert!(
            listing.lines().any(|l| l.starts_with(id) && l.contains("yes")),
            "{id} not listed:\n{listing}"
        );
    }

    // (b) Three peers without a fleet certificate try to join every robot.
    let handshakes_before = robots.count("Hint: increase the system open file limit");
    let tcp: Vec<String> = robots.ports.iter().map(|p| mesh_tests::endpoint(*p)).collect();
    let plain = MeshSettings::explicit(vec![mesh_tests::endpoint(free_port())], tcp);
    // TLS that trusts the fleet CA but has no certificate of its own.
    let no_cert = {
        let mut c = MeshSettings::explicit(vec![], robots.endpoints())
            .zenoh_config()
            .unwrap();
        c.insert_json5("listen/endpoints", "[]").unwrap();
        c.insert_json5("transport/link/tls/root_ca_certificate", &format!("{ca:?}"))
            .unwrap();
        c.insert_json5("transport/link/tls/verify_name_on_connect", "false")
            .unwrap();
        c
    };
    // Another CA's certificate for "r0", presented by a peer that trusts the fleet CA.
    let impostor = MeshSettings {
        tls: Some(TlsIdentity {
            ca_file: certs.join("ca.crt"),
            ..TlsIdentity::in_dir(&other, "r0")
        }),
        ..MeshSettings::explicit(vec![tls_endpoint(free_port())], robots.endpoints())
    };
    let open = |c: zenoh::Config| async move {
        tokio::time::timeout(Duration::from_secs(10), zenoh::open(c))
            .await
            .expect("open must not hang")
            .unwrap()
    };
    let rogues = [
        ("plain TCP", open(plain.zenoh_config().unwrap()).await),
        ("TLS, no certificate", open(no_cert).await),
        (
            "certificate of another CA",
            open(impostor.zenoh_config().unwrap()).await,
        ),
    ];
    // Each robot's TLS listener refuses each rogue's handshake; wait until it has, so
    // what follows is sent after the refusals.
    let refused = wait_for(Duration::from_secs(15), || {
        let logs = robots.logs();
        logs.iter().all(|l| {
            [
                "received corrupt message",
                "peer sent no certificates",
                "invalid peer certificate",
            ]
            .iter()
            .all(|why| l.lines().any(|x| x.contains(why) && x.contains("Hint: increase")))
        })
    })
    .await;
    assert!(
        refused,
        "handshakes not refused as expected:\n{}",
        robots.logs().join("\n")
    );
    let mut sent = 0;
    for (what, session) in &rogues {
        let peers = session.info().peers_zid().await.count();
        assert_eq!(peers, 0, "{what}: a rogue got a session");
        sent += inject(session, fleet, 20).await;
    }
    // A valid fleet certificate whose name no robot lists gets its links (TLS checks
    // only the CA) but the access control gives it nothing, in or out.
    let unlisted = mesh::open(&member_settings(&certs, "r7", robots.endpoints()))
        .await
        .unwrap();
    let heard = Arc::new(AtomicU64::new(0));
    let h = heard.clone();
    let _listening = unlisted
        .declare_subscriber(fleet.state_all())
        .allowed_origin(zenoh::sample::Locality::Remote)
        .callback(move |_| {
            h.fetch_add(1, Ordering::SeqCst);
        })
        .await
        .unwrap();
    assert!(
        wait_for(Duration::from_secs(10), || { peer_count(&unlisted) == ROBOTS.len() }).await,
        "the unlisted identity did not link"
    );
    // The robots do not even declare their subscribers to it (egress rules), while the
    // observer, which they list, knows of them.
    let remote_subscriber = |s: zenoh::Session| async move {
        let publisher = s
            .declare_publisher(fleet.state_all())
            .allowed_destination(zenoh::sample::Locality::Remote)
            .await
            .unwrap();
        publisher.matching_status().await.unwrap().matching()
    };
    assert!(
        remote_subscriber(watcher.session.clone()).await,
        "the observer knows the robots' subscribers"
    );
    assert!(
        !remote_subscriber(unlisted.clone()).await,
        "the unlisted identity knows a robot's subscriber"
    );
    let unlisted_sent = inject(&unlisted, fleet, 20).await;
    sent += unlisted_sent;
    let states = fresh_states(&watcher).await;
    // Each robot's neighbours are the two real robots (a rogue counted would make three);
    // a state can come late on a loaded machine and drop one for a tick, so wait for it.
    let real_neighbours = wait_for(Duration::from_secs(5), || {
        let s = watcher.snapshot();
        ROBOTS
            .iter()
            .all(|id| s.get(*id).is_some_and(|m| m.neighbours == Some(2)))
    })
    .await;
    assert!(
        real_neighbours,
        "the robots keep their real neighbours: {:?}",
        neighbours(&watcher)
    );
    for id in ROBOTS {
        let m = &states[id];
        assert!(m.neighbours <= Some(2), "{id} counted a rogue as a neighbour: {m:?}");
        assert_eq!(m.rejected, Some(0), "{id} received none of the rogues' messages: {m:?}");
        assert_ne!(m.mode, Mode::Stopped, "{id} was stopped by a rogue");
        assert!(m.pose.position_m.x.abs() < 10.0, "{id} took a rogue's pose: {m:?}");
    }
    let alive = watcher.alive.lock().unwrap().clone();
    assert!(!alive.contains("ghost"), "the ghost's token reached someone: {alive:?}");
    let unlisted_heard = heard.load(Ordering::SeqCst);
    assert_eq!(unlisted_heard, 0, "the unlisted identity heard robots' states");
    unlisted.close().await.unwrap();
    let handshakes = robots.count("Hint: increase the system open file limit") - handshakes_before;
    for (_, session) in rogues {
        session.close().await.unwrap();
    }
    eprintln!(
        "security figures: rogue messages put {sent}, reached a robot 0; TLS handshakes refused by the robots \
         {handshakes}; {unlisted_sent} of the puts were the unlisted identity's, over its TLS links, which its \
         zenoh did not send on (no robot declared a subscriber to it); states it heard {unlisted_heard}"
    );
}

/// The `r9` robot identity's session: a token and a valid state every 100 ms (default
/// put QoS, so in order with its other puts) until paused.
struct Member {
    session: zenoh::Session,
    paused: Arc<AtomicBool>,
    seq: Arc<AtomicU64>,
    task: tokio::task::JoinHandle<()>,
    _token: zenoh::liveliness::LivelinessToken,
}

impl Member {
    async fn join(settings: &MeshSettings, fleet: Fleet, id: &str) -> Self {
        let session = mesh::open(settings).await.unwrap();
        let id = RobotId::new(id).unwrap();
        let token = session.liveliness().declare_token(fleet.alive(&id)).await.unwrap();
        let (paused, seq) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicU64::new(0)));
        let (s, p, q) = (session.clone(), paused.clone(), seq.clone());
        let task = tokio::spawn(async move {
            loop {
                if !p.load(Ordering::SeqCst) {
                    let n = q.fetch_add(1, Ordering::SeqCst) + 1;
                    let _ = s.put(fleet.state(&id), wire::encode_state(&state(id, n, 8.0))).await;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        });
        Self {
            session,
            paused,
            seq,
            task,
            _token: token,
        }
    }
}

fn operator_command(certs: &Path, fleet: &str, robots: &Robots, command: &[&str]) {
    let mut args: Vec<String> = command.iter().map(|s| s.to_string()).collect();
    args.extend([
        "--fleet".into(),
        fleet.into(),
        "--no-multicast".into(),
        "--for-s".into(),
        "1".into(),
    ]);
    for e in robots.endpoints() {
        args.extend(["--connect".into(), e]);
    }
    for (flag, file) in [
        ("--tls-ca", "ca.crt"),
        ("--tls-cert", "operator.crt"),
        ("--tls-key", "operator.key"),
    ] {
        args.extend([flag.into(), certs.join(file).to_string_lossy().into_owned()]);
    }
    let out = run("mesh-node", &args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        out.status.success(),
        "{command:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_the_operator_identity_commands_the_fleet() {
    let dir = Scratch::new("sec-acl");
    let certs = dir.path("certs");
    fleet_certs(&certs, &NAMES);
    let fleet_name = "secacl";
    let fleet = Fleet::new(fleet_name).unwrap();
    let robots = start_robots(&dir, fleet_name, &[("RUST_LOG", ACL_LOG)]);
    let watcher = Watcher::with_settings(fleet, &member_settings(&certs, "viz", robots.endpoints())).await;
    assert!(
        wait_for(Duration::from_secs(45), || all_have(&watcher, 2)).await,
        "{:?}",
        neighbours(&watcher)
    );

    // A session with a valid robot certificate (r9, listed among the robots) joins: the
    // robots take it as a neighbour, so its link is up and its own state gets through.
    let member = Member::join(&member_settings(&certs, "r9", robots.endpoints()), fleet, "r9").await;
    assert!(
        wait_for(Duration::from_secs(10), || all_have(&watcher, 3)).await,
        "r9 not taken as a neighbour: {:?}",
        neighbours(&watcher)
    );
    // It goes quiet until every robot has dropped it ("stale")...
    member.paused.store(true, Ordering::SeqCst);
    assert!(
        wait_for(Duration::from_secs(5), || all_have(&watcher, 2)).await,
        "{:?}",
        neighbours(&watcher)
    );
    // ...then puts what only an operator (formation, stop), a localiser (pose_in) or
    // another robot (its state) may, and then its own state again. Same session, same
    // priority: a robot that takes r9 back has had every earlier put.
    let ghost = RobotId::new("ghost").unwrap();
    let r0 = RobotId::new("r0").unwrap();
    let hijack = mesh_node::controller::Formation {
        rev: 1_000_000,
        objective: mesh_node::control::Objective::Heading,
        offsets_m: BTreeMap::new(),
    };
    let forbidden: Vec<(String, Vec<u8>)> = vec![
        (fleet.formation(), wire::encode_formation(&hijack)),
        (
            fleet.stop(),
            wire::encode_stop(&StopMsg {
                stop: true,
                reason: "robot r9".into(),
                epoch: None,
            }),
        ),
        (fleet.formation(), b"not a formation".to_vec()),
        (fleet.stop(), vec![0x01]),
        (fleet.state(&r0), b"\xff\xfe garbage".to_vec()),
        (fleet.state(&ghost), b"\xff\xfe garbage".to_vec()),
        (
            fleet.pose_in(&r0),
            wire::encode_pose_in(&PoseInMsg {
                t_s: 0.0,
                pose: Pose::new(100.0, 100.0, 0.0),
            }),
        ),
        (fleet.pose_in(&r0), vec![0x01]),
    ];
    let rounds = 5;
    for _ in 0..rounds {
        for (key, bytes) in &forbidden {
            member.session.put(key, bytes.clone()).await.unwrap();
        }
    }
    member.paused.store(false, Ordering::SeqCst);
    assert!(
        wait_for(Duration::from_secs(10), || all_have(&watcher, 3)).await,
        "r9 not taken back: {:?}",
        neighbours(&watcher)
    );
    let states = fresh_states(&watcher).await;
    for id in ROBOTS {
        let m = &states[id];
        assert_eq!(m.rev, 0, "{id} applied a robot's formation: {m:?}");
        assert_ne!(m.mode, Mode::Stopped, "{id} obeyed a robot's stop: {m:?}");
        assert_eq!(m.rejected, Some(0), "{id} received a forbidden message: {m:?}");
        assert!(m.pose.position_m.x.abs() < 10.0, "{id} took r9's pose_in: {m:?}");
    }

    // (c) The operator identity's formation is applied, although its revision is lower
    // than the one r9 tried.
    let file = dir.path("heading.toml");
    std::fs::write(&file, "rev = 500\nobjective = \"heading\"\n").unwrap();
    operator_command(&certs, fleet_name, &robots, &["formation", &file.to_string_lossy()]);
    assert!(
        wait_for(Duration::from_secs(10), || {
            let s = watcher.snapshot();
            ROBOTS.iter().all(|id| s.get(*id).is_some_and(|m| m.rev == 500))
        })
        .await,
        "the operator's formation was not applied: {:?}",
        neighbours(&watcher)
    );
    // (d) And its stop and resume are obeyed.
    operator_command(&certs, fleet_name, &robots, &["stop", "--reason", "test"]);
    let mode_is = |stopped: bool| {
        let s = watcher.snapshot();
        ROBOTS
            .iter()
            .all(|id| s.get(*id).is_some_and(|m| (m.mode == Mode::Stopped) == stopped))
    };
    assert!(
        wait_for(Duration::from_secs(5), || mode_is(true)).await,
        "{:?}",
        neighbours(&watcher)
    );
    operator_command(&certs, fleet_name, &robots, &["resume"]);
    assert!(
        wait_for(Duration::from_secs(5), || mode_is(false)).await,
        "{:?}",
        neighbours(&watcher)
    );

    member.task.abort();
    // What the robots' access control dropped from r9, from its TRACE lines: every
    // "unauthorized to Put (ingress) on KEY" line from r9's zid is a put dropped, except
    // one per permission cache built for KEY (when zenoh builds one it logs every message
    // kind, so a Delete line for KEY, of which r9 sent none, marks each).
    let zid = member.session.zid().to_string();
    let dropped = |log: &str, key: &str| {
        let lines = |kind: &str| {
            let tail = format!("unauthorized to {kind} (ingress) on {key}");
            log.lines().filter(|l| l.contains(&zid) && l.ends_with(&tail)).count()
        };
        lines("Put").saturating_sub(lines("Delete"))
    };
    let keys = [
        fleet.formation(),
        fleet.stop(),
        fleet.state(&r0),
        fleet.state(&ghost),
        fleet.pose_in(&r0),
    ];
    let logs = robots.logs();
    let mut figures = Vec::new();
    for key in &keys {
        let per_robot: Vec<usize> = logs.iter().map(|l| dropped(l, key)).collect();
        figures.push(format!("{key} {per_robot:?}"));
    }
    for (id, log) in ROBOTS.iter().zip(&logs) {
        assert!(
            dropped(log, &fleet.formation()) > 0 && dropped(log, &fleet.stop()) > 0,
            "{id}'s access control logged no dropped formation or stop from r9"
        );
    }
    eprintln!(
        "security figures: r9 sent {} forbidden puts ({rounds} rounds of {}) and {} states of its own; \
         puts dropped by the robots' access control (r0, r1, r2): {}",
        rounds * forbidden.len(),
        forbidden.len(),
        member.seq.load(Ordering::SeqCst),
        figures.join("; ")
    );
    member.session.close().await.unwrap();
}

#[test]
fn bad_tls_settings_are_named_before_anything_joins() {
    let dir = Scratch::new("sec-bad");
    let certs = dir.path("certs");
    fleet_certs(&certs, &["r1", "r2", "operator"]);
    let other = dir.path("other");
    fleet_certs(&other, &["r1"]);
    let robot = |name: &str, tls: &str, acl: bool| {
        let path = dir.path(&format!("{name}.toml"));
        let acl = if acl {
            "[mesh.acl]\nrobots = [\"r1\", \"r2\"]\noperators = [\"operator\"]\n"
        } else {
            ""
        };
        std::fs::write(
            &path,
            format!("fleet = \"bad\"\nid = \"r1\"\n[mesh]\nmulticast_scouting = false\n{tls}{acl}"),
        )
        .unwrap();
        path.to_string_lossy().into_owned()
    };
    let tls = |ca: &str, cert: &str, key: &str| {
        format!("[mesh.tls]\nca_file = \"{ca}\"\ncert_file = \"{cert}\"\nkey_file = \"{key}\"\n")
    };
    let fails = |args: &[&str], expected: &[&str]| {
        let out = run("mesh-node", args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail");
        for e in expected {
            assert!(stderr.contains(e), "{args:?}: expected {e:?} in:\n{stderr}");
        }
    };
    let good = robot("good", &tls("certs/ca.crt", "certs/r1.crt", "certs/r1.key"), true);
    // Checked all the way: the good file gets past the TLS checks (and fails later only
    // because "tcp/" is not a TLS endpoint).
    fails(
        &["run", "--config", &good, "--listen", "tcp/127.0.0.1:0"],
        &["Error: mesh.listen: with TLS every endpoint is tls/HOST:PORT, got \"tcp/127.0.0.1:0\""],
    );
    let wrong_name = robot("name", &tls("certs/ca.crt", "certs/r2.crt", "certs/r2.key"), true);
    fails(
        &["run", "--config", &wrong_name],
        &[
            "Error: mesh.tls.cert_file: ",
            "common name is \"r2\", not this robot's id \"r1\"",
        ],
    );
    let wrong_ca = robot("ca", &tls("certs/ca.crt", "other/r1.crt", "other/r1.key"), true);
    fails(
        &["run", "--config", &wrong_ca],
        &["Error: mesh.tls.cert_file: ", "was not issued by the CA of"],
    );
    let no_key = robot("key", &tls("certs/ca.crt", "certs/r1.crt", "certs/r1.nokey"), true);
    fails(
        &["run", "--config", &no_key],
        &["Error: mesh.tls.key_file: ", "cannot read"],
    );
    let not_a_ca = robot("notca", &tls("certs/r2.crt", "certs/r1.crt", "certs/r1.key"), true);
    fails(
        &["run", "--config", &not_a_ca],
        &["Error: mesh.tls.ca_file: ", "is not a CA certificate"],
    );
    let no_acl = robot("noacl", &tls("certs/ca.crt", "certs/r1.crt", "certs/r1.key"), false);
    fails(
        &["run", "--config", &no_acl],
        &["Error: mesh.acl: a robot with TLS needs an access policy"],
    );
    let file = |f: &str| certs.join(f).to_string_lossy().into_owned();
    let (ca, cert, key) = (file("ca.crt"), file("operator.crt"), file("operator.key"));
    fails(
        &["list", "--fleet", "bad", "--tls-ca", &ca],
        &["--tls-cert", "--tls-key"],
    );
    fails(
        &[
            "stop",
            "--fleet",
            "bad",
            "--tls-ca",
            &ca,
            "--tls-cert",
            &cert,
            "--tls-key",
            &cert,
        ],
        &["Error: --tls-key: ", "holds no PRIVATE KEY"],
    );
    fails(
        &[
            "stop",
            "--fleet",
            "bad",
            "--tls-ca",
            &ca,
            "--tls-cert",
            &cert,
            "--tls-key",
            &key,
            "--connect",
            "tcp/127.0.0.1:1",
        ],
        &["with TLS every endpoint is tls/HOST:PORT"],
    );
}

/// A subscriber of `session` on `key_expr` that counts its samples by key into `counts`.
async fn count_samples(session: &zenoh::Session, key_expr: &str, counts: &Counts) -> zenoh::pubsub::Subscriber<()> {
    let c = counts.clone();
    session
        .declare_subscriber(key_expr.to_owned())
        .callback(move |sample| {
            *c.lock()
                .unwrap()
                .entry(sample.key_expr().as_str().to_owned())
                .or_default() += 1;
        })
        .await
        .unwrap()
}

type Counts = Arc<std::sync::Mutex<BTreeMap<String, usize>>>;

fn total(counts: &Counts) -> usize {
    counts.lock().unwrap().values().sum()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn under_an_acl_only_the_ros2_participants_see_the_ros2_face() {
    let dir = Scratch::new("sec-ros2");
    let certs = dir.path("certs");
    fleet_certs(&certs, &NAMES);
    let fleet_name = "secros";
    let fleet = Fleet::new(fleet_name).unwrap();
    let robots = start_robots_with(
        &dir,
        fleet_name,
        &[],
        "ros2 = [\"rviz\"]\n",
        "\n[ros2]\nenabled = true\n",
    );

    // Both ask for each robot's odometry of any type hash, as a ROS 2 tool that knows
    // the topic and its type would. The observer asks for the fleet's states after
    // that: once the states arrive, the robots have had both its declarations.
    let odometry_of = |id: &str| format!("0/{id}/odom/nav_msgs::msg::dds_::Odometry_/*");
    let observer = mesh::open(&member_settings(&certs, "viz", robots.endpoints()))
        .await
        .unwrap();
    let mut subscribers = Vec::new();
    let observer_ros2: Counts = Arc::default();
    let odometry: Counts = Arc::default();
    for id in ROBOTS {
        subscribers.push(count_samples(&observer, &odometry_of(id), &observer_ros2).await);
    }
    let observer_states: Counts = Arc::default();
    subscribers.push(count_samples(&observer, &fleet.state_all(), &observer_states).await);
    let rviz = mesh::open(&member_settings(&certs, "rviz", robots.endpoints()))
        .await
        .unwrap();
    for id in ROBOTS {
        subscribers.push(count_samples(&rviz, &odometry_of(id), &odometry).await);
    }
    let odometry_keys = |c: &Counts| c.lock().unwrap().len();
    assert!(
        wait_for(Duration::from_secs(45), || total(&observer_states) > 0
            && odometry_keys(&odometry) == 3)
        .await,
        "states to the observer: {}; odometry to rviz: {:?}\n{}",
        total(&observer_states),
        odometry.lock().unwrap(),
        robots.logs().join("\n")
    );
    // From then on the robots publish their faces on: rviz gets them, the observer,
    // whose subscription the robots have, gets none.
    let before = total(&odometry);
    assert!(
        wait_for(Duration::from_secs(10), || total(&odometry) >= before + 30).await,
        "{:?}",
        odometry.lock().unwrap()
    );
    for id in ROBOTS {
        assert!(
            odometry
                .lock()
                .unwrap()
                .keys()
                .any(|k| k.starts_with(&format!("0/{id}/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_"))),
            "{id}: {:?}",
            odometry.lock().unwrap()
        );
    }
    assert_eq!(total(&observer_ros2), 0, "{:?}", observer_ros2.lock().unwrap());

    // The ROS 2 graph: rviz sees each robot's node token, the observer none.
    let graph = liveliness_tokens(&rviz, "@ros2_lv/0/**").await;
    for id in ROBOTS {
        assert!(
            graph.iter().any(|t| t.ends_with(&format!("/NN/%/%{id}/mesh_node"))),
            "{id}: {graph:?}"
        );
    }
    assert_eq!(
        liveliness_tokens(&observer, "@ros2_lv/0/**").await,
        Vec::<String>::new()
    );
    rviz.close().await.unwrap();
    observer.close().await.unwrap();
}
