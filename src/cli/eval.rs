//! `atppnet eval`: the reference's metrics of predictions, from files, from the model
//! run on a data file's `past`, or over every window of a sequence folder.

use std::path::{Path, PathBuf};

use super::SensorArgs;
use crate::cloud::write_ply;
use crate::config::SensorConfig;
use crate::data::{masked_range, reproject, target_points, Sequence};
use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::metrics::{evaluate_batch, summarize, ChamferOptions, Dims, SampleMetrics, Summary};
use crate::tensors::TensorFile;
use crate::viz::{write_range_comparison_png, RangeScale};

/// Arguments of `atppnet eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// safetensors with `future` [B,N,4,H,W] (range, x, y, z); with --weights or
    /// --baseline it also needs `past` [B,M,C,H,W].
    #[arg(long, conflicts_with = "sequence")]
    pub data: Option<PathBuf>,
    /// safetensors with `rv` and `mask_logits` [B,N,H,W] (what `atppnet predict` writes).
    #[arg(long, requires = "data", conflicts_with_all = ["weights", "baseline"])]
    pub predictions: Option<PathBuf>,
    /// Model weights: predictions are computed on the GPU from `past` (or the sequence).
    #[arg(long, conflicts_with = "baseline")]
    pub weights: Option<PathBuf>,
    /// A KITTI-format sequence folder (`velodyne/*.bin` or the processed layout):
    /// every window of M past and N future scans is evaluated.
    #[arg(long)]
    pub sequence: Option<PathBuf>,
    /// A model-free baseline instead of --weights: `last-frame` predicts the last past
    /// scan for every future step (the classic "no motion" reference point).
    #[arg(long, value_parser = ["last-frame"])]
    pub baseline: Option<String>,
    /// Past/future steps for --baseline on a sequence (models carry their own).
    #[arg(long, default_value_t = 5)]
    pub steps: usize,
    /// Samples per GPU batch with --weights.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Evaluate at most this many windows of the sequence.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Skip the windows of a sequence whose scans are empty or unreadable (listed in the
    /// output as `skipped`) instead of stopping at the first one.
    #[arg(long)]
    pub skip_invalid: bool,
    /// Sampled Chamfer variant: this many points drawn from each cloud (the paper uses 65536).
    #[arg(long)]
    pub cd_samples: Option<usize>,
    /// Seed of the sampled Chamfer variant.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write predicted and true clouds (PLY) and range images (PNG) per sample here.
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Sensor geometry overrides (default: the files' `config` metadata).
    #[command(flatten)]
    pub sensor: SensorArgs,
}

/// Where predictions come from.
enum Predictor {
    Model {
        model: crate::Model,
        ctx: Context,
        /// Planned on first use, for the channel count the data actually has.
        session: Option<(usize, Box<crate::Session>)>,
        n_future: usize,
    },
    LastFrame {
        n_future: usize,
    },
}

impl Predictor {
    /// `past` is `[B, M, C, H, W]`; returns `rv`, `mask_logits` `[B, N, H, W]`.
    fn predict(
        &mut self,
        past: &[f32],
        dims: Dims,
        m: usize,
        c: usize,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        match self {
            Predictor::Model {
                model,
                ctx,
                session,
                n_future,
            } => {
                if session.as_ref().map(|(ch, _)| *ch) != Some(c) {
                    let s = crate::Session::with_channels(
                        ctx,
                        model,
                        dims.batch,
                        c,
                        dims.height,
                        dims.width,
                    )?;
                    *session = Some((c, Box::new(s)));
                }
                let Some((_, sess)) = session.as_mut() else {
                    return Err(Error::Gpu("no session".into()));
                };
                let p = sess.predict(past)?;
                if (p.batch, p.steps, p.height, p.width)
                    != (dims.batch, *n_future, dims.height, dims.width)
                {
                    return Err(Error::Shape(format!(
                        "prediction is [{}, {}, {}, {}], expected [{}, {}, {}, {}]",
                        p.batch,
                        p.steps,
                        p.height,
                        p.width,
                        dims.batch,
                        n_future,
                        dims.height,
                        dims.width
                    )));
                }
                Ok((p.rv, p.mask_logits))
            }
            Predictor::LastFrame { n_future } => {
                let hw = dims.pixels();
                let mut rv = Vec::with_capacity(dims.batch * *n_future * hw);
                let mut ml = Vec::with_capacity(rv.capacity());
                for b in 0..dims.batch {
                    let last = &past[((b * m + m - 1) * c) * hw..][..hw];
                    for _ in 0..*n_future {
                        rv.extend(last.iter().map(|&r| if r > 0.0 { r } else { 0.0 }));
                        ml.extend(last.iter().map(|&r| if r > 0.0 { 20.0 } else { -20.0 }));
                    }
                }
                Ok((rv, ml))
            }
        }
    }
}

