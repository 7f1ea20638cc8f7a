//! [`Session`]: a model planned for one (batch, H, W) on one context, ready to predict.
//!
//! A batch too large for the adapter's `max_storage_buffer_binding_size` (lavapipe's is
//! 128 MiB: KITTI 64 x 2048 at batch 2 needs a 160 MiB decoder tensor) is run in chunks:
//! the plan is made for the largest chunk that fits and replayed once per chunk. Every
//! op of the network is per sample, so this changes no number; it costs one
//! submit-and-wait per chunk, nothing next to a chunk's forward.

use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::model::Model;
use crate::plan::graph::{self, Precision, Tuning};
use crate::plan::network::{self, Io};
use crate::plan::{add_stage_times, Plan, StageTimes};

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

/// Planning options beyond the input shape; `Default` is what [`Session::new`] uses.
#[derive(Clone, Debug, Default)]
pub struct SessionOptions {
    /// Channels per input frame (default: the model's `in_channels`). The reference
    /// loader's 4 (range, x, y, z) also work: the network reads the first ones.
    pub channels: Option<usize>,
    /// At most this many samples per pass (default: as many as the adapter's binding
    /// limit allows, up to the whole batch). Lower it to cap GPU memory: the plan's
    /// activations scale with the chunk, not the batch.
    pub max_chunk: Option<usize>,
    /// Kernel choices (default: [`Tuning::for_context`]).
    pub tuning: Option<Tuning>,
    /// Activation precision (default f32). [`Precision::F16`] needs a device with
    /// `SHADER_F16` and runs the GPU forms whatever `tuning` says (the CPU forms are f32
    /// only); README "Command line" gives its measured tolerance.
    pub precision: Precision,
}

