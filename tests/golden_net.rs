//! Whole-network goldens from our PyTorch reference (tools/reference, checked against
//! the authors' own golden): every configuration the engine must support.
//!
//! Tolerances (issue #2): rv max abs <= 0.05 m and mean abs <= 2e-3 m, mask logits max
//! abs <= 0.02, mask decisions differ on <= 0.1% of pixels. fp32 reorderings alone give
//! ~0.005 m and ~0.0006 (fp64 vs fp32 floors per case are in the io metadata); the
//! ablations in tests/golden/ABLATIONS.md show any broken rule moves rv by > 30 m.

mod common;

use std::path::Path;

use atppnet::{Session, SessionOptions, Tuning};

fn run_case(name: &str) {
    let (model, io) = common::golden_case(name);
    let past = io.f32("past").unwrap();
    let s = &past.shape;
    let mut sess = Session::with_channels(common::ctx(), &model, s[0], s[2], s[3], s[4]).unwrap();
    let pred = sess.predict(&past.data).unwrap();
    let rv = io.f32("rv").unwrap();
    let ml = io.f32("mask_logits").unwrap();
    assert_eq!(pred.shape().to_vec(), rv.shape, "{name}: output shape");
    let d_rv = common::diff(&pred.rv, &rv.data);
    let d_m = common::diff(&pred.mask_logits, &ml.data);
    let flips = common::mask_flips(&pred.mask_logits, &ml.data);
    eprintln!("{name}: rv {d_rv:?} mask {d_m:?} flips {flips:.5}");
    assert!(d_rv.max_abs <= 0.05, "{name}: rv max abs {}", d_rv.max_abs);
    assert!(
        d_rv.mean_abs <= 2e-3,
        "{name}: rv mean abs {}",
        d_rv.mean_abs
    );
    assert!(d_m.max_abs <= 0.02, "{name}: mask max abs {}", d_m.max_abs);
    assert!(flips <= 1e-3, "{name}: mask decision flips {flips}");
}

/// The one-pixel Conv-LSTM kernel hardware GPUs get (`Tuning::default()`); the other
/// cases run with the adapter's own choice, four pixels on lavapipe / llvmpipe.
#[test]
fn kitti_16x128_gpu_tuning() {
    let (model, io) = common::golden_case("kitti_16x128");
    let past = io.f32("past").unwrap();
    let s = &past.shape;
    let opts = SessionOptions {
        channels: Some(s[2]),
        tuning: Some(Tuning::default()),
        ..SessionOptions::default()
    };
    let mut sess = Session::with_options(common::ctx(), &model, s[0], s[3], s[4], &opts).unwrap();
    let pred = sess.predict(&past.data).unwrap();
    let d = common::diff(&pred.rv, &io.f32("rv").unwrap().data);
    assert!(d.max_abs <= 0.05 && d.mean_abs <= 2e-3, "{d:?}");
}

#[test]
fn kitti_16x128() {
    run_case("kitti_16x128");
}

#[test]
fn nuscenes_16x128() {
    run_case("nuscenes_16x128");
}

#[test]
fn window_m3() {
    run_case("m3");
}

#[test]
fn window_m7() {
    run_case("m7");
}

#[test]
fn batch_2() {
    run_case("b2");
}

#[test]
fn single_skip_level() {
    run_case("skip1");
}

#[test]
fn branch3d_two_entries() {
    run_case("cnn3d2");
}

#[test]
fn f16_weights() {
    run_case("f16");
}

#[test]
fn generator_matches_reference() {
    let js: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/generator_check.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let want: Vec<f32> = js["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    assert_eq!(common::generated(1, 1.0, 4), want);
}
