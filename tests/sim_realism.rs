//! The realistic model (`Realism::Real`, the default) against the ideal one: the same
//! seed gives the same bytes, each revolution starts at another azimuth phase, every
//! laser has its own elevation, the ground is not a plane and the car rides it. Small
//! sensors keep the debug build fast; the properties do not depend on the resolution.

use std::f64::consts::PI;

use atppnet::sim::{Firing, Realism, Scenario, SensorModel, SimConfig, Simulator};

fn sensor() -> SensorModel {
    SensorModel {
        beams: 16,
        columns: 512,
        ..SensorModel::kitti()
    }
}

fn sim(realism: Realism, scenario: Scenario, frames: usize) -> Simulator {
    Simulator::new(SimConfig {
        seed: 4242,
        frames,
        scenario,
        sensor: sensor(),
        threads: 2,
        realism,
    })
    .unwrap()
}

fn bits(points: &[[f32; 4]]) -> Vec<u32> {
    points.iter().flatten().map(|v| v.to_bits()).collect()
}

/// Elevation of a point's ray (noise is along the ray, so this is the laser's).
fn elevation(p: &[f32; 4]) -> f64 {
    let [x, y, z, _] = p.map(f64::from);
    z.atan2(x.hypot(y))
}

/// Where a point's azimuth falls inside its column, in columns from the column centre
/// of the reference projection, -0.5 .. 0.5.
fn in_column(p: &[f32; 4], columns: usize) -> f64 {
    let az = f64::from(p[1]).atan2(f64::from(p[0]));
    let u = 0.5 * (1.0 - az / PI) * columns as f64 - 0.5;
    u - u.round()
}

/// Circular mean of in-column positions (period 1 column).
fn mean_phase(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut c) = (0.0, 0.0);
    for x in v {
        s += (2.0 * PI * x).sin();
        c += (2.0 * PI * x).cos();
    }
    s.atan2(c) / (2.0 * PI)
}

#[test]
fn the_realistic_model_is_deterministic_per_seed() {
    let a = sim(Realism::Real, Scenario::City, 4);
    let b = Simulator::new(SimConfig {
        threads: 1,
        ..a.config().clone()
    })
    .unwrap();
    for f in [0, 3] {
        assert_eq!(bits(&a.scan(f).unwrap()), bits(&b.scan(f).unwrap()));
        assert_eq!(a.pose(f).unwrap(), b.pose(f).unwrap());
    }
    // Same street, same road, another sensor model: different scans.
    let ideal = sim(Realism::Ideal, Scenario::City, 4);
    assert_ne!(bits(&a.scan(2).unwrap()), bits(&ideal.scan(2).unwrap()));
}

#[test]
fn every_revolution_starts_at_another_phase() {
    let m = sensor();
    let real = sim(Realism::Real, Scenario::Open, 6);
    let ideal = sim(Realism::Ideal, Scenario::Open, 6);
    // Laser 15 (the bottom one; group 15 % 4 = 3): its points' place inside the column,
    // in the level frame (the car pitches and rolls; a tilted laser's points turn off
    // its firing azimuth by up to tilt x tan(elevation) in the sensor's own frame).
    let laser = |s: &Simulator, f: usize| {
        let firing = s.firing(f).unwrap();
        let (f_el, r) = (firing.elevation[15], firing.tilt_matrix());
        let pts = s.scan(f).unwrap();
        let own: Vec<f64> = pts
            .iter()
            .filter(|p| (elevation(p) - f_el).abs() < 1e-4)
            .map(|p| {
                let v = [0, 1, 2].map(|i| f64::from(p[i]));
                let l =
                    [0, 1, 2].map(|i| (r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2]) as f32);
                in_column(&[l[0], l[1], l[2], 0.0], m.columns)
            })
            .collect();
        assert!(own.len() > m.columns / 2, "frame {f}: {} points", own.len());
        own
    };
    let phases: Vec<f64> = (0..6)
        .map(|f| mean_phase(laser(&real, f).into_iter()))
        .collect();
    for w in phases.windows(2) {
        let d = (w[1] - w[0]).rem_euclid(1.0);
        // The phase steps by the golden ratio's fraction of a column (0.618, i.e. 0.382
        // the other way): never less than 0.1 column between consecutive scans.
        assert!(d.min(1.0 - d) > 0.1, "phases {phases:?}");
    }
    // Jitter spreads the firings by at most 0.05 column around the scan's phase; the
    // mean of ~500 uniform jitters (std 0.029 / sqrt(500) = 0.0013) is within 0.01 of it.
    for f in [0, 5] {
        let p0 = phases[f];
        for x in laser(&real, f) {
            let d = (x - p0).rem_euclid(1.0);
            assert!(d.min(1.0 - d) < 0.05 + 0.01, "frame {f}: {x} vs {p0}");
        }
    }
    // The ideal grid fires at the column centres, every scan.
    for f in [0, 5] {
        assert!(laser(&ideal, f).iter().all(|x| x.abs() < 1e-3));
    }
}

