//! Projection, re-projection and readers against the numpy reference
//! (tools/reference/metrics_ref.py, fixtures written by make_metric_fixtures.py).
//!
//! Agreement criterion: at least 99.9% of pixels bit-identical (range, xyz, intensity).
//! Why not 100%: numpy's float32 arctan2/arcsin may come from a different libm (or
//! SIMD implementation) than Rust's, and a 1-ulp angle difference moves a point across a
//! pixel edge when it lies within ~1e-4 px of it. Exact depth ties cannot differ: both
//! sides let the later of two equal-depth points win (the numpy reference uses a stable
//! sort; the authors' unstable argsort may pick either, which no port can reproduce).

use std::path::{Path, PathBuf};

use atppnet::data::{
    project, read_kitti_bin, read_npy_f32, read_nuscenes_bin, read_scan, write_npy_f32, ScanFormat,
    Sequence,
};
use atppnet::{Error, SensorConfig};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn cfg(h: usize, w: usize, kitti: bool) -> SensorConfig {
    let mut c = if kitti {
        SensorConfig::kitti()
    } else {
        SensorConfig::nuscenes()
    };
    c.height = h;
    c.width = w;
    c
}

fn agreement(got: &[f32], want: &[f32], what: &str) -> f64 {
    assert_eq!(got.len(), want.len(), "{what}: sizes");
    let same = got
        .iter()
        .zip(want)
        .filter(|(a, b)| a.to_bits() == b.to_bits())
        .count();
    let frac = same as f64 / got.len() as f64;
    eprintln!(
        "{what}: {same}/{} identical ({:.4}%)",
        got.len(),
        100.0 * frac
    );
    frac
}

#[test]
fn kitti_projection_matches_numpy() {
    let scan = read_kitti_bin(&fixture("scan_kitti.bin")).unwrap();
    assert_eq!(scan.non_finite(), 3);
    let img = project(&scan.points, &cfg(16, 128, true));
    let range = read_npy_f32(&fixture("kitti_16x128_range.npy")).unwrap();
    assert_eq!(range.shape, [16, 128]);
    let xyz = read_npy_f32(&fixture("kitti_16x128_xyz.npy")).unwrap();
    assert_eq!(xyz.shape, [16, 128, 4]);
    let inten = read_npy_f32(&fixture("kitti_16x128_intensity.npy")).unwrap();
    assert!(agreement(&img.range, &range.data, "kitti 16x128 range") >= 0.999);
    assert!(agreement(&img.xyz, &xyz.data, "kitti 16x128 xyz") >= 0.999);
    // Intensity also checks which of two equal-depth duplicates won (the later one).
    assert!(agreement(&img.intensity, &inten.data, "kitti 16x128 intensity") >= 0.999);
    let r2 = read_npy_f32(&fixture("kitti_32x256_range.npy")).unwrap();
    let img2 = project(&scan.points, &cfg(32, 256, true));
    assert!(agreement(&img2.range, &r2.data, "kitti 32x256 range") >= 0.999);
}

#[test]
fn nuscenes_projection_matches_numpy() {
    let scan = read_nuscenes_bin(&fixture("scan_nuscenes.pcd.bin")).unwrap();
    assert_eq!(scan.len(), 2500);
    // The format's own rule (the reference's x/y swap, float64) against numpy's.
    let img = ScanFormat::NuScenes.project(&scan.points, &cfg(16, 128, false));
    let range = read_npy_f32(&fixture("nuscenes_16x128_range.npy")).unwrap();
    let xyz = read_npy_f32(&fixture("nuscenes_16x128_xyz.npy")).unwrap();
    assert!(agreement(&img.range, &range.data, "nuscenes range") >= 0.999);
    assert!(agreement(&img.xyz, &xyz.data, "nuscenes xyz") >= 0.999);
}

