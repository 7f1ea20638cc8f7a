//! `atppnet eval`: the reference's metrics of predictions, from files, from the model
//! run on a data file's `past`, or over every window of one or more sequences (as the
//! reference's `test.py`). Parsing and printing only: the work is in [`crate::eval`].

use std::path::PathBuf;

use super::SensorArgs;
use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::eval::{
    data_root, drop_invalid, evaluate_files, evaluate_samples, select_samples, summarize_results,
    write_stats, ArtifactWriter, EvalOptions, EvalSet, FilePredictions, Predictor, RunConfig,
    SampleResult, Shard, ShardResults,
};
use crate::gpu::Context;
use crate::metrics::{ChamferOptions, SkippedWindow, Summary};

/// Arguments of `atppnet eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// safetensors with `future` [B,N,4,H,W] (range, x, y, z); with --weights or
    /// --baseline it also needs `past` [B,M,C,H,W].
    #[arg(long, conflicts_with_all = ["sequence", "sequences", "data_root"])]
    pub data: Option<PathBuf>,
    /// safetensors with `rv` and `mask_logits` [B,N,H,W] (what `atppnet predict` writes).
    #[arg(long, requires = "data", conflicts_with_all = ["weights", "baseline"])]
    pub predictions: Option<PathBuf>,
    /// Model weights: predictions are computed on the GPU from `past` (or the sequences).
    #[arg(long, conflicts_with = "baseline")]
    pub weights: Option<PathBuf>,
    /// One sequence folder (`velodyne/*.bin` or the processed layout): every window of
    /// M past and N future scans is evaluated.
    #[arg(long, conflicts_with_all = ["sequences", "data_root"])]
    pub sequence: Option<PathBuf>,
    /// The reference's YAML (`parameters.yml` / a run's `hparams.yaml`): DATA_CONFIG,
    /// MODEL.N_PAST_STEPS / N_FUTURE_STEPS, TEST.N_DOWNSAMPLED_POINTS_CD and
    /// DATA_CONFIG.SPLIT.TEST (when --sequences is absent). Flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Root holding the sequences: the reference's processed root (`ROOT/08/processed/
    /// range/*.npy`) or a KITTI `sequences/` folder (`ROOT/08/velodyne/*.bin`).
    /// Default: $PCF_DATA_PROCESSED, as the reference.
    #[arg(long)]
    pub data_root: Option<PathBuf>,
    /// Sequence numbers under --data-root, pooled into one test set in this order.
    #[arg(long, num_args = 1..)]
    pub sequences: Option<Vec<u32>>,
    /// A model-free baseline instead of --weights: `last-frame` predicts the last past
    /// scan for every future step (the classic "no motion" reference point).
    #[arg(long, value_parser = ["last-frame"])]
    pub baseline: Option<String>,
    /// Past and future steps for --baseline (default: the config's, else 5).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Samples per GPU batch with --weights.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Evaluate at most this many windows (of the pooled set, before --shard).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Only every N-th window, starting at the K-th (0 <= K < N), e.g. 2/8; with
    /// --stats-dir its per-sample results are written for `atppnet merge-stats`.
    #[arg(long, requires = "stats_dir", conflicts_with = "data")]
    pub shard: Option<Shard>,
    /// Skip the windows whose scans are empty or unreadable (listed in the output as
    /// `skipped`) instead of stopping at the first one.
    #[arg(long)]
    pub skip_invalid: bool,
    /// Sampled Chamfer variant: this many points drawn from each cloud (the paper uses
    /// 65536); default: TEST.N_DOWNSAMPLED_POINTS_CD of --config, else all points.
    #[arg(long)]
    pub cd_samples: Option<usize>,
    /// Seed of the sampled Chamfer variant.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write the reference's `stats_<time>.yml` (mean, std, quantile, chamfer_distances
    /// per step) into this folder.
    #[arg(long)]
    pub stats_dir: Option<PathBuf>,
    /// Write clouds in the reference's layout (DIR/point_clouds/<seq>/gt/<frame>.ply,
    /// pred/<frame>/<frame+s>.ply) and range images (DIR/range/<seq>/<frame>.png).
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Also the paper's pose error L_P per step (README "Odometry"): per window the
    /// odometry over the past true clouds, branched into the true, the predicted and the
    /// copy-last future clouds. Not with --data.
    #[arg(long, conflicts_with = "data")]
    pub odometry: bool,
    /// The odometry's voxel size in metres (default: the sensor's MAX_RANGE / 100).
    #[arg(long, requires = "odometry")]
    pub odometry_voxel: Option<f64>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Sensor geometry overrides (default: --config, else the files' `config` metadata).
    #[command(flatten)]
    pub sensor: SensorArgs,
    /// Print no progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Which adapter to open.
    #[command(flatten)]
    pub gpu: super::GpuArgs,
}

