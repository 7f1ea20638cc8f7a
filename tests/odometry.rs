//! `atppnet::odometry` and `eval`'s pose-error protocol on small synthetic scenes (a few
//! thousand points per scan, so the debug build stays fast): tracking a known drive,
//! same bits on every run and thread count, branching by `Clone`, a flat floor refused,
//! the metric against `evo`'s (fixture by `tools/reference/odometry_ref.py`), and the
//! protocol's two anchors (the truth as prediction gives 0, copy-last the true motion).

use atppnet::eval::{window_pose_errors, WindowClouds};
use atppnet::odometry::{pose_error_xy, trajectory_errors, Odometry, OdometryConfig, Pose};
use atppnet::rng::SplitMix64;

/// A box: centre, half sizes, yaw.
struct Cuboid {
    c: [f64; 3],
    h: [f64; 3],
    yaw: f64,
}

/// A street: ground, boxes of every size and orientation along 140 m of road.
fn world(seed: u64) -> Vec<Cuboid> {
    let mut r = SplitMix64::new(seed);
    (0..40)
        .map(|i| Cuboid {
            c: [
                -20.0 + 2.5 * i as f64 + r.range(-1.0, 1.0),
                r.sign() * r.range(5.0, 15.0),
                r.range(-0.5, 2.0),
            ],
            h: [r.range(0.2, 2.5), r.range(0.2, 2.5), r.range(0.5, 2.5)],
            yaw: r.range(0.0, 3.1),
        })
        .collect()
}

/// The sensor's pose at frame `k`: 1 m per frame along a gentle left curve.
fn true_pose(k: usize) -> Pose {
    let yaw = 0.01 * k as f64;
    let mut p = Pose::exp(&[0.0, 0.0, 0.0, 0.0, 0.0, yaw]);
    p.t = [
        (0..k).map(|i| (0.01 * i as f64).cos()).sum(),
        (0..k).map(|i| (0.01 * i as f64).sin()).sum(),
        0.0,
    ];
    p
}

/// Scan `k`: fresh random points on the boxes' faces and the ground (z = -1.7, with
/// 2 cm of bumps) within 40 m, in the sensor frame. No two scans share a point.
fn scan(boxes: &[Cuboid], k: usize, pose: &Pose, ground: bool) -> Vec<[f32; 3]> {
    let mut r = SplitMix64::stream(k as u64, "scan");
    let inv = pose.inverse();
    let mut world_pts = Vec::new();
    for b in boxes {
        for _ in 0..BOX_POINTS {
            let face = r.below(6) as usize;
            let (ax, s) = (face / 2, if face % 2 == 0 { 1.0 } else { -1.0 });
            let mut l = [r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0)];
            l[ax] = s;
            let (x, y, z) = (l[0] * b.h[0], l[1] * b.h[1], l[2] * b.h[2]);
            let (sn, cs) = b.yaw.sin_cos();
            world_pts.push([
                b.c[0] + cs * x - sn * y,
                b.c[1] + sn * x + cs * y,
                b.c[2] + z,
            ]);
        }
    }
    if ground {
        for _ in 0..GROUND_POINTS {
            let (x, y) = (
                pose.t[0] + r.range(-40.0, 40.0),
                pose.t[1] + r.range(-40.0, 40.0),
            );
            world_pts.push([x, y, -1.7 + 0.02 * (x * 0.7).sin() * (y * 1.3).cos()]);
        }
    }
    world_pts
        .into_iter()
        .map(|p| inv.apply(p))
        .filter(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() < 40.0)
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect()
}

/// Points per box and on the ground per scan: few, so a scan registers in a fraction
/// of a second in a debug build (each test is a handful of scans).
const BOX_POINTS: usize = 60;
const GROUND_POINTS: usize = 1000;

fn cfg() -> OdometryConfig {
    OdometryConfig::for_max_range(40.0)
}

fn drive(frames: usize) -> (Vec<Vec<[f32; 3]>>, Vec<Pose>) {
    let boxes = world(7);
    let gt: Vec<Pose> = (0..frames).map(true_pose).collect();
    let clouds = gt
        .iter()
        .enumerate()
        .map(|(k, p)| scan(&boxes, k, p, true))
        .collect();
    (clouds, gt)
}

