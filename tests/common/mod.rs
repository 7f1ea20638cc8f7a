//! Shared test helpers: one GPU context per test binary, golden comparison.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use atppnet::Context;

/// One context per test binary: lavapipe compiles each pipeline once, and the cache in
/// the context makes every later use free. A missing adapter fails, never skips.
pub fn ctx() -> &'static Context {
    static CTX: OnceLock<Context> = OnceLock::new();
    CTX.get_or_init(|| {
        let c =
            Context::new().expect("a GPU adapter is required (CI installs mesa-vulkan-drivers)");
        eprintln!("adapter: {} ({:?})", c.info().name, c.info().backend);
        c
    })
}

/// A second context on the same adapter holding exactly `wgpu::Limits::default()`
/// (16 KiB workgroup memory, 8 storage buffers per stage, 256 invocations): the GPU
/// forms' tests run under it, so what passes here fits every GPU.
pub fn ctx_default_limits() -> &'static Context {
    static CTX: OnceLock<Context> = OnceLock::new();
    CTX.get_or_init(|| {
        let c = Context::with_options(&atppnet::gpu::ContextOptions {
            limits: atppnet::gpu::LimitsChoice::Default,
            ..Default::default()
        })
        .expect("a GPU adapter is required (CI installs mesa-vulkan-drivers)");
        let l = c.limits();
        assert_eq!(l.max_compute_workgroup_storage_size, 16384);
        assert_eq!(l.max_storage_buffers_per_shader_stage, 8);
        assert_eq!(l.max_compute_invocations_per_workgroup, 256);
        c
    })
}

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `../shared/reference/golden` beside the checkout, if present.
pub fn shared_golden() -> Option<PathBuf> {
    let p = root().join("../shared/reference/golden");
    p.is_dir().then_some(p)
}

/// Error statistics of `got` against `want`.
#[derive(Debug, Clone, Copy)]
pub struct Diff {
    pub max_abs: f32,
    pub mean_abs: f64,
}

pub fn diff(got: &[f32], want: &[f32]) -> Diff {
    assert_eq!(got.len(), want.len(), "length mismatch");
    let mut max_abs = 0f32;
    let mut sum = 0f64;
    for (g, w) in got.iter().zip(want) {
        let d = (g - w).abs();
        assert!(d.is_finite(), "non-finite output {g} vs {w}");
        max_abs = max_abs.max(d);
        sum += d as f64;
    }
    Diff {
        max_abs,
        mean_abs: sum / got.len().max(1) as f64,
    }
}

/// Fraction of pixels whose mask decision (logit >= 0) differs.
pub fn mask_flips(got: &[f32], want: &[f32]) -> f64 {
    let n = got
        .iter()
        .zip(want)
        .filter(|(g, w)| (**g >= 0.0) != (**w >= 0.0))
        .count();
    n as f64 / got.len().max(1) as f64
}

pub fn exists(p: &Path) -> bool {
    p.exists()
}

/// The golden weight generator of tests/golden/README.md: element i of a generated
/// tensor is splitmix64(seed + i) -> top 24 bits -> [-1, 1) -> times scale, in f32.
pub fn generated(seed: u64, scale: f32, n: usize) -> Vec<f32> {
    (0..n as u64)
        .map(|i| {
            let mut z = seed.wrapping_add(i).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            let u = (z >> 40) as f32;
            (u * (1.0 / 8_388_608.0) - 1.0) * scale
        })
        .collect()
}

/// A golden weights file with its `generated` tensors filled in, as safetensors bytes
/// (what a real checkpoint of that configuration would be).
pub fn expand_weights(path: &Path) -> Vec<u8> {
    use safetensors::tensor::TensorView;
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let mut meta = meta.metadata().clone().unwrap_or_default();
    let gen: Vec<(String, Vec<usize>, Vec<f32>)> = match meta.remove("generated") {
        None => Vec::new(),
        Some(js) => {
            let v: serde_json::Value = serde_json::from_str(&js).unwrap();
            v.as_object()
                .unwrap()
                .iter()
                .map(|(name, d)| {
                    let shape: Vec<usize> = d["shape"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_u64().unwrap() as usize)
                        .collect();
                    let n = shape.iter().product();
                    let data = generated(
                        d["seed"].as_u64().unwrap(),
                        d["scale"].as_f64().unwrap() as f32,
                        n,
                    );
                    (name.clone(), shape, data)
                })
                .collect()
        }
    };
    let mut views: Vec<(String, TensorView<'_>)> =
        st.iter().map(|(n, v)| (n.to_string(), v)).collect();
    for (n, s, d) in &gen {
        views.push((
            n.clone(),
            TensorView::new(safetensors::Dtype::F32, s.clone(), bytemuck::cast_slice(d)).unwrap(),
        ));
    }
    safetensors::serialize(views, Some(meta)).unwrap()
}

/// Model options that also pack the Winograd forms' weights, so a golden can run them.
pub fn with_winograd() -> atppnet::ModelOptions {
    atppnet::ModelOptions {
        winograd: true,
        ..atppnet::ModelOptions::default()
    }
}

/// A committed golden network case: its model (generated tensors filled in, loaded with
/// the Winograd weights too) and its io file (`past`, `rv`, `mask_logits`).
pub fn golden_case(name: &str) -> (atppnet::Model, atppnet::tensors::TensorFile) {
    use atppnet::tensors::TensorFile;
    let dir = root().join("tests/golden/net");
    let wpath = dir.join(format!("{name}.weights.safetensors"));
    let bytes = expand_weights(&wpath);
    let model = atppnet::Model::from_file(
        &TensorFile::from_bytes(&bytes, &wpath).unwrap(),
        &with_winograd(),
    )
    .unwrap();
    let io = TensorFile::read(&dir.join(format!("{name}.io.safetensors"))).unwrap();
    (model, io)
}

/// The m3 golden checkpoint (generated tensors filled in) and its `past` input, written
/// into `d` as files for the command line: `(weights, input)`.
pub fn m3_cli_fixtures(d: &Path) -> (PathBuf, PathBuf) {
    use atppnet::tensors::{write_f32, TensorFile};
    let wsrc = root().join("tests/golden/net/m3.weights.safetensors");
    let w = d.join("w.safetensors");
    std::fs::write(&w, expand_weights(&wsrc)).unwrap();
    let io = TensorFile::read(&root().join("tests/golden/net/m3.io.safetensors")).unwrap();
    let past = io.f32("past").unwrap();
    let inp = d.join("in.safetensors");
    write_f32(
        &inp,
        &[("past", &past.shape, &past.data)],
        &std::collections::HashMap::new(),
    )
    .unwrap();
    (w, inp)
}

/// Mean squared nearest distance from each point of `q` to `t`, by kiddo's k-d tree in
/// f64: the independent oracle of the Chamfer tests.
pub fn kiddo_mean(q: &[[f32; 3]], t: &[[f32; 3]]) -> f64 {
    use kiddo::{ImmutableKdTree, SquaredEuclidean};
    let pts: Vec<[f64; 3]> = t.iter().map(|p| p.map(|c| c as f64)).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&pts);
    q.iter()
        .map(|p| {
            tree.nearest_one::<SquaredEuclidean>(&p.map(|c| c as f64))
                .distance
        })
        .sum::<f64>()
        / q.len() as f64
}
