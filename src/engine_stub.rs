//! PLACEHOLDER for the network engine, owned by the lead: REPLACE THIS FILE (and its
//! two lines in `lib.rs`) with the real `Model` / `Session` / `Prediction` when the
//! engine lands. It only mirrors the agreed API so that `atppnet eval --weights` and
//! `--sequence` compile against it; every call fails with a clear error.

use std::path::Path;

use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::gpu::Context;

fn unavailable() -> Error {
    Error::Config(
        "the network engine is not part of this build (engine_stub.rs placeholder)".into(),
    )
}

/// A loaded checkpoint (placeholder).
#[derive(Debug)]
pub struct Model {
    sensor: SensorConfig,
}

impl Model {
    /// Loads weights (placeholder: always an error).
    pub fn load(path: &Path) -> Result<Model> {
        let _ = path;
        Err(unavailable())
    }

    /// The sensor configuration of the checkpoint.
    pub fn sensor(&self) -> &SensorConfig {
        &self.sensor
    }

    /// Past frames `M`.
    pub fn n_past(&self) -> usize {
        5
    }

    /// Future frames `N`.
    pub fn n_future(&self) -> usize {
        5
    }
}

/// A planned inference session (placeholder).
#[derive(Debug)]
pub struct Session;

impl Session {
    /// Plans a session (placeholder: always an error).
    pub fn new(
        ctx: &Context,
        model: &Model,
        batch: usize,
        height: usize,
        width: usize,
    ) -> Result<Session> {
        let _ = (ctx, model, batch, height, width);
        Err(unavailable())
    }

    /// Runs the network on `past` `[B, M, C, H, W]` (placeholder: always an error).
    pub fn predict(&mut self, past: &[f32], channels: usize) -> Result<Prediction> {
        let _ = (past, channels);
        Err(unavailable())
    }
}

/// Network outputs: `rv` and `mask_logits` `[batch, steps, height, width]`.
#[derive(Clone, Debug)]
pub struct Prediction {
    /// Predicted range.
    pub rv: Vec<f32>,
    /// Mask logits.
    pub mask_logits: Vec<f32>,
    /// `B`.
    pub batch: usize,
    /// `N`.
    pub steps: usize,
    /// `H`.
    pub height: usize,
    /// `W`.
    pub width: usize,
}
