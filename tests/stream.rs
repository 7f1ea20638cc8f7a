//! The streaming predictor against fresh `Session::predict` forwards on the same windows:
//! equal bit for bit (same adapter, same tuning, batch 1), since the encoder runs per
//! frame and the recurrent part is the same plan. No tolerance: any difference in the
//! ring order, a stale slot or a different kernel choice changes bits.

mod common;

use atppnet::data::{masked_range, project, reproject};
use atppnet::sim::{Scenario, SensorModel, SimConfig, Simulator};
use atppnet::{
    Model, Precision, ScanInput, Session, SessionOptions, StreamOptions, StreamPredictor, Tuning,
};

fn golden_model(name: &str) -> (Model, Vec<f32>, Vec<usize>) {
    let (model, io) = common::golden_case(name);
    let past = io.f32("past").unwrap();
    (model, past.data, past.shape)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Pushes `frames` one by one and checks every prediction against a fresh session on
/// the window it was made from (`single`: one submission per prediction where the
/// device has timestamps); returns how many predictions were compared.
fn check_stream(
    model: &Model,
    frames: &[Vec<f32>],
    c: usize,
    h: usize,
    w: usize,
    (tuning, precision): (Tuning, Precision),
    single: bool,
) -> usize {
    // The GPU forms on the context holding exactly wgpu::Limits::default().
    let ctx = match tuning.gemm || precision == Precision::F16 {
        true => common::ctx_default_limits(),
        false => common::ctx(),
    };
    let sensor = atppnet::SensorConfig {
        height: h,
        width: w,
        ..model.sensor().clone()
    };
    let opts = StreamOptions {
        channels: Some(c),
        tuning: Some(tuning),
        precision,
        single_submission: Some(single),
    };
    let mut stream = StreamPredictor::with_options(ctx, model, &sensor, &opts).unwrap();
    let sopts = SessionOptions {
        channels: Some(c),
        tuning: Some(tuning),
        precision,
        ..SessionOptions::default()
    };
    let mut sess = Session::with_options(ctx, model, 1, h, w, &sopts).unwrap();
    let m = model.n_past();
    let mut compared = 0;
    for (i, f) in frames.iter().enumerate() {
        let got = stream.push(ScanInput::Frame(f), 100 + i as u64).unwrap();
        assert_eq!(
            got.is_some(),
            i + 1 >= m,
            "push {i}: prediction only once M are in"
        );
        let Some(p) = got else { continue };
        assert_eq!(p.stamp, 100 + i as u64);
        assert_eq!(
            p.window,
            ((100 + i + 1 - m) as u64..=100 + i as u64).collect::<Vec<_>>()
        );
        let past: Vec<f32> = frames[i + 1 - m..=i].concat();
        let want = sess.predict(&past).unwrap();
        assert_eq!(
            bits(&p.rv()),
            bits(&want.rv),
            "push {i}: rv differs from a fresh forward"
        );
        assert_eq!(
            bits(&p.mask_logits()),
            bits(&want.mask_logits),
            "push {i}: mask logits differ from a fresh forward"
        );
        compared += 1;
    }
    compared
}

/// Golden-case frames of sample 0, then `extra` more taken from its start again, so
/// the ring wraps and slots are reused.
fn frames_of(past: &[f32], s: &[usize], extra: usize) -> Vec<Vec<f32>> {
    let per = s[2] * s[3] * s[4];
    (0..s[1] + extra)
        .map(|t| past[(t % s[1]) * per..][..per].to_vec())
        .collect()
}

#[test]
fn stream_equals_fresh_forwards_general_3d_branch() {
    // cnn3d2: the general (down/up) 3D branch, so the branch's [B, C, M, h, w] view of
    // the ring's time order matters.
    let (model, past, s) = golden_model("cnn3d2");
    let frames = frames_of(&past, &s, 2);
    let n = check_stream(
        &model,
        &frames,
        s[2],
        s[3],
        s[4],
        (atppnet::Tuning::for_context(common::ctx()), Precision::F32),
        true,
    );
    assert_eq!(n, 3);
}

#[test]
fn stream_equals_fresh_forwards_at_f16() {
    // f16 (the GPU forms, Limits::default()): features cross the ring as f16 and the
    // frame is converted on upload exactly as Session's input is, so still bit-identical.
    let (model, past, s) = golden_model("m3");
    let frames = frames_of(&past, &s, 2);
    let form = (Tuning::gpu(), Precision::F16);
    let n = check_stream(&model, &frames, s[2], s[3], s[4], form, true);
    assert_eq!(n, 3);
}

#[test]
fn stream_equals_fresh_forwards_gpu_tuning_m3() {
    // m3 (M = 3) with the GPU forms hardware GPUs get; the ring wraps twice; encoder,
    // recurrent part and readback as separate submissions.
    let (model, past, s) = golden_model("m3");
    let frames = frames_of(&past, &s, 4);
    let form = (Tuning::default(), Precision::F32);
    let n = check_stream(&model, &frames, s[2], s[3], s[4], form, false);
    assert_eq!(n, 5);
}

#[test]
fn raw_scans_of_a_simulated_drive_give_the_reference_clouds() {
    // The shipped demo weights on simulated KITTI scans (projected by the stream) against
    // a session fed the same projections; the clouds are the thresholded, re-projected
    // prediction.
    let model = Model::load(&atppnet::demo::default_weights().unwrap()).unwrap();
    let sensor = model.sensor().clone();
    let m = model.n_past();
    let sim = Simulator::new(SimConfig {
        seed: 77,
        frames: m + 1,
        scenario: Scenario::City,
        sensor: SensorModel::kitti(),
        threads: 0,
        // The demo weights' model (either would do: this compares two paths).
        realism: atppnet::sim::Realism::Ideal,
    })
    .unwrap();
    let ctx = common::ctx();
    let mut stream = StreamPredictor::new(ctx, &model, &sensor).unwrap();
    let c = stream.channels();
    let mut sess = Session::with_channels(ctx, &model, 1, c, sensor.height, sensor.width).unwrap();
    let hw = sensor.height * sensor.width;
    let mut frames = Vec::new();
    let mut last = None;
    for f in 0..m + 1 {
        let scan = sim.scan(f).unwrap();
        let flat: Vec<f32> = scan.iter().flatten().copied().collect();
        frames.push(project(&scan, &sensor).channels()[..c * hw].to_vec());
        last = stream.push(ScanInput::Kitti(&flat), f as u64).unwrap();
        if f + 1 == m {
            assert!(last.is_some());
        }
    }
    let p = last.expect("a prediction");
    let want = sess.predict(&frames[1..].concat()).unwrap();
    assert_eq!(bits(&p.rv()), bits(&want.rv));
    assert_eq!(bits(&p.mask_logits()), bits(&want.mask_logits));
    assert_eq!(p.steps.len(), model.n_future());
    let mut total = 0;
    for (k, st) in p.steps.iter().enumerate() {
        assert_eq!(st.ahead, k + 1);
        let masked = masked_range(
            &want.rv[k * hw..][..hw],
            &want.mask_logits[k * hw..][..hw],
            sensor.mask_threshold,
        );
        let pts = reproject(&masked, sensor.height, sensor.width, &sensor);
        assert_eq!(st.points, pts, "step {}: cloud", k + 1);
        total += pts.len();
    }
    assert!(total > 0, "the demo model predicts some points");
    let cost = p.cost;
    assert!(cost.projection_ms > 0.0 && cost.encoder_ms > 0.0 && cost.recurrent_ms > 0.0);

    // Reset: the next M-1 scans give nothing, the M-th a prediction again.
    stream.reset();
    assert!(stream.is_empty());
    for (i, f) in frames.iter().take(m).enumerate() {
        let got = stream.push(ScanInput::Frame(f), i as u64).unwrap();
        assert_eq!(got.is_some(), i + 1 == m);
        if let Some(p) = got {
            let want = sess.predict(&frames[..m].concat()).unwrap();
            assert_eq!(bits(&p.rv()), bits(&want.rv), "after reset");
        }
    }
}

#[test]
fn bad_scans_are_errors_and_leave_the_window() {
    let (model, past, s) = golden_model("m3");
    let sensor = atppnet::SensorConfig {
        height: s[3],
        width: s[4],
        ..model.sensor().clone()
    };
    let ctx = common::ctx();
    let opts = StreamOptions {
        channels: Some(s[2]),
        ..StreamOptions::default()
    };
    let mut stream = StreamPredictor::with_options(ctx, &model, &sensor, &opts).unwrap();
    let frames = frames_of(&past, &s, 0);
    stream.push(ScanInput::Frame(&frames[0]), 0).unwrap();
    let e = stream
        .push(ScanInput::Kitti(&[1.0, 2.0, 3.0]), 1)
        .unwrap_err();
    assert!(
        e.to_string().contains("whole number of 4-float points"),
        "{e}"
    );
    let e = stream.push(ScanInput::NuScenes(&[0.0; 8]), 1).unwrap_err();
    assert!(e.to_string().contains("5-float"), "{e}");
    let e = stream
        .push(ScanInput::Frame(&frames[0][1..]), 1)
        .unwrap_err();
    assert!(e.to_string().contains("expected ["), "{e}");
    let mut nan = frames[0].clone();
    nan[5] = f32::NAN;
    let e = stream.push(ScanInput::Frame(&nan), 1).unwrap_err();
    assert!(e.to_string().contains("NaN at flat index 5"), "{e}");
    assert_eq!(stream.len(), 1, "errors before GPU work keep the window");
}

/// Forcing the Winograd forms on a model loaded without their weights is an error for
/// the streaming predictor as for a session (one check, `Tuning::check_winograd_weights`),
/// not a silent run of the direct forms.
#[test]
fn winograd_without_its_weights_is_refused_by_stream_and_session() {
    let model = Model::load(&common::root().join(atppnet::demo::DEFAULT_WEIGHTS)).unwrap();
    let tuning = Tuning {
        winograd: atppnet::plan::tuning::Winograd::F2,
        ..Tuning::for_context(common::ctx())
    };
    let opts = StreamOptions {
        tuning: Some(tuning),
        ..StreamOptions::default()
    };
    let e = StreamPredictor::with_options(common::ctx(), &model, model.sensor(), &opts)
        .err()
        .expect("stream without the Winograd weights");
    assert!(e.to_string().contains("needs the Winograd weights"), "{e}");
    let s = model.sensor();
    let sopts = SessionOptions {
        tuning: Some(tuning),
        ..SessionOptions::default()
    };
    let e = Session::with_options(common::ctx(), &model, 1, s.height, s.width, &sopts)
        .err()
        .expect("session without the Winograd weights");
    assert!(e.to_string().contains("needs the Winograd weights"), "{e}");
}
