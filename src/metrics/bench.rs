//! A full-scale Chamfer benchmark on a simulated LiDAR pair, callable from
//! `atppnet bench --chamfer` and from `benches/chamfer.rs`.
//!
//! The clouds are ray-cast scans of a synthetic street (ground, two building rows,
//! parked cars, poles) by a 64-beam sensor (+3..-25 degrees, KITTI-like), the second
//! scan taken 1 m further along the street with the cars moved: the density falls off
//! with range like a real scan, which is what makes a spatial search hard (a random
//! uniform cloud would flatter any grid).

use std::time::Instant;

use super::chamfer::{chamfer, ChamferResult};
use super::sample::sample_indices;
use crate::error::Result;
use crate::gpu::Context;
use crate::rng::SplitMix64;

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
    let (a, b) = simulated_scan_pair(n, 1);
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

#[derive(Clone, Copy)]
struct Aabb {
    lo: [f64; 3],
    hi: [f64; 3],
}

struct Scene {
    boxes: Vec<Aabb>,
    /// Vertical cylinders: centre x, y, radius, top z.
    poles: Vec<[f64; 4]>,
    ground_z: f64,
}

fn street(rng: &mut SplitMix64, car_shift: f64) -> Scene {
    let mut u =
        |lo: f64, hi: f64| lo + (hi - lo) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    let ground_z = -1.73;
    let mut boxes = Vec::new();
    // Building rows on both sides, with gaps between buildings.
    for side in [-1.0f64, 1.0] {
        let mut x = -90.0;
        while x < 90.0 {
            let len = u(8.0, 25.0);
            let setback = u(9.0, 14.0);
            let height = u(4.0, 15.0);
            let (y0, y1) = if side > 0.0 {
                (setback, setback + 10.0)
            } else {
                (-setback - 10.0, -setback)
            };
            boxes.push(Aabb {
                lo: [x, y0, ground_z],
                hi: [x + len, y1, ground_z + height],
            });
            x += len + u(1.0, 6.0);
        }
    }
    let mut rng2 = SplitMix64::new(99);
    let mut u2 =
        |lo: f64, hi: f64| lo + (hi - lo) * (rng2.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    // Parked and moving cars (the moving ones shift between the two scans).
    for i in 0..40 {
        let x = u2(-70.0, 70.0) + if i % 3 == 0 { car_shift } else { 0.0 };
        let y = if i % 2 == 0 {
            u2(4.0, 6.5)
        } else {
            -u2(4.0, 6.5)
        };
        let (l, w, h) = (u2(3.8, 4.8), u2(1.6, 1.9), u2(1.4, 1.7));
        boxes.push(Aabb {
            lo: [x, y, ground_z],
            hi: [x + l, y + w, ground_z + h],
        });
    }
    let poles = (0..30)
        .map(|i| {
            let y = if i % 2 == 0 { 7.5 } else { -7.5 };
            [
                u2(-80.0, 80.0),
                y + u2(-0.3, 0.3),
                u2(0.1, 0.4),
                ground_z + u2(3.0, 7.0),
            ]
        })
        .collect();
    Scene {
        boxes,
        poles,
        ground_z,
    }
}

fn hit_box(o: [f64; 3], d: [f64; 3], b: &Aabb) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-12 {
            if o[k] < b.lo[k] || o[k] > b.hi[k] {
                return None;
            }
        } else {
            let (a, c) = ((b.lo[k] - o[k]) / d[k], (b.hi[k] - o[k]) / d[k]);
            t0 = t0.max(a.min(c));
            t1 = t1.min(a.max(c));
        }
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

fn hit_pole(o: [f64; 3], d: [f64; 3], p: &[f64; 4]) -> Option<f64> {
    let (ox, oy) = (o[0] - p[0], o[1] - p[1]);
    let a = d[0] * d[0] + d[1] * d[1];
    let b = 2.0 * (ox * d[0] + oy * d[1]);
    let c = ox * ox + oy * oy - p[2] * p[2];
    let disc = b * b - 4.0 * a * c;
    if a < 1e-12 || disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / (2.0 * a);
    let z = o[2] + t * d[2];
    (t > 0.0 && z <= p[3]).then_some(t)
}

fn cast(scene: &Scene, origin: [f64; 3], columns: usize, rng: &mut SplitMix64) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(64 * columns);
    for beam in 0..64 {
        let pitch = (3.0 - 28.0 * beam as f64 / 63.0).to_radians();
        for col in 0..columns {
            let yaw = std::f64::consts::TAU * col as f64 / columns as f64;
            let d = [
                pitch.cos() * yaw.cos(),
                pitch.cos() * yaw.sin(),
                pitch.sin(),
            ];
            let mut t = f64::INFINITY;
            if d[2] < 0.0 {
                t = (scene.ground_z - origin[2]) / d[2];
            }
            for b in &scene.boxes {
                if let Some(h) = hit_box(origin, d, b) {
                    t = t.min(h);
                }
            }
            for p in &scene.poles {
                if let Some(h) = hit_pole(origin, d, p) {
                    t = t.min(h);
                }
            }
            if t < 84.0 {
                // ~2 cm range noise, as a real sensor has.
                let noise = ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.04;
                let r = t + noise;
                out.push([(r * d[0]) as f32, (r * d[1]) as f32, (r * d[2]) as f32]);
            }
        }
    }
    out
}

/// Two simulated scans of about `n` points each (exactly `n` when the ray cast gives
/// more), in the sensor frame, reproducible from `seed`. The second scan is taken 1 m
/// further along the street, with a third of the cars moved by 2 m.
pub fn simulated_scan_pair(n: usize, seed: u64) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut rng = SplitMix64::new(seed);
    // About 92% of the rays hit something within range in this street.
    let columns = ((n as f64 / (64.0 * 0.9)).ceil() as usize).max(4);
    let s0 = street(&mut SplitMix64::new(seed ^ 0x5eed), 0.0);
    let s1 = street(&mut SplitMix64::new(seed ^ 0x5eed), 2.0);
    let a = cast(&s0, [0.0, 0.0, 0.0], columns, &mut rng);
    // Both in the street's frame, like a predicted and a true scan of the same instant.
    let b = cast(&s1, [1.0, 0.0, 0.0], columns, &mut rng);
    let trim = |v: Vec<[f32; 3]>, rng: &mut SplitMix64| -> Vec<[f32; 3]> {
        if v.len() <= n {
            return v;
        }
        let mut idx = sample_indices(rng, v.len(), n);
        idx.sort_unstable();
        idx.into_iter().map(|i| v[i]).collect()
    };
    let a = trim(a, &mut rng);
    let b = trim(b, &mut rng);
    (a, b)
}
