//! GPU Chamfer distance against independent oracles: the all-pairs GPU kernel, a CPU
//! k-d tree (`kiddo`, f64) and a CPU brute force (f64), on random clouds, LiDAR-like
//! clouds and degenerate ones (one point, duplicates, far outliers, empty).
//!
//! Tolerance: the GPU computes each squared distance in f32 from f32 coordinates
//! (like the reference's CUDA kernel); the oracles work in f64. Both find the same
//! neighbour (ties aside, which give the same distance), so the means differ only by f32
//! rounding of the distance itself: relative 1e-6 on the means (per-point f32 error
//! ~2^-23 ~ 1.2e-7 of |d|^2, plus cancellation for points nearly on top of each other,
//! bounded by an absolute 1e-9 m^2).

mod common;

use atppnet::metrics::{chamfer, chamfer_brute, chamfer_sampled, nearest_sq_distances};
use atppnet::rng::SplitMix64;

fn uniform(rng: &mut SplitMix64) -> f32 {
    ((rng.next_u64() >> 40) as f32) / (1u64 << 24) as f32
}

fn random_cloud(n: usize, seed: u64, scale: f32) -> Vec<[f32; 3]> {
    let mut r = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            [
                (uniform(&mut r) - 0.5) * scale,
                (uniform(&mut r) - 0.5) * scale,
                (uniform(&mut r) - 0.5) * scale * 0.1,
            ]
        })
        .collect()
}