#[test]
fn tracks_a_known_drive_with_the_same_bits_on_any_thread_count() {
    let (clouds, gt) = drive(10);
    let run = |threads: usize, frames: usize| -> Vec<Pose> {
        let mut odo = Odometry::new(OdometryConfig { threads, ..cfg() }).unwrap();
        clouds[..frames]
            .iter()
            .map(|c| odo.register(c).unwrap())
            .collect()
    };
    let one = run(1, clouds.len());
    let e = trajectory_errors(&one, &gt).unwrap();
    // 9 m driven; fresh random points each scan (point-to-point ICP between two random
    // samplings of a surface is biased by ~1-2 cm per scan): 8 cm APE, 3 cm RPE.
    assert!(e.ape_rmse_m < 0.08, "{e:?}");
    assert!(e.rpe_translation_m.median < 0.03, "{e:?}");
    assert!(e.rpe_rotation_deg.median < 0.1, "{e:?}");
    // Deterministic: the same bits on 3 threads (chunks are summed in order); the first
    // 4 scans show it (a map, a velocity and a threshold already in play).
    assert_eq!(one[..4], run(3, 4)[..]);
}

#[test]
fn a_cloned_state_branches_like_the_original() {
    let (clouds, _) = drive(5);
    let mut odo = Odometry::new(cfg()).unwrap();
    for c in &clouds[..3] {
        odo.register(c).unwrap();
    }
    let mut a = odo.clone();
    let mut b = odo.clone();
    for c in &clouds[3..] {
        assert_eq!(a.register(c).unwrap(), b.register(c).unwrap());
        odo.register(c).unwrap();
    }
    assert_eq!(a.pose(), odo.pose());
}

#[test]
fn a_flat_floor_is_refused_not_posed() {
    // Ground alone (no boxes, 1 cm RMS of bumps): x, y and yaw are unconstrained.
    let floor = scan(&[], 0, &true_pose(0), true);
    let mut odo = Odometry::new(cfg()).unwrap();
    let err = odo.register(&floor).unwrap_err().to_string();
    assert!(
        err.contains("did not converge") && err.contains("scan 0") && err.contains("one plane"),
        "{err}"
    );
    // One box on it is structure enough.
    let (clouds, _) = drive(1);
    odo.register(&clouds[0]).unwrap();
    // Nothing left after cropping is an error too, not a pose.
    let err = odo.register(&[[100.0, 0.0, 0.0]]).unwrap_err().to_string();
    assert!(err.contains("no point"), "{err}");
}

#[derive(serde::Deserialize)]
struct MedMean {
    median: f64,
    mean: f64,
}

#[derive(serde::Deserialize)]
struct EvoFixture {
    reference: Vec<[f64; 12]>,
    estimate: Vec<[f64; 12]>,
    ape_xy_squared: Vec<f64>,
    ape_rmse_m: f64,
    rpe_translation_m: MedMean,
    rpe_rotation_deg: MedMean,
}

#[test]
fn metrics_agree_with_evo() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/odometry/evo_pose_error.json"
    );
    let f: EvoFixture = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let r: Vec<Pose> = f.reference.iter().map(Pose::from_row_major).collect();
    let e: Vec<Pose> = f.estimate.iter().map(Pose::from_row_major).collect();
    // L_P per pose = evo's APE (translation part, both projected to XY) squared. 1e-9:
    // both sides are a handful of f64 operations on numbers of order 10.
    for (i, want) in f.ape_xy_squared.iter().enumerate() {
        let got = pose_error_xy(&e[i], &r[i]);
        assert!((got - want).abs() < 1e-9, "pose {i}: {got} vs evo {want}");
    }
    let t = trajectory_errors(&e, &r).unwrap();
    // evo's trajectories start at the identity, so our re-basing is a no-op here.
    assert!((t.ape_rmse_m - f.ape_rmse_m).abs() < 1e-9);
    assert!((t.rpe_translation_m.median - f.rpe_translation_m.median).abs() < 1e-9);
    assert!((t.rpe_translation_m.mean - f.rpe_translation_m.mean).abs() < 1e-9);
    // Degrees from acos of a trace near 3: 1e-6 deg (acos amplifies rounding there).
    assert!((t.rpe_rotation_deg.median - f.rpe_rotation_deg.median).abs() < 1e-6);
    assert!((t.rpe_rotation_deg.mean - f.rpe_rotation_deg.mean).abs() < 1e-6);
}

