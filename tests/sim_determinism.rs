//! The simulator is a pure function of its configuration.

use atppnet::sim::{Scenario, SimConfig, Simulator};

fn bits(points: &[[f32; 4]]) -> Vec<u32> {
    points.iter().flatten().map(|v| v.to_bits()).collect()
}

fn cfg(seed: u64, scenario: Scenario, threads: usize) -> SimConfig {
    SimConfig {
        seed,
        frames: 12,
        scenario,
        threads,
        ..SimConfig::default()
    }
}

#[test]
fn same_seed_same_bytes_for_any_thread_count() {
    for scenario in [Scenario::City, Scenario::Highway] {
        let a = Simulator::new(cfg(11, scenario, 1)).unwrap();
        let b = Simulator::new(cfg(11, scenario, 3)).unwrap();
        for frame in [0, 11] {
            let (pa, pb) = (a.scan(frame).unwrap(), b.scan(frame).unwrap());
            assert!(pa.len() > 50_000, "{scenario}: only {} points", pa.len());
            assert_eq!(bits(&pa), bits(&pb), "{scenario} frame {frame}");
            assert_eq!(a.pose(frame).unwrap(), b.pose(frame).unwrap());
        }
    }
}

#[test]
fn different_seed_different_scan() {
    let a = Simulator::new(cfg(1, Scenario::City, 0)).unwrap();
    let b = Simulator::new(cfg(2, Scenario::City, 0)).unwrap();
    assert_ne!(bits(&a.scan(3).unwrap()), bits(&b.scan(3).unwrap()));
    assert_ne!(a.pose(11).unwrap(), b.pose(11).unwrap());
}

#[test]
fn consecutive_frames_differ_and_the_car_moves() {
    let sim = Simulator::new(cfg(5, Scenario::City, 0)).unwrap();
    assert_ne!(bits(&sim.scan(0).unwrap()), bits(&sim.scan(1).unwrap()));
    let p0 = sim.pose(0).unwrap();
    let p11 = sim.pose(11).unwrap();
    // Frame 0 is the reference frame.
    assert_eq!(
        p0,
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0]
        ]
    );
    let moved = p11[0][3].hypot(p11[1][3]);
    assert!(
        moved > 1.0 && moved < 1.1 * 13.0 * 1.1,
        "moved {moved} m in 1.1 s"
    );
}

#[test]
fn out_of_range_frames_and_bad_configs_are_errors() {
    let sim = Simulator::new(cfg(5, Scenario::Open, 0)).unwrap();
    assert!(sim.scan(12).is_err());
    assert!(sim.pose(usize::MAX).is_err());
    let mut bad = cfg(5, Scenario::City, 0);
    bad.frames = 0;
    assert!(Simulator::new(bad.clone()).is_err());
    bad.frames = 10;
    bad.sensor.beams = 0;
    assert!(Simulator::new(bad.clone()).is_err());
    bad.sensor = atppnet::sim::SensorModel::kitti();
    bad.sensor.fov_up_deg = f64::NAN;
    assert!(Simulator::new(bad).is_err());
    assert!("tunnel".parse::<Scenario>().is_err());
    assert_eq!("Highway".parse::<Scenario>().unwrap(), Scenario::Highway);
}
