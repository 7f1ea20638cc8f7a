//! Full-scale Chamfer benchmark: one simulated KITTI-size pair (~120k x ~120k points).
//!
//! `cargo bench --bench chamfer` prints the adapter, the cloud sizes, the first call
//! (with pipeline compilation) and criterion's timing of the steady state. It also
//! writes the two clouds as KITTI `.bin` to `target/chamfer_bench/` so that
//! `tools/bench_chamfer_scipy.py` can time scipy's cKDTree on the very same points.
//! Set `ATPPNET_BENCH_POINTS` to change the size.

use std::hint::black_box;
use std::path::PathBuf;

use atppnet::metrics::{bench_chamfer, chamfer, simulated_scan_pair};
use atppnet::Context;
use criterion::{criterion_group, criterion_main, Criterion};

fn points() -> usize {
    std::env::var("ATPPNET_BENCH_POINTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(120_000)
}

fn full_scale(c: &mut Criterion) {
    let ctx = Context::new().expect("a GPU adapter");
    let n = points();
    let info = ctx.info();
    println!("adapter: {} ({:?})", info.name, info.backend);
    let t = bench_chamfer(&ctx, n).expect("bench_chamfer");
    println!(
        "chamfer {} x {} points: first call {:.3} s, median {:.4} s, min {:.4} s over {} runs, CD = {:.6} m^2",
        t.points_a, t.points_b, t.first_call_s, t.median_s, t.min_s, t.runs, t.result.total
    );
    let (a, b) = simulated_scan_pair(n, 1).unwrap();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/chamfer_bench");
    if std::fs::create_dir_all(&dir).is_ok() {
        let _ = atppnet::cloud::write_kitti_bin(&dir.join("a.bin"), &a, None);
        let _ = atppnet::cloud::write_kitti_bin(&dir.join("b.bin"), &b, None);
        println!(
            "clouds written to {} (compare: tools/bench_chamfer_scipy.py)",
            dir.display()
        );
    }
    let mut g = c.benchmark_group("chamfer");
    g.sample_size(10);
    g.bench_function(format!("gpu_{}x{}", a.len(), b.len()), |bench| {
        bench.iter(|| black_box(chamfer(&ctx, &a, &b).expect("chamfer")))
    });
    g.finish();
}

criterion_group!(benches, full_scale);
criterion_main!(benches);
