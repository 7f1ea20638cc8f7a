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