fn make_predictor(
    a: &EvalArgs,
    ctx: &Context,
    batch: usize,
    h: usize,
    w: usize,
) -> Result<(Predictor, Option<SensorConfig>, usize, usize)> {
    if let Some(wp) = &a.weights {
        let model = crate::Model::load(wp)?;
        model.check_shape(batch, model.n_past(), model.arch().in_channels, h, w)?;
        let (m, n) = (model.n_past(), model.n_future());
        let cfg = model.sensor().clone();
        return Ok((
            Predictor::Model {
                model,
                ctx: ctx.clone(),
                session: None,
                n_future: n,
            },
            Some(cfg),
            m,
            n,
        ));
    }
    if a.baseline.is_some() {
        if a.steps == 0 {
            return Err(Error::Config("--steps must be at least 1".into()));
        }
        return Ok((
            Predictor::LastFrame { n_future: a.steps },
            None,
            a.steps,
            a.steps,
        ));
    }
    Err(Error::Config(
        "give --predictions, --weights or --baseline".into(),
    ))
}

/// Runs `atppnet eval`.
pub fn run(cli: &super::Cli, a: &EvalArgs) -> Result<()> {
    let cd = ChamferOptions {
        samples: a.cd_samples,
        seed: a.seed,
    };
    if a.cd_samples == Some(0) {
        return Err(Error::Config("--cd-samples must be positive".into()));
    }
    if a.limit == Some(0) {
        return Err(Error::Config("--limit must be at least 1".into()));
    }
    let ctx = super::context(&cli.adapter)?;
    let summary = if let Some(seq) = &a.sequence {
        eval_sequence(a, &ctx, seq, &cd)?
    } else if let Some(data) = &a.data {
        eval_files(a, &ctx, data, &cd)?
    } else {
        return Err(Error::Config(
            "give --data (with --predictions, --weights or --baseline) or --sequence".into(),
        ));
    };
    if a.json {
        let text = serde_json::to_string_pretty(&summary)
            .map_err(|e| Error::Input(format!("JSON: {e}")))?;
        println!("{text}");
    } else {
        print!("{}", table(&summary));
    }
    Ok(())
}

fn eval_files(a: &EvalArgs, ctx: &Context, data: &Path, cd: &ChamferOptions) -> Result<Summary> {
    let df = TensorFile::read(data)?;
    let (fshape, future) = df.f32_rank("future", 5)?;
    if fshape[2] != 4 {
        return Err(Error::tensor(
            "future",
            format!(
                "{}: shape {fshape:?}, expected [B, N, 4, H, W]",
                data.display()
            ),
        ));
    }
    let (b, n, h, w) = (fshape[0], fshape[1], fshape[3], fshape[4]);
    let (rv, ml, meta_cfg) = if let Some(pp) = &a.predictions {
        let pf = TensorFile::read(pp)?;
        let (rs, rv) = pf.f32_rank("rv", 4)?;
        let (ms, ml) = pf.f32_rank("mask_logits", 4)?;
        if rs != [b, n, h, w] || ms != rs {
            return Err(Error::Shape(format!(
                "{}: rv {rs:?} and mask_logits {ms:?} must both be [{b}, {n}, {h}, {w}] like `future` in {}",
                pp.display(),
                data.display()
            )));
        }
        (rv, ml, pf.sensor_config()?.or(df.sensor_config()?))
    } else {
        let (pshape, past) = df.f32_rank("past", 5)?;
        let (m, c) = (pshape[1], pshape[2]);
        if m == 0 || c == 0 {
            return Err(Error::tensor(
                "past",
                format!(
                    "{}: shape {pshape:?} has no frames or channels",
                    data.display()
                ),
            ));
        }
        if pshape[0] != b || pshape[3] != h || pshape[4] != w {
            return Err(Error::Shape(format!(
                "{}: past {pshape:?} does not match future {fshape:?}",
                data.display()
            )));
        }
        let (mut pred, model_cfg, _, nf) = make_predictor(a, ctx, b, h, w)?;
        let pred_dims = Dims {
            batch: b,
            steps: n,
            height: h,
            width: w,
        };
        if nf != n {
            return Err(Error::Shape(format!(
                "the predictor gives {nf} future steps, `future` has {n}"
            )));
        }
        let (rv, ml) = pred.predict(&past, pred_dims, m, c)?;
        (rv, ml, model_cfg.or(df.sensor_config()?))
    };
    let mut cfg = a.sensor.resolve(meta_cfg)?;
    // The tensors decide the image size; the config gives the angles and ranges.
    cfg.height = h;
    cfg.width = w;
    let dims = Dims {
        batch: b,
        steps: n,
        height: h,
        width: w,
    };
    let samples = evaluate_batch(ctx, &rv, &ml, &future, dims, &cfg, cd, 0)?;
    if let Some(dir) = &a.save {
        save_batch(dir, 0, &rv, &ml, &future, dims, &cfg)?;
    }
    summarize(&samples, a.cd_samples)
}

