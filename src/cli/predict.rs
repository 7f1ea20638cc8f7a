//! `atppnet predict`: past range images in, rv and mask logits out (`--input`), or a
//! folder of raw scans in, predicted clouds out (`--scans`, the streaming predictor).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use clap::Args;

use super::{GpuArgs, KernelArgs, SensorArgs};
use crate::error::{Error, Result};
use crate::formats::{open_scans, ScanOptions, ScanSource};
use crate::model::{Model, ModelOptions};
use crate::robotlog::{is_mcap_path, predict_log};
use crate::session::Session;
use crate::stream::{predict_folder, CloudFormat, StreamPredictor};
use crate::tensors::{write_f32, TensorFile};

/// Flags of `atppnet predict`.
#[derive(Args, Debug)]
pub struct PredictArgs {
    /// Checkpoint (safetensors, original state-dict names); default: the shipped demo
    /// weights (16 x 512, trained on simulated drives).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Input safetensors holding `past` f32 [B, M, C, H, W] (channel 0 = range, -1 = empty).
    #[arg(
        long,
        required_unless_present = "scans",
        conflicts_with = "scans",
        requires = "output"
    )]
    pub input: Option<PathBuf>,
    /// Output safetensors: `rv` and `mask_logits` f32 [B, N, H, W], config in metadata.
    #[arg(long, requires = "input")]
    pub output: Option<PathBuf>,
    /// A folder of raw scans (`velodyne/*.bin`, `*.bin` or nuScenes `*.pcd.bin`, sorted by
    /// name): every M consecutive scans of one scene give N predicted clouds.
    #[arg(long, requires = "out")]
    pub scans: Option<PathBuf>,
    /// Where `--scans` writes `<frame>/<frame+k>.<ext>` (frame: 6-digit index of the
    /// window's newest scan in sorted order; k = 1..N).
    #[arg(long, requires = "scans")]
    pub out: Option<PathBuf>,
    /// Cloud format of `--scans`: bin (KITTI float32 x, y, z, 0) or ply.
    #[arg(long, default_value = "bin", requires = "scans")]
    pub format: String,
    /// Scene list for `--scans` (one line per scan: `<scene>` in sorted order, or
    /// `<scan file> <scene>`); windows never cross scenes. Without it nuScenes folders are
    /// split where the sweeps' timestamps jump by more than 3 sweeps.
    #[arg(long, requires = "scans")]
    pub scenes: Option<PathBuf>,
    /// The PointCloud2 topic of a robot log given as `--scans` (`.mcap` file or rosbag2
    /// folder); default: its only one.
    #[arg(long, requires = "scans")]
    pub topic: Option<String>,
    /// With `--out X.mcap`: the input topics copied unchanged into the output log
    /// (comma-separated; default: the scans' topic and /tf, /tf_static when present).
    #[arg(long, requires = "scans", value_delimiter = ',')]
    pub copy_topics: Option<Vec<String>>,
    /// Project `--scans` even when their field of view or beam count does not fit the
    /// model's range image (a folder is then only warned about).
    #[arg(long, requires = "scans")]
    pub force_sensor: bool,
    /// Print a JSON summary of `--scans` on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub sensor: SensorArgs,
    #[command(flatten)]
    pub kernel: KernelArgs,
    #[command(flatten)]
    pub gpu: GpuArgs,
}

/// Loads a model applying CLI sensor overrides.
pub fn load_model(weights: &std::path::Path, sensor: &SensorArgs, winograd: bool) -> Result<Model> {
    let plain = ModelOptions {
        winograd,
        ..ModelOptions::default()
    };
    let base = Model::load_with(weights, &plain)?;
    if !sensor.any() {
        return Ok(base);
    }
    let s = sensor.apply(base.sensor())?;
    Model::load_with(
        weights,
        &ModelOptions {
            sensor: Some(s),
            winograd,
        },
    )
}

