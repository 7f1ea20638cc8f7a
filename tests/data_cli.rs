//! The `preprocess` and `eval` subcommands end to end, on the committed fixtures and on
//! small generated sequences. Expected numbers come from the numpy reference fixture.

use std::path::{Path, PathBuf};
use std::process::Command;

use atppnet::data::read_npy_f32;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atppnet-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn atppnet(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A moving-sensor sequence of `n` scans, each a rotated and shifted copy of the fixture.
fn write_sequence(dir: &Path, n: usize) {
    let scan = atppnet::data::read_kitti_bin(&fixture("scan_kitti.bin")).unwrap();
    let vel = dir.join("velodyne");
    std::fs::create_dir_all(&vel).unwrap();
    for i in 0..n {
        let (s, c) = (0.05 * i as f32).sin_cos();
        let pts: Vec<[f32; 3]> = scan
            .points
            .iter()
            .map(|p| {
                [
                    c * p[0] - s * p[1] - 0.3 * i as f32,
                    s * p[0] + c * p[1],
                    p[2],
                ]
            })
            .collect();
        let inten: Vec<f32> = scan.points.iter().map(|p| p[3]).collect();
        atppnet::cloud::write_kitti_bin(&vel.join(format!("{i:06}.bin")), &pts, Some(&inten))
            .unwrap();
    }
}

#[test]
fn preprocess_writes_the_reference_layout() {
    let dir = tmp("pre");
    let scans = dir.join("scans");
    std::fs::create_dir_all(&scans).unwrap();
    // Sorted input order decides the numbering: b.bin -> 000001.
    std::fs::copy(fixture("scan_kitti.bin"), scans.join("b.bin")).unwrap();
    std::fs::write(scans.join("a.bin"), []).unwrap();
    let out = dir.join("out");
    let args = [
        "atppnet",
        "preprocess",
        "--scans",
        scans.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--sensor",
        "kitti",
        "--height",
        "16",
        "--width",
        "128",
    ];
    atppnet::cli::run(args).unwrap();
    let r = read_npy_f32(&out.join("range/000001.npy")).unwrap();
    let want = read_npy_f32(&fixture("kitti_16x128_range.npy")).unwrap();
    assert_eq!(r.shape, [16, 128]);
    let same = r
        .data
        .iter()
        .zip(&want.data)
        .filter(|(a, b)| a.to_bits() == b.to_bits())
        .count();
    assert!(same as f64 >= 0.999 * want.data.len() as f64);
    assert_eq!(
        read_npy_f32(&out.join("xyz/000001.npy")).unwrap().shape,
        [16, 128, 4]
    );
    let inten = read_npy_f32(&out.join("intensity/000001.npy")).unwrap();
    assert_eq!(
        inten.data,
        read_npy_f32(&fixture("kitti_16x128_intensity.npy"))
            .unwrap()
            .data
    );
    // The empty scan is an all-empty image.
    assert!(read_npy_f32(&out.join("range/000000.npy"))
        .unwrap()
        .data
        .iter()
        .all(|&v| v == -1.0));

    // A truncated scan stops the run with its name and leaves no partial output.
    std::fs::write(scans.join("c.bin"), [0u8; 10]).unwrap();
    let out2 = dir.join("out2");
    let args2 = [
        "atppnet",
        "preprocess",
        "--scans",
        scans.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
        "--sensor",
        "kitti",
        "--height",
        "16",
        "--width",
        "128",
    ];
    let e = atppnet::cli::run(args2).unwrap_err();
    assert!(e.to_string().contains("c.bin"), "{e}");
    // Nothing appears under --out: the images are built aside and moved in at the end.
    assert!(!out2.exists(), "a failed run left a partial output");
    // --sensor is required (it picks the format).
    let args3 = [
        "atppnet",
        "preprocess",
        "--scans",
        scans.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ];
    assert!(atppnet::cli::run(args3).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn eval_files_json_matches_the_numpy_reference() {
    let f = fixture("metrics_16x64.safetensors");
    let f = f.to_str().unwrap();
    let (ok, out, err) = atppnet(&["eval", "--data", f, "--predictions", f, "--json"]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["steps"], 3);
    assert_eq!(j["samples"], 2);
    for key in [
        "chamfer_distance",
        "range_l1",
        "chamfer_std",
        "chamfer_quartiles",
        "mean_chamfer_distance",
        "range_l1_mean",
        "mask_bce",
    ] {
        assert!(!j[key].is_null(), "missing {key}");
    }
    // numpy/scipy reference (make_metric_fixtures.py): CD [B=2, N=3].
    let bytes = std::fs::read(f).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let cd: Vec<f64> = st
        .tensor("expected_chamfer")
        .unwrap()
        .data()
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    for s in 0..3 {
        let want = (cd[s] + cd[3 + s]) / 2.0;
        let got = j["chamfer_distance"][s].as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-6 * want,
            "step {s}: {got} vs {want}"
        );
        assert_eq!(j["chamfer_quartiles"][s].as_array().unwrap().len(), 3);
    }
    // The table is the default.
    let (ok, out, _) = atppnet(&[
        "eval",
        "--data",
        f,
        "--predictions",
        f,
        "--cd-samples",
        "200",
        "--seed",
        "3",
    ]);
    assert!(
        ok && out.contains("sampled, 200 points") && out.contains("mean"),
        "{out}"
    );
}

#[test]
fn eval_errors_are_clear() {
    let f = fixture("metrics_16x64.safetensors");
    let scan = fixture("scan_kitti.bin");
    let (ok, _, err) = atppnet(&[
        "eval",
        "--data",
        scan.to_str().unwrap(),
        "--predictions",
        f.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("scan_kitti.bin"), "{err}");
    let (ok, _, err) = atppnet(&[
        "eval",
        "--data",
        f.to_str().unwrap(),
        "--weights",
        f.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("error:"), "{err}");
    let (ok, _, err) = atppnet(&[
        "eval",
        "--data",
        f.to_str().unwrap(),
        "--baseline",
        "last-frame",
    ]);
    assert!(
        !ok && err.contains("past"),
        "a data file without `past`: {err}"
    );
}

#[test]
fn eval_sequence_raw_and_processed_agree() {
    let dir = tmp("seq");
    write_sequence(&dir, 7);
    let geo = ["--height", "16", "--width", "128", "--sensor", "kitti"];
    let save = dir.join("save");
    let mut args = vec![
        "eval",
        "--sequence",
        dir.to_str().unwrap(),
        "--baseline",
        "last-frame",
        "--steps",
        "2",
        "--json",
        "--save",
        save.to_str().unwrap(),
    ];
    args.extend(geo);
    let (ok, raw, err) = atppnet(&args);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&raw).unwrap();
    assert_eq!(j["samples"], 4, "7 frames, 2 past + 2 future");
    assert_eq!(j["steps"], 2);
    // The further ahead, the worse a no-motion prediction gets.
    let c = &j["chamfer_distance"];
    assert!(c[1].as_f64().unwrap() > c[0].as_f64().unwrap(), "{c}");
    // The reference's layout: the last sample (3) is predicted from frame 3 + M - 1 = 4,
    // steps numbered from 1; the sequence is named after its folder.
    let name = dir.file_name().unwrap().to_str().unwrap();
    let clouds = save.join("point_clouds").join(name);
    for rel in [
        "gt/000005.ply",
        "gt/000006.ply",
        "pred/000004/000005.ply",
        "pred/000004/000006.ply",
        "pred/000001/000002.ply",
    ] {
        assert!(clouds.join(rel).exists(), "{rel}");
    }
    assert!(
        !clouds.join("pred/000004/000004.ply").exists(),
        "steps start at 1"
    );
    assert!(save.join("range").join(name).join("000004.png").exists());
    let ply = std::fs::read(clouds.join("gt/000002.ply")).unwrap();
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0\n"));

    // Preprocess the same scans, then evaluate the processed layout: same numbers.
    let processed = dir.join("processed");
    let mut pre = vec![
        "atppnet",
        "preprocess",
        "--scans",
        dir.to_str().unwrap(),
        "--out",
        processed.to_str().unwrap(),
    ];
    pre.extend(geo);
    atppnet::cli::run(pre).unwrap();
    std::fs::remove_dir_all(dir.join("velodyne")).unwrap();
    let mut args = vec![
        "eval",
        "--sequence",
        dir.to_str().unwrap(),
        "--baseline",
        "last-frame",
        "--steps",
        "2",
        "--json",
    ];
    args.extend(geo);
    let (ok, processed_out, err) = atppnet(&args);
    assert!(ok, "{err}");
    let k: serde_json::Value = serde_json::from_str(&processed_out).unwrap();
    assert_eq!(j["chamfer_distance"], k["chamfer_distance"]);
    assert_eq!(j["range_l1"], k["range_l1"]);
    std::fs::remove_dir_all(&dir).unwrap();
}