/// A model planned for a fixed input shape: buffers, bind groups and pipelines are made
/// once in [`Session::new`] and replayed by every [`Session::predict`]. A `Session` is
/// `Send`; make one per thread (they can share one [`Model`] and one [`Context`]).
pub struct Session {
    model: Model,
    plan: Plan,
    io: Io,
    batch: usize,
    /// Samples per pass of `plan` (`batch` unless the adapter's limits force chunks).
    chunk: usize,
    precision: Precision,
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
        let opts = SessionOptions {
            channels: Some(channels),
            ..SessionOptions::default()
        };
        Self::with_options(ctx, model, batch, height, width, &opts)
    }

    /// Plans with [`SessionOptions`].
    pub fn with_options(
        ctx: &Context,
        model: &Model,
        batch: usize,
        height: usize,
        width: usize,
        opts: &SessionOptions,
    ) -> Result<Self> {
        let channels = opts.channels.unwrap_or(model.arch().in_channels);
        model.check_shape(batch, model.n_past(), channels, height, width)?;
        check_host_memory(model, batch, channels, height, width)?;
        if opts.max_chunk == Some(0) {
            return Err(Error::Input("max_chunk must be at least 1".into()));
        }
        let cap = opts.max_chunk.unwrap_or(batch).min(batch);
        let max_binding = ctx.limits().max_storage_buffer_binding_size;
        let tuning = Tuning::for_plan(ctx, opts.tuning, opts.precision)?;
        tuning.check_winograd_weights(model)?;
        let build = network::BuildOptions {
            tuning,
            precision: opts.precision,
            frame_group_bytes: network::FRAME_GROUP_BYTES,
        };
        // Fewest chunks whose (equal, rounded-up) size fits; a chunk of 1 that still
        // does not fit is left to Plan::new, which names the tensor in its error.
        let mut n = batch.div_ceil(cap);
        let (chunk, graph, io) = loop {
            let c = batch.div_ceil(n);
            let (g, io) = network::build_opts(model, c, channels, height, width, &build);
            if c == 1 || graph::largest_tensor_bytes(&g) <= max_binding {
                break (c, g, io);
            }
            n += 1;
        };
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
            chunk,
            precision: opts.precision,
            channels,
            height,
            width,
        })
    }

    /// The activation precision it was planned with.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Dispatches per forward pass, by stage in execution order (`encoder2d`,
    /// `branch3d`, `level<s>`, `decoder2d`): per chunk, so a chunked batch replays them.
    pub fn stage_dispatches(&self) -> Vec<(String, usize)> {
        self.plan.stage_dispatches()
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

    /// Samples per pass: the batch, or less when the adapter's binding limit (or
    /// [`SessionOptions::max_chunk`]) splits it.
    pub fn chunk(&self) -> usize {
        self.chunk
    }

    /// GPU memory the plan holds, in bytes.
    pub fn gpu_bytes(&self) -> u64 {
        self.plan.gpu_bytes()
    }

    /// Floating-point operations of one forward for the whole batch.
    pub fn flops(&self) -> u64 {
        self.plan.flops() / self.chunk as u64 * self.batch as u64
    }

    /// Multiplications of one forward for the whole batch, of the kernel forms chosen
    /// (the Winograd forms do fewer than `flops() / 2`).
    pub fn mults(&self) -> u64 {
        self.plan.mults() / self.chunk as u64 * self.batch as u64
    }

    /// Dispatches per forward (all chunks).
    pub fn dispatch_count(&self) -> usize {
        self.plan.dispatch_count() * self.chunks()
    }

    fn chunks(&self) -> usize {
        self.batch.div_ceil(self.chunk)
    }

    /// Chunk `c` of `past`, padded with empty (-1) samples past the batch's end.
    fn chunk_input<'a>(&self, past: &'a [f32], c: usize) -> std::borrow::Cow<'a, [f32]> {
        let per = past.len() / self.batch;
        let lo = c * self.chunk * per;
        let hi = ((c + 1) * self.chunk * per).min(past.len());
        if hi - lo == self.chunk * per {
            std::borrow::Cow::Borrowed(&past[lo..hi])
        } else {
            let mut v = past[lo..hi].to_vec();
            v.resize(self.chunk * per, -1.0);
            std::borrow::Cow::Owned(v)
        }
    }

    /// Runs every chunk (one submission each) and joins the outputs, summing stage times.
    async fn run_chunks(&self, past: &[f32]) -> Result<(Vec<Vec<f32>>, StageTimes)> {
        if self.chunk == self.batch {
            return self.plan.run_async(&[past]).await;
        }
        let per_out = self.model.n_future() * self.height * self.width;
        let mut outs: Vec<Vec<f32>> = (0..2)
            .map(|_| Vec::with_capacity(self.batch * per_out))
            .collect();
        let mut times = StageTimes::default();
        for c in 0..self.chunks() {
            let input = self.chunk_input(past, c);
            let (o, t) = self.plan.run_async(&[&input]).await?;
            let keep = (self.batch - c * self.chunk).min(self.chunk) * per_out;
            for (all, part) in outs.iter_mut().zip(&o) {
                all.extend_from_slice(&part[..keep.min(part.len())]);
            }
            times.gpu_timestamps = t.gpu_timestamps;
            add_stage_times(&mut times.stages, &t.stages);
        }
        Ok((outs, times))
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
        check_physical(
            past,
            self.channels,
            self.height * self.width,
            self.model.sensor().max_range,
        )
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
        let (outs, _) = pollster::block_on(self.run_chunks(past))?;
        check_outputs(&outs)?;
        Ok(self.wrap(outs))
    }

    /// Like [`Session::predict`] for `past` holding 1 to `batch` samples: the missing
    /// samples are padded with empty (-1) frames and their outputs dropped, so the last,
    /// short batch of an evaluation runs on the same plan.
    pub fn predict_samples(&mut self, past: &[f32]) -> Result<Prediction> {
        let per: usize = self.input_shape()[1..].iter().product();
        let samples = past.len() / per.max(1);
        if samples == 0 || samples > self.batch || samples * per != past.len() {
            return Err(Error::Shape(format!(
                "past has {} values: not 1 to {} samples of {:?}",
                past.len(),
                self.batch,
                &self.input_shape()[1..]
            )));
        }
        if samples == self.batch {
            return self.predict(past);
        }
        let mut padded = past.to_vec();
        padded.resize(self.batch * per, -1.0);
        let mut p = self.predict(&padded)?;
        let keep = samples * p.steps * p.height * p.width;
        p.rv.truncate(keep);
        p.mask_logits.truncate(keep);
        p.batch = samples;
        Ok(p)
    }

    /// Like [`Session::predict`], also returning per-stage GPU times where available.
    pub fn predict_timed(&mut self, past: &[f32]) -> Result<(Prediction, StageTimes)> {
        self.check_input(past)?;
        let (outs, t) = pollster::block_on(self.run_chunks(past))?;
        check_outputs(&outs)?;
        Ok((self.wrap(outs), t))
    }

    /// Per-stage host-side timing (one submission per stage); see [`Plan::profile_stages`].
    pub fn profile_stages(&self, past: &[f32]) -> Result<Vec<(String, f64)>> {
        self.check_input(past)?;
        let mut total: Vec<(String, f64)> = Vec::new();
        for c in 0..self.chunks() {
            let t = self.plan.profile_stages(&[&self.chunk_input(past, c)])?;
            add_stage_times(&mut total, &t);
        }
        Ok(total)
    }

    /// Per-kernel host-side timing (one submission per dispatch), summed over chunks;
    /// see [`Plan::profile_kernels`].
    pub fn profile_kernels(&self, past: &[f32]) -> Result<Vec<crate::plan::KernelTime>> {
        self.check_input(past)?;
        let mut total: Vec<crate::plan::KernelTime> = Vec::new();
        for c in 0..self.chunks() {
            for k in self.plan.profile_kernels(&[&self.chunk_input(past, c)])? {
                crate::plan::add_kernel_time(&mut total, k);
            }
        }
        Ok(total)
    }

    /// Async [`Session::predict`]: awaits the GPU instead of blocking the thread.
    pub async fn predict_async(&mut self, past: &[f32]) -> Result<Prediction> {
        self.check_input(past)?;
        let (outs, _) = self.run_chunks(past).await?;
        check_outputs(&outs)?;
        Ok(self.wrap(outs))
    }
}

