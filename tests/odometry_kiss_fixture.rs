//! `atppnet::odometry` against the reference odometry: the poses KISS-ICP 1.3.0 (PyPI,
//! `tools/reference/kiss_icp_poses.py`) estimated on a short simulated drive, committed
//! as `tests/fixtures/odometry/kiss_icp_city_70710_20.txt` (how it was made: that
//! folder's README). The scans are not committed: the simulator is deterministic per
//! seed on any machine and thread count, so this test regenerates them with the
//! library and runs its own odometry on exactly the clouds kiss-icp saw.

use atppnet::odometry::{read_kitti_poses, trajectory_errors, Odometry, OdometryConfig, Pose};
use atppnet::sim::{Realism, Scenario, SimConfig, Simulator};

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/odometry/kiss_icp_city_70710_20.txt"
);

#[test]
fn tracks_like_kiss_icp_on_a_simulated_drive() {
    let kiss = read_kitti_poses(std::path::Path::new(FIXTURE)).unwrap();
    assert_eq!(kiss.len(), 20, "the fixture is a 20-scan drive");
    // The drive is generated for its 20 scans (traffic depends on the duration), and the
    // first FRAMES are registered: 64x2048 scans cost ~1 s each in a debug build.
    let sim = Simulator::new(SimConfig {
        seed: 70710,
        frames: kiss.len(),
        scenario: Scenario::City,
        realism: Realism::Real,
        ..SimConfig::default()
    })
    .unwrap();
    // kiss_icp_poses.py's configuration: voxel 0.85 m, max range 85 m, min range 0.
    let mut odo = Odometry::new(OdometryConfig::for_max_range(85.0)).unwrap();
    let mut ours = Vec::new();
    let mut truth = Vec::new();
    let kiss = &kiss[..FRAMES];
    for k in 0..FRAMES {
        let pts: Vec<[f32; 3]> = sim
            .scan(k)
            .unwrap()
            .iter()
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        ours.push(odo.register(&pts).unwrap());
        truth.push(Pose::from_row_major(&flat(sim.pose(k).unwrap())));
    }
    // Pose by pose against kiss-icp. The two are the same algorithm but not the same
    // bits: kiss-icp keeps the points of a voxel in hash-map order and sums its normal
    // equations in TBB's order, this engine in scan and chunk order, so the maps hold
    // different points of the same surfaces and the poses differ by what one scan's
    // registration noise is (RPE ~3 cm per frame, drifting apart as a random walk).
    let mut worst = (0.0f64, 0.0f64);
    for (k, (a, b)) in ours.iter().zip(kiss).enumerate() {
        let d = a.inverse().compose(b);
        let (dt, da) = (d.translation_norm(), d.angle().to_degrees());
        worst = (worst.0.max(dt), worst.1.max(da));
        assert!(
            dt < TRANSLATION_TOL_M && da < ROTATION_TOL_DEG,
            "scan {k}: {dt:.4} m / {da:.4} deg from kiss-icp's pose"
        );
    }
    // Against the simulator's truth: at least as good as kiss-icp, give or take that
    // same noise.
    let e_ours = trajectory_errors(&ours, &truth).unwrap();
    let e_kiss = trajectory_errors(kiss, &truth).unwrap();
    assert!(
        e_ours.ape_rmse_m <= e_kiss.ape_rmse_m + APE_MARGIN_M,
        "APE {:.4} m vs kiss-icp {:.4} m (worst pose gap {worst:?})",
        e_ours.ape_rmse_m,
        e_kiss.ape_rmse_m
    );
    eprintln!(
        "APE ours {:.4} m, kiss-icp {:.4} m over {:.2} m; worst gap {:.4} m / {:.4} deg; RPE median ours {:.4} m / {:.4} deg",
        e_ours.ape_rmse_m,
        e_kiss.ape_rmse_m,
        e_ours.distance_m,
        worst.0,
        worst.1,
        e_ours.rpe_translation_m.median,
        e_ours.rpe_rotation_deg.median
    );
}

/// Scans registered: 10 of the fixture's 20 (9.8 m driven), for the debug build's time.
const FRAMES: usize = 10;
/// Largest gap to kiss-icp's pose allowed: over all 20 scans the gap was at most 4.6 cm
/// and 0.19 deg (both odometries' RPE median is 3 cm / 0.12 deg per scan); twice that.
const TRANSLATION_TOL_M: f64 = 0.10;
const ROTATION_TOL_DEG: f64 = 0.4;
/// Our APE may exceed kiss-icp's by this much (on 20 scans: 6.7 vs 6.3 cm).
const APE_MARGIN_M: f64 = 0.03;

/// A 3x4 row-major matrix as 12 numbers.
fn flat(m: [[f64; 4]; 3]) -> [f64; 12] {
    let mut out = [0.0; 12];
    for (i, row) in m.iter().enumerate() {
        out[4 * i..4 * i + 4].copy_from_slice(row);
    }
    out
}
