//! The reference's evaluation metrics (ATPPNET_SPEC.md "Metrics"), per future step:
//! range L1, mask BCE and the Chamfer distance, plus their statistics over the samples of
//! a sequence (mean, standard deviation with Bessel's correction and linear quartiles, as
//! the reference's `torch.std` / `torch.quantile`).
//!
//! Layouts: `rv` and `mask_logits` are `[B, N, H, W]`, `future` is `[B, N, 4, H, W]`
//! (range, x, y, z; `-1` where empty), all row-major f32.

mod bench;
mod chamfer;
mod sample;
mod stats;

pub use bench::{bench_chamfer, simulated_scan_pair, ChamferTiming};
pub use chamfer::{
    chamfer, chamfer_brute, chamfer_per_point, chamfer_sampled, nearest_sq_distances, ChamferResult,
};
pub use sample::{derive_seed, sample_indices};
pub use stats::{mean, quantile_linear, quartiles, std_population, std_sample};

use crate::config::SensorConfig;
use crate::data::{predicted_points, target_points};
use crate::error::{Error, Result};
use crate::gpu::Context;

/// Tensor sizes of one evaluation batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dims {
    /// Samples `B`.
    pub batch: usize,
    /// Future steps `N`.
    pub steps: usize,
    /// Rows `H`.
    pub height: usize,
    /// Columns `W`.
    pub width: usize,
}

impl Dims {
    /// `H * W`.
    pub fn pixels(&self) -> usize {
        self.height * self.width
    }

    fn check(&self, name: &str, len: usize, channels: usize) -> Result<()> {
        let need = self.batch * self.steps * channels * self.pixels();
        if len != need {
            return Err(Error::tensor(
                name,
                format!(
                    "has {len} values, expected {need} for [{}, {}{}, {}, {}]",
                    self.batch,
                    self.steps,
                    if channels == 1 {
                        String::new()
                    } else {
                        format!(", {channels}")
                    },
                    self.height,
                    self.width
                ),
            ));
        }
        Ok(())
    }
}

/// `BCE(sigmoid(x), y)` computed stably from the logit: `max(x,0) - x y + ln(1 + e^-|x|)`.
pub fn bce_with_logits(x: f64, y: f64) -> f64 {
    x.max(0.0) - x * y + (-x.abs()).exp().ln_1p()
}

/// Per-step range L1 over `[B, N, H, W]`: the prediction with pixels whose target is `-1`
/// set to `-1`, mean absolute difference over all `B*H*W` pixels of the step (invalid
/// pixels count as 0 in the sum and 1 in the count).
pub fn range_l1_per_step(rv: &[f32], target_range: &[f32], dims: Dims) -> Result<Vec<f64>> {
    dims.check("rv", rv.len(), 1)?;
    dims.check("target range", target_range.len(), 1)?;
    let hw = dims.pixels();
    let mut out = vec![0.0; dims.steps];
    for b in 0..dims.batch {
        for (s, o) in out.iter_mut().enumerate() {
            let off = (b * dims.steps + s) * hw;
            *o += l1_sum(&rv[off..off + hw], &target_range[off..off + hw]);
        }
    }
    let count = (dims.batch * hw) as f64;
    Ok(out.into_iter().map(|x| x / count).collect())
}

fn l1_sum(rv: &[f32], t: &[f32]) -> f64 {
    rv.iter()
        .zip(t)
        .map(|(&r, &t)| {
            let r = if t == -1.0 { -1.0 } else { r };
            (r as f64 - t as f64).abs()
        })
        .sum()
}

fn bce_sum(logits: &[f32], t: &[f32]) -> f64 {
    logits
        .iter()
        .zip(t)
        .map(|(&x, &t)| bce_with_logits(x as f64, if t != -1.0 { 1.0 } else { 0.0 }))
        .sum()
}

