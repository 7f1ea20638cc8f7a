//! Scans in, clouds out: a streaming predictor for a robot that gets one scan at a time.
//!
//! [`StreamPredictor::push`] takes one scan (raw KITTI / nuScenes points, points with
//! their format's [`crate::formats::Projection`], a range image or a ready frame). Its 2D-encoder features are computed once, on arrival, into slot
//! `k % M` of a ring on the GPU and kept for the next M-1 predictions; once M scans are
//! in, every push runs only the recurrent part (3D branch, Conv-LSTM levels with
//! attention, 2D decoder) on the window and returns, per future step, the range image,
//! the mask logits and the point cloud (pixels whose mask passes the threshold,
//! re-projected as the reference does).
//!
//! Why this equals a fresh [`crate::Session::predict`] bit for bit (same adapter, same
//! [`Tuning`], batch 1): the encoder works per frame, and its kernels are chosen by the
//! frame's size, never by the frame count (`plan::network::build_encoder`); the
//! recurrent plan is built by the same function as the session's recurrent part and
//! reads the ring copied into time order. `tests/stream.rs` checks it.
//!
//! Gaps in the scans (a dropped scan, a new drive, a nuScenes scene boundary) are the
//! caller's to notice: call [`StreamPredictor::reset`] and the next M scans refill the
//! window. After a GPU error the stream resets itself (the ring may be half written).

mod input;
mod passes;
mod write;

// Scan folders and their scenes live in `crate::formats`; these names stay here for
// callers of the stream API.
pub use crate::formats::{
    scene_breaks_from_gaps, scenes_from_list, timestamp_us, ScanFolder, ScanWindow,
    NUSCENES_SWEEP_US,
};
pub use input::ScanInput;
pub use write::{
    predict_folder, summarize_costs, CloudFormat, CostSummary, FolderSummary, PredictTotals,
    Quantiles,
};

use std::collections::VecDeque;
use std::time::Instant;

use crate::config::SensorConfig;
use crate::data::predicted_points;
use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::model::Model;
use crate::plan::graph::{Precision, Tuning};
use crate::plan::network::{self, EncoderIo, RecurrentIo};
use crate::plan::Plan;

/// Options of [`StreamPredictor::new`]; `Default` is what a plain `new` uses.
#[derive(Clone, Debug, Default)]
pub struct StreamOptions {
    /// Channels per frame (default: the model's `in_channels`; at most 4 for raw scans
    /// and range images: range, x, y, z). Use the same as the session you compare with.
    pub channels: Option<usize>,
    /// Kernel choices (default: [`Tuning::for_device`] of the context's adapter).
    pub tuning: Option<Tuning>,
    /// Activation precision (default f32; f16 as in `SessionOptions::precision`: needs
    /// `SHADER_F16`, runs the GPU forms).
    pub precision: Precision,
    /// `false`: submit the encoder, the recurrent part and the readback separately and
    /// time them on the host, even where the device has timestamp queries (default:
    /// one submission per prediction, stages timed by GPU timestamps, where it has).
    /// The outputs are the same either way.
    pub single_submission: Option<bool>,
}

/// Host-timed cost of one push, in milliseconds. `recurrent_ms`, `readback_ms` and
/// `reprojection_ms` are 0 for the first M-1 scans (no prediction yet).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ScanCost {
    /// Projecting the raw scan into a range image (0 for a ready frame).
    pub projection_ms: f64,
    /// Writing the frame into the GPU's staging memory.
    pub upload_ms: f64,
    /// The 2D encoder on this one frame, and the copy of its features into the ring.
    pub encoder_ms: f64,
    /// Copying the ring into time order and the recurrent part.
    pub recurrent_ms: f64,
    /// Copying `rv` and `mask_logits` back to the host.
    pub readback_ms: f64,
    /// Thresholding the mask and re-projecting every step into points.
    pub reprojection_ms: f64,
}

impl ScanCost {
    /// The whole push.
    pub fn total_ms(&self) -> f64 {
        self.projection_ms
            + self.upload_ms
            + self.encoder_ms
            + self.recurrent_ms
            + self.readback_ms
            + self.reprojection_ms
    }
}

/// One predicted future step.
#[derive(Clone, Debug, PartialEq)]
pub struct FutureStep {
    /// Steps ahead of the newest scan: 1..=N.
    pub ahead: usize,
    /// Predicted range in metres, `[H, W]`.
    pub range: Vec<f32>,
    /// Mask logits, `[H, W]`.
    pub mask_logits: Vec<f32>,
    /// Pixels with `sigmoid(mask) >= threshold` re-projected (row-major pixel order).
    pub points: Vec<[f32; 3]>,
}

