//! One loaded model serving several sessions: different shapes, different threads, the
//! async API, and plan replay giving identical results.

mod common;

use atppnet::{Model, Session, SessionOptions};

fn m3() -> (Model, Vec<f32>, Vec<usize>, Vec<f32>) {
    let (model, io) = common::golden_case("m3");
    let past = io.f32("past").unwrap();
    (model, past.data, past.shape, io.f32("rv").unwrap().data)
}

#[test]
fn threads_share_model_and_context() {
    let (model, past, s, rv) = m3();
    let ctx = common::ctx().clone();
    std::thread::scope(|sc| {
        // Thread 1: the golden shape, checked against the reference.
        let (m1, c1, p1, r1, s1) = (model.clone(), ctx.clone(), &past, &rv, s.clone());
        let a = sc.spawn(move || {
            let mut sess = Session::with_channels(&c1, &m1, s1[0], s1[2], s1[3], s1[4]).unwrap();
            let pred = sess.predict(p1).unwrap();
            common::diff(&pred.rv, r1)
        });
        // Thread 2: another shape (twice as wide, batch 2) on the same model and device.
        let (m2, c2) = (model.clone(), ctx.clone());
        let b = sc.spawn(move || {
            let (h, w) = (s[3], s[4] * 2);
            let mut sess = Session::new(&c2, &m2, 2, h, w).unwrap();
            let pred = sess
                .predict(&vec![7.5f32; 2 * m2.n_past() * h * w])
                .unwrap();
            assert_eq!(pred.shape(), [2, m2.n_future(), h, w]);
            assert!(pred.rv.iter().all(|v| v.is_finite()));
        });
        let d = a.join().unwrap();
        b.join().unwrap();
        // Same tolerance as tests/golden_net.rs.
        assert!(d.max_abs <= 0.05, "{d:?}");
    });
}

#[test]
fn async_predict_and_replay_are_identical() {
    let (model, past, s, _) = m3();
    let mut sess = Session::with_channels(common::ctx(), &model, s[0], s[2], s[3], s[4]).unwrap();
    let a = sess.predict(&past).unwrap();
    let b = pollster::block_on(sess.predict_async(&past)).unwrap();
    let c = sess.predict(&past).unwrap();
    // The same plan replayed on the same input is bit-identical.
    assert_eq!(a, b);
    assert_eq!(a, c);
}

#[test]
fn wrong_input_length_is_an_error() {
    let (model, past, s, _) = m3();
    let mut sess = Session::with_channels(common::ctx(), &model, s[0], s[2], s[3], s[4]).unwrap();
    let err = sess.predict(&past[1..]).unwrap_err();
    assert!(err.to_string().contains("expected"), "{err}");
}

/// A batch planned in chunks (as the adapter's binding limit forces at KITTI 64 x 2048,
/// batch >= 2, on lavapipe) gives each sample the reference's output: `b2` run one
/// sample per pass, and a batch of 3 (`b2`'s samples 0, 1, 0) in chunks of 2, whose
/// second chunk is padded. Checked against the PyTorch golden with
/// tests/golden_net.rs's tolerances.
#[test]
fn chunked_batches_match_the_reference() {
    let (model, io) = common::golden_case("b2");
    let past = io.f32("past").unwrap();
    let rv = io.f32("rv").unwrap().data;
    let s = &past.shape;
    let (per_in, per_out) = (past.data.len() / 2, rv.len() / 2);
    let check = |got: &[f32], want: &[f32], what: &str| {
        let d = common::diff(got, want);
        assert!(d.max_abs <= 0.05 && d.mean_abs <= 2e-3, "{what}: {d:?}");
    };
    for (batch, chunk, order) in [(2usize, 1usize, vec![0usize, 1]), (3, 2, vec![0, 1, 0])] {
        let opts = SessionOptions {
            channels: Some(s[2]),
            max_chunk: Some(chunk),
            ..SessionOptions::default()
        };
        let mut sess =
            Session::with_options(common::ctx(), &model, batch, s[3], s[4], &opts).unwrap();
        assert_eq!(sess.chunk(), chunk);
        let input: Vec<f32> = order
            .iter()
            .flat_map(|&i| past.data[i * per_in..(i + 1) * per_in].to_vec())
            .collect();
        let pred = sess.predict(&input).unwrap();
        assert_eq!(pred.shape()[0], batch);
        for (k, &i) in order.iter().enumerate() {
            check(
                &pred.rv[k * per_out..(k + 1) * per_out],
                &rv[i * per_out..(i + 1) * per_out],
                &format!("batch {batch} chunk {chunk} sample {k}"),
            );
        }
    }
}