/// Runs `predict`.
pub fn run(a: &PredictArgs) -> Result<()> {
    // Outputs are checked before the model loads or the GPU starts.
    if let Some(output) = &a.output {
        super::paths::check_output_file("--output", output)?;
    }
    if let Some(out) = &a.out {
        if is_mcap_path(out) {
            super::paths::check_output_file("--out", out)?;
        } else {
            super::paths::check_output_dir("--out", out)?;
        }
    }
    let weights = match &a.weights {
        Some(w) => w.clone(),
        None => crate::demo::default_weights()?,
    };
    match (&a.scans, &a.out, &a.input, &a.output) {
        (Some(scans), Some(out), _, _) => run_scans(a, &weights, scans, out),
        (_, _, Some(input), Some(output)) => run_tensor(
            a,
            &load_model(&weights, &a.sensor, a.kernel.winograd_weights())?,
            input,
            output,
        ),
        _ => Err(Error::Input(
            "predict needs --input and --output, or --scans and --out".into(),
        )),
    }
}

/// `--scans DIR --out DIR`: the streaming predictor over a scan folder or a robot log.
/// The scans are opened (a log indexed, its topic chosen) before the model loads, so a
/// wrong path or topic fails at once.
fn run_scans(a: &PredictArgs, weights: &Path, scans: &Path, out: &Path) -> Result<()> {
    let format = CloudFormat::parse(&a.format)?;
    let source = open_scans(
        scans,
        &ScanOptions {
            scene_list: a.scenes.clone(),
            topic: a.topic.clone(),
        },
    )?;
    let log = log_of(&source);
    if let Some(log) = log {
        for w in log.warnings() {
            eprintln!("warning: {w}");
        }
    }
    if is_mcap_path(out) && log.is_none() {
        return Err(Error::Input(format!(
            "--out {}: an MCAP output takes a robot log as --scans (an .mcap file or a rosbag2 folder); {} holds {}",
            out.display(),
            scans.display(),
            source.describe()
        )));
    }
    let model = &load_model(weights, &a.sensor, a.kernel.winograd_weights())?;
    let m = model.n_past();
    let windows = source.windows(m).len();
    if windows == 0 {
        return Err(Error::Input(format!(
            "{}: {} scans in {} scene(s) are too few for one window of {m}",
            scans.display(),
            source.len(),
            source.scene_count()
        )));
    }
    if let Some(w) = source.check_sensor(model.sensor(), a.force_sensor)? {
        eprintln!("warning: {w}");
    }
    let ctx = a.gpu.context()?;
    let opts = crate::StreamOptions {
        tuning: Some(a.kernel.tuning(&ctx)),
        precision: a.kernel.precision.precision(),
        ..Default::default()
    };
    let mut stream = StreamPredictor::with_options(&ctx, model, model.sensor(), &opts)?;
    let bar = indicatif::ProgressBar::new(windows as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} windows [{elapsed_precise} < {eta}] {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let progress = |k: usize| bar.set_position(k as u64);
    let summary = match log.filter(|_| is_mcap_path(out)) {
        Some(log) => {
            let copy = a
                .copy_topics
                .clone()
                .unwrap_or_else(|| log.default_copy_topics());
            predict_log(&mut stream, log, out, &copy, progress).map(|s| Summary::Log(Box::new(s)))
        }
        None => predict_folder(&mut stream, &source, out, format, progress).map(Summary::Folder),
    };
    bar.finish_and_clear();
    let summary = summary?;
    let t = match &summary {
        Summary::Folder(s) => &s.totals,
        Summary::Log(s) => &s.totals,
    };
    if a.json {
        let js = serde_json::json!({
            "adapter": ctx.info().name,
            "backend": format!("{:?}", ctx.info().backend),
            "weights": a.weights.as_ref().map_or_else(|| "demo".into(), |p| p.display().to_string()),
            "past": m,
            "future": model.n_future(),
            "height": model.sensor().height,
            "width": model.sensor().width,
            "summary": summary,
        });
        println!("{js}");
    } else {
        eprintln!(
            "wrote {} clouds ({} points) for {} windows of {} scans in {} scene(s) to {}; per scan median {:.1} ms, p95 {:.1} ms on {}",
            t.clouds,
            t.points,
            t.windows,
            t.scans,
            t.scenes,
            out.display(),
            t.cost.per_scan_ms.median,
            t.cost.per_scan_ms.p95,
            ctx.info().name
        );
    }
    Ok(())
}

/// What `--scans` wrote: a folder of clouds, or an MCAP log.
#[derive(serde::Serialize)]
#[serde(untagged)]
enum Summary {
    Folder(crate::stream::FolderSummary),
    Log(Box<crate::robotlog::LogSummary>),
}

/// The robot log behind `source`, if it is one.
fn log_of(source: &ScanSource) -> Option<&crate::robotlog::RobotLog> {
    match source {
        ScanSource::Log(l) => Some(l),
        _ => None,
    }
}

/// `--input FILE --output FILE`: one forward on a `past` tensor.
fn run_tensor(a: &PredictArgs, model: &Model, input_path: &Path, output: &Path) -> Result<()> {
    let input = TensorFile::read(input_path)?;
    let past = input.f32("past")?;
    if past.shape.len() != 5 {
        return Err(Error::tensor(
            "past",
            format!(
                "in {} has shape {:?}, expected [B, M, C, H, W]",
                input_path.display(),
                past.shape
            ),
        ));
    }
    let s = &past.shape;
    check_size_flags(a, input_path, s)?;
    model
        .check_shape(s[0], s[1], s[2], s[3], s[4])
        .map_err(|e| Error::tensor("past", format!("in {}: {e}", input_path.display())))?;
    if let Some(i) = past.data.iter().position(|v| !v.is_finite()) {
        return Err(Error::tensor(
            "past",
            format!(
                "in {} holds {} at flat index {i}",
                input_path.display(),
                past.data[i]
            ),
        ));
    }
    let ctx = a.gpu.context()?;
    let opts = crate::SessionOptions {
        channels: Some(s[2]),
        ..a.kernel.session_options(&ctx)
    };
    let mut sess = Session::with_options(&ctx, model, s[0], s[3], s[4], &opts)?;
    let pred = sess.predict(&past.data)?;
    let shape = pred.shape();
    let mut meta = HashMap::new();
    let yaml = model
        .config_yaml()
        .map(str::to_string)
        .unwrap_or_else(|| crate::model::synth::ArchSpec::kitti().yaml(model.sensor()));
    meta.insert("config".to_string(), yaml);
    let sn = model.sensor();
    meta.insert(
        "sensor".to_string(),
        format!(
            "{{\"fov_up\":{},\"fov_down\":{},\"min_range\":{},\"max_range\":{},\"mask_threshold\":{}}}",
            sn.fov_up, sn.fov_down, sn.min_range, sn.max_range, sn.mask_threshold
        ),
    );
    meta.insert(
        "adapter".to_string(),
        format!("{} ({:?})", ctx.info().name, ctx.info().backend),
    );
    write_f32(
        output,
        &[
            ("rv", &shape, &pred.rv),
            ("mask_logits", &shape, &pred.mask_logits),
        ],
        &meta,
    )?;
    eprintln!(
        "wrote {} (rv, mask_logits {:?}) on {}",
        output.display(),
        shape,
        ctx.info().name
    );
    Ok(())
}

/// `--height` / `--width` cannot change the image size here (it is `past`'s shape), so
/// they must agree with it instead of being silently ignored.
fn check_size_flags(a: &PredictArgs, input: &Path, shape: &[usize]) -> Result<()> {
    for (flag, v, have) in [
        ("--height", a.sensor.height, shape[3]),
        ("--width", a.sensor.width, shape[4]),
    ] {
        if let Some(v) = v.filter(|&v| v != have) {
            return Err(Error::Config(format!(
                "{flag} {v} disagrees with `past` in {} ({shape:?}): predict takes the image size from the input",
                input.display()
            )));
        }
    }
    Ok(())
}
