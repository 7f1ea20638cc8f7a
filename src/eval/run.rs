//! The evaluation loop: batches of pooled samples -> predictor -> the reference's
//! metrics (and artifacts), in sample order.

use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::metrics::{evaluate_batch, ChamferOptions, Dims, SampleMetrics, SkippedWindow};

use super::artifacts::{ArtifactWriter, SampleImages};
use super::dataset::{EvalSample, EvalSet, FrameCache, Shard};
use super::pose_error::{image_pose_errors, WindowPoseErrors};
use super::predictor::Predictor;
use crate::odometry::{poses_beside_scans, OdometryConfig, Pose};

/// How to run an evaluation over an [`EvalSet`].
#[derive(Clone, Debug, Default)]
pub struct EvalOptions {
    /// Chamfer variant (all points, or sampled).
    pub chamfer: ChamferOptions,
    /// Only the first this many samples of the pooled set (before sharding).
    pub limit: Option<usize>,
    /// Only this shard's samples.
    pub shard: Option<Shard>,
    /// Write each sample's clouds and picture here.
    pub save: Option<ArtifactWriter>,
    /// Also the pose error of each window ([`super::pose_error`]) with this odometry.
    pub odometry: Option<OdometryConfig>,
}

/// The metrics of one evaluated sample, with where it came from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SampleResult {
    /// Index in the pooled set (the order of one unsharded run).
    pub index: usize,
    /// Sequence name (`08`).
    pub sequence: String,
    /// The reference's `scan_idx`: the last past frame.
    pub frame: usize,
    /// Its metrics per step (fields inline in JSON and shard files).
    #[serde(flatten)]
    pub metrics: SampleMetrics,
    /// Its pose errors (`eval --odometry`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<WindowPoseErrors>,
}

/// The samples an evaluation of `set` visits: every window of the predictor's `M` past
/// and `N` future frames, limited, then sharded. An error if there are none.
pub fn select_samples(
    set: &EvalSet,
    m: usize,
    n: usize,
    opts: &EvalOptions,
) -> Result<(Vec<EvalSample>, usize)> {
    let mut all = set.samples(m, n);
    if let Some(l) = opts.limit {
        all.truncate(l);
    }
    let total = all.len();
    if total == 0 {
        let names: Vec<&str> = set.sequences.iter().map(|s| s.name.as_str()).collect();
        return Err(Error::Input(format!(
            "sequences {names:?} ({} frames) are too short for one window of {m} past + {n} future",
            set.frames()
        )));
    }
    let shard = opts.shard.unwrap_or(Shard::ALL);
    all.retain(|s| shard.contains(s.index));
    Ok((all, total))
}

/// `samples` without those with a frame that does not load (an empty or unreadable
/// scan), and the skipped ones with the reason naming the file. Each frame is read once
/// here; the evaluation reads the valid ones again, which keeps one frame cache.
pub fn drop_invalid(
    set: &EvalSet,
    samples: Vec<EvalSample>,
    cfg: &SensorConfig,
) -> (Vec<EvalSample>, Vec<SkippedWindow>) {
    let mut bad: std::collections::HashMap<(usize, usize), Option<String>> = Default::default();
    let mut keep = Vec::with_capacity(samples.len());
    let mut skipped = Vec::new();
    for s in samples {
        let seq = &set.sequences[s.sequence];
        let reason = s.window.past.iter().chain(&s.window.future).find_map(|&i| {
            bad.entry((s.sequence, i))
                .or_insert_with(|| {
                    seq.sequence
                        .frame(i, cfg)
                        .err()
                        .map(|e| format!("sequence {} frame {i}: {e}", seq.name))
                })
                .clone()
        });
        match reason {
            Some(reason) => skipped.push(SkippedWindow {
                sample: s.index,
                reason,
            }),
            None => keep.push(s),
        }
    }
    (keep, skipped)
}