/// Mean BCE-with-logits of `mask_logits` against `target_range != -1` over every element.
pub fn mask_bce(mask_logits: &[f32], target_range: &[f32]) -> Result<f64> {
    if mask_logits.len() != target_range.len() {
        return Err(Error::tensor(
            "mask_logits",
            format!(
                "has {} values but the target range has {}",
                mask_logits.len(),
                target_range.len()
            ),
        ));
    }
    if mask_logits.is_empty() {
        return Ok(0.0);
    }
    Ok(bce_sum(mask_logits, target_range) / mask_logits.len() as f64)
}

/// How the Chamfer distance is evaluated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ChamferOptions {
    /// `None`: all points (the reference's default, `N_DOWNSAMPLED_POINTS_CD = -1`).
    /// `Some(k)`: the sampled variant with `k` points per cloud.
    pub samples: Option<usize>,
    /// Base seed of the sampled variant; sample `s`, step `t` uses
    /// [`derive_seed`]`(seed, s, t)`.
    pub seed: u64,
}

/// The metrics of one sample (one window), per future step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SampleMetrics {
    /// Chamfer distance per step.
    pub chamfer: Vec<f64>,
    /// Range L1 per step (mean over the sample's H*W pixels).
    pub range_l1: Vec<f64>,
    /// Mask BCE per step (mean over H*W).
    pub mask_bce: Vec<f64>,
    /// Predicted points per step (pixels with mask >= threshold and range > 0).
    pub predicted_points: Vec<usize>,
    /// Target points per step (pixels with range > 0).
    pub target_points: Vec<usize>,
}

/// Computes every sample's metrics for one batch. `first_sample` numbers the batch's
/// samples within the whole evaluation (it only seeds the sampled Chamfer variant).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_batch(
    ctx: &Context,
    rv: &[f32],
    mask_logits: &[f32],
    future: &[f32],
    dims: Dims,
    cfg: &SensorConfig,
    cd: &ChamferOptions,
    first_sample: usize,
) -> Result<Vec<SampleMetrics>> {
    dims.check("rv", rv.len(), 1)?;
    dims.check("mask_logits", mask_logits.len(), 1)?;
    dims.check("future", future.len(), 4)?;
    let hw = dims.pixels();
    let mut out = Vec::with_capacity(dims.batch);
    for b in 0..dims.batch {
        let mut m = SampleMetrics {
            chamfer: Vec::with_capacity(dims.steps),
            range_l1: Vec::with_capacity(dims.steps),
            mask_bce: Vec::with_capacity(dims.steps),
            predicted_points: Vec::with_capacity(dims.steps),
            target_points: Vec::with_capacity(dims.steps),
        };
        for s in 0..dims.steps {
            let off = (b * dims.steps + s) * hw;
            let fr = &future[(b * dims.steps + s) * 4 * hw..][..4 * hw];
            let target_range = &fr[..hw];
            let r = &rv[off..off + hw];
            let ml = &mask_logits[off..off + hw];
            m.range_l1.push(l1_sum(r, target_range) / hw as f64);
            m.mask_bce.push(bce_sum(ml, target_range) / hw as f64);
            let pred = predicted_points(r, ml, dims.height, dims.width, cfg);
            let tgt = target_points(fr, dims.height, dims.width);
            let res = match cd.samples {
                None => chamfer(ctx, &pred, &tgt)?,
                Some(k) => chamfer_sampled(
                    ctx,
                    &pred,
                    &tgt,
                    k,
                    derive_seed(cd.seed, (first_sample + b) as u64, s as u64),
                )?,
            };
            m.chamfer.push(res.total);
            m.predicted_points.push(pred.len());
            m.target_points.push(tgt.len());
        }
        out.push(m);
    }
    Ok(out)
}