fn cpu_nearest(q: &[[f32; 3]], t: &[[f32; 3]]) -> Vec<f64> {
    q.iter()
        .map(|p| {
            t.iter()
                .map(|s| {
                    (0..3)
                        .map(|k| (p[k] as f64 - s[k] as f64).powi(2))
                        .sum::<f64>()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

fn assert_close(got: f64, want: f64, what: &str) {
    let tol = 1e-6 * want.abs() + 1e-9;
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} (|diff| {} > {tol})",
        (got - want).abs()
    );
}

fn check_against_cpu(a: &[[f32; 3]], b: &[[f32; 3]], what: &str) {
    let r = chamfer(common::ctx(), a, b).unwrap();
    let ab = cpu_nearest(a, b).iter().sum::<f64>() / a.len() as f64;
    let ba = cpu_nearest(b, a).iter().sum::<f64>() / b.len() as f64;
    assert_close(r.a_to_b_mean, ab, &format!("{what} a->b"));
    assert_close(r.b_to_a_mean, ba, &format!("{what} b->a"));
    assert_close(r.total, ab + ba, &format!("{what} total"));
    assert_eq!((r.a_points, r.b_points), (a.len(), b.len()));
}

#[test]
fn random_clouds_match_kiddo_and_all_pairs() {
    for (na, nb, seed) in [(3000, 2500, 1), (257, 5000, 2), (4096, 31, 3)] {
        let a = random_cloud(na, seed, 40.0);
        let b = random_cloud(nb, seed + 100, 40.0);
        let r = chamfer(common::ctx(), &a, &b).unwrap();
        assert_close(r.a_to_b_mean, common::kiddo_mean(&a, &b), "a->b vs kiddo");
        assert_close(r.b_to_a_mean, common::kiddo_mean(&b, &a), "b->a vs kiddo");
        let brute = chamfer_brute(common::ctx(), &a, &b).unwrap();
        assert_close(r.total, brute.total, "tree vs all-pairs GPU");
    }
}

#[test]
fn per_point_distances_equal_the_all_pairs_oracle() {
    let a = random_cloud(2000, 11, 10.0);
    let b = random_cloud(1500, 12, 10.0);
    let d = nearest_sq_distances(common::ctx(), &a, &b).unwrap();
    let want = cpu_nearest(&a, &b);
    for (i, (&g, &w)) in d.iter().zip(&want).enumerate() {
        assert!(
            (g as f64 - w).abs() <= 1e-6 * w + 1e-9,
            "point {i}: {g} vs {w}"
        );
    }
}

#[test]
fn lidar_like_pair_matches_kiddo() {
    let (a, b) = atppnet::metrics::simulated_scan_pair(20_000, 5).unwrap();
    assert!(a.len() > 15_000 && b.len() > 15_000);
    let r = chamfer(common::ctx(), &a, &b).unwrap();
    assert_close(r.a_to_b_mean, common::kiddo_mean(&a, &b), "lidar a->b");
    assert_close(r.b_to_a_mean, common::kiddo_mean(&b, &a), "lidar b->a");
}

#[test]
fn degenerate_clouds() {
    let one = vec![[1.0f32, 2.0, 3.0]];
    let cloud = random_cloud(700, 21, 5.0);
    check_against_cpu(&one, &cloud, "one point vs cloud");
    check_against_cpu(&cloud, &one, "cloud vs one point");
    check_against_cpu(&one, &one, "one vs one");
    // Duplicates: every point repeated many times, and a cloud of one repeated point.
    let mut dup: Vec<[f32; 3]> = cloud
        .iter()
        .take(50)
        .flat_map(|p| std::iter::repeat_n(*p, 40))
        .collect();
    dup.extend(std::iter::repeat_n([0.5f32, 0.5, 0.5], 300));
    check_against_cpu(&dup, &cloud, "duplicates");
    check_against_cpu(&vec![[0.25f32, -1.0, 2.0]; 999], &cloud, "all identical");
    let same = chamfer(common::ctx(), &dup, &dup).unwrap();
    assert_eq!(same.total, 0.0, "a cloud against itself");
    // Far outliers: a few points 1e4..1e6 m away must neither break exactness nor the
    // sort of the other points.
    let mut outl = cloud.clone();
    outl.extend([[1e6f32, 0.0, 0.0], [-3e4, 2e4, 5.0], [0.0, 0.0, 1e5]]);
    check_against_cpu(&outl, &cloud, "outliers in a");
    check_against_cpu(&cloud, &outl, "outliers in b");
    // Collinear / planar clouds (zero extent on some axes).
    let line: Vec<[f32; 3]> = (0..500).map(|i| [i as f32 * 0.01, 0.0, 0.0]).collect();
    check_against_cpu(&line, &cloud, "a line");
}

#[test]
fn empty_clouds_have_the_documented_result() {
    let c = random_cloud(10, 1, 1.0);
    let r = chamfer(common::ctx(), &[], &[]).unwrap();
    assert_eq!((r.a_to_b_mean, r.b_to_a_mean, r.total), (0.0, 0.0, 0.0));
    let r = chamfer(common::ctx(), &[], &c).unwrap();
    assert_eq!(r.a_to_b_mean, 0.0);
    assert!(r.b_to_a_mean.is_infinite() && r.total.is_infinite());
    let r = chamfer(common::ctx(), &c, &[]).unwrap();
    assert!(r.a_to_b_mean.is_infinite() && r.total.is_infinite());
    assert_eq!(r.b_to_a_mean, 0.0);
}

#[test]
fn non_finite_points_are_an_input_error() {
    let c = random_cloud(10, 1, 1.0);
    let mut bad = c.clone();
    bad[3][1] = f32::NAN;
    let e = chamfer(common::ctx(), &bad, &c).unwrap_err();
    assert!(matches!(e, atppnet::Error::Input(_)), "{e}");
    assert!(e.to_string().contains("point 3"), "{e}");
    bad[3][1] = f32::INFINITY;
    assert!(chamfer(common::ctx(), &c, &bad).is_err());
}

#[test]
fn sampled_variant_is_seeded_and_exact_on_its_samples() {
    let a = random_cloud(3000, 31, 20.0);
    let b = random_cloud(2000, 32, 20.0);
    let r1 = chamfer_sampled(common::ctx(), &a, &b, 500, 42).unwrap();
    let r2 = chamfer_sampled(common::ctx(), &a, &b, 500, 42).unwrap();
    let r3 = chamfer_sampled(common::ctx(), &a, &b, 500, 43).unwrap();
    assert_eq!(r1, r2);
    assert_ne!(r1.total, r3.total);
    assert_eq!((r1.a_points, r1.b_points), (500, 500));
    // The same subsets drawn by hand give the same exact result.
    let mut rng = SplitMix64::new(42);
    let ia = atppnet::metrics::sample_indices(&mut rng, a.len(), 500);
    let ib = atppnet::metrics::sample_indices(&mut rng, b.len(), 500);
    let sa: Vec<_> = ia.iter().map(|&i| a[i]).collect();
    let sb: Vec<_> = ib.iter().map(|&i| b[i]).collect();
    check_against_cpu(&sa, &sb, "sampled subsets");
    assert_close(
        r1.total,
        chamfer(common::ctx(), &sa, &sb).unwrap().total,
        "sampled",
    );
    // More samples than points: min(samples, |a|, |b|) like the reference.
    let r = chamfer_sampled(common::ctx(), &a, &b, 1_000_000, 1).unwrap();
    assert_eq!((r.a_points, r.b_points), (2000, 2000));
}

#[test]
fn far_apart_and_offset_clouds() {
    // The two clouds share one grid: clouds far from each other (every query's first
    // cells are empty, the search has to grow), and clouds far from the origin.
    let a = random_cloud(600, 41, 3.0);
    let b: Vec<[f32; 3]> = random_cloud(500, 42, 3.0)
        .iter()
        .map(|p| [p[0] + 5e3, p[1] - 2e3, p[2] + 40.0])
        .collect();
    check_against_cpu(&a, &b, "far apart");
    let off: Vec<[f32; 3]> = a.iter().map(|p| [p[0] + 3e4, p[1], p[2] - 1e3]).collect();
    let off2: Vec<[f32; 3]> = b
        .iter()
        .map(|p| [p[0] - 5e3 + 3e4, p[1] + 2e3, p[2] - 1e3 - 40.0])
        .collect();
    check_against_cpu(&off, &off2, "far from the origin");
}

#[test]
fn outliers_on_both_sides_and_in_clusters() {
    // Far outliers in both clouds at once, some of them near each other (an outlier's
    // nearest neighbour is another outlier), plus a dense cluster and a sparse shell.
    let mut a = random_cloud(3000, 51, 20.0);
    let mut b = random_cloud(2000, 52, 20.0);
    a.extend(random_cloud(400, 53, 0.05));
    b.extend((0..200).map(|i| {
        let t = i as f32 * 0.0314;
        [60.0 * t.cos(), 60.0 * t.sin(), 0.0]
    }));
    a.extend([[2e5f32, 2e5, 0.0], [2e5, 2e5, 1.0], [-7e4, 0.0, 3e3]]);
    b.extend([[2e5f32, 2e5, 0.5], [0.0, -9e5, 0.0], [1e3, 1e3, 1e3]]);
    check_against_cpu(&a, &b, "outliers both sides");
    let d = nearest_sq_distances(common::ctx(), &a, &b).unwrap();
    let want = cpu_nearest(&a, &b);
    for (i, (&g, &w)) in d.iter().zip(&want).enumerate() {
        assert!(
            (g as f64 - w).abs() <= 1e-6 * w + 1e-9,
            "point {i}: {g} vs {w}"
        );
    }
}

#[test]
fn full_size_lidar_pair_matches_kiddo() {
    // The benchmark's size (the grid's parameters were tuned on it): exact both ways.
    let (a, b) = atppnet::metrics::simulated_scan_pair(120_000, 1).unwrap();
    let r = chamfer(common::ctx(), &a, &b).unwrap();
    assert_close(r.a_to_b_mean, common::kiddo_mean(&a, &b), "120k lidar a->b");
    assert_close(r.b_to_a_mean, common::kiddo_mean(&b, &a), "120k lidar b->a");
}

#[test]
fn massive_duplicates_and_crowded_cells_stay_exact() {
    // Tens of thousands of points on one spot (e.g. invalid pixels projected to the
    // origin) crowd one grid cell: the queries that would scan it all are handed to the
    // fallback searches (all-pairs for a few, the tree for many) and must stay exact.
    let mut a = vec![[0.0f32, 0.0, 0.0]; 30_000];
    a.extend(random_cloud(3000, 61, 30.0));
    let b = random_cloud(2500, 62, 30.0);
    let r = chamfer(common::ctx(), &a, &b).unwrap();
    assert_close(r.a_to_b_mean, common::kiddo_mean(&a, &b), "crowded a->b");
    assert_close(r.b_to_a_mean, common::kiddo_mean(&b, &a), "crowded b->a");
    // Two tight clusters far apart: every query's nearest neighbour is in the other one.
    let c1 = random_cloud(20_000, 63, 0.01);
    let c2: Vec<[f32; 3]> = random_cloud(20_000, 64, 0.01)
        .iter()
        .map(|p| [p[0] + 1e4, p[1], p[2]])
        .collect();
    let r = chamfer(common::ctx(), &c1, &c2).unwrap();
    assert_close(r.a_to_b_mean, common::kiddo_mean(&c1, &c2), "clusters a->b");
    assert_close(r.b_to_a_mean, common::kiddo_mean(&c2, &c1), "clusters b->a");
}