/// What a push returns once the window is full.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamPrediction {
    /// The stamp (index or timestamp) of the newest scan, the one it was made from.
    pub stamp: u64,
    /// The stamps of the window's M scans, oldest first.
    pub window: Vec<u64>,
    /// N steps, 1 ahead first.
    pub steps: Vec<FutureStep>,
    /// What this push cost.
    pub cost: ScanCost,
}

impl StreamPrediction {
    /// All steps' range images joined, `[N, H, W]` (a batch-1 `Prediction::rv`).
    pub fn rv(&self) -> Vec<f32> {
        self.steps
            .iter()
            .flat_map(|s| s.range.iter().copied())
            .collect()
    }

    /// All steps' mask logits joined, `[N, H, W]`.
    pub fn mask_logits(&self) -> Vec<f32> {
        self.steps
            .iter()
            .flat_map(|s| s.mask_logits.iter().copied())
            .collect()
    }
}

/// A model planned for a stream of single scans; see the module docs.
pub struct StreamPredictor {
    ctx: Context,
    model: Model,
    sensor: SensorConfig,
    channels: usize,
    /// Bytes of an activation element (the features in the ring, the uploaded frame).
    elem_bytes: usize,
    enc: Plan,
    enc_io: EncoderIo,
    rec: Plan,
    rec_io: RecurrentIo,
    /// Per level: M slots of one frame's features.
    ring: Vec<wgpu::Buffer>,
    /// `rv` then `mask_logits` of one prediction (then the timestamps, with a timer).
    staging: wgpu::Buffer,
    /// Bytes of `rv` and `mask_logits` together.
    out_bytes: u64,
    /// 4 bytes copied at the end of a submission, so mapping it awaits that submission.
    fence: wgpu::Buffer,
    /// Timestamp queries (where the device has them): a prediction is then one
    /// submission, its stages timed on the GPU (see `passes.rs`).
    timer: Option<passes::Timer>,
    /// Stamps of the scans in the ring, oldest first (at most M).
    stamps: VecDeque<u64>,
    /// Ring slot the next scan goes into.
    next_slot: usize,
    last_cost: ScanCost,
}

pub(super) fn buffer(
    ctx: &Context,
    label: &str,
    size: u64,
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    ctx.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(4),
        usage,
        mapped_at_creation: false,
    })
}

