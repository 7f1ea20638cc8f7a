//! The engine against the golden computed by the authors' own code
//! (`../shared/reference/golden`, not committed: 44 MB). Where the shared folder is
//! absent this test says so and checks nothing else; the committed goldens in
//! tests/golden cover the same network.

mod common;

use atppnet::tensors::TensorFile;
use atppnet::{Model, Precision, Session, SessionOptions, Tuning};

#[test]
fn kitti_full_matches_authors_reference() {
    let Some(dir) = common::shared_golden() else {
        eprintln!("../shared/reference/golden not found; nothing to compare");
        return;
    };
    let model = Model::load(&dir.join("kitti_full.weights.safetensors")).unwrap();
    let io = TensorFile::read(&dir.join("kitti_full_16x128_b1.io.safetensors")).unwrap();
    let past = io.f32("past").unwrap();
    let s = &past.shape;
    let gpu = Some(Tuning::gpu());
    let forms = [
        ("auto", common::ctx(), None, Precision::F32),
        ("gpu", common::ctx_default_limits(), gpu, Precision::F32),
        ("gpu-f16", common::ctx_default_limits(), gpu, Precision::F16),
    ];
    for (form, ctx, tuning, precision) in forms {
        let opts = SessionOptions {
            channels: Some(s[2]),
            tuning,
            precision,
            ..SessionOptions::default()
        };
        let mut sess = Session::with_options(ctx, &model, s[0], s[3], s[4], &opts).unwrap();
        let t = std::time::Instant::now();
        let pred = sess.predict(&past.data).unwrap();
        eprintln!(
            "{form}: forward {:?}, {} dispatches, {} bytes",
            t.elapsed(),
            sess.dispatch_count(),
            sess.gpu_bytes()
        );
        let rv = io.f32("rv").unwrap();
        let mask = io.f32("mask_logits").unwrap();
        let d_rv = common::diff(&pred.rv, &rv.data);
        let d_m = common::diff(&pred.mask_logits, &mask.data);
        let flips = common::mask_flips(&pred.mask_logits, &mask.data);
        eprintln!("{form}: rv {d_rv:?} mask {d_m:?} flips {flips}");
        if precision == Precision::F16 {
            // Reported, not bounded: these are the authors' freshly initialised
            // (untrained) weights, which amplify f16 rounding like the random goldens
            // (measured: rv mean abs 0.29 m, 0.6% of mask decisions; see
            // tests/golden_net.rs F16_RANDOM). f16's tolerance is checked on trained
            // weights there (`demo_trained_weights_fp64`).
            continue;
        }
        // Tolerances of issue #2: fp32 reorderings alone give ~0.005 m / 0.0006 here.
        assert!(
            d_rv.max_abs <= 0.05 && d_rv.mean_abs <= 2e-3,
            "{form}: rv {d_rv:?}"
        );
        assert!(d_m.max_abs <= 0.02, "{form}: mask {d_m:?}");
        assert!(flips <= 1e-3, "{form}: mask flips {flips}");
    }
}
