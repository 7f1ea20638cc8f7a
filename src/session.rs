//! [`Session`]: a model planned for one (batch, H, W) on one context, ready to predict.

use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::model::Model;
use crate::plan::network::{self, Io};
use crate::plan::{Plan, StageTimes};

/// The network's output for a batch.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// Predicted range in metres, `[B, N, H, W]`.
    pub rv: Vec<f32>,
    /// Mask logits, `[B, N, H, W]`; a pixel is a point where `sigmoid >= MASK_THRESHOLD`.
    pub mask_logits: Vec<f32>,
    /// B.
    pub batch: usize,
    /// N.
    pub steps: usize,
    /// H.
    pub height: usize,
    /// W.
    pub width: usize,
}

impl Prediction {
    /// The `[B, N, H, W]` shape.
    pub fn shape(&self) -> [usize; 4] {
        [self.batch, self.steps, self.height, self.width]
    }
}

/// A model planned for a fixed input shape: buffers, bind groups and pipelines are made
/// once in [`Session::new`] and replayed by every [`Session::predict`]. A `Session` is
/// `Send`; make one per thread (they can share one [`Model`] and one [`Context`]).
pub struct Session {
    model: Model,
    plan: Plan,
    io: Io,
    batch: usize,
    channels: usize,
    height: usize,
    width: usize,
}

impl Session {
    /// Plans `model` for `batch` samples of single-channel (range) `height x width` input.
    pub fn new(
        ctx: &Context,
        model: &Model,
        batch: usize,
        height: usize,
        width: usize,
    ) -> Result<Self> {
        Self::with_channels(ctx, model, batch, model.arch().in_channels, height, width)
    }

    /// Plans for input with `channels` channels per frame (the reference loader's 4:
    /// range, x, y, z; the network reads the first `in_channels`).
    pub fn with_channels(
        ctx: &Context,
        model: &Model,
        batch: usize,
        channels: usize,
        height: usize,
        width: usize,
    ) -> Result<Self> {
        model.check_shape(batch, model.n_past(), channels, height, width)?;
        let (graph, io) = network::build(model, batch, channels, height, width);
        let plan = Plan::new(
            ctx,
            &graph,
            &model.params().data,
            &[io.past],
            &[io.rv, io.mask],
        )?;
        Ok(Self {
            model: model.clone(),
            plan,
            io,
            batch,
            channels,
            height,
            width,
        })
    }

    /// Input shape `[B, M, C, H, W]` this session takes.
    pub fn input_shape(&self) -> [usize; 5] {
        [
            self.batch,
            self.model.n_past(),
            self.channels,
            self.height,
            self.width,
        ]
    }

    /// GPU memory the plan holds, in bytes.
    pub fn gpu_bytes(&self) -> u64 {
        self.plan.gpu_bytes()
    }

    /// Floating-point operations of one forward for the whole batch.
    pub fn flops(&self) -> u64 {
        self.plan.flops()
    }

    /// Dispatches per forward.
    pub fn dispatch_count(&self) -> usize {
        self.plan.dispatch_count()
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    fn check_input(&self, past: &[f32]) -> Result<()> {
        let want: usize = self.input_shape().iter().product();
        if past.len() != want {
            return Err(Error::Shape(format!(
                "past has {} values, expected {:?} = {want}",
                past.len(),
                self.input_shape()
            )));
        }
        if let Some(i) = past.iter().position(|v| !v.is_finite()) {
            return Err(Error::Input(format!(
                "past contains {} at flat index {i}",
                past[i]
            )));
        }
        Ok(())
    }

    fn wrap(&self, mut outs: Vec<Vec<f32>>) -> Prediction {
        let mask_logits = outs.pop().unwrap_or_default();
        let rv = outs.pop().unwrap_or_default();
        let _ = self.io;
        Prediction {
            rv,
            mask_logits,
            batch: self.batch,
            steps: self.model.n_future(),
            height: self.height,
            width: self.width,
        }
    }

    /// Runs one forward on `past` (`[B, M, C, H, W]`, row-major) and blocks for the result.
    pub fn predict(&mut self, past: &[f32]) -> Result<Prediction> {
        self.check_input(past)?;
        let outs = self.plan.run(&[past])?;
        Ok(self.wrap(outs))
    }

    /// Like [`Session::predict`], also returning per-stage GPU times where available.
    pub fn predict_timed(&mut self, past: &[f32]) -> Result<(Prediction, StageTimes)> {
        self.check_input(past)?;
        let (outs, t) = self.plan.run_timed(&[past])?;
        Ok((self.wrap(outs), t))
    }

    /// Per-stage host-side timing (one submission per stage); see [`Plan::profile_stages`].
    pub fn profile_stages(&self, past: &[f32]) -> Result<Vec<(String, f64)>> {
        self.check_input(past)?;
        self.plan.profile_stages(&[past])
    }

    /// Async [`Session::predict`]: awaits the GPU instead of blocking the thread.
    pub async fn predict_async(&mut self, past: &[f32]) -> Result<Prediction> {
        self.check_input(past)?;
        let (outs, _) = self.plan.run_async(&[past]).await?;
        Ok(self.wrap(outs))
    }
}
