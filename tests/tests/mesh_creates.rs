//! The paper's experiment in software: four `mesh-node --base create` processes, each
//! driving its own `create-emu` (an emulated Create 1 on a pseudo-terminal) through the
//! serial driver, on loopback, reach the formation of `scenarios/paper-fig12.toml`. The
//! robots' neighbours are whoever they reach (all of them here), not the scenario's
//! switching sequence; gains, start poses and offsets are the scenario's.
//!
//! Checked on the robots' published states (their odometry) and on the emulated bodies'
//! true poses, which each emulator prints when it exits: the bodies are in formation,
//! odometry agrees with them (compared after the operator's `stop`, so nothing moves),
//! and the nodes' shutdown left every robot stopped in Passive. The emulators' drive-command intervals are the control loop as the robot
//! sees it over the serial link; the test prints them.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::control::{Mode, Pose};
use mesh_node::keys::Fleet;
use mesh_node::metrics::{CONVERGED_FORMATION_ERROR_M, CONVERGED_HEADING_SPREAD_RAD, formation_error_m};
use mesh_tests::{Child, Scratch, Watcher, endpoint, fleet_metrics, free_port, run, scenario, wait_for};
use nalgebra::Vector2;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_nodes_on_four_emulated_creates_reach_the_paper_fig12_formation() {
    let dir = Scratch::new("creates");
    let sc = sim_mesh::scenario::Scenario::load(&scenario("paper-fig12.toml")).unwrap();
    let offsets: Vec<(String, Vector2<f64>)> = sc
        .robots
        .iter()
        .zip(&sc.formations[0].offsets_m)
        .map(|(r, o)| (r.id.to_string(), *o))
        .collect();
    let config = dir.path("robot.toml");
    std::fs::write(
        &config,
        format!(
            "control_period_s = {}\n[gains]\n{}",
            sc.control_period_s,
            toml::to_string(&sc.gains).unwrap()
        ),
    )
    .unwrap();

    let fleet = "creates";
    let ports: Vec<u16> = sc.robots.iter().map(|_| free_port()).collect();
    let mut emus = Vec::new();
    let mut nodes = Vec::new();
    for (k, r) in sc.robots.iter().enumerate() {
        let tty = dir.path(&format!("{}.tty", r.id));
        let args: Vec<String> = ["--model", "create1", "--link", tty.to_str().unwrap()]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let out = dir.path(&format!("{}.emu.out", r.id));
        emus.push((
            Child::spawn_to("create-emu", &args, dir.path(&format!("{}.emu.log", r.id)), Some(&out)),
            out,
        ));
        assert!(
            wait_for(Duration::from_secs(5), || tty.exists()).await,
            "no pty for {}",
            r.id
        );
        let mut args: Vec<String> = [
            "run",
            "--base",
            "create",
            "--model",
            "create1",
            "--port",
            tty.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        args.extend(["--config".into(), config.to_string_lossy().into_owned()]);
        args.extend([
            "--fleet".into(),
            fleet.into(),
            "--id".into(),
            r.id.to_string(),
            "--no-multicast".into(),
        ]);
        args.extend(["--listen".into(), endpoint(ports[k])]);
        if k > 0 {
            args.extend(["--connect".into(), endpoint(ports[0])]);
        }
        args.extend([
            "--x-m".into(),
            r.start_m.x.to_string(),
            "--y-m".into(),
            r.start_m.y.to_string(),
            "--heading-deg".into(),
            r.start_heading_rad.to_degrees().to_string(),
        ]);
        nodes.push(Child::spawn("mesh-node", &args, dir.path(&format!("{}.log", r.id))));
    }
    let watcher = Watcher::new(Fleet::new(fleet).unwrap(), ports.iter().map(|p| endpoint(*p)).collect()).await;
    let linked = wait_for(Duration::from_secs(30), || {
        let s = watcher.snapshot();
        s.len() == 4 && s.values().all(|m| m.neighbours == Some(3))
    })
    .await;
    let logs = || {
        sc.robots
            .iter()
            .map(|r| std::fs::read_to_string(dir.path(&format!("{}.log", r.id))).unwrap_or_default())
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert!(linked, "neighbour sets: {:?}\n{}", watcher.snapshot(), logs());

    let mut file = "rev = 12\n[offsets_m]\n".to_owned();
    for (id, o) in &offsets {
        file += &format!("{id} = [{}, {}]\n", o.x, o.y);
    }
    std::fs::write(dir.path("formation.toml"), file).unwrap();
    let formation = dir.path("formation.toml");
    let mut args = vec![
        "formation",
        formation.to_str().unwrap(),
        "--fleet",
        fleet,
        "--no-multicast",
        "--for-s",
        "1",
    ];
    let connect: Vec<String> = ports.iter().map(|p| endpoint(*p)).collect();
    for c in &connect {
        args.extend(["--connect", c]);
    }
    let out = run("mesh-node", &args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let mut min_separation_m = f64::INFINITY;
    let converged = wait_for(Duration::from_secs(60), || {
        let s = watcher.snapshot();
        let poses: Vec<Vector2<f64>> = s.values().map(|m| m.pose.position_m).collect();
        for (i, a) in poses.iter().enumerate() {
            for b in &poses[i + 1..] {
                min_separation_m = min_separation_m.min((a - b).norm());
            }
        }
        s.values().all(|m| m.rev == 12)
            && fleet_metrics(&s, &offsets)
                .is_some_and(|(e, h)| e < CONVERGED_FORMATION_ERROR_M && h < CONVERGED_HEADING_SPREAD_RAD)
    })
    .await;
    assert!(
        converged,
        "no convergence: {:?}\n{}",
        fleet_metrics(&watcher.snapshot(), &offsets),
        logs()
    );
    assert!(
        min_separation_m > 2.0 * sc.gains.body_radius_m,
        "bodies overlapped: {min_separation_m} m"
    );

    // The operator's stop halts every Create; once all report it, odometry is still.
    let mut args = vec!["stop", "--fleet", fleet, "--no-multicast", "--for-s", "0.5"];
    for c in &connect {
        args.extend(["--connect", c]);
    }
    let out = run("mesh-node", &args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t_stop = watcher.snapshot().values().map(|m| m.t_s).fold(0.0, f64::max);
    let stopped = wait_for(Duration::from_secs(5), || {
        let s = watcher.snapshot();
        s.values().all(|m| m.mode == Mode::Stopped && m.t_s > t_stop + 0.3)
    })
    .await;
    assert!(stopped, "{:?}", watcher.snapshot());
    let published = watcher.snapshot();

    // SIGTERM: each node stops its robot and leaves it in Passive; then each emulator
    // prints where its body is.
    for n in &mut nodes {
        assert!(n.terminate(Duration::from_secs(5)), "mesh-node did not exit on SIGTERM");
    }
    let mut bodies = Vec::new();
    for ((emu, out), r) in emus.iter_mut().zip(&sc.robots) {
        assert!(emu.terminate(Duration::from_secs(5)));
        let text = std::fs::read_to_string(out).unwrap();
        let end: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
        assert_eq!(end["mode"], "Passive", "{}: {end}", r.id);
        assert_eq!(end["wheels_mm_s"], serde_json::json!([0, 0]), "{}: {end}", r.id);
        eprintln!(
            "{} command intervals over serial (ms): {}",
            r.id, end["command_interval_ms"]
        );
        // The emulator's body starts at its own origin; place it at the start pose.
        let p = &end["pose"];
        let (x, y, th) = (
            p["x_m"].as_f64().unwrap(),
            p["y_m"].as_f64().unwrap(),
            p["heading_rad"].as_f64().unwrap(),
        );
        let (c, s) = (r.start_heading_rad.cos(), r.start_heading_rad.sin());
        let body = Pose::new(
            r.start_m.x + c * x - s * y,
            r.start_m.y + s * x + c * y,
            r.start_heading_rad + th,
        );
        let said = published[&r.id.to_string()].pose.position_m;
        assert!(
            (said - body.position_m).norm() < 0.03,
            "{}: odometry says {said:?}, the body is at {:?}",
            r.id,
            body.position_m
        );
        bodies.push(body);
    }
    let offs: Vec<Vector2<f64>> = offsets.iter().map(|(_, o)| *o).collect();
    let true_error_m = formation_error_m(&bodies, &offs).unwrap();
    assert!(
        true_error_m < 2.0 * CONVERGED_FORMATION_ERROR_M,
        "true formation error {true_error_m} m"
    );
    eprintln!("true formation error {true_error_m:.4} m, min separation {min_separation_m:.3} m");
}
