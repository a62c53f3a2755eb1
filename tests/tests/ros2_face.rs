//! A `mesh-node` robot with `[ros2]` in its robot.toml is a ROS 2 participant in
//! rmw_zenoh's formats, as a second zenoh session (not the encoder's code) sees it: its
//! node and publisher liveliness tokens, its data keys, the 33-byte attachments, and
//! Odometry, PoseStamped and TFMessage samples decoded by the `cdr` crate.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_tests::ros2_msgs::{Odometry, PoseStamped, TfMessage, Vector3};
use mesh_tests::{Child, Scratch, endpoint, free_port, wait_for};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A sample: its key, payload and attachment.
type Sample = (String, Vec<u8>, Vec<u8>);

const ODOM_HASH: &str = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_with_ros2_on_is_seen_in_rmw_zenoh_formats() {
    let dir = Scratch::new("ros2face");
    let config = dir.path("robot.toml");
    std::fs::write(&config, "[ros2]\nenabled = true\ndomain_id = 3\n").unwrap();
    let port = free_port();
    let args: Vec<String> = [
        "run",
        "--config",
        config.to_str().unwrap(),
        "--fleet",
        "ros",
        "--id",
        "create-1",
        "--no-multicast",
        "--listen",
        &endpoint(port),
        "--x-m",
        "1.5",
        "--y-m",
        "-2.0",
        "--heading-deg",
        "90",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let _robot = Child::spawn("mesh-node", &args, dir.path("robot.log"));

    let settings = mesh_node::mesh::MeshSettings::explicit(vec![endpoint(free_port())], vec![endpoint(port)]);
    let session = mesh_node::mesh::open(&settings).await.unwrap();
    let samples: Arc<Mutex<Vec<Sample>>> = Arc::default();
    let s = samples.clone();
    let _sub = session
        .declare_subscriber("3/**")
        .callback(move |sample| {
            let key = sample.key_expr().as_str().to_owned();
            let payload = sample.payload().to_bytes().to_vec();
            let attachment = sample.attachment().map(|a| a.to_bytes().to_vec()).unwrap_or_default();
            s.lock().unwrap().push((key, payload, attachment));
        })
        .await
        .unwrap();
    let per_topic = |samples: &[Sample]| {
        let mut count: BTreeMap<String, usize> = BTreeMap::new();
        for (k, _, _) in samples {
            *count.entry(k.clone()).or_default() += 1;
        }
        count
    };
    assert!(
        wait_for(Duration::from_secs(20), || {
            let c = per_topic(&samples.lock().unwrap());
            c.len() == 3 && c.values().all(|n| *n >= 3)
        })
        .await,
        "samples on three keys: {:?}",
        per_topic(&samples.lock().unwrap())
    );
    let samples = samples.lock().unwrap().clone();
    let keys: Vec<String> = per_topic(&samples).into_keys().collect();
    assert_eq!(
        keys,
        [
            format!("3/create_1/odom/nav_msgs::msg::dds_::Odometry_/{ODOM_HASH}"),
            "3/create_1/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8".to_owned(),
            "3/tf/tf2_msgs::msg::dds_::TFMessage_/RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087".to_owned(),
        ]
    );

    // Attachments: sequence numbers counting up per publisher, the source time, a GID
    // of 16 bytes that is the publisher's own.
    let now_ns = SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as i64;
    let mut gids = BTreeMap::new();
    for key in &keys {
        let mine: Vec<&Sample> = samples.iter().filter(|(k, _, _)| k == key).collect();
        for pair in mine.windows(2) {
            let seq = |a: &[u8]| i64::from_le_bytes(a[..8].try_into().unwrap());
            assert_eq!(seq(&pair[1].2), seq(&pair[0].2) + 1, "{key}");
        }
        for (_, _, a) in &mine {
            assert_eq!(a.len(), 33, "{key}");
            let t = i64::from_le_bytes(a[8..16].try_into().unwrap());
            assert!((now_ns - t).abs() < 60_000_000_000, "{key}: {t}");
            assert_eq!(a[16], 16);
            gids.entry(key.clone()).or_insert_with(|| a[17..].to_vec());
            assert_eq!(gids[key], a[17..], "{key}: one GID per publisher");
        }
    }
    assert_eq!(gids.values().collect::<std::collections::BTreeSet<_>>().len(), 3);

    // Payloads: the robot holds still at its start pose, facing +y.
    let (_, odom, att) = samples.iter().rev().find(|(k, _, _)| k == &keys[0]).unwrap();
    let odom: Odometry = cdr::deserialize(odom).unwrap();
    assert_eq!(
        (odom.header.frame_id.as_str(), odom.child_frame_id.as_str()),
        ("world", "create_1/base_link")
    );
    let at = Vector3 {
        x: 1.5,
        y: -2.0,
        z: 0.0,
    };
    let p = &odom.pose.pose;
    assert!(
        (p.position.x - at.x).abs() < 1e-9 && (p.position.y - at.y).abs() < 1e-9,
        "{p:?}"
    );
    let half = std::f64::consts::FRAC_PI_4;
    assert!((p.orientation.z - half.sin()).abs() < 1e-9 && (p.orientation.w - half.cos()).abs() < 1e-9);
    assert_eq!(odom.pose.covariance, [[0.0; 6]; 6]);
    let twist = &odom.twist.twist;
    assert_eq!((twist.linear.y, twist.angular.x), (0.0, 0.0));
    assert!(twist.linear.x.abs() < 1e-9 && twist.angular.z.abs() < 1e-9);
    let stamp_ns = i64::from(odom.header.stamp.sec) * 1_000_000_000 + i64::from(odom.header.stamp.nanosec);
    assert_eq!(stamp_ns, i64::from_le_bytes(att[8..16].try_into().unwrap()));

    let (_, pose, _) = samples.iter().rev().find(|(k, _, _)| k == &keys[1]).unwrap();
    let pose: PoseStamped = cdr::deserialize(pose).unwrap();
    assert_eq!((pose.header.frame_id.as_str(), &pose.pose), ("world", p));
    let (_, tf, _) = samples.iter().rev().find(|(k, _, _)| k == &keys[2]).unwrap();
    let tf: TfMessage = cdr::deserialize(tf).unwrap();
    assert_eq!(tf.transforms.len(), 1);
    let t = &tf.transforms[0];
    assert_eq!(
        (t.header.frame_id.as_str(), t.child_frame_id.as_str()),
        ("world", "create_1/base_link")
    );
    assert_eq!(
        (&t.transform.translation, &t.transform.rotation),
        (&p.position, &p.orientation)
    );

    // Liveliness: the node and one token per publisher, naming the same keys.
    let mut tokens = mesh_tests::liveliness_tokens(&session, "@ros2_lv/3/**").await;
    tokens.sort();
    let zid_of = |t: &str| t.split('/').nth(2).unwrap().to_owned();
    assert_eq!(tokens.len(), 4, "{tokens:?}");
    let zid = zid_of(&tokens[0]);
    assert!(zid.len() >= 16 && zid.chars().all(|c| c.is_ascii_hexdigit()), "{zid}");
    assert!(tokens.iter().all(|t| zid_of(t) == zid));
    assert!(
        tokens.contains(&format!("@ros2_lv/3/{zid}/0/0/NN/%/%create_1/mesh_node")),
        "{tokens:?}"
    );
    assert!(
        tokens.contains(&format!(
            "@ros2_lv/3/{zid}/0/1/MP/%/%create_1/mesh_node/%create_1%odom/nav_msgs::msg::dds_::Odometry_/{ODOM_HASH}/::,10:,:,:,,"
        )),
        "{tokens:?}"
    );
    for key in &keys {
        let parts: Vec<&str> = key.split('/').collect();
        let (ty, hash) = (parts[parts.len() - 2], parts[parts.len() - 1]);
        let topic = format!("%{}", parts[1..parts.len() - 2].join("%"));
        assert!(
            tokens
                .iter()
                .any(|t| t.contains(&format!("/MP/%/%create_1/mesh_node/{topic}/{ty}/{hash}/"))),
            "no publisher token for {key}: {tokens:?}"
        );
    }
    session.close().await.unwrap();
}
