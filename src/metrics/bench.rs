//! A full-scale Chamfer benchmark on a simulated LiDAR pair, callable from
//! `atppnet bench --chamfer` and from `benches/chamfer.rs`.
//!
//! The clouds are two consecutive scans of the built-in simulator's city drive
//! (`crate::sim`: a 64-beam KITTI-like sensor, +3..-25 degrees): the density falls off
//! with range like a real scan, which is what makes a spatial search hard (a random
//! uniform cloud would flatter any grid). The simulator is the one ray caster of the
//! crate; this module used to carry a second, simpler one.

use std::time::Instant;

use super::chamfer::{chamfer, ChamferResult};
use super::sample::sample_indices;
use crate::error::Result;
use crate::gpu::Context;
use crate::rng::SplitMix64;
use crate::sim::{SimConfig, Simulator};

/// Timings of [`bench_chamfer`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct ChamferTiming {
    /// Points in the first cloud.
    pub points_a: usize,
    /// Points in the second cloud.
    pub points_b: usize,
    /// The first call, including pipeline compilation (lavapipe JIT-compiles each one).
    pub first_call_s: f64,
    /// Median of the timed calls (upload, sort, tree build, both searches, readback).
    pub median_s: f64,
    /// Fastest timed call.
    pub min_s: f64,
    /// Timed calls.
    pub runs: usize,
    /// The distance itself (identical in every run).
    pub result: ChamferResult,
}

/// Times [`chamfer`] on a simulated scan pair of about `n` points each: one untimed-for-
/// the-median first call, then 5 timed calls.
pub fn bench_chamfer(ctx: &Context, n: usize) -> Result<ChamferTiming> {
    let (a, b) = simulated_scan_pair(n, 1)?;
    let t0 = Instant::now();
    let result = chamfer(ctx, &a, &b)?;
    let first_call_s = t0.elapsed().as_secs_f64();
    let runs = 5;
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        let r = chamfer(ctx, &a, &b)?;
        times.push(t.elapsed().as_secs_f64());
        debug_assert_eq!(r, result);
    }
    times.sort_by(f64::total_cmp);
    Ok(ChamferTiming {
        points_a: a.len(),
        points_b: b.len(),
        first_call_s,
        median_s: times[runs / 2],
        min_s: times[0],
        runs,
        result,
    })
}

/// Two point clouds (x, y, z), as [`simulated_scan_pair`] gives them.
pub type ScanPair = (Vec<[f32; 3]>, Vec<[f32; 3]>);

/// Two simulated scans of at most `n` points each (exactly `n` when the scans have more;
/// a KITTI-like HDL-64 scan has about 115k), reproducible from `seed`: consecutive frames
/// of the built-in simulator's city drive (`crate::sim`, the same ray caster as
/// `atppnet simulate`), each in its sensor frame, like a predicted and a true scan.
pub fn simulated_scan_pair(n: usize, seed: u64) -> Result<ScanPair> {
    let sim = Simulator::new(SimConfig {
        seed,
        frames: 2,
        ..SimConfig::default()
    })?;
    let mut rng = SplitMix64::new(seed);
    let mut pick = |frame: usize| -> Result<Vec<[f32; 3]>> {
        let v = sim.scan(frame)?;
        let idx: Vec<usize> = if v.len() <= n {
            (0..v.len()).collect()
        } else {
            let mut idx = sample_indices(&mut rng, v.len(), n);
            idx.sort_unstable();
            idx
        };
        Ok(idx
            .into_iter()
            .map(|i| [v[i][0], v[i][1], v[i][2]])
            .collect())
    };
    let a = pick(0)?;
    let b = pick(1)?;
    Ok((a, b))
}
