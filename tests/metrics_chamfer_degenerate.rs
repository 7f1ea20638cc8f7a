//! The exact Chamfer distance on degenerate clouds (issue 14, finding 1): property tests
//! against an independent oracle on generated clouds (duplicates, one- and two-point
//! clouds, all points in one grid cell, far outliers), and the issue's own case.
//!
//! Oracle: a CPU k-d tree in f64 (`kiddo`), brute force in f64 for tiny clouds. The
//! GPU computes each squared distance in f32 from f32 coordinates, so the means agree
//! to f32 rounding of the distance: relative 1e-6 plus 1e-9 m^2 absolute (see
//! tests/metrics_chamfer.rs for the derivation).
//!
//! Before the fix, a 64x2048-size target on two locations gave a mean of ~1e35: lavapipe
//! ends all loops of a SIMD group after 65535 iterations, so queries next to crowded
//! cells came back unanswered (3e38) or with a farther point.

mod common;

use atppnet::metrics::{chamfer, simulated_scan_pair};
use atppnet::rng::SplitMix64;
use proptest::prelude::*;

fn brute_mean(q: &[[f32; 3]], t: &[[f32; 3]]) -> f64 {
    q.iter()
        .map(|p| {
            t.iter()
                .map(|s| (0..3).map(|k| (p[k] as f64 - s[k] as f64).powi(2)).sum())
                .fold(f64::INFINITY, f64::min)
        })
        .sum::<f64>()
        / q.len() as f64
}

fn oracle(q: &[[f32; 3]], t: &[[f32; 3]]) -> f64 {
    if q.len() * t.len() <= 4096 {
        brute_mean(q, t)
    } else {
        common::kiddo_mean(q, t)
    }
}

fn close(got: f64, want: f64) -> bool {
    (got - want).abs() <= 1e-6 * want.abs() + 1e-9
}

fn check(a: &[[f32; 3]], b: &[[f32; 3]]) -> Result<(), TestCaseError> {
    let r = chamfer(common::ctx(), a, b).map_err(|e| TestCaseError::fail(e.to_string()))?;
    let (ab, ba) = (oracle(a, b), oracle(b, a));
    prop_assert!(close(r.a_to_b_mean, ab), "a->b {} vs {ab}", r.a_to_b_mean);
    prop_assert!(close(r.b_to_a_mean, ba), "b->a {} vs {ba}", r.b_to_a_mean);
    Ok(())
}

fn unit(r: &mut SplitMix64) -> f32 {
    atppnet::rng::unit_f64(r.next_u64()) as f32
}

/// A degenerate cloud of `n` points: `kind` 0 = `n` copies of a few locations, 1 = one
/// point, 2 = two points, 3 = all inside one 1 mm box (one grid cell), 4 = a spread
/// cloud with a few far outliers (1e4..1e6 m), 5 = half duplicates of one spot.
fn degenerate(kind: u8, n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut r = SplitMix64::new(seed);
    let spot = |r: &mut SplitMix64| {
        [
            unit(r) * 60.0 - 30.0,
            unit(r) * 60.0 - 30.0,
            unit(r) * 4.0 - 2.0,
        ]
    };
    match kind {
        0 => {
            let k = 1 + (seed % 3) as usize;
            let spots: Vec<[f32; 3]> = (0..k).map(|_| spot(&mut r)).collect();
            (0..n).map(|i| spots[i % k]).collect()
        }
        1 => vec![spot(&mut r)],
        2 => vec![spot(&mut r), spot(&mut r)],
        3 => {
            let c = spot(&mut r);
            (0..n)
                .map(|_| {
                    [
                        c[0] + unit(&mut r) * 1e-3,
                        c[1] + unit(&mut r) * 1e-3,
                        c[2] + unit(&mut r) * 1e-3,
                    ]
                })
                .collect()
        }
        4 => {
            let mut v: Vec<[f32; 3]> = (0..n).map(|_| spot(&mut r)).collect();
            for i in 0..3 {
                let far = 10f32.powi(4 + i);
                v.push([far * (unit(&mut r) - 0.5), far, far * unit(&mut r)]);
            }
            v
        }
        _ => {
            let c = spot(&mut r);
            (0..n)
                .map(|i| if i % 2 == 0 { c } else { spot(&mut r) })
                .collect()
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10, failure_persistence: None, ..ProptestConfig::default() })]

    /// A degenerate cloud against a spread one, both ways round.
    #[test]
    fn degenerate_against_spread(kind in 0u8..6, n in 1usize..1500, seed in any::<u64>()) {
        let d = degenerate(kind, n, seed);
        let s = degenerate(4, 1000, seed ^ 0x55);
        check(&d, &s)?;
        check(&s, &d)?;
    }

    /// Two degenerate clouds against each other.
    #[test]
    fn degenerate_against_degenerate(k1 in 0u8..6, k2 in 0u8..6, n in 1usize..1500, seed in any::<u64>()) {
        check(&degenerate(k1, n, seed), &degenerate(k2, n / 2 + 1, seed.wrapping_add(1)))?;
    }
}

/// The case at a sixth of its size: a LiDAR prediction against a target whose
/// points sit on two locations, and on one. Before: a->b came back ~1e35 m^2.
#[test]
fn lidar_against_two_and_one_location_targets() {
    let (a, _) = simulated_scan_pair(20_000, 1).unwrap();
    let n = 20_000;
    let two: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            if i % 2 == 0 {
                [1.0, 2.0, 0.5]
            } else {
                [-10.0, 5.0, -1.0]
            }
        })
        .collect();
    let one = vec![[3.0f32, 1.0, 0.0]; n];
    for (name, t) in [("two locations", &two), ("one location", &one)] {
        let r = chamfer(common::ctx(), &a, t).unwrap();
        let (ab, ba) = (common::kiddo_mean(&a, t), common::kiddo_mean(t, &a));
        assert!(
            close(r.a_to_b_mean, ab),
            "{name}: a->b {} vs {ab}",
            r.a_to_b_mean
        );
        assert!(
            close(r.b_to_a_mean, ba),
            "{name}: b->a {} vs {ba}",
            r.b_to_a_mean
        );
    }
}