#[test]
fn protocol_anchors_truth_gives_zero_and_copy_last_the_true_motion() {
    let (clouds, gt) = drive(8);
    let (past, future) = clouds.split_at(3);
    let w = WindowClouds {
        past,
        future,
        predicted: Some(future),
        truth: Some((gt[2], &gt[3..])),
    };
    let e = window_pose_errors(&cfg(), &w).unwrap();
    // The same clouds through a cloned state: the same bits, so exactly 0.
    assert_eq!(e.model.as_deref(), Some(&[0.0; 5][..]));
    assert_eq!(e.coasted, 0);
    // Copy-last: the estimate stays at p_t, so L_P is the true motion |p_tau - p_t|^2
    // (k m after k frames), within 10% (the odometry's own error is a few cm).
    let inv = gt[2].inverse();
    for (k, lp) in e.copy_last.iter().enumerate() {
        let truth = pose_error_xy(&Pose::IDENTITY, &inv.compose(&gt[3 + k]));
        assert!(
            (lp - truth).abs() <= 0.1 * truth,
            "step {}: {lp} vs {truth}",
            k + 1
        );
    }
    // Branch A against the poses: the odometry's own error is small.
    let sq = e.odometry_sq.unwrap();
    assert!(sq.iter().all(|&s| s < 0.05 * 0.05), "{sq:?}");
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("atppnet-odometry-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.join("velodyne")).unwrap();
    d
}

fn write_drive(dir: &std::path::Path, clouds: &[Vec<[f32; 3]>], gt: &[Pose]) {
    for (k, c) in clouds.iter().enumerate() {
        atppnet::cloud::write_kitti_bin(&dir.join(format!("velodyne/{k:06}.bin")), c, None)
            .unwrap();
    }
    atppnet::odometry::write_kitti_poses(&dir.join("poses.txt"), gt).unwrap();
    std::fs::write(dir.join("calib.txt"), "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
}

fn atppnet(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .args(args)
        .output()
        .unwrap();
    let s = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (out.status.success(), s(&out.stdout), s(&out.stderr))
}

#[test]
fn cli_writes_kitti_poses_and_scores_them_and_names_bad_input() {
    let d = tmp("cli");
    let (clouds, gt) = drive(5);
    write_drive(&d, &clouds, &gt);
    let out = d.join("est.txt");
    let (o, dir) = (out.to_str().unwrap(), d.to_str().unwrap());
    let (ok, stdout, err) = atppnet(&[
        "odometry",
        "--scans",
        dir,
        "--output",
        o,
        "--json",
        "-q",
        "--max-range",
        "40",
    ]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(j["scans"], 5);
    // poses.txt beside velodyne/ was found and used: 8 cm APE, as the library test
    // (fresh random points each scan bias point-to-point ICP by ~1-2 cm per scan).
    assert!(j["ape_rmse_m"].as_f64().unwrap() < 0.08, "{j}");
    assert!(
        j["rpe_translation_m"]["median"].as_f64().is_some()
            && j["rpe_rotation_deg"]["mean"].as_f64().is_some()
    );
    // The trajectory picture beside the poses (a PNG: its signature).
    let png = std::fs::read(d.join("est.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
    assert_eq!(j["plot"], serde_json::json!(d.join("est.png")));
    let est = atppnet::odometry::read_kitti_poses(&out).unwrap();
    assert_eq!(est.len(), 5);
    assert_eq!(est[0], Pose::IDENTITY);

    // --gt with the wrong number of poses: an error naming that file.
    let short = d.join("short.txt");
    atppnet::odometry::write_kitti_poses(&short, &gt[..4]).unwrap();
    let (ok, _, err) = atppnet(&[
        "odometry",
        "--scans",
        dir,
        "--output",
        o,
        "--gt",
        short.to_str().unwrap(),
        "-q",
    ]);
    assert!(
        !ok && err.contains("short.txt") && err.contains("4 poses") && err.contains("5 scans"),
        "{err}"
    );

    // One empty scan, then one corrupt scan: each is named.
    let bad = d.join("velodyne/000003.bin");
    std::fs::write(&bad, b"").unwrap();
    let (ok, _, err) = atppnet(&["odometry", "--scans", dir, "--output", o, "-q"]);
    assert!(
        !ok && err.contains("000003.bin") && err.contains("empty"),
        "{err}"
    );
    std::fs::write(&bad, [0u8; 10]).unwrap();
    let (ok, _, err) = atppnet(&["odometry", "--scans", dir, "--output", o, "-q"]);
    assert!(
        !ok && err.contains("000003.bin") && err.contains("10 bytes"),
        "{err}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn cli_refuses_a_flat_floor() {
    let d = tmp("floor");
    let gt: Vec<Pose> = (0..2).map(true_pose).collect();
    let clouds: Vec<_> = gt
        .iter()
        .enumerate()
        .map(|(k, p)| scan(&[], k, p, true))
        .collect();
    write_drive(&d, &clouds, &gt);
    let o = d.join("est.txt");
    let (ok, _, err) = atppnet(&[
        "odometry",
        "--scans",
        d.to_str().unwrap(),
        "--output",
        o.to_str().unwrap(),
        "-q",
    ]);
    assert!(
        !ok && err.contains("000000.bin") && err.contains("did not converge"),
        "{err}"
    );
    assert!(!o.exists(), "nothing written");
    std::fs::remove_dir_all(&d).unwrap();
}
