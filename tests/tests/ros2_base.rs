//! `mesh-node run --base ros2`: two robots whose bases are simulated ROS 2 bases (a zenoh
//! session each that takes `cmd_vel` in rmw_zenoh's keys, decodes it with the `cdr`
//! crate, drives a unicycle and answers with `odom`) come into a formation; then one
//! base's odometry goes silent and its robot sends it nothing but zero.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::Pose;
use mesh_node::keys::Fleet;
use mesh_node::ros2::msgs;
use mesh_tests::ros2_msgs::Twist;
use mesh_tests::{Child, Scratch, Watcher, endpoint, fleet_metrics, formed, free_port, run, wait_for};
use nalgebra::Vector2;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A ROS 2 base on its own zenoh session: the twists it was sent (when, v, w), its pose
/// in its odometry frame, and whether it publishes odometry.
struct SimBase {
    port: u16,
    twists: Arc<Mutex<Vec<(Instant, f64, f64)>>>,
    odometry_on: Arc<AtomicBool>,
    _session: zenoh::Session,
}

impl SimBase {
    async fn start(ns: &str) -> Self {
        let port = free_port();
        let settings = mesh_node::mesh::MeshSettings::explicit(vec![endpoint(port)], vec![]);
        let session = mesh_node::mesh::open(&settings).await.unwrap();
        let twists: Arc<Mutex<Vec<(Instant, f64, f64)>>> = Arc::default();
        let t = twists.clone();
        let sub = session
            .declare_subscriber(format!("0/{ns}/cmd_vel/geometry_msgs::msg::dds_::Twist_/*"))
            .callback(move |sample| {
                let twist: Twist = cdr::deserialize(&sample.payload().to_bytes()).unwrap();
                assert_eq!(sample.attachment().map(|a| a.len()), Some(33));
                t.lock()
                    .unwrap()
                    .push((Instant::now(), twist.linear.x, twist.angular.z));
            })
            .await
            .unwrap();
        let odometry_on = Arc::new(AtomicBool::new(true));
        let (on, t, s) = (odometry_on.clone(), twists.clone(), session.clone());
        let key = format!(
            "0/{ns}/odom/nav_msgs::msg::dds_::Odometry_/{}",
            msgs::ODOMETRY.type_hash
        );
        tokio::spawn(async move {
            let _sub = sub;
            let mut pose = Pose::new(0.0, 0.0, 0.0);
            let dt = Duration::from_millis(20);
            let mut tick = tokio::time::interval(dt);
            for k in 0u64.. {
                tick.tick().await;
                let (v, w) = t.lock().unwrap().last().map_or((0.0, 0.0), |&(_, v, w)| (v, w));
                mesh_node::base::integrate_unicycle(&mut pose, v, w, dt.as_secs_f64());
                if k % 2 == 0 && on.load(Ordering::Relaxed) {
                    let odom = msgs::odometry(msgs::Stamp::default(), "odom", "base_link", &pose, v, w);
                    if s.put(key.clone(), odom).await.is_err() {
                        break;
                    }
                }
            }
        });
        Self {
            port,
            twists,
            odometry_on,
            _session: session,
        }
    }
}

fn robot(id: &str, listen: u16, connect: &[u16], start: (f64, f64), dir: &Scratch) -> Child {
    let mut args: Vec<String> = [
        "run",
        "--base",
        "ros2",
        "--fleet",
        "rosbase",
        "--id",
        id,
        "--no-multicast",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(["--listen".into(), endpoint(listen)]);
    for p in connect {
        args.extend(["--connect".into(), endpoint(*p)]);
    }
    args.extend(["--x-m".into(), start.0.to_string(), "--y-m".into(), start.1.to_string()]);
    Child::spawn("mesh-node", &args, dir.path(&format!("{id}.log")))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_ros2_bases_form_up_and_a_silent_base_gets_zero() {
    let dir = Scratch::new("ros2base");
    let (base_a, base_b) = (SimBase::start("tb1").await, SimBase::start("tb2").await);
    let (port_a, port_b) = (free_port(), free_port());
    let _a = robot("tb1", port_a, &[base_a.port], (0.0, 0.0), &dir);
    let _b = robot("tb2", port_b, &[port_a, base_b.port], (2.5, 0.8), &dir);
    let watcher = Watcher::new(Fleet::new("rosbase").unwrap(), vec![endpoint(port_a), endpoint(port_b)]).await;
    let linked = wait_for(Duration::from_secs(20), || {
        let s = watcher.snapshot();
        s.len() == 2 && s.values().all(|m| m.neighbours == Some(1))
    })
    .await;
    assert!(linked, "{:?}", watcher.snapshot().keys().collect::<Vec<_>>());

    let offsets = vec![
        ("tb1".to_owned(), Vector2::new(0.0, 0.0)),
        ("tb2".to_owned(), Vector2::new(1.0, 0.0)),
    ];
    let file = dir.path("formation.toml");
    std::fs::write(&file, "rev = 3\n[offsets_m]\ntb1 = [0.0, 0.0]\ntb2 = [1.0, 0.0]\n").unwrap();
    let (ea, eb) = (endpoint(port_a), endpoint(port_b));
    let out = run(
        "mesh-node",
        &[
            "formation",
            file.to_str().unwrap(),
            "--fleet",
            "rosbase",
            "--no-multicast",
            "--for-s",
            "1",
            "--connect",
            &ea,
            "--connect",
            &eb,
        ],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The robots' poses are their bases' odometry placed at their starts.
    let converged = wait_for(Duration::from_secs(90), || formed(&watcher.snapshot(), &offsets, 3)).await;
    assert!(
        converged,
        "no convergence: {:?}",
        fleet_metrics(&watcher.snapshot(), &offsets)
    );
    let moved = |b: &SimBase| b.twists.lock().unwrap().iter().any(|&(_, v, _)| v.abs() > 0.01);
    assert!(moved(&base_a) && moved(&base_b), "both bases were driven");

    // Base tb1 goes silent: within its odometry timeout (0.5 s) and a tick, only zero.
    base_a.odometry_on.store(false, Ordering::Relaxed);
    let silent_at = Instant::now();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let twists = base_a.twists.lock().unwrap().clone();
    let after: Vec<&(Instant, f64, f64)> = twists
        .iter()
        .filter(|(t, _, _)| *t > silent_at + Duration::from_millis(700))
        .collect();
    assert!(after.len() >= 5, "the robot keeps commanding its base: {}", after.len());
    assert!(after.iter().all(|&&(_, v, w)| v == 0.0 && w == 0.0), "{after:?}");
}
