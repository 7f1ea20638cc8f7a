//! Writing sequences: KITTI layout, exact byte counts, atomicity, and clean errors.

use std::fs;
use std::path::{Path, PathBuf};

use atppnet::sim::{write_sequence, write_sequence_with, Scenario, SimConfig, WriteOptions};

/// A fresh scratch directory per test (no tempfile crate: the tests remove it).
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atppnet-sim-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    fs::create_dir_all(&d).unwrap();
    d
}

fn cfg(seed: u64, frames: usize) -> SimConfig {
    SimConfig {
        seed,
        frames,
        scenario: Scenario::City,
        ..SimConfig::default()
    }
}

fn leftovers(parent: &Path) -> Vec<String> {
    fs::read_dir(parent)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect()
}

#[test]
fn writes_a_kitti_sequence_that_reads_back() {
    let root = scratch("layout");
    let dir = root.join("seq");
    let info = write_sequence(&dir, &cfg(4, 3)).unwrap();
    assert_eq!(info.points.len(), 3);
    for (k, &n) in info.points.iter().enumerate() {
        let bytes = fs::read(dir.join(format!("velodyne/{k:06}.bin"))).unwrap();
        assert_eq!(bytes.len() % 16, 0, "16-byte stride");
        assert_eq!(bytes.len() / 16, n);
        assert!(n > 50_000);
        let floats: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        for p in floats.chunks_exact(4) {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!(r > 0.5 && r < 120.5 && (0.0..1.0).contains(&p[3]), "{p:?}");
        }
    }
    assert_eq!(fs::read_dir(dir.join("velodyne")).unwrap().count(), 3);
    let poses = fs::read_to_string(dir.join("poses.txt")).unwrap();
    let rows: Vec<Vec<f64>> = poses
        .lines()
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 3);
    assert!(rows.iter().all(|r| r.len() == 12));
    assert_eq!(
        rows[0],
        vec![1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    );
    // Rotation rows stay orthonormal.
    for r in &rows {
        let n0 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        assert!((n0 - 1.0).abs() < 1e-6);
    }
    let times = fs::read_to_string(dir.join("times.txt")).unwrap();
    let t: Vec<f64> = times.lines().map(|l| l.trim().parse().unwrap()).collect();
    assert_eq!(t, vec![0.0, 0.1, 0.2]);
    assert!(fs::read_to_string(dir.join("calib.txt"))
        .unwrap()
        .starts_with("Tr:"));
    let meta: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("sim.json")).unwrap()).unwrap();
    assert_eq!(meta["seed"], 4);
    assert_eq!(meta["scenario"], "city");
    assert!(leftovers(&root).is_empty(), "{:?}", leftovers(&root));
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn same_config_writes_identical_files() {
    let root = scratch("same");
    let (a, b) = (root.join("a"), root.join("b"));
    write_sequence(&a, &cfg(9, 2)).unwrap();
    write_sequence(&b, &cfg(9, 2)).unwrap();
    for f in [
        "velodyne/000000.bin",
        "velodyne/000001.bin",
        "poses.txt",
        "sim.json",
    ] {
        assert_eq!(
            fs::read(a.join(f)).unwrap(),
            fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn unwritable_or_occupied_outputs_are_errors_not_panics() {
    let root = scratch("errors");
    // A regular file where a parent directory should be: no OS lets us create below it
    // (permission bits would not stop root, which CI runs as).
    let file = root.join("not-a-dir");
    fs::write(&file, b"x").unwrap();
    let err = write_sequence(&file.join("seq"), &cfg(1, 1)).unwrap_err();
    assert!(err.to_string().contains("not-a-dir"), "{err}");
    // The output path itself is a file.
    assert!(write_sequence(&file, &cfg(1, 1)).is_err());
    assert_eq!(fs::read(&file).unwrap(), b"x");
    // A non-empty directory is kept unless overwrite is asked for.
    let occupied = root.join("occupied");
    fs::create_dir(&occupied).unwrap();
    fs::write(occupied.join("keep.txt"), b"mine").unwrap();
    let err = write_sequence(&occupied, &cfg(1, 1)).unwrap_err();
    assert!(err.to_string().contains("not empty"), "{err}");
    assert_eq!(fs::read(occupied.join("keep.txt")).unwrap(), b"mine");
    // An invalid configuration fails before anything is created.
    assert!(write_sequence(&root.join("never"), &cfg(1, 0)).is_err());
    assert!(!root.join("never").exists());
    // No partial directories are left behind by any of the failures.
    assert!(leftovers(&root).is_empty(), "{:?}", leftovers(&root));
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn overwrite_replaces_and_an_empty_directory_is_filled() {
    let root = scratch("overwrite");
    let dir = root.join("seq");
    fs::create_dir(&dir).unwrap();
    write_sequence(&dir, &cfg(2, 2)).unwrap();
    fs::write(dir.join("stale.txt"), b"old").unwrap();
    let mut calls = Vec::new();
    let info = write_sequence_with(
        &dir,
        &cfg(3, 1),
        &WriteOptions { overwrite: true },
        |k, n| calls.push((k, n)),
    )
    .unwrap();
    assert_eq!(calls, vec![(1, 1)]);
    assert_eq!(info.points.len(), 1);
    assert!(!dir.join("stale.txt").exists());
    assert!(!dir.join("velodyne/000001.bin").exists());
    assert_eq!(
        fs::read_to_string(dir.join("poses.txt"))
            .unwrap()
            .lines()
            .count(),
        1
    );
    assert!(leftovers(&root).is_empty(), "{:?}", leftovers(&root));
    fs::remove_dir_all(&root).unwrap();
}
