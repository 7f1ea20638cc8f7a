//! Geometry sanity: the ground, known solids at known distances, and the range-image
//! layout under the reference projection.

use atppnet::sim::{
    cast_scan, LocalScene, Prim, Realism, Scenario, SensorModel, Shape, SimConfig, Simulator,
};

/// Noise is 2 cm (1 sigma); 10 sigma leaves no room for flakiness.
const TOL: f64 = 0.2;

fn range(p: &[f32; 4]) -> f64 {
    let [x, y, z, _] = p.map(f64::from);
    (x * x + y * y + z * z).sqrt()
}

fn azimuth_deg(p: &[f32; 4]) -> f64 {
    f64::from(p[1]).atan2(f64::from(p[0])).to_degrees()
}

/// The reference projection (ATPPNet's preprocessing), kept here for checks only:
/// `(row, column)` of a point.
fn project(p: &[f32; 4], m: &SensorModel) -> (i64, i64) {
    let r = range(p);
    let yaw = -f64::from(p[1]).atan2(f64::from(p[0]));
    let pitch = (f64::from(p[2]) / r).asin();
    let (up, down) = (m.fov_up_deg.to_radians(), m.fov_down_deg.to_radians());
    let fov = up.abs() + down.abs();
    let u = (0.5 * (yaw / std::f64::consts::PI + 1.0) * m.columns as f64).floor() as i64;
    let v = ((1.0 - (pitch + down.abs()) / fov) * m.beams as f64).floor() as i64;
    (v, u)
}

fn scene(prims: Vec<Prim>) -> LocalScene {
    LocalScene {
        prims,
        ground_z: Some(-1.73),
        terrain: None,
    }
}

/// The ideal model's ground (the realistic one is uneven on purpose: `sim_realism`).
#[test]
fn open_road_is_a_flat_ground_at_minus_mount_height() {
    let sim = Simulator::new(SimConfig {
        seed: 3,
        frames: 5,
        scenario: Scenario::Open,
        realism: Realism::Ideal,
        ..SimConfig::default()
    })
    .unwrap();
    let m = SensorModel::kitti();
    for frame in [0, 4] {
        let pts = sim.scan(frame).unwrap();
        // Downward beams reach the ground within 120 m below about -0.83 deg.
        let reaching = (0..m.beams)
            .filter(|&k| m.elevation(k) < 0.0 && 1.73 / (-m.elevation(k)).tan() < 120.0)
            .count();
        let expected = reaching * m.columns;
        assert!(
            pts.len() as f64 > 0.8 * expected as f64 && pts.len() <= expected,
            "{} points, {} rays reach the ground",
            pts.len(),
            expected
        );
        for p in &pts {
            assert!(
                (f64::from(p[2]) + 1.73).abs() < 0.05,
                "ground point at z = {}",
                p[2]
            );
            assert!(range(p) <= 120.0 + TOL);
            assert!((0.0..1.0).contains(&p[3]));
        }
    }
}

#[test]
fn a_box_at_a_known_distance_returns_that_range() {
    let m = SensorModel::kitti();
    // A 10 m wide, 5 m tall wall whose front face is at x = 20.
    let wall = Prim::new(
        Shape::Box {
            center: [21.0, 0.0],
            yaw: 0.0,
            half: [1.0, 5.0],
            z: [-1.73, 3.27],
        },
        0.5,
    );
    let pts = cast_scan(&m, &scene(vec![wall]), 9, 0, 2);
    let on_face: Vec<_> = pts
        .iter()
        .filter(|p| azimuth_deg(p).abs() < 10.0 && p[2] > -1.5)
        .collect();
    assert!(on_face.len() > 1000, "{} points on the wall", on_face.len());
    for p in &on_face {
        assert!((f64::from(p[0]) - 20.0).abs() < TOL, "x = {}", p[0]);
        assert!(p[1].abs() <= 5.0 + TOL as f32);
    }
    // Nothing is seen through the wall.
    assert!(pts.iter().all(|p| !(p[0] > 20.5 && p[1].abs() < 4.5)));
    // The centre column's horizontal beam: range 20 m.
    let centre = on_face
        .iter()
        .min_by(|a, b| (a[1].abs() + a[2].abs()).total_cmp(&(b[1].abs() + b[2].abs())))
        .unwrap();
    assert!((range(centre) - 20.0).abs() < TOL);
}

#[test]
fn a_rotated_box_is_hit_on_its_near_corner() {
    let m = SensorModel::kitti();
    // A 2x2 m box rotated 45 deg: its nearest corner points at the sensor at 10 m.
    let d = 10.0 + std::f64::consts::SQRT_2;
    let b = Prim::new(
        Shape::Box {
            center: [0.0, d],
            yaw: std::f64::consts::FRAC_PI_4,
            half: [1.0, 1.0],
            z: [-1.73, 1.0],
        },
        0.5,
    );
    let pts = cast_scan(&m, &scene(vec![b]), 1, 0, 1);
    let near = pts
        .iter()
        .filter(|p| p[1] > 5.0 && p[2] > -1.6)
        .map(|p| f64::from(p[0]).hypot(f64::from(p[1])))
        .fold(f64::INFINITY, f64::min);
    assert!(
        (near - 10.0).abs() < TOL,
        "nearest horizontal distance {near}"
    );
}

