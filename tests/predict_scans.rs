//! `atppnet predict --scans` end to end on a simulated drive: the clouds it writes equal
//! re-projecting `predict --input` on the same windows (bit for bit: both run batch-1
//! forwards on the same adapter, and the thresholding and re-projection are the same
//! functions). Plus scene splitting of scan folders, which needs no GPU.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use atppnet::data::{masked_range, reproject, Sequence};
use atppnet::stream::{scene_breaks_from_gaps, ScanFolder, ScanWindow};
use atppnet::tensors::{write_f32, TensorFile};
use atppnet::Model;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "atppnet-predict-scans-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn atppnet(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "atppnet {args:?} failed: {stderr}");
    // Simulated KITTI scans fit the demo model's sensor: no misfit warning.
    assert!(!stderr.contains("warning"), "atppnet {args:?}: {stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn read_bin(path: &Path) -> Vec<[f32; 3]> {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(b.len() % 16, 0, "{}", path.display());
    b.chunks_exact(16)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes(c[4 * i..4 * i + 4].try_into().unwrap());
            assert_eq!(f(3), 0.0, "intensity is 0");
            [f(0), f(1), f(2)]
        })
        .collect()
}

#[test]
fn scans_to_clouds_equal_reprojected_predict_input() {
    let dir = tmp("drive");
    let (sim, out) = (dir.join("sim"), dir.join("out"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    atppnet(&[
        "simulate",
        "--out",
        &s(&sim),
        "--frames",
        "6",
        "--seed",
        "3",
        "-q",
    ]);
    let js = atppnet(&["predict", "--scans", &s(&sim), "--out", &s(&out), "--json"]);
    let v: serde_json::Value = serde_json::from_str(js.trim()).unwrap();
    let model = Model::load(&atppnet::demo::default_weights().unwrap()).unwrap();
    let (m, n) = (model.n_past(), model.n_future());
    let sensor = model.sensor().clone();
    let (h, w) = (sensor.height, sensor.width);
    assert_eq!(v["summary"]["windows"], 6 - m + 1);
    assert_eq!(v["summary"]["clouds"], (6 - m + 1) * n);
    for stage in ["projection_ms", "encoder_ms", "recurrent_ms", "readback_ms"] {
        assert!(
            v["summary"]["cost"]["stages"][stage].as_f64().unwrap() > 0.0,
            "{stage}"
        );
    }

    // The same windows through `predict --input`, then thresholded and re-projected.
    let seq = Sequence::open(&sim).unwrap();
    let c = model.arch().in_channels;
    let hw = h * w;
    let frames: Vec<Vec<f32>> = (0..seq.len())
        .map(|i| seq.frame(i, &sensor).unwrap().channels[..c * hw].to_vec())
        .collect();
    // Both windows' folders hold N clouds named by the future scans' indices.
    for last in [m - 1, 5] {
        for k in 1..=n {
            assert!(out.join(format!("{last:06}/{:06}.bin", last + k)).is_file());
        }
    }
    // The last window (its newest scan went into a reused ring slot) against
    // `predict --input`.
    let last = 5;
    let past = frames[last + 1 - m..=last].concat();
    let (inp, res) = (
        dir.join(format!("in{last}.st")),
        dir.join(format!("out{last}.st")),
    );
    write_f32(&inp, &[("past", &[1, m, c, h, w], &past)], &HashMap::new()).unwrap();
    atppnet(&["predict", "--input", &s(&inp), "--output", &s(&res)]);
    let f = TensorFile::read(&res).unwrap();
    let (rv, ml) = (
        f.f32("rv").unwrap().data,
        f.f32("mask_logits").unwrap().data,
    );
    for k in 1..=n {
        let o = (k - 1) * hw;
        let masked = masked_range(&rv[o..o + hw], &ml[o..o + hw], sensor.mask_threshold);
        let want = reproject(&masked, h, w, &sensor);
        let path = out.join(format!("{last:06}/{:06}.bin", last + k));
        assert_eq!(read_bin(&path), want, "{}", path.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn touch_all(dir: &Path, names: &[String]) -> Vec<PathBuf> {
    names
        .iter()
        .map(|n| {
            let p = dir.join(n);
            std::fs::write(&p, [0u8; 20]).unwrap();
            p
        })
        .collect()
}

#[test]
fn nuscenes_folders_split_at_time_gaps_and_scene_lists() {
    let dir = tmp("nus");
    // Two scenes at 20 Hz with a 2 s gap; one dropped sweep (100 ms) inside scene 0 is
    // not a boundary (3 sweeps = 150 ms is the limit).
    let mut t: Vec<u64> = (0..6).map(|i| 1_000_000 + i * 50_000).collect();
    t[5] += 50_000;
    t.extend((0..4).map(|i| 3_000_000 + i * 50_000));
    let names: Vec<String> = t
        .iter()
        .map(|us| format!("n008-2018-08-01__LIDAR_TOP__{us}.pcd.bin"))
        .collect();
    touch_all(&dir, &names);
    let f = ScanFolder::open(&dir).unwrap();
    assert_eq!(f.scenes, vec![0, 0, 0, 0, 0, 0, 1, 1, 1, 1]);
    let ws = f.windows(3);
    assert_eq!(ws.len(), 4 + 2);
    assert!(ws.iter().all(|w| f.scenes[w.first] == f.scenes[w.last]));
    assert_eq!(ws[4], ScanWindow { first: 6, last: 8 });

    // A scene list overrides the gaps: bare names in sorted order...
    let list = dir.join("scenes.txt");
    let mut text = String::from("# scene per scan\n");
    for i in 0..10 {
        text += if i < 3 {
            "scene-0061\n"
        } else {
            "scene-0103\n"
        };
    }
    std::fs::write(&list, text).unwrap();
    let f2 = ScanFolder::open(&dir)
        .unwrap()
        .with_scene_list(&list)
        .unwrap();
    assert_eq!(f2.scenes, vec![0, 0, 0, 1, 1, 1, 1, 1, 1, 1]);
    assert_eq!(f2.windows(3).len(), 1 + 5);
    // ...or `file scene` pairs in any order; a missing scan is an error naming it.
    let pairs: String = names[1..]
        .iter()
        .rev()
        .map(|n| format!("{n} scene-1\n"))
        .collect();
    std::fs::write(&list, pairs).unwrap();
    let e = ScanFolder::open(&dir)
        .unwrap()
        .with_scene_list(&list)
        .unwrap_err();
    assert!(e.to_string().contains(&names[0]), "{e}");
    assert_eq!(
        scene_breaks_from_gaps(&[0, 10, 5, 15], 10),
        vec![0, 0, 1, 1]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn predict_scans_errors_are_clear() {
    let dir = tmp("errors");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    // Too few scans for one window.
    touch_all(&dir, &["000000.bin".into(), "000001.bin".into()]);
    let out = Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .args(["predict", "--scans", &s(&dir), "--out", &s(&dir.join("o"))])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("too few for one window"),
        "{err}"
    );
    assert!(!dir.join("o").exists(), "nothing written");
    // --scans without --out, and an unknown format.
    let out = Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .args(["predict", "--scans", &s(&dir)])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let out = Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .args([
            "predict",
            "--scans",
            &s(&dir),
            "--out",
            "x",
            "--format",
            "xyz",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("expected bin or ply"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