/// Evaluates `samples` (from [`select_samples`]) of `set` with `predictor`, frames
/// read with `cfg`; writes artifacts when `opts.save` is given; calls `progress` after each
/// batch with the samples done so far.
pub fn evaluate_samples(
    ctx: &Context,
    set: &EvalSet,
    samples: &[EvalSample],
    predictor: &mut Predictor,
    cfg: &SensorConfig,
    opts: &EvalOptions,
    progress: &mut dyn FnMut(&[SampleResult]),
) -> Result<Vec<SampleResult>> {
    let (m, n) = (predictor.n_past(), predictor.n_future());
    let (h, w) = (cfg.height, cfg.width);
    let hw = h * w;
    let batch = predictor.batch();
    let mut cache = FrameCache::default();
    let t_all = std::time::Instant::now();
    let mut odometry_s = 0.0;
    let truth_poses: Vec<Option<Vec<Pose>>> = match opts.odometry {
        Some(_) => set
            .sequences
            .iter()
            .map(|s| poses_beside_scans(&s.sequence.root).map(|p| p.map(|(p, _)| p)))
            .collect::<Result<_>>()?,
        None => Vec::new(),
    };
    let mut out: Vec<SampleResult> = Vec::with_capacity(samples.len());
    for (ci, chunk) in samples.chunks(batch).enumerate() {
        let mut past = Vec::with_capacity(chunk.len() * m * 4 * hw);
        let mut future = Vec::with_capacity(chunk.len() * n * 4 * hw);
        for s in chunk {
            cache.gather(set, s, cfg, &mut past, &mut future)?;
        }
        cache.keep_from(samples.get((ci + 1) * batch));
        let (rv, ml) = predictor.predict(&past, chunk.len(), 4, h, w)?;
        let dims = Dims {
            batch: chunk.len(),
            steps: n,
            height: h,
            width: w,
        };
        // The sampled Chamfer variant seeds each sample by its pooled index, so a shard
        // draws the same points as one run.
        for (b, s) in chunk.iter().enumerate() {
            let one = Dims { batch: 1, ..dims };
            let (o, f) = (b * n * hw, b * n * 4 * hw);
            let images = SampleImages {
                rv: &rv[o..o + n * hw],
                mask_logits: &ml[o..o + n * hw],
                future: &future[f..f + n * 4 * hw],
                steps: n,
                height: h,
                width: w,
            };
            let mut met = evaluate_batch(
                ctx,
                images.rv,
                images.mask_logits,
                images.future,
                one,
                cfg,
                &opts.chamfer,
                s.index,
            )?;
            let Some(met) = met.pop() else {
                return Err(Error::Shape("no metrics for a sample".into()));
            };
            let t_pose = std::time::Instant::now();
            let pose = match &opts.odometry {
                None => None,
                Some(oc) => {
                    let truth = truth_poses.get(s.sequence).and_then(|p| p.as_deref());
                    let past_frames = &past[b * m * 4 * hw..(b + 1) * m * 4 * hw];
                    let baseline = matches!(predictor, Predictor::CopyLast { .. });
                    let png = opts
                        .save
                        .as_ref()
                        .map(|wr| wr.odometry_png_path(&set.sequences[s.sequence].name, s.frame()));
                    let ctx = PoseCtx {
                        oc,
                        m,
                        baseline,
                        cfg,
                        png: png.as_deref(),
                    };
                    Some(sample_pose_errors(&ctx, s, &images, past_frames, truth)?)
                }
            };
            odometry_s += t_pose.elapsed().as_secs_f64();
            if let Some(wr) = &opts.save {
                wr.write(&set.sequences[s.sequence].name, s.frame(), &images, cfg)?;
            }
            out.push(SampleResult {
                index: s.index,
                sequence: set.sequences[s.sequence].name.clone(),
                frame: s.frame(),
                metrics: met,
                pose,
            });
        }
        progress(&out);
    }
    if opts.odometry.is_some() {
        // `RUST_LOG=atppnet=info` shows what --odometry adds to an evaluation.
        let all = t_all.elapsed().as_secs_f64();
        log::info!(
            "odometry: {odometry_s:.2} s of the evaluation's {all:.2} s ({:.1}% added to the {:.2} s without it)",
            100.0 * odometry_s / (all - odometry_s).max(1e-9),
            all - odometry_s
        );
    }
    Ok(out)
}

/// What every sample's pose errors share.
struct PoseCtx<'a> {
    oc: &'a OdometryConfig,
    m: usize,
    baseline: bool,
    cfg: &'a SensorConfig,
    png: Option<&'a std::path::Path>,
}

/// The pose errors of one sample (see [`super::pose_error`]).
fn sample_pose_errors(
    c: &PoseCtx,
    s: &EvalSample,
    images: &SampleImages,
    past: &[f32],
    truth: Option<&[Pose]>,
) -> Result<WindowPoseErrors> {
    let truth = truth.and_then(|g| {
        let t = *g.get(s.frame())?;
        let fut: Option<Vec<Pose>> = s.window.future.iter().map(|&i| g.get(i).copied()).collect();
        Some((t, fut?))
    });
    let truth = truth.as_ref().map(|(t, f)| (*t, f.as_slice()));
    if let Some(p) = c.png.and_then(|p| p.parent()) {
        std::fs::create_dir_all(p).map_err(|e| crate::Error::io(p, e))?;
    }
    image_pose_errors(c.oc, past, c.m, images, c.baseline, c.cfg, truth, c.png)
}