#[test]
fn every_laser_has_its_own_elevation_and_stays_in_its_row() {
    let m = sensor();
    let real = Firing::calibrated(&m, 1, 0);
    let ideal = Firing::ideal(&m);
    let row = (m.fov_up_deg - m.fov_down_deg).to_radians() / m.beams as f64;
    let offsets: Vec<f64> = (0..m.beams)
        .map(|k| (real.elevation[k] - ideal.elevation[k]) / row)
        .collect();
    // Within a quarter row of the bin centre (the reference projection keeps laser k in
    // row k), not all alike, and the table is the unit's: the same for every drive.
    assert!(offsets.iter().all(|o| o.abs() <= 0.25), "{offsets:?}");
    let spread = offsets.iter().cloned().fold(f64::MIN, f64::max)
        - offsets.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 0.2, "{offsets:?}");
    assert_eq!(Firing::calibrated(&m, 2, 7).elevation, real.elevation);
    // Four azimuth groups about 2 columns apart.
    assert_eq!(real.groups().len(), 4);
    // The scan's points carry those elevations: every laser's distinct value shows up.
    let s = sim(Realism::Real, Scenario::Open, 1);
    let pts = s.scan(0).unwrap();
    let table = s.firing(0).unwrap().elevation;
    for (k, e) in table.iter().enumerate().filter(|(_, e)| **e < -0.02) {
        let n = pts
            .iter()
            .filter(|p| (elevation(p) - e).abs() < 1e-5)
            .count();
        assert!(n > m.columns / 2, "laser {k}: {n} points at its elevation");
    }
}

/// RMS distance of the ground points within 30 m from their least-squares plane.
fn plane_residual(points: &[[f32; 4]]) -> f64 {
    let near: Vec<[f64; 3]> = points
        .iter()
        .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
        .filter(|p| p[0].hypot(p[1]) < 30.0)
        .collect();
    // Normal equations of z = a + b x + c y.
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for p in &near {
        let r = [1.0, p[0], p[1]];
        for i in 0..3 {
            for j in 0..3 {
                ata[i][j] += r[i] * r[j];
            }
            atb[i] += r[i] * p[2];
        }
    }
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(ata);
    let coef: Vec<f64> = (0..3)
        .map(|c| {
            let mut m = ata;
            for (r, row) in m.iter_mut().enumerate() {
                row[c] = atb[r];
            }
            det(m) / d
        })
        .collect();
    let ss: f64 = near
        .iter()
        .map(|p| (p[2] - coef[0] - coef[1] * p[0] - coef[2] * p[1]).powi(2))
        .sum();
    (ss / near.len() as f64).sqrt()
}

#[test]
fn the_road_is_not_a_plane_and_the_car_rides_it() {
    let real = sim(Realism::Real, Scenario::Open, 150);
    let ideal = sim(Realism::Ideal, Scenario::Open, 150);
    let (r, i) = (
        plane_residual(&real.scan(0).unwrap()),
        plane_residual(&ideal.scan(0).unwrap()),
    );
    // The ideal ground is the plane (2 cm range noise projects to a few mm in z); the
    // real one has undulations of 2-5 cm and roughness of 0.4-1.2 cm per wave.
    assert!(i < 0.006, "ideal ground is {i} m off a plane");
    assert!(r > 0.015, "real ground is only {r} m off a plane");
    // The car follows the grade: the pose's z changes over a 15 s drive, and the ideal
    // car stays at the height it started.
    let dz = (0..150)
        .map(|f| real.pose(f).unwrap()[2][3].abs())
        .fold(0.0, f64::max);
    assert!(dz > 0.05, "real drive climbs only {dz} m");
    assert!((0..150).all(|f| ideal.pose(f).unwrap()[2][3] == 0.0));
    // And tilts with it: pitch or roll against frame 0 (a rotation that is not a pure
    // yaw) of more than 0.05 deg somewhere, never more than 3 deg (a gentle road).
    let tilt = |p: [[f64; 4]; 3]| p[2][0].hypot(p[2][1]).asin().to_degrees();
    let most = (0..150)
        .map(|f| tilt(real.pose(f).unwrap()))
        .fold(0.0, f64::max);
    assert!(most > 0.05 && most < 3.0, "tilt {most} deg");
    assert!((0..150).all(|f| tilt(ideal.pose(f).unwrap()) == 0.0));
}

#[test]
fn solids_stand_on_the_uneven_ground() {
    // A city scan of the realistic model: no ray passes under a facade or a curb, so
    // nothing is seen below the ground by more than the noise (uneven ground included).
    // The terrain is given in the level frame, the points in the tilted sensor's.
    let real = sim(Realism::Real, Scenario::City, 1);
    let scene = real.scene(0).unwrap();
    let t = scene.terrain.clone().expect("the real model has a terrain");
    let r = real.firing(0).unwrap().tilt_matrix();
    let mut hint = t.centre_index;
    for p in real.scan(0).unwrap() {
        let s = [0, 1, 2].map(|i| f64::from(p[i]));
        let l = [0, 1, 2].map(|i| r[i][0] * s[0] + r[i][1] * s[1] + r[i][2] * s[2]);
        let g = t.height(l[0], l[1], &mut hint);
        assert!(l[2] > g - 0.12, "point {l:?} is below the ground {g}");
    }
}
