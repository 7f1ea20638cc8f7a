//! Streaming a scan source to predicted clouds on disk, and summarising per-scan costs.

use std::path::{Path, PathBuf};

use super::{ScanCost, ScanInput, StreamPredictor};
use crate::cloud::{write_kitti_bin, write_ply};
use crate::error::{Error, Result};
use crate::formats::ScanSource;
use crate::metrics::quantile_linear;

/// How predicted clouds are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CloudFormat {
    /// KITTI velodyne `.bin`: `x, y, z, 0` as little-endian f32 per point.
    Bin,
    /// Binary little-endian PLY with `x, y, z`.
    Ply,
}

impl CloudFormat {
    /// The file extension (no dot).
    pub fn ext(self) -> &'static str {
        match self {
            CloudFormat::Bin => "bin",
            CloudFormat::Ply => "ply",
        }
    }

    /// Parses `bin` or `ply`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "bin" => Ok(CloudFormat::Bin),
            "ply" => Ok(CloudFormat::Ply),
            other => Err(Error::Input(format!(
                "cloud format `{other}`: expected bin or ply"
            ))),
        }
    }
}

/// Median and 95th percentile, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Quantiles {
    /// Median.
    pub median: f64,
    /// 95th percentile (numpy's linear method).
    pub p95: f64,
}

impl Quantiles {
    /// Of `v` (NaN when empty).
    pub fn of(v: &[f64]) -> Self {
        Self {
            median: quantile_linear(v, 0.5),
            p95: quantile_linear(v, 0.95),
        }
    }
}

/// Per-scan costs of the pushes that predicted: whole-push quantiles and stage medians.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct CostSummary {
    /// Pushes summarised.
    pub scans: usize,
    /// Whole push (all stages).
    pub per_scan_ms: Quantiles,
    /// Median of each stage, milliseconds.
    pub stages: ScanCost,
}

/// Summarises `costs` (typically the pushes that returned a prediction).
pub fn summarize_costs(costs: &[ScanCost]) -> CostSummary {
    let med =
        |f: fn(&ScanCost) -> f64| quantile_linear(&costs.iter().map(f).collect::<Vec<_>>(), 0.5);
    CostSummary {
        scans: costs.len(),
        per_scan_ms: Quantiles::of(&costs.iter().map(ScanCost::total_ms).collect::<Vec<_>>()),
        stages: ScanCost {
            projection_ms: med(|c| c.projection_ms),
            upload_ms: med(|c| c.upload_ms),
            encoder_ms: med(|c| c.encoder_ms),
            recurrent_ms: med(|c| c.recurrent_ms),
            readback_ms: med(|c| c.readback_ms),
            reprojection_ms: med(|c| c.reprojection_ms),
        },
    }
}

/// What [`predict_folder`] did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FolderSummary {
    /// What was read and predicted.
    #[serde(flatten)]
    pub totals: PredictTotals,
    /// Where they went.
    pub out: PathBuf,
    /// Cloud format.
    pub format: CloudFormat,
}

/// What a run of the streaming predictor over scans did, whatever it wrote to (a folder
/// of clouds, [`FolderSummary`], or a robot log, `robotlog::LogSummary`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct PredictTotals {
    /// Scans read.
    pub scans: usize,
    /// Scenes the source was split into.
    pub scenes: usize,
    /// Windows predicted (each gives N clouds).
    pub windows: usize,
    /// Clouds written.
    pub clouds: usize,
    /// Points in all clouds.
    pub points: usize,
    /// Per-scan cost of the pushes that predicted.
    pub cost: CostSummary,
}

/// Streams every scan of `source` through `stream` (reset at each scene start) and
/// writes each window's N clouds as `out/<frame>/<frame+k>.<ext>`, `frame` being the
/// 6-digit index (in the source's order) of the window's newest scan. `progress` is called
/// after each window with the number done so far. Each file is written atomically.
pub fn predict_folder(
    stream: &mut StreamPredictor,
    source: &ScanSource,
    out: &Path,
    format: CloudFormat,
    mut progress: impl FnMut(usize),
) -> Result<FolderSummary> {
    let mut costs = Vec::new();
    let (mut clouds, mut points) = (0, 0);
    stream.reset();
    let (scenes, projection) = (source.scenes(), source.projection());
    for i in 0..source.len() {
        if i > 0 && scenes[i] != scenes[i - 1] {
            stream.reset();
        }
        let scan = source.read(i)?;
        // `read` decoded the points, so a push error here is the GPU's.
        let Some(pred) = stream.push(ScanInput::Points(&scan.points, projection), i as u64)? else {
            continue;
        };
        let dir = out.join(format!("{i:06}"));
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        for step in &pred.steps {
            let path = dir.join(format!("{:06}.{}", i + step.ahead, format.ext()));
            match format {
                CloudFormat::Bin => write_kitti_bin(&path, &step.points, None)?,
                CloudFormat::Ply => write_ply(&path, &step.points, None)?,
            }
            clouds += 1;
            points += step.points.len();
        }
        costs.push(pred.cost);
        progress(costs.len());
    }
    Ok(FolderSummary {
        totals: PredictTotals {
            scans: source.len(),
            scenes: source.scene_count(),
            windows: costs.len(),
            clouds,
            points,
            cost: summarize_costs(&costs),
        },
        out: out.to_path_buf(),
        format,
    })
}