/// Metrics over all samples of an evaluation, per step and overall. This is what
/// `atppnet eval --json` prints.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Future steps `N`.
    pub steps: usize,
    /// Samples evaluated.
    pub samples: usize,
    /// Mean Chamfer distance per step (squared metres).
    pub chamfer_distance: Vec<f64>,
    /// Mean of `chamfer_distance` over the steps (the reference's `mean_chamfer_distance`).
    pub mean_chamfer_distance: f64,
    /// Chamfer distance of the last step (the reference's `final_chamfer_distance`).
    pub final_chamfer_distance: f64,
    /// Standard deviation (Bessel's correction, `torch.std`) of the per-sample Chamfer
    /// distance, per step; `NaN` (JSON `null`) for a single sample.
    pub chamfer_std: Vec<f64>,
    /// `[q25, q50, q75]` of the per-sample Chamfer distance per step (`torch.quantile`).
    pub chamfer_quartiles: Vec<[f64; 3]>,
    /// Mean range L1 per step (metres).
    pub range_l1: Vec<f64>,
    /// Range L1 over all steps (the reference's `loss_range_view`).
    pub range_l1_mean: f64,
    /// Standard deviation (Bessel's correction) of the per-sample range L1, per step.
    pub range_l1_std: Vec<f64>,
    /// `[q25, q50, q75]` of the per-sample range L1 per step.
    pub range_l1_quartiles: Vec<[f64; 3]>,
    /// Mask BCE per step.
    pub mask_bce_per_step: Vec<f64>,
    /// Mask BCE over everything (the reference's `loss_mask`).
    pub mask_bce: f64,
    /// Mean number of predicted points per step.
    pub predicted_points: Vec<f64>,
    /// Mean number of target points per step.
    pub target_points: Vec<f64>,
    /// Points per cloud of the sampled Chamfer variant (`null`: all points).
    pub cd_samples: Option<usize>,
    /// Windows left out because a frame could not be used (`eval --skip-invalid`),
    /// each with the reason; empty otherwise.
    pub skipped: Vec<SkippedWindow>,
    /// `eval --odometry`'s pose errors (keys `pose_error`, ... at the top level).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub pose: Option<crate::eval::PoseSummary>,
}

/// A window `eval --skip-invalid` left out.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SkippedWindow {
    /// Sample number of the window.
    pub sample: usize,
    /// Why (the frame's error, naming its file).
    pub reason: String,
}

/// Aggregates per-sample metrics. Every sample has the same pixel count, so the mean of
/// the per-sample range L1 and BCE equals the reference's mean over all `B*H*W` pixels.
pub fn summarize(samples: &[SampleMetrics], cd_samples: Option<usize>) -> Result<Summary> {
    let steps = samples.first().map_or(0, |s| s.chamfer.len());
    if samples.iter().any(|s| s.chamfer.len() != steps) {
        return Err(Error::Shape(
            "samples have different numbers of steps".into(),
        ));
    }
    // Per step, the values of all samples.
    let by_step = |f: fn(&SampleMetrics, usize) -> f64| -> Vec<Vec<f64>> {
        (0..steps)
            .map(|s| samples.iter().map(|m| f(m, s)).collect())
            .collect()
    };
    let cd = by_step(|m, s| m.chamfer[s]);
    let l1 = by_step(|m, s| m.range_l1[s]);
    let bce = by_step(|m, s| m.mask_bce[s]);
    let pred = by_step(|m, s| m.predicted_points[s] as f64);
    let tgt = by_step(|m, s| m.target_points[s] as f64);
    let map =
        |v: &[Vec<f64>], g: fn(&[f64]) -> f64| -> Vec<f64> { v.iter().map(|c| g(c)).collect() };
    let chamfer_distance = map(&cd, mean);
    let range_l1 = map(&l1, mean);
    let mask_bce_per_step = map(&bce, mean);
    Ok(Summary {
        steps,
        samples: samples.len(),
        mean_chamfer_distance: mean(&chamfer_distance),
        final_chamfer_distance: chamfer_distance.last().copied().unwrap_or(f64::NAN),
        chamfer_std: map(&cd, std_sample),
        chamfer_quartiles: cd.iter().map(|c| quartiles(c)).collect(),
        range_l1_mean: mean(&range_l1),
        range_l1_std: map(&l1, std_sample),
        range_l1_quartiles: l1.iter().map(|c| quartiles(c)).collect(),
        mask_bce: mean(&mask_bce_per_step),
        chamfer_distance,
        range_l1,
        mask_bce_per_step,
        predicted_points: map(&pred, mean),
        target_points: map(&tgt, mean),
        cd_samples,
        skipped: Vec::new(),
        pose: None,
    })
}