pub(super) fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl StreamPredictor {
    /// Plans `model` for single scans of `sensor`'s `height x width` with default options.
    /// `sensor` is used for projection, re-projection and the mask threshold; the rv
    /// head's range bounds are the model's own (load the model with the same sensor).
    pub fn new(ctx: &Context, model: &Model, sensor: &SensorConfig) -> Result<Self> {
        Self::with_options(ctx, model, sensor, &StreamOptions::default())
    }

    /// [`StreamPredictor::new`] with [`StreamOptions`].
    pub fn with_options(
        ctx: &Context,
        model: &Model,
        sensor: &SensorConfig,
        opts: &StreamOptions,
    ) -> Result<Self> {
        sensor.validate()?;
        let channels = opts.channels.unwrap_or(model.arch().in_channels);
        let (h, w, m) = (sensor.height, sensor.width, model.n_past());
        model.check_shape(1, m, channels, h, w)?;
        let precision = opts.precision;
        let tuning = Tuning::for_plan(ctx, opts.tuning, precision)?;
        tuning.check_winograd_weights(model)?;
        let weights = &model.params().data;
        let eb = precision.bytes();
        let (eg, enc_io) = network::build_encoder(model, 1, channels, h, w, (tuning, precision));
        if let Some(f) = enc_io.features.iter().find(|f| f.frame_len() * eb % 4 != 0) {
            // Ring copies move whole 4-byte words.
            return Err(Error::Shape(format!(
                "a level feature of {} values per frame cannot be streamed at f16 (odd)",
                f.frame_len()
            )));
        }
        let enc = Plan::new(ctx, &eg, weights, &[enc_io.input], &[])?;
        let (rg, rec_io) = network::build_recurrent(model, 1, h, w, (tuning, precision));
        let rec = Plan::new(ctx, &rg, weights, &[], &[])?;
        let copy = wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let ring = enc_io
            .features
            .iter()
            .enumerate()
            .map(|(s, f)| {
                buffer(
                    ctx,
                    &format!("ring{s}"),
                    (m * f.frame_len() * eb) as u64,
                    copy,
                )
            })
            .collect();
        let out_bytes = (2 * model.n_future() * h * w * 4) as u64;
        let read = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let timer = match opts.single_submission {
            Some(false) => None,
            _ => passes::Timer::new(ctx),
        };
        let tail = if timer.is_some() {
            passes::TIMER_BYTES
        } else {
            0
        };
        Ok(Self {
            ctx: ctx.clone(),
            model: model.clone(),
            sensor: sensor.clone(),
            channels,
            elem_bytes: eb,
            enc,
            enc_io,
            rec,
            rec_io,
            ring,
            staging: buffer(ctx, "stream staging", out_bytes + tail, read),
            out_bytes,
            fence: buffer(ctx, "stream fence", 4, read),
            timer,
            stamps: VecDeque::with_capacity(m),
            next_slot: 0,
            last_cost: ScanCost::default(),
        })
    }

    /// Channels per frame the encoder reads.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The sensor configuration scans are projected with.
    pub fn sensor(&self) -> &SensorConfig {
        &self.sensor
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Scans in the window (M once it is full).
    pub fn len(&self) -> usize {
        self.stamps.len()
    }

    /// Whether no scan is in the window.
    pub fn is_empty(&self) -> bool {
        self.stamps.is_empty()
    }

    /// Forgets every scan: the next M pushes refill the window (a gap, a new drive).
    pub fn reset(&mut self) {
        self.stamps.clear();
        self.next_slot = 0;
    }

    /// The cost of the latest push (also in [`StreamPrediction::cost`]).
    pub fn last_cost(&self) -> ScanCost {
        self.last_cost
    }

    /// GPU memory both plans and the ring hold, in bytes.
    pub fn gpu_bytes(&self) -> u64 {
        self.enc.gpu_bytes()
            + self.rec.gpu_bytes()
            + self.ring.iter().map(|b| b.size()).sum::<u64>()
    }

    /// Adds one scan with its `stamp` (index or timestamp, the caller's units) and blocks;
    /// returns the prediction once M scans are in, `None` before.
    pub fn push(&mut self, scan: ScanInput<'_>, stamp: u64) -> Result<Option<StreamPrediction>> {
        pollster::block_on(self.push_async(scan, stamp))
    }

    /// Async [`StreamPredictor::push`]: awaits the GPU instead of blocking the thread.
    /// A bad scan is an error before any GPU work and leaves the window as it was.
    pub async fn push_async(
        &mut self,
        scan: ScanInput<'_>,
        stamp: u64,
    ) -> Result<Option<StreamPrediction>> {
        let mut cost = ScanCost::default();
        let t = Instant::now();
        let frame = input::to_frame(scan, self.channels, &self.sensor)?;
        if !matches!(scan, ScanInput::Frame(_)) {
            cost.projection_ms = ms(t);
        }
        let out = self.run(&frame, stamp, &mut cost).await;
        if out.is_err() {
            self.reset();
        }
        self.last_cost = cost;
        out
    }

    async fn run(
        &mut self,
        frame: &[f32],
        stamp: u64,
        cost: &mut ScanCost,
    ) -> Result<Option<StreamPrediction>> {
        let m = self.model.n_past();
        let t = Instant::now();
        let input = self.pinned(&self.enc, self.enc_io.input)?;
        self.ctx.queue().write_buffer(
            input,
            0,
            &crate::plan::element_bytes(frame, self.elem_bytes),
        );
        cost.upload_ms = ms(t);

        let full = self.stamps.len() + 1 >= m;
        // After this push the oldest scan sits in the slot after the new one.
        let oldest = (self.next_slot + 1) % m;
        let outputs = if full && self.timer.is_some() {
            Some(self.fused(oldest, cost).await?)
        } else {
            let t = Instant::now();
            self.encode().await?;
            cost.encoder_ms = ms(t);
            if full {
                Some(self.staged(oldest, cost).await?)
            } else {
                None
            }
        };
        if self.stamps.len() == m {
            self.stamps.pop_front();
        }
        self.stamps.push_back(stamp);
        self.next_slot = (self.next_slot + 1) % m;
        let Some((rv, mask)) = outputs else {
            return Ok(None);
        };
        let t = Instant::now();
        let steps = self.steps(&rv, &mask);
        cost.reprojection_ms = ms(t);
        Ok(Some(StreamPrediction {
            stamp,
            window: self.stamps.iter().copied().collect(),
            steps,
            cost: *cost,
        }))
    }

    fn steps(&self, rv: &[f32], mask: &[f32]) -> Vec<FutureStep> {
        let (h, w) = (self.sensor.height, self.sensor.width);
        let hw = h * w;
        (0..self.model.n_future())
            .map(|k| {
                let range = rv[k * hw..(k + 1) * hw].to_vec();
                let mask_logits = mask[k * hw..(k + 1) * hw].to_vec();
                FutureStep {
                    ahead: k + 1,
                    points: predicted_points(&range, &mask_logits, h, w, &self.sensor),
                    range,
                    mask_logits,
                }
            })
            .collect()
    }
}
