//! `atppnet preprocess`: raw scans -> the reference's `range/`, `xyz/`, `intensity/`
//! `.npy` files, numbered in sorted input order.

use std::path::{Path, PathBuf};

use super::{SensorArgs, SensorPreset};
use crate::data::write_npy_f32;
use crate::error::{Error, Result};
use crate::formats::{open_scans, ScanOptions, ScanSource};

/// Arguments of `atppnet preprocess`.
#[derive(Debug, Clone, clap::Args)]
pub struct PreprocessArgs {
    /// Folder of raw scans (`*.bin` for KITTI, `*.pcd.bin` for nuScenes; the format is
    /// told by the file names), or a KITTI sequence folder with a `velodyne/` subfolder.
    #[arg(long)]
    pub scans: PathBuf,
    /// Output folder; `range/`, `xyz/` and `intensity/` are created in it (pass
    /// `SEQ/processed` to get the reference's tree).
    #[arg(long)]
    pub out: PathBuf,
    /// Sensor geometry (default: the preset of the scans' format, kitti for `*.bin`,
    /// nuscenes for `*.pcd.bin`).
    #[command(flatten)]
    pub sensor: SensorArgs,
    /// The PointCloud2 topic when `--scans` is a robot log (`.mcap` file or rosbag2
    /// folder); default: its only one.
    #[arg(long)]
    pub topic: Option<String>,
    /// Project the scans even when their field of view or beam count does not fit the
    /// sensor configuration (without it, a misfit is warned about).
    #[arg(long)]
    pub force_sensor: bool,
    /// Print no progress bar and no summary (errors only).
    #[arg(long, short)]
    pub quiet: bool,
}

/// A progress bar over `n` scans, hidden with `--quiet` (indicatif hides it by itself
/// when stderr is not a terminal).
fn progress(n: usize, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} scans [{elapsed_precise} < {eta}]",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Runs `atppnet preprocess`.
pub fn run(a: &PreprocessArgs) -> Result<()> {
    super::paths::check_output_dir("--out", &a.out)?;
    let opts = ScanOptions {
        topic: a.topic.clone(),
        ..Default::default()
    };
    let source = open_scans(&a.scans, &opts)?;
    let native = source.native_sensor();
    let preset = a.sensor.sensor.or(native).unwrap_or(SensorPreset::Kitti);
    let cfg = a.sensor.apply(&preset.config())?;
    if let Some(n) = native.filter(|&n| n != preset && !a.quiet) {
        eprintln!(
            "warning: {} holds {} (the {} format) but --sensor is {}; projecting with the {} geometry",
            a.scans.display(),
            source.describe(),
            n.name(),
            preset.name(),
            preset.name()
        );
    }
    if let Some(w) = source
        .check_sensor(&cfg, a.force_sensor)?
        .filter(|_| !a.quiet)
    {
        eprintln!("warning: {w}");
    }
    // Built in a temporary folder and moved into place at the end, so an interrupted
    // run never leaves a half-filled range/ that looks complete.
    let tmp = crate::data::temp_dir_beside(&a.out)?;
    let result = write_all(&source, &cfg, &tmp, a.quiet)
        .and_then(|stats| crate::data::install_dirs(&tmp, &a.out, &SUBDIRS).map(|()| stats));
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    let (dropped, pixels) = result?;
    if a.quiet {
        return Ok(());
    }
    let (h, w) = (cfg.height, cfg.width);
    eprintln!(
        "preprocessed {} scans into {} ({h}x{w}, {:.1}% pixels filled on average{})",
        source.len(),
        a.out.display(),
        100.0 * pixels as f64 / (source.len() * h * w) as f64,
        if dropped > 0 {
            format!(", {dropped} non-finite points dropped")
        } else {
            String::new()
        }
    );
    Ok(())
}

const SUBDIRS: [&str; 3] = ["range", "xyz", "intensity"];

/// Writes every scan's images under `out`; returns (non-finite points dropped, filled
/// pixels).
fn write_all(
    source: &ScanSource,
    cfg: &crate::SensorConfig,
    out: &Path,
    quiet: bool,
) -> Result<(usize, usize)> {
    for sub in SUBDIRS {
        let d = out.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    }
    let (h, w) = (cfg.height, cfg.width);
    let mut dropped = 0usize;
    let mut pixels = 0usize;
    let bar = progress(source.len(), quiet);
    let projection = source.projection();
    for i in 0..source.len() {
        bar.inc(1);
        let scan = source.read(i)?;
        dropped += scan.non_finite();
        let img = projection.project(&scan.points, cfg);
        pixels += img.valid_pixels();
        let name = format!("{i:06}.npy");
        write_npy_f32(&out.join("range").join(&name), &[h, w], &img.range)?;
        write_npy_f32(&out.join("xyz").join(&name), &[h, w, 4], &img.xyz)?;
        write_npy_f32(&out.join("intensity").join(&name), &[h, w], &img.intensity)?;
    }
    bar.finish_and_clear();
    Ok((dropped, pixels))
}
