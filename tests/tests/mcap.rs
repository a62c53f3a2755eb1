//! `sim-mesh run --mcap`: the file is read back by readers that are not ours (the `mcap`
//! crate's reader for the container, the `cdr` crate's serde decoder for the messages)
//! with a channel per topic, the ROS 2 schemas, one message per control tick, and an
//! Odometry whose fields are the run's final pose.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::ros2_msgs::{Odometry, PoseStamped, Quaternion, TfMessage};
use mesh_tests::{Scratch, run, scenario};
use std::collections::BTreeMap;

fn yaw_of(q: &Quaternion) -> f64 {
    assert!(q.x == 0.0 && q.y == 0.0, "planar: {q:?}");
    2.0 * q.z.atan2(q.w)
}

#[test]
fn a_run_reads_back_with_every_topic_its_schema_and_one_message_per_tick() {
    let dir = Scratch::new("mcap");
    let (mcap_path, report_path) = (dir.path("run.mcap"), dir.path("report.json"));
    let fig12 = scenario("paper-fig12.toml");
    let out = run(
        "sim-mesh",
        &[
            "run",
            fig12.to_str().unwrap(),
            "--no-rrd",
            "--duration-s",
            "3",
            "--mcap",
            mcap_path.to_str().unwrap(),
            "--report",
            report_path.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&report_path).unwrap()).unwrap();
    let ticks = report["ticks"].as_u64().unwrap();
    let finals = report["final_poses"].as_array().unwrap();
    assert_eq!(finals.len(), 4);

    let bytes = std::fs::read(&mcap_path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let topics: BTreeMap<String, (String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().expect("every channel has a schema");
            (
                c.topic.clone(),
                (c.message_encoding.clone(), s.name.clone(), s.encoding.clone()),
            )
        })
        .collect();
    let mut expected = BTreeMap::new();
    for f in finals {
        let id = f["id"].as_str().unwrap();
        expected.insert(format!("/{id}/odom"), "nav_msgs/msg/Odometry");
        expected.insert(format!("/{id}/pose"), "geometry_msgs/msg/PoseStamped");
    }
    expected.insert("/tf".into(), "tf2_msgs/msg/TFMessage");
    for m in ["formation_error_m", "heading_spread_rad", "min_separation_m"] {
        expected.insert(format!("/fleet/{m}"), "std_msgs/msg/Float64");
    }
    assert_eq!(topics.keys().collect::<Vec<_>>(), expected.keys().collect::<Vec<_>>());
    for (topic, (encoding, schema, schema_encoding)) in &topics {
        assert_eq!(
            (encoding.as_str(), schema_encoding.as_str()),
            ("cdr", "ros2msg"),
            "{topic}"
        );
        assert_eq!(schema, expected[topic], "{topic}");
    }

    // One message per view: a view per control tick and one at the end.
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut last: BTreeMap<String, Vec<u8>> = BTreeMap::new();
    let mut previous_time = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert!(m.log_time >= previous_time, "messages in time order");
        previous_time = m.log_time;
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        last.insert(m.channel.topic.clone(), m.data.into_owned());
    }
    for topic in expected.keys().filter(|t| !t.starts_with("/fleet/formation")) {
        assert_eq!(counts.get(topic).copied(), Some(ticks + 1), "{topic}");
    }
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, counts.values().sum::<u64>());

    // The last Odometry of each robot is its final pose, in `world`.
    for f in finals {
        let id = f["id"].as_str().unwrap();
        let odom: Odometry = cdr::deserialize(&last[&format!("/{id}/odom")]).unwrap();
        assert_eq!(odom.header.frame_id, "world");
        assert_eq!(odom.child_frame_id, format!("{id}/base_link"));
        let p = &odom.pose.pose;
        assert!((p.position.x - f["x_m"].as_f64().unwrap()).abs() < 1e-9, "{odom:?}");
        assert!((p.position.y - f["y_m"].as_f64().unwrap()).abs() < 1e-9, "{odom:?}");
        assert_eq!(p.position.z, 0.0);
        let yaw = yaw_of(&p.orientation);
        let theta = f["theta_rad"].as_f64().unwrap();
        assert!(
            (yaw - theta).sin().abs() < 1e-9 && (yaw - theta).cos() > 0.0,
            "{yaw} vs {theta}"
        );
        assert_eq!(
            (odom.pose.covariance, odom.twist.covariance),
            ([[0.0; 6]; 6], [[0.0; 6]; 6])
        );
        let t = &odom.twist.twist;
        assert!(t.linear.x.is_finite() && t.linear.y == 0.0 && t.angular.x == 0.0 && t.angular.z.is_finite());
        assert!(odom.header.stamp.nanosec < 1_000_000_000 && odom.header.stamp.sec > 0);

        let pose: PoseStamped = cdr::deserialize(&last[&format!("/{id}/pose")]).unwrap();
        assert_eq!(pose.header.frame_id, "world");
        assert_eq!(pose.pose.position.x, p.position.x);
    }
    let tf: TfMessage = cdr::deserialize(&last["/tf"]).unwrap();
    let children: Vec<&str> = tf.transforms.iter().map(|t| t.child_frame_id.as_str()).collect();
    let mut wanted: Vec<String> = finals
        .iter()
        .map(|f| format!("{}/base_link", f["id"].as_str().unwrap()))
        .collect();
    wanted.sort();
    let mut got: Vec<String> = children.iter().map(|s| s.to_string()).collect();
    got.sort();
    assert_eq!(got, wanted);
    for t in &tf.transforms {
        assert_eq!(t.header.frame_id, "world");
        assert_eq!(t.transform.translation.z, 0.0);
        assert!(t.transform.rotation.w.is_finite());
    }
    let spread: f64 = cdr::deserialize(&last["/fleet/heading_spread_rad"]).unwrap();
    assert_eq!(spread, report["final_heading_spread_rad"].as_f64().unwrap());
}
