//! Metrics against the numpy/scipy reference (committed fixture) and against the
//! authors' own loss module (the shared golden, when ../shared is present).
//!
//! Tolerances: range L1 and BCE are sums of f64 terms over f32 inputs on both sides:
//! relative 1e-9 vs numpy, 1e-4 vs the golden (torch summed in float32). Chamfer: the
//! GPU computes squared distances in f32, scipy in f64: relative 1e-6 vs numpy; 2e-4 vs
//! the golden (the authors' CUDA kernel and float32 means).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use atppnet::data::{masked_range, reproject};
use atppnet::metrics::{
    evaluate_batch, mask_bce, range_l1_per_step, summarize, ChamferOptions, Dims,
};
use atppnet::{Context, SensorConfig};
use safetensors::SafeTensors;

fn ctx() -> &'static Context {
    static CTX: OnceLock<Context> = OnceLock::new();
    CTX.get_or_init(|| Context::new().expect("a GPU adapter (install mesa-vulkan-drivers)"))
}

fn f32s(st: &SafeTensors, name: &str) -> (Vec<usize>, Vec<f32>) {
    let t = st.tensor(name).unwrap();
    assert_eq!(t.dtype(), safetensors::Dtype::F32, "{name}");
    (
        t.shape().to_vec(),
        t.data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
    )
}

fn f64s(st: &SafeTensors, name: &str) -> Vec<f64> {
    let t = st.tensor(name).unwrap();
    assert_eq!(t.dtype(), safetensors::Dtype::F64, "{name}");
    t.data()
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

struct Case {
    dims: Dims,
    future: Vec<f32>,
    rv: Vec<f32>,
    logits: Vec<f32>,
    cfg: SensorConfig,
}

fn load(path: &Path) -> (Vec<u8>, String) {
    let bytes = std::fs::read(path).unwrap();
    let (_, meta) = SafeTensors::read_metadata(&bytes).unwrap();
    let config = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get("config").cloned())
        .unwrap();
    (bytes, config)
}

fn case(bytes: &[u8], config: &str) -> Case {
    let st = SafeTensors::deserialize(bytes).unwrap();
    let (shape, future) = f32s(&st, "future");
    let (_, rv) = f32s(&st, "rv");
    let (_, logits) = f32s(&st, "mask_logits");
    let dims = Dims {
        batch: shape[0],
        steps: shape[1],
        height: shape[3],
        width: shape[4],
    };
    Case {
        dims,
        future,
        rv,
        logits,
        cfg: SensorConfig::from_yaml(config).unwrap(),
    }
}

fn target_range(c: &Case) -> Vec<f32> {
    let hw = c.dims.pixels();
    c.future
        .chunks_exact(4 * hw)
        .flat_map(|f| f[..hw].to_vec())
        .collect()
}