/// Runs `atppnet eval`.
pub fn run(a: &EvalArgs) -> Result<()> {
    // Output folders are checked before the model loads or the GPU starts.
    if let Some(dir) = &a.save {
        super::paths::check_output_dir("--save", dir)?;
    }
    if let Some(dir) = &a.stats_dir {
        super::paths::check_output_dir("--stats-dir", dir)?;
    }
    if a.cd_samples == Some(0) {
        return Err(Error::Config("--cd-samples must be positive".into()));
    }
    if a.limit == Some(0) {
        return Err(Error::Config("--limit must be at least 1".into()));
    }
    let run_cfg = a.config.as_deref().map(RunConfig::read).transpose()?;
    let cd_samples = a
        .cd_samples
        .or(run_cfg.as_ref().and_then(|c| c.cd_samples.flatten()));
    let chamfer = ChamferOptions {
        samples: cd_samples,
        seed: a.seed,
    };
    if a.data.is_none() && a.sequence.is_none() && a.sequences.is_none() && run_cfg.is_none() {
        return Err(Error::Config(
            "give --data, --sequence DIR, or --sequences (or --config with DATA_CONFIG.SPLIT.TEST)"
                .into(),
        ));
    }
    let ctx = a.gpu.context()?;
    let save = a.save.as_deref().map(ArtifactWriter::new);
    let (results, total, skipped) = if let Some(data) = &a.data {
        let base = run_cfg.as_ref().map(|c| c.sensor.clone());
        let resolve = |meta: Option<SensorConfig>| a.sensor.resolve(base.clone().or(meta));
        let mut pred;
        let preds = match &a.predictions {
            Some(p) => FilePredictions::File(p),
            None => {
                pred = make_predictor(a, &ctx, run_cfg.as_ref())?;
                FilePredictions::Predictor(&mut pred)
            }
        };
        let r = evaluate_files(&ctx, data, preds, &resolve, &chamfer, save.as_ref())?;
        let n = r.len();
        (r, n, Vec::new())
    } else {
        eval_sequences(a, &ctx, run_cfg.as_ref(), chamfer, save)?
    };
    finish(a, results, total, skipped, cd_samples)
}

fn finish(
    a: &EvalArgs,
    results: Vec<SampleResult>,
    total: usize,
    skipped: Vec<SkippedWindow>,
    cd_samples: Option<usize>,
) -> Result<()> {
    let mut summary = summarize_results(&results, cd_samples)?;
    summary.skipped = skipped;
    if let Some(dir) = &a.stats_dir {
        let shard = a.shard.map(|shard| ShardResults {
            shard,
            total_samples: total,
            cd_samples,
            cd_seed: a.seed,
            samples: results.clone(),
        });
        let path = write_stats(dir, &results, shard.as_ref())?;
        eprintln!("wrote {}", path.display());
    }
    print_summary(&summary, a.json)
}

/// Prints a summary as the table or as JSON (shared with `merge-stats`).
pub(super) fn print_summary(summary: &Summary, json: bool) -> Result<()> {
    if json {
        let text = serde_json::to_string_pretty(summary)
            .map_err(|e| Error::Input(format!("JSON: {e}")))?;
        println!("{text}");
    } else {
        print!("{}", table(summary));
    }
    Ok(())
}

fn make_predictor(a: &EvalArgs, ctx: &Context, cfg: Option<&RunConfig>) -> Result<Predictor> {
    let (cm, cn) = (cfg.and_then(|c| c.n_past), cfg.and_then(|c| c.n_future));
    if let Some(wp) = &a.weights {
        let model = crate::Model::load(wp)?;
        if let Some(c) = cfg {
            c.check_steps(model.n_past(), model.n_future(), &wp.display().to_string())?;
        }
        return Ok(Predictor::model(ctx, model, a.batch));
    }
    if a.baseline.is_some() {
        let (m, n) = match a.steps {
            Some(s) => (s, s),
            None => (cm.unwrap_or(5), cn.unwrap_or(5)),
        };
        if m == 0 || n == 0 {
            return Err(Error::Config("--steps must be at least 1".into()));
        }
        return Ok(Predictor::CopyLast {
            n_past: m,
            n_future: n,
        });
    }
    Err(Error::Config(
        "give --predictions, --weights or --baseline".into(),
    ))
}