fn eval_sequence(a: &EvalArgs, ctx: &Context, root: &Path, cd: &ChamferOptions) -> Result<Summary> {
    let seq = Sequence::open(root)?;
    // The image size must be known before the model session is planned: from the
    // flags, else the preset/KITTI default, refined below by the model's own config.
    let pre = a.sensor.resolve(None)?;
    let batch = a.batch.max(1);
    let (mut pred, model_cfg, m, n) = make_predictor(a, ctx, batch, pre.height, pre.width)?;
    let cfg = a.sensor.resolve(model_cfg)?;
    let (h, w) = (cfg.height, cfg.width);
    let mut windows = seq.windows(m, n);
    if let Some(l) = a.limit {
        windows.truncate(l);
    }
    if windows.is_empty() {
        return Err(Error::Input(format!(
            "{}: {} frames are too few for one window of {m} past + {n} future",
            root.display(),
            seq.len()
        )));
    }
    let bar = indicatif::ProgressBar::new(windows.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} windows [{elapsed_precise} < {eta}] {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let hw = h * w;
    // No larger batch than there are windows (a huge --batch would be padded up to).
    let batch = batch.min(windows.len());
    // Frames are shared by up to M+N overlapping windows: keep the recent ones.
    let mut cache: std::collections::HashMap<usize, Vec<f32>> = std::collections::HashMap::new();
    let mut all: Vec<SampleMetrics> = Vec::with_capacity(windows.len());
    let mut skipped = Vec::new();
    if a.skip_invalid {
        windows = valid_windows(&seq, &cfg, windows, &mut skipped);
        if windows.is_empty() {
            return Err(Error::Input(format!(
                "{}: every window has an invalid scan (first: {})",
                root.display(),
                skipped
                    .first()
                    .map_or("", |s: &crate::metrics::SkippedWindow| &s.reason)
            )));
        }
    }
    for chunk in windows.chunks(batch) {
        let mut past = Vec::with_capacity(chunk.len() * m * 4 * hw);
        let mut future = Vec::with_capacity(chunk.len() * n * 4 * hw);
        for win in chunk {
            for (&i, dst) in win
                .past
                .iter()
                .map(|i| (i, 0))
                .chain(win.future.iter().map(|i| (i, 1)))
            {
                if let std::collections::hash_map::Entry::Vacant(e) = cache.entry(i) {
                    let frame = seq.frame(i, &cfg).map_err(|e| {
                        Error::Input(format!(
                            "window {} (frame {i}): {e} (--skip-invalid skips such windows)",
                            win.sample
                        ))
                    })?;
                    e.insert(frame.channels);
                }
                let f = &cache[&i];
                if dst == 0 {
                    past.extend_from_slice(f)
                } else {
                    future.extend_from_slice(f)
                }
            }
        }
        let first = chunk[0].sample;
        cache.retain(|&k, _| k >= first + chunk.len());
        let dims = Dims {
            batch: chunk.len(),
            steps: n,
            height: h,
            width: w,
        };
        // A model session is planned for a fixed batch: pad the last chunk.
        let (rv, ml) = if chunk.len() < batch && matches!(pred, Predictor::Model { .. }) {
            let per = m * 4 * hw;
            let mut padded = past.clone();
            for _ in chunk.len()..batch {
                padded.extend_from_slice(&past[past.len() - per..]);
            }
            let full = Dims { batch, ..dims };
            let (rv, ml) = pred.predict(&padded, full, m, 4)?;
            let keep = chunk.len() * n * hw;
            (rv[..keep].to_vec(), ml[..keep].to_vec())
        } else {
            pred.predict(&past, dims, m, 4)?
        };
        let res = evaluate_batch(ctx, &rv, &ml, &future, dims, &cfg, cd, first)?;
        if let Some(dir) = &a.save {
            save_batch(dir, first, &rv, &ml, &future, dims, &cfg)?;
        }
        all.extend(res);
        bar.inc(chunk.len() as u64);
        if let Some(last) = all.last() {
            bar.set_message(format!(
                "last CD {:.3}",
                last.chamfer.iter().sum::<f64>() / n as f64
            ));
        }
    }
    bar.finish_and_clear();
    let mut summary = summarize(&all, a.cd_samples)?;
    summary.skipped = skipped;
    Ok(summary)
}

/// The windows whose frames all load; the others go to `skipped` with the reason.
/// Each frame is checked once (loading is repeated later, which costs a second read
/// of the valid scans but keeps one frame cache for the evaluation loop).
fn valid_windows(
    seq: &Sequence,
    cfg: &SensorConfig,
    windows: Vec<crate::data::Window>,
    skipped: &mut Vec<crate::metrics::SkippedWindow>,
) -> Vec<crate::data::Window> {
    let mut bad: std::collections::HashMap<usize, Option<String>> = Default::default();
    let mut keep = Vec::with_capacity(windows.len());
    for win in windows {
        let reason = win.past.iter().chain(&win.future).find_map(|&i| {
            bad.entry(i)
                .or_insert_with(|| seq.frame(i, cfg).err().map(|e| format!("frame {i}: {e}")))
                .clone()
        });
        match reason {
            Some(reason) => skipped.push(crate::metrics::SkippedWindow {
                sample: win.sample,
                reason,
            }),
            None => keep.push(win),
        }
    }
    keep
}

/// Writes, per sample, `pred_<step>.ply`, `true_<step>.ply` and `range.png`
/// (truth / prediction / |error| per step) under `dir/sample_NNNNNN/`.
fn save_batch(
    dir: &Path,
    first: usize,
    rv: &[f32],
    ml: &[f32],
    future: &[f32],
    dims: Dims,
    cfg: &SensorConfig,
) -> Result<()> {
    let hw = dims.pixels();
    for b in 0..dims.batch {
        let sdir = dir.join(format!("sample_{:06}", first + b));
        std::fs::create_dir_all(&sdir).map_err(|e| Error::io(&sdir, e))?;
        let mut truth = Vec::with_capacity(dims.steps * hw);
        let mut pred = Vec::with_capacity(dims.steps * hw);
        for s in 0..dims.steps {
            let off = (b * dims.steps + s) * hw;
            let fr = &future[(b * dims.steps + s) * 4 * hw..][..4 * hw];
            let masked = masked_range(&rv[off..off + hw], &ml[off..off + hw], cfg.mask_threshold);
            write_ply(
                &sdir.join(format!("pred_{s}.ply")),
                &reproject(&masked, dims.height, dims.width, cfg),
                None,
            )?;
            write_ply(
                &sdir.join(format!("true_{s}.ply")),
                &target_points(fr, dims.height, dims.width),
                None,
            )?;
            truth.extend_from_slice(&fr[..hw]);
            pred.extend_from_slice(&masked);
        }
        let scale = RangeScale::new(cfg.min_range, cfg.max_range, dims.height, dims.width);
        write_range_comparison_png(
            &sdir.join("range.png"),
            &truth,
            &pred,
            dims.steps,
            dims.height,
            dims.width,
            &scale,
        )?;
    }
    Ok(())
}

fn table(s: &Summary) -> String {
    use std::fmt::Write;
    let mut t = String::new();
    let cd_kind = match s.cd_samples {
        Some(k) => format!("sampled, {k} points per cloud"),
        None => "all points".to_string(),
    };
    let _ = writeln!(
        t,
        "ATPPNet evaluation: {} samples, {} future steps (Chamfer distance: {cd_kind})",
        s.samples, s.steps
    );
    let _ = writeln!(
        t,
        "{:>5} {:>12} {:>10} {:>10} {:>10} {:>10} {:>12} {:>10}",
        "step", "CD [m^2]", "CD std", "CD q25", "CD q50", "CD q75", "range L1 [m]", "mask BCE"
    );
    for i in 0..s.steps {
        let q = s.chamfer_quartiles[i];
        let _ = writeln!(
            t,
            "{:>5} {:>12.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>12.4} {:>10.4}",
            i + 1,
            s.chamfer_distance[i],
            s.chamfer_std[i],
            q[0],
            q[1],
            q[2],
            s.range_l1[i],
            s.mask_bce_per_step[i]
        );
    }
    let _ = writeln!(
        t,
        "{:>5} {:>12.4} {:>10} {:>10} {:>10} {:>10} {:>12.4} {:>10.4}",
        "mean", s.mean_chamfer_distance, "", "", "", "", s.range_l1_mean, s.mask_bce
    );
    t
}