#[test]
fn cylinders_spheres_and_cones_return_their_surface() {
    let m = SensorModel::kitti();
    let pole = Prim::new(
        Shape::Cylinder {
            center: [15.0, 0.0],
            radius: 0.5,
            z: [-1.73, 6.0],
        },
        0.5,
    );
    let ball = Prim::new(
        Shape::Sphere {
            center: [0.0, -12.0, 0.0],
            radius: 1.5,
        },
        0.5,
    );
    let cone = Prim::new(
        Shape::Cone {
            center: [-10.0, 0.0],
            radius: 2.0,
            z: [-1.73, 2.27],
        },
        0.5,
    );
    let pts = cast_scan(&m, &scene(vec![pole, ball, cone]), 4, 0, 2);
    let near = |pred: &dyn Fn(&[f32; 4]) -> bool| -> Vec<[f32; 4]> {
        pts.iter()
            .filter(|p| pred(p) && p[2] > -1.6)
            .copied()
            .collect()
    };
    // The pole: every point on it is 0.5 m from its axis.
    let on_pole = near(&|p| p[0] > 10.0 && p[1].abs() < 1.0);
    assert!(on_pole.len() > 50);
    for p in &on_pole {
        let r = (f64::from(p[0]) - 15.0).hypot(f64::from(p[1]));
        assert!((r - 0.5).abs() < TOL, "pole radius {r}");
    }
    // The sphere: 1.5 m from its centre; the nearest point is 10.5 m away.
    let on_ball = near(&|p| p[1] < -8.0);
    assert!(on_ball.len() > 50);
    let mut nearest = f64::INFINITY;
    for p in &on_ball {
        let [x, y, z, _] = p.map(f64::from);
        let r = (x * x + (y + 12.0) * (y + 12.0) + z * z).sqrt();
        assert!((r - 1.5).abs() < TOL, "sphere radius {r}");
        nearest = nearest.min(range(p));
    }
    assert!((nearest - 10.5).abs() < TOL, "sphere nearest {nearest}");
    // The cone: radius shrinks linearly from 2 m at the ground to 0 at the apex.
    let on_cone = near(&|p| p[0] < -6.0);
    assert!(on_cone.len() > 50);
    for p in &on_cone {
        let [x, y, z, _] = p.map(f64::from);
        let r = (x + 10.0).hypot(y);
        let want = 2.0 * (2.27 - z) / 4.0;
        assert!(
            (r - want).abs() < TOL,
            "cone radius {r} at z {z}, want {want}"
        );
    }
}

/// One point per pixel holds on the ideal grid only: the realistic model's per-laser
/// azimuth offsets, phase and jitter move points across column borders on purpose.
#[test]
fn points_fill_distinct_pixels_of_the_reference_projection() {
    let m = SensorModel::kitti();
    let sim = Simulator::new(SimConfig {
        seed: 8,
        frames: 2,
        scenario: Scenario::City,
        realism: Realism::Ideal,
        ..SimConfig::default()
    })
    .unwrap();
    let pts = sim.scan(1).unwrap();
    let mut seen = vec![false; m.beams * m.columns];
    let mut prev = (-1i64, -1i64);
    for p in &pts {
        let (v, u) = project(p, &m);
        assert!((0..m.beams as i64).contains(&v) && (0..m.columns as i64).contains(&u));
        let i = v as usize * m.columns + u as usize;
        assert!(!seen[i], "two points in pixel ({v}, {u})");
        seen[i] = true;
        // Points come column by column, each column top-down.
        assert!((u, v) > (prev.1, prev.0), "order ({v},{u}) after {prev:?}");
        prev = (v, u);
    }
    // A street scene fills most of the image (the sky above the facades stays empty).
    let fill = pts.len() as f64 / seen.len() as f64;
    assert!(fill > 0.7 && fill < 0.995, "fill {fill}");
}

#[test]
fn the_sensor_sees_nothing_inside_a_solid_and_nothing_beyond_its_reach() {
    let m = SensorModel::kitti();
    // The sensor inside a box: the box is ignored, the ground still returns.
    let around = Prim::new(
        Shape::Box {
            center: [0.0, 0.0],
            yaw: 0.3,
            half: [1.0, 1.0],
            z: [-1.73, 1.0],
        },
        0.5,
    );
    let pts = cast_scan(&m, &scene(vec![around]), 2, 0, 1);
    assert!(pts.iter().all(|p| (p[2] + 1.73).abs() < 0.05));
    // A wall at 150 m is out of reach; no ground either.
    let far = Prim::new(
        Shape::Box {
            center: [151.0, 0.0],
            yaw: 0.0,
            half: [1.0, 50.0],
            z: [-10.0, 50.0],
        },
        0.9,
    );
    let none = LocalScene {
        prims: vec![far],
        ground_z: None,
        terrain: None,
    };
    assert!(cast_scan(&m, &none, 2, 0, 1).is_empty());
}