fn eval_sequences(
    a: &EvalArgs,
    ctx: &Context,
    run_cfg: Option<&RunConfig>,
    chamfer: ChamferOptions,
    save: Option<ArtifactWriter>,
) -> Result<(Vec<SampleResult>, usize, Vec<SkippedWindow>)> {
    let set = match &a.sequence {
        Some(dir) => EvalSet::single(dir)?,
        None => {
            let ids = match (&a.sequences, run_cfg) {
                (Some(ids), _) => ids.clone(),
                (None, Some(c)) => c.test_sequences.clone(),
                (None, None) => Vec::new(),
            };
            EvalSet::open_root(&data_root(a.data_root.as_deref())?, &ids)?
        }
    };
    let mut pred = make_predictor(a, ctx, run_cfg)?;
    let base = match (run_cfg, &pred) {
        (Some(c), _) => c.sensor.clone(),
        (None, Predictor::Model { model, .. }) => model.sensor().clone(),
        (None, _) => SensorConfig::kitti(),
    };
    let cfg = a.sensor.apply(&base)?;
    let odometry = a
        .odometry
        .then(|| {
            let mut o = crate::odometry::OdometryConfig::for_sensor(&cfg);
            if let Some(v) = a.odometry_voxel {
                o.voxel_size = v;
            }
            o.validate().map(|_| o)
        })
        .transpose()?;
    let opts = EvalOptions {
        chamfer,
        limit: a.limit,
        shard: a.shard,
        save,
        odometry,
    };
    let (mut samples, total) = select_samples(&set, pred.n_past(), pred.n_future(), &opts)?;
    let mut skipped = Vec::new();
    if a.skip_invalid {
        (samples, skipped) = drop_invalid(&set, samples, &cfg);
        if samples.is_empty() {
            let first = skipped.first().map_or("", |s| s.reason.as_str());
            return Err(Error::Input(format!(
                "every window has an invalid scan (first: {first})"
            )));
        }
    }
    // No larger batch than there are samples: `--batch 1000000 --limit 2` plans for 2.
    pred.limit_batch(samples.len());
    let bar = indicatif::ProgressBar::new(samples.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} windows [{elapsed_precise} < {eta}] {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if a.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut progress = |done: &[SampleResult]| {
        bar.set_position(done.len() as u64);
        if let Some(cd) = done.last().map(|r| &r.metrics.chamfer) {
            let n = cd.len().max(1) as f64;
            bar.set_message(format!("last CD {:.3}", cd.iter().sum::<f64>() / n));
        }
    };
    let results = evaluate_samples(ctx, &set, &samples, &mut pred, &cfg, &opts, &mut progress)?;
    bar.finish_and_clear();
    Ok((results, total, skipped))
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
    if let Some(p) = &s.pose {
        t.push_str(&pose_table(p));
    }
    t
}

/// The pose-error rows (`--odometry`): L_P per step and its mean.
pub(super) fn pose_table(p: &crate::eval::PoseSummary) -> String {
    use std::fmt::Write;
    let mut t = String::from("pose error L_P [m^2] (README \"Odometry\")\n");
    let row = |t: &mut String, name: &str, v: &[f64], m: f64| {
        let _ = write!(t, "{name:>12}");
        for x in v {
            let _ = write!(t, " {x:>9.4}");
        }
        let _ = writeln!(t, " {m:>9.4}");
    };
    let _ = write!(t, "{:>12}", "step");
    for k in 1..=p.pose_error.len() {
        let _ = write!(t, " {:>9}", format!("t+{k}"));
    }
    let _ = writeln!(t, " {:>9}", "mean");
    if p.pose_error_of == "model" {
        row(&mut t, "prediction", &p.pose_error, p.pose_error_mean);
    }
    row(
        &mut t,
        "copy-last",
        &p.pose_error_copy_last,
        p.pose_error_copy_last_mean,
    );
    if let Some(a) = p.odometry_ape_m {
        let _ = writeln!(
            t,
            "odometry's own error (true clouds vs the data's poses): APE {a:.4} m"
        );
    }
    if p.pose_coasted > 0 {
        let _ = writeln!(
            t,
            "{} scans could not be registered (kept the constant-velocity guess)",
            p.pose_coasted
        );
    }
    t
}
