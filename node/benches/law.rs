//! One robot's command, the law alone: 2, 6 and 20 neighbours, with and without an
//! obstacle in range, and on a radio of limited range (every link taut, so the robot
//! sends probes round cycles, relays its neighbours' and keeps its links). `cargo bench
//! -p mesh-node --bench law`; under `cargo test` each case runs once.

#![allow(missing_docs)] // criterion's macros generate the undocumented `benches` and `main`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mesh_node::control::lineage::Lineage;
use mesh_node::control::spread::{Extent, Extreme};
use mesh_node::control::way_round::{Probe, WayRoundNews};
use mesh_node::control::{Facing, Gains, LawInput, LawState, Neighbour, Objective, Obstacle, Pose, command};
use nalgebra::Vector2;
use std::hint::black_box;
use std::sync::Arc;

fn neighbours(n: usize) -> Vec<Neighbour> {
    (0..n)
        .map(|k| {
            let a = k as f64 * 0.7;
            Neighbour {
                pose: Pose::new(3.0 * a.cos(), 3.0 * a.sin(), a),
                stopped_position_m: Vector2::new(3.0 * a.cos(), 3.0 * a.sin()),
                offset_m: Vector2::new((k % 3) as f64, (k / 3) as f64),
                commanded_speed_mps: 0.2,
                own_speed_when_heard_mps: 0.2,
                bump_started_s: Some(1.0),
                bump_origin: k as u32,
                tag: k as u32,
                heading_reference: Vector2::new(a.cos(), a.sin()),
                heading_lineage: Some(Lineage::fresh(7)),
                extent: Some(Extent([0, 1, 2, 3].map(|d| Extreme {
                    ahead_m: 0.1 * (k + d) as f64,
                    hops: (k % 4) as u32 + 1,
                    origin: 100 + ((k + d) % 5) as u32,
                }))),
                formation_reference_m: Some(Vector2::new(0.1 * k as f64, 0.0)),
                formation_lineage: Some(Lineage::fresh(7)),
                age_s: 0.05,
            }
        })
        .collect()
}

/// What each of `n` neighbours says of the way round: two probes it relays, one of
/// them come round to the bench's robot (tag 99); every other one holds its link to it
/// locked, and the rest are ready to let it open.
fn way_round_news(n: usize) -> Vec<Option<Arc<WayRoundNews>>> {
    (0..n)
        .map(|k| {
            let probe = |origin: usize, target: u32| Probe {
                origin: origin as u32,
                target,
                length_m: 2.999,
                weight_m: 0.0,
                age_s: 0.1 * (k % 3) as f64,
                round: true,
            };
            let probes = [probe((k + 1) % n, 99), probe((k + 2) % n, ((k + 3) % n) as u32)];
            let (locked, ready): (&[u32], &[u32]) = if k % 2 == 0 { (&[99], &[]) } else { (&[], &[99]) };
            Some(Arc::new(WayRoundNews::new(&probes, locked, ready)))
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("command");
    for n in [2usize, 6, 20] {
        let ns = neighbours(n);
        let news = way_round_news(n);
        // The neighbours stand 3 m off: a radio of 3.11 m keeps links within 3.01 m, so
        // every link is within the way round's taut band.
        let radio = Gains {
            link_range_m: Some(3.11),
            ..Gains::default()
        };
        for (label, obstacles, gains, way_round) in [
            ("no obstacle", Vec::new(), Gains::default(), &[][..]),
            (
                "obstacle in range",
                vec![Obstacle::robot(Vector2::new(0.8, 0.1), Vector2::new(-0.2, 0.0))],
                Gains::default(),
                &[][..],
            ),
            ("radio", Vec::new(), radio, &news[..]),
        ] {
            let input = LawInput {
                // Its heading's unit vector comes worked out, as the controller hands
                // it (`mesh_node::controller::Controller::step_facing`).
                facing: Facing::new(Pose::new(0.0, 0.0, 0.1)),
                offset_m: Vector2::new(0.5, 0.5),
                tag: 99,
                neighbours: &ns,
                way_round,
                lately: &[],
                obstacles: &obstacles,
                objective: Objective::Formation,
                speed_mps: 0.2,
                t_s: 10.0,
                period_s: 0.1,
                held: None,
                route_m: None,
            };
            group.bench_with_input(BenchmarkId::new(label, n), &input, |b, input| {
                let mut state = LawState::default();
                b.iter(|| command(black_box(input), &mut state, &gains))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
