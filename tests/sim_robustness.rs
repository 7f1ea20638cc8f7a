//! Long drives over many seeds: the generated street never puts a solid where the ego
//! car is, and every scan sees a street.

use atppnet::sim::{Scenario, Shape, SimConfig, Simulator};

/// Height in the sensor frame below which a solid cannot touch a car body.
const BODY_LOW: f64 = -1.3;

/// Horizontal clearance between the sensor (origin) and a solid's footprint above
/// [`BODY_LOW`], metres (a verge hummock is a big sphere mostly under the ground).
fn clearance(shape: &Shape) -> f64 {
    match *shape {
        Shape::Box {
            center, yaw, half, ..
        } => {
            let (s, c) = yaw.sin_cos();
            // The origin in the box frame.
            let x = -(center[0] * c + center[1] * s);
            let y = center[0] * s - center[1] * c;
            let dx = (x.abs() - half[0]).max(0.0);
            let dy = (y.abs() - half[1]).max(0.0);
            dx.hypot(dy)
        }
        Shape::Cylinder { center, radius, .. } | Shape::Cone { center, radius, .. } => {
            (center[0].hypot(center[1]) - radius).max(0.0)
        }
        Shape::Sphere { center, radius } => {
            let below = (BODY_LOW - center[2]).max(0.0);
            let r = (radius * radius - below * below).max(0.0).sqrt();
            (center[0].hypot(center[1]) - r).max(0.0)
        }
    }
}

#[test]
fn the_ego_lane_stays_clear_over_long_drives() {
    for scenario in [Scenario::City, Scenario::Highway] {
        for seed in 0..6u64 {
            let frames = 1500;
            let sim = Simulator::new(SimConfig {
                seed,
                frames,
                scenario,
                ..SimConfig::default()
            })
            .unwrap();
            let mut moved = 0.0;
            let mut prev = sim.pose(0).unwrap();
            for frame in (0..frames).step_by(5) {
                let scene = sim.scene(frame).unwrap();
                assert!(
                    !scene.prims.is_empty(),
                    "{scenario} seed {seed} frame {frame}"
                );
                for p in &scene.prims {
                    // Only solids that reach the height of a car body matter.
                    let low = match p.shape {
                        Shape::Box { z, .. }
                        | Shape::Cylinder { z, .. }
                        | Shape::Cone { z, .. } => z[1] < BODY_LOW,
                        Shape::Sphere { center, radius } => center[2] + radius < BODY_LOW,
                    };
                    // Nor do those wholly above it (an overpass deck 5 .. 6.5 m up).
                    let high = match p.shape {
                        Shape::Box { z, .. }
                        | Shape::Cylinder { z, .. }
                        | Shape::Cone { z, .. } => z[0] > 1.0,
                        Shape::Sphere { center, radius } => center[2] - radius > 1.0,
                    };
                    let c = clearance(&p.shape);
                    assert!(
                        low || high || c > 0.9,
                        "{scenario} seed {seed} frame {frame}: {:?} is {c} m from the sensor",
                        p.shape
                    );
                }
                let pose = sim.pose(frame).unwrap();
                moved += (pose[0][3] - prev[0][3]).hypot(pose[1][3] - prev[1][3]);
                prev = pose;
                let v = sim.speed(frame).unwrap();
                assert!((0.0..=40.0).contains(&v));
            }
            // 150 s of driving covers real distance (city stops included).
            assert!(moved > 300.0, "{scenario} seed {seed}: only {moved} m");
        }
    }
}

#[test]
fn every_scan_of_a_drive_sees_a_street() {
    for (seed, scenario) in [(21, Scenario::City), (22, Scenario::Highway)] {
        let sim = Simulator::new(SimConfig {
            seed,
            frames: 400,
            scenario,
            ..SimConfig::default()
        })
        .unwrap();
        for frame in (0..400).step_by(57) {
            let pts = sim.scan(frame).unwrap();
            // The ground alone gives ~90k points; solids add and occlude some.
            assert!(
                pts.len() > 60_000,
                "{scenario} frame {frame}: {}",
                pts.len()
            );
            let above = pts.iter().filter(|p| p[2] > -1.0).count();
            assert!(
                above > 2_000,
                "{scenario} frame {frame}: {above} points above the ground"
            );
            assert!(pts.iter().all(|p| p.iter().all(|v| v.is_finite())));
        }
    }
}

#[test]
fn the_longest_allowed_drive_is_generated() {
    let sim = Simulator::new(SimConfig {
        seed: 1,
        frames: atppnet::sim::MAX_FRAMES,
        scenario: Scenario::Highway,
        threads: 1,
        ..SimConfig::default()
    })
    .unwrap();
    let last = sim.frames() - 1;
    assert!(sim.scan(last).unwrap().len() > 60_000);
}