#[test]
fn projection_rules() {
    let c = cfg(8, 16, true);
    // Beyond/at max range, at the origin and non-finite points are dropped.
    let pts = [
        [85.0f32, 0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0, 1.0],
        [f32::NAN, 0.0, 0.0, 1.0],
        [10.0, 0.0, -1.0, 0.25],
        [20.0, 0.0, -2.0, 0.5],  // same pixel, farther: loses
        [10.0, 0.0, -1.0, 0.75], // exact tie with the first: the later wins
    ];
    let img = project(&pts, &c);
    assert_eq!(img.valid_pixels(), 1);
    let p = img.range.iter().position(|&r| r != -1.0).unwrap();
    assert!((img.range[p] - 101f32.sqrt()).abs() < 1e-6);
    assert_eq!(img.intensity[p], 0.75);
    assert_eq!(&img.xyz[4 * p..4 * p + 4], &[10.0, 0.0, -1.0, 1.0]);
    // An empty scan is an empty image, not an error.
    let e = project(&[], &c);
    assert_eq!(e.valid_pixels(), 0);
    assert!(e.range.iter().all(|&r| r == -1.0) && e.xyz.iter().all(|&v| v == -1.0));
}

#[test]
fn reader_errors_name_the_file() {
    let dir = std::env::temp_dir().join(format!("atppnet-data-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.bin");
    std::fs::write(&bad, [0u8; 18]).unwrap();
    let e = read_kitti_bin(&bad).unwrap_err();
    assert!(matches!(e, Error::Format { .. }), "{e}");
    assert!(
        e.to_string().contains("bad.bin") && e.to_string().contains("18 bytes"),
        "{e}"
    );
    // 20 bytes is one nuScenes point but not a whole number of KITTI points.
    std::fs::write(&bad, [0u8; 20]).unwrap();
    assert!(read_kitti_bin(&bad).is_err());
    assert_eq!(read_scan(&bad, ScanFormat::NuScenes).unwrap().len(), 1);
    let empty = dir.join("empty.bin");
    std::fs::write(&empty, []).unwrap();
    assert!(read_kitti_bin(&empty).unwrap().is_empty());
    let e = read_kitti_bin(&dir.join("missing.bin")).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("missing.bin"),
        "{e}"
    );
    let e = read_npy_f32(&bad).unwrap_err();
    assert!(e.to_string().contains("bad.bin"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn npy_round_trip_and_no_partial_files() {
    let dir = std::env::temp_dir().join(format!("atppnet-npy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("a.npy");
    let data: Vec<f32> = (0..24).map(|i| i as f32 * 0.5 - 3.0).collect();
    write_npy_f32(&p, &[2, 3, 4], &data).unwrap();
    let back = read_npy_f32(&p).unwrap();
    assert_eq!(back.shape, [2, 3, 4]);
    assert_eq!(back.data, data);
    // A shape mismatch is refused before anything is written.
    assert!(write_npy_f32(&dir.join("b.npy"), &[5], &data).is_err());
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sequence_of_processed_frames() {
    let dir = std::env::temp_dir().join(format!("atppnet-seq-{}", std::process::id()));
    let proc_dir = dir.join("processed");
    for sub in ["range", "xyz"] {
        std::fs::create_dir_all(proc_dir.join(sub)).unwrap();
    }
    let range = read_npy_f32(&fixture("kitti_16x128_range.npy")).unwrap();
    let xyz = read_npy_f32(&fixture("kitti_16x128_xyz.npy")).unwrap();
    for i in 0..4 {
        write_npy_f32(
            &proc_dir.join(format!("range/{i:06}.npy")),
            &range.shape,
            &range.data,
        )
        .unwrap();
        write_npy_f32(
            &proc_dir.join(format!("xyz/{i:06}.npy")),
            &xyz.shape,
            &xyz.data,
        )
        .unwrap();
    }
    let seq = Sequence::open(&dir).unwrap();
    assert_eq!(seq.len(), 4);
    assert_eq!(seq.windows(2, 2).len(), 1);
    let f = seq.frame(0, &cfg(16, 128, true)).unwrap();
    assert_eq!(&f.channels[..2048], &range.data[..]);
    assert_eq!(f.channels[2048 + 5], xyz.data[5 * 4]);
    // A frame of the wrong size names the file.
    let e = seq.frame(1, &cfg(32, 128, true)).unwrap_err();
    assert!(e.to_string().contains("000001.npy"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