/// How far past `MAX_RANGE` an input value may lie: ranges and coordinates of real
/// scans stay within `max_range`; far beyond it the network's activations overflow f32
/// (a `past` of 3e38 gave thousands of NaN outputs).
const PHYSICAL_MARGIN: f32 = 4.0;

/// Refuses `past` values outside the physical range, naming the flat index: a range
/// (channel 0) below -1 (the empty-pixel mark) or any value beyond
/// `PHYSICAL_MARGIN x max_range` in magnitude (the x, y, z channels may be negative).
fn check_physical(past: &[f32], channels: usize, pixels: usize, max_range: f32) -> Result<()> {
    let limit = PHYSICAL_MARGIN * max_range.max(1.0);
    let range_channel = |i: usize| (i / pixels.max(1)) % channels.max(1) == 0;
    let bad = |(i, &v): (usize, &f32)| v.abs() > limit || (v < -1.0 && range_channel(i));
    match past.iter().enumerate().position(bad) {
        None => Ok(()),
        Some(i) => Err(Error::tensor(
            "past",
            format!(
                "value {} at flat index {i} is outside the physical range (ranges in [-1, {limit}], \
                 coordinates within ±{limit}: {PHYSICAL_MARGIN} x MAX_RANGE)",
                past[i]
            ),
        )),
    }
}

/// Host memory a session of this shape needs at least: its input and both outputs.
pub fn host_bytes(
    model: &Model,
    batch: usize,
    channels: usize,
    height: usize,
    width: usize,
) -> u128 {
    let per = (model.n_past() * channels + 2 * model.n_future()) as u128;
    4 * batch as u128 * per * height as u128 * width as u128
}

/// Refuses a batch whose input and outputs alone exceed the host's available memory
/// (`MemAvailable`, where the OS reports it), before anything is allocated: a batch of
/// 10^6 used to end in the OOM killer instead of an error.
fn check_host_memory(
    model: &Model,
    batch: usize,
    channels: usize,
    height: usize,
    width: usize,
) -> Result<()> {
    let need = host_bytes(model, batch, channels, height, width);
    let have = available_memory().unwrap_or(u64::MAX);
    if need > have as u128 {
        return Err(Error::Limit {
            limit: "host memory available (MemAvailable)",
            have,
            need: need.min(u64::MAX as u128) as u64,
            what: format!(
                "batch {batch} of [{}, {channels}, {height}, {width}] inputs and [{}, {height}, {width}] outputs",
                model.n_past(),
                model.n_future()
            ),
        });
    }
    Ok(())
}

/// `MemAvailable` from `/proc/meminfo` in bytes (Linux), else `None`.
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb.saturating_mul(1024))
}

/// No NaN or infinity leaves a session: finite, in-range inputs give finite outputs
/// for a sane checkpoint, so one here is an error naming the output and index.
fn check_outputs(outs: &[Vec<f32>]) -> Result<()> {
    for (name, o) in ["rv", "mask_logits"].iter().zip(outs) {
        if let Some(i) = o.iter().position(|v| !v.is_finite()) {
            return Err(Error::tensor(
                *name,
                format!("the network produced {} at flat index {i} (overflow in the checkpoint's weights or input?)", o[i]),
            ));
        }
    }
    Ok(())
}
