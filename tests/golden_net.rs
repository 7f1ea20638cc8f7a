//! Whole-network goldens from our PyTorch reference (tools/reference, checked against
//! the authors' own golden): every configuration the engine must support.
//!
//! Tolerances (issue #2): rv max abs <= 0.05 m and mean abs <= 2e-3 m, mask logits max
//! abs <= 0.02, mask decisions differ on <= 0.1% of pixels. fp32 reorderings alone give
//! ~0.005 m and ~0.0006 (fp64 vs fp32 floors per case are in the io metadata); the
//! ablations in tests/golden/ABLATIONS.md show any broken rule moves rv by > 30 m.

mod common;

use std::path::Path;

use atppnet::plan::network::{self, BuildOptions};
use atppnet::plan::tuning::Winograd;
use atppnet::plan::Plan;
use atppnet::tensors::TensorFile;
use atppnet::{Precision, Session, SessionOptions, Tuning};

/// The forms every case runs under: the adapter's own choice (lavapipe: the CPU forms
/// with subgroup rows), the same with the Winograd F(2x2,3x3) cells forced (the models
/// are loaded with their weights), the CPU forms without subgroups (llvmpipe-GL's), and
/// the GPU forms under `wgpu::Limits::default()` at f32 and at f16.
fn forms() -> Vec<(
    &'static str,
    &'static atppnet::Context,
    Option<Tuning>,
    Precision,
)> {
    let cpu = Tuning::for_device_type(wgpu::DeviceType::Cpu);
    let dl = common::ctx_default_limits();
    let winograd = Tuning {
        winograd: Winograd::F2,
        ..Tuning::for_context(common::ctx())
    };
    vec![
        ("auto", common::ctx(), None, Precision::F32),
        (
            "cpu-winograd",
            common::ctx(),
            Some(winograd),
            Precision::F32,
        ),
        ("cpu-nosg", common::ctx(), Some(cpu), Precision::F32),
        ("gpu", dl, Some(Tuning::gpu()), Precision::F32),
        ("gpu-f16", dl, Some(Tuning::gpu()), Precision::F16),
    ]
}

fn run_case(name: &str) {
    let (model, io) = common::golden_case(name);
    run_forms(name, &model, &io, F16_RANDOM);
}

/// f16 bounds `(rv mean abs m, mask decision flips)` on the random-weight cases. Their
/// weights are calibrated so rv spans the whole range, which makes them hypersensitive
/// to rounding: fp32 alone (6e-8 relative) moves rv by up to 8e-4 m, so f16's 2.4e-4
/// moves it by ~0.1 m whatever the kernels do (measured by rounding only the conv
/// stores, or only the staged weights, to f16 in the f32 build: 0.07 / 0.09 m mean).
/// So here f16 is checked for running the right network (an ablated rule moves rv by
/// more than 30 m, tests/golden/ABLATIONS.md); issue 11's tolerance is checked on the
/// trained weights (`demo_trained`).
const F16_RANDOM: (f64, f64) = (0.25, 5e-3);

/// Issue 11's f16 tolerance against the f64 reference: rv mean abs <= 0.01 m, mask
/// decisions differ on <= 0.5% of pixels.
const F16_TRAINED: (f64, f64) = (0.01, 5e-3);

fn run_forms(name: &str, model: &atppnet::Model, io: &TensorFile, f16: (f64, f64)) {
    let past = io.f32("past").unwrap();
    let s = &past.shape;
    for (form, ctx, tuning, precision) in forms() {
        let opts = SessionOptions {
            channels: Some(s[2]),
            tuning,
            precision,
            ..SessionOptions::default()
        };
        let mut sess = Session::with_options(ctx, model, s[0], s[3], s[4], &opts).unwrap();
        let pred = sess.predict(&past.data).unwrap();
        check(
            &format!("{name} {form}"),
            &pred,
            io,
            (precision == Precision::F16).then_some(f16),
        );
    }
}

/// The shipped trained weights on two scene.py scenes against the reference's fp64
/// forward (tools/reference/make_trained_golden.py), every form; the f16 forms to
/// issue 11's tolerance.
#[test]
fn demo_trained_weights_fp64() {
    let path = common::root().join(atppnet::demo::DEFAULT_WEIGHTS);
    let model =
        atppnet::Model::from_file(&TensorFile::read(&path).unwrap(), &common::with_winograd())
            .unwrap();
    let io = TensorFile::read(&common::root().join("tests/golden/net/demo_trained.io.safetensors"))
        .unwrap();
    run_forms("demo_trained", &model, &io, F16_TRAINED);
}

/// Issue #2's tolerances at f32; at f16 `f16 = (rv mean abs, mask flips)`, max abs
/// reported (the random cases' reference is the f32 golden, within `fp64_max_abs_rv`
/// <= 0.001 m of the f64 forward; the trained case's is the f64 forward itself).
fn check(what: &str, pred: &atppnet::Prediction, io: &TensorFile, f16: Option<(f64, f64)>) {
    let rv = io.f32("rv").unwrap();
    let ml = io.f32("mask_logits").unwrap();
    assert_eq!(pred.shape().to_vec(), rv.shape, "{what}: output shape");
    let d_rv = common::diff(&pred.rv, &rv.data);
    let d_m = common::diff(&pred.mask_logits, &ml.data);
    let flips = common::mask_flips(&pred.mask_logits, &ml.data);
    eprintln!("{what}: rv {d_rv:?} mask {d_m:?} flips {flips:.5}");
    if let Some((mean, flip)) = f16 {
        assert!(
            d_rv.mean_abs <= mean,
            "{what}: rv mean abs {}",
            d_rv.mean_abs
        );
        assert!(flips <= flip, "{what}: mask decision flips {flips}");
        return;
    }
    assert!(d_rv.max_abs <= 0.05, "{what}: rv max abs {}", d_rv.max_abs);
    assert!(
        d_rv.mean_abs <= 2e-3,
        "{what}: rv mean abs {}",
        d_rv.mean_abs
    );
    assert!(d_m.max_abs <= 0.02, "{what}: mask max abs {}", d_m.max_abs);
    assert!(flips <= 1e-3, "{what}: mask decision flips {flips}");
}

/// The full-resolution stages in frame groups (here one frame per group, the budget
/// lowered to 1 byte) give the same bits as all frames at once, for the CPU and the
/// GPU forms: grouping only splits per-frame ops.
#[test]
fn frame_groups_change_no_value() {
    let (model, io) = common::golden_case("b2");
    let past = io.f32("past").unwrap();
    let s = &past.shape;
    for (form, ctx, tuning, precision) in forms().into_iter().filter(|f| f.3 == Precision::F32) {
        let tuning = tuning.unwrap_or_else(|| Tuning::for_context(ctx));
        let run = |group: usize| {
            let opts = BuildOptions {
                tuning,
                precision,
                frame_group_bytes: group,
            };
            let (g, nio) = network::build_opts(&model, s[0], s[2], s[3], s[4], &opts);
            let plan = Plan::new(
                ctx,
                &g,
                &model.params().data,
                &[nio.past],
                &[nio.rv, nio.mask],
            );
            (g.ops.len(), plan.unwrap().run(&[&past.data]).unwrap())
        };
        let (n_all, all) = run(network::FRAME_GROUP_BYTES);
        let (n_one, one) = run(1);
        assert!(
            n_one > n_all,
            "{form}: grouping split nothing ({n_one} vs {n_all} dispatches)"
        );
        assert_eq!(all[0], one[0], "{form}: rv differs in frame groups");
        assert_eq!(all[1], one[1], "{form}: mask logits differ in frame groups");
    }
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
