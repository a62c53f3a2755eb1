//! The simulated radio (`sim_mesh::radio`) between real zenoh sessions on 127.0.0.1:
//! sessions link only while within range, a link is made when two robots come into
//! range and broken when they leave it, and a put reaches only the sessions in range.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test

use mesh_node::mesh::{self, MeshSettings};
use nalgebra::Vector2;
use sim_mesh::radio::Radio;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;

const RANGE_M: f64 = 1.5;

fn peers(session: &zenoh::Session) -> usize {
    session.info().peers_zid().wait().count()
}

async fn wait_until(limit: Duration, mut condition: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < limit {
        if condition() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    condition()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_link_only_within_range_as_robots_move() {
    // Three robots on a line 1 m apart: a chain (0-1, 1-2); 0 and 2 are 2 m apart.
    let mut positions = vec![Vector2::new(0.0, 0.0), Vector2::new(1.0, 0.0), Vector2::new(2.0, 0.0)];
    let mut radio = Radio::default();
    let mut sessions = Vec::new();
    for _ in 0..positions.len() {
        let settings = MeshSettings {
            wait_for_peers: false,
            ..MeshSettings::explicit(vec!["tcp/127.0.0.1:0".into()], radio.relays_for_next().await.unwrap())
        };
        let session = mesh::open(&settings).await.unwrap();
        let locator = session.info().locators().await[0].to_string();
        radio.joined(&locator).unwrap();
        sessions.push(session);
    }
    assert_eq!(radio.set_range(&positions, RANGE_M), 2);
    let chain = |s: &[zenoh::Session]| peers(&s[0]) == 1 && peers(&s[1]) == 2 && peers(&s[2]) == 1;
    assert!(
        wait_until(Duration::from_secs(20), || chain(&sessions)).await,
        "not the chain: {:?}",
        sessions.iter().map(peers).collect::<Vec<_>>()
    );

    // A put from robot 0 reaches robot 1, never robot 2.
    let heard: Vec<Arc<AtomicUsize>> = (0..3).map(|_| Arc::default()).collect();
    let mut subscribers = Vec::new();
    for (s, h) in sessions.iter().zip(&heard) {
        let h = h.clone();
        subscribers.push(
            s.declare_subscriber("radio/test")
                .callback(move |_| {
                    h.fetch_add(1, Ordering::SeqCst);
                })
                .await
                .unwrap(),
        );
    }
    let publisher = sessions[0].declare_publisher("radio/test").await.unwrap();
    assert!(
        wait_until(Duration::from_secs(10), || {
            let _ = publisher.put(vec![1u8]).wait();
            heard[1].load(Ordering::SeqCst) >= 3
        })
        .await,
        "robot 1, in range, heard nothing"
    );
    assert_eq!(
        heard[2].load(Ordering::SeqCst),
        0,
        "robot 2, out of range, heard robot 0"
    );

    // Robot 2 drives next to robot 0 (0.58 m away), leaving robot 1 just beyond range
    // (1.53 m): the link 0-2 is made, the link 1-2 broken.
    positions[2] = Vector2::new(-0.5, 0.3);
    assert_eq!(radio.set_range(&positions, RANGE_M), 2);
    let moved = |s: &[zenoh::Session]| peers(&s[0]) == 2 && peers(&s[1]) == 1 && peers(&s[2]) == 1;
    assert!(
        wait_until(Duration::from_secs(20), || moved(&sessions)).await,
        "the links did not follow the move: {:?}",
        sessions.iter().map(peers).collect::<Vec<_>>()
    );
    assert!(
        wait_until(Duration::from_secs(10), || {
            let _ = publisher.put(vec![1u8]).wait();
            heard[2].load(Ordering::SeqCst) >= 3
        })
        .await,
        "robot 2, now in range of robot 0, heard nothing"
    );

    drop(subscribers);
    drop(radio);
    for s in sessions {
        s.close().await.unwrap();
    }
}
