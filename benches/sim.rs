//! Simulator throughput: one KITTI scan (64 x 2048 rays) per scenario, single-threaded
//! and on all cores, plus generating a 150-frame drive. `cargo bench --bench sim`.

use std::hint::black_box;

use atppnet::sim::{Scenario, SimConfig, Simulator};
use criterion::{criterion_group, criterion_main, Criterion};

fn scans(c: &mut Criterion) {
    for scenario in [Scenario::City, Scenario::Highway] {
        for threads in [1, 0] {
            let sim = Simulator::new(SimConfig {
                seed: 1,
                frames: 150,
                scenario,
                threads,
                ..SimConfig::default()
            })
            .expect("valid configuration");
            let label = if threads == 1 {
                "1 thread"
            } else {
                "all cores"
            };
            let mut frame = 0;
            c.bench_function(&format!("scan {scenario} 64x2048 ({label})"), |b| {
                b.iter(|| {
                    frame = (frame + 37) % 150;
                    black_box(sim.scan(frame).expect("frame in range"))
                })
            });
        }
    }
    c.bench_function("Simulator::new city 150 frames", |b| {
        b.iter(|| {
            black_box(
                Simulator::new(SimConfig {
                    seed: black_box(2),
                    ..SimConfig::default()
                })
                .expect("valid configuration"),
            )
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = scans
}
criterion_main!(benches);