#[test]
fn metrics_match_numpy_reference() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/metrics_16x64.safetensors");
    let (bytes, config) = load(&path);
    let c = case(&bytes, &config);
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let tr = target_range(&c);
    let l1 = range_l1_per_step(&c.rv, &tr, c.dims).unwrap();
    for (g, w) in l1.iter().zip(f64s(&st, "expected_range_l1_per_step")) {
        assert!(rel(*g, w) < 1e-9, "range L1 {g} vs {w}");
    }
    let bce = mask_bce(&c.logits, &tr).unwrap();
    assert!(
        rel(bce, f64s(&st, "expected_mask_bce")[0]) < 1e-9,
        "BCE {bce}"
    );

    // Re-projection of the masked prediction, sample 0 step 0, point for point.
    let hw = c.dims.pixels();
    let masked = masked_range(&c.rv[..hw], &c.logits[..hw], c.cfg.mask_threshold);
    let pts = reproject(&masked, c.dims.height, c.dims.width, &c.cfg);
    let (shape, want) = f32s(&st, "expected_reprojection_b0s0");
    assert_eq!(
        pts.len(),
        shape[0],
        "re-projected point count (includes the -3e-8 logits)"
    );
    let max_err = pts
        .iter()
        .flatten()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(max_err < 1e-4, "re-projection differs by {max_err} m");

    let samples = evaluate_batch(
        ctx(),
        &c.rv,
        &c.logits,
        &c.future,
        c.dims,
        &c.cfg,
        &ChamferOptions::default(),
        0,
    )
    .unwrap();
    let cd = f64s(&st, "expected_chamfer");
    let l1s = f64s(&st, "expected_range_l1_per_sample");
    for (b, m) in samples.iter().enumerate() {
        for s in 0..c.dims.steps {
            let w = cd[b * c.dims.steps + s];
            assert!(
                rel(m.chamfer[s], w) < 1e-6,
                "CD b{b} s{s}: {} vs {w}",
                m.chamfer[s]
            );
            assert!(rel(m.range_l1[s], l1s[b * c.dims.steps + s]) < 1e-9);
        }
    }
    let sum = summarize(&samples, None).unwrap();
    // The std is a difference of nearly equal CDs: its error scales with the CDs
    // themselves (1e-6 relative of each), not with the std.
    let cd_scale = cd.iter().fold(0f64, |m, v| m.max(v.abs()));
    for (s, (g, w)) in sum
        .chamfer_std
        .iter()
        .zip(f64s(&st, "expected_chamfer_std"))
        .enumerate()
    {
        assert!((g - w).abs() < 2e-6 * cd_scale, "std step {s}: {g} vs {w}");
    }
    let q = f64s(&st, "expected_chamfer_quartiles");
    for s in 0..c.dims.steps {
        for k in 0..3 {
            assert!(
                rel(sum.chamfer_quartiles[s][k], q[3 * s + k]) < 1e-6,
                "quartile {s},{k}"
            );
        }
    }
    assert!(rel(sum.mask_bce, bce) < 1e-12);
    assert!(rel(sum.range_l1_mean, l1.iter().sum::<f64>() / l1.len() as f64) < 1e-12);
}

fn shared_golden() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/reference/golden/kitti_full_16x128_b1.io.safetensors");
    if p.exists() {
        Some(p)
    } else {
        eprintln!(
            "NOTICE: {} is absent; the shared-golden metrics check is skipped",
            p.display()
        );
        None
    }
}

#[test]
fn metrics_match_the_authors_loss_module() {
    let Some(path) = shared_golden() else { return };
    let (bytes, config) = load(&path);
    let c = case(&bytes, &config);
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let tr = target_range(&c);
    let l1 = range_l1_per_step(&c.rv, &tr, c.dims).unwrap();
    let (_, want_l1) = f32s(&st, "range_l1_per_step");
    let (_, want_cd) = f32s(&st, "chamfer_per_step");
    let (_, want_bce) = f32s(&st, "mask_bce");
    let (_, want_l1_all) = f32s(&st, "range_l1");
    let mut worst = [0f64; 3];
    for (g, w) in l1.iter().zip(&want_l1) {
        worst[0] = worst[0].max(rel(*g, *w as f64));
    }
    let sum = summarize(
        &evaluate_batch(
            ctx(),
            &c.rv,
            &c.logits,
            &c.future,
            c.dims,
            &c.cfg,
            &ChamferOptions::default(),
            0,
        )
        .unwrap(),
        None,
    )
    .unwrap();
    worst[0] = worst[0].max(rel(sum.range_l1_mean, want_l1_all[0] as f64));
    worst[1] = rel(sum.mask_bce, want_bce[0] as f64);
    for (g, w) in sum.chamfer_distance.iter().zip(&want_cd) {
        worst[2] = worst[2].max(rel(*g, *w as f64));
    }
    eprintln!(
        "golden relative errors: range L1 {:.2e}, mask BCE {:.2e}, Chamfer {:.2e}",
        worst[0], worst[1], worst[2]
    );
    assert!(
        worst[0] <= 1e-4 && worst[1] <= 1e-4 && worst[2] <= 2e-4,
        "{worst:?}"
    );
}
