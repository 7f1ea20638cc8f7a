//! `atppnet preprocess`: raw scans -> the reference's `range/`, `xyz/`, `intensity/`
//! `.npy` files, numbered in sorted input order.

use std::path::PathBuf;

use super::{SensorArgs, SensorPreset};
use crate::data::{
    nuscenes_to_reference_axes, project_with, read_scan, write_npy_f32, Precision, ScanFormat,
};
use crate::error::{Error, Result};

/// Arguments of `atppnet preprocess`.
#[derive(Debug, Clone, clap::Args)]
pub struct PreprocessArgs {
    /// Folder of raw scans (`*.bin` for KITTI, `*.pcd.bin` for nuScenes), or a KITTI
    /// sequence folder with a `velodyne/` subfolder.
    #[arg(long)]
    pub scans: PathBuf,
    /// Output folder; `range/`, `xyz/` and `intensity/` are created in it (pass
    /// `SEQ/processed` to get the reference's tree).
    #[arg(long)]
    pub out: PathBuf,
    /// Sensor geometry; `--sensor` (default kitti) also picks the file format.
    #[command(flatten)]
    pub sensor: SensorArgs,
    /// Print no progress bar and no summary (errors only).
    #[arg(long, short)]
    pub quiet: bool,
}

/// How a scan format is named in messages.
fn format_name(f: ScanFormat) -> &'static str {
    match f {
        ScanFormat::Kitti => "KITTI .bin",
        ScanFormat::NuScenes => "nuScenes .pcd.bin",
    }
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
    let preset = a.sensor.sensor.unwrap_or(SensorPreset::Kitti);
    let cfg = a.sensor.apply(&preset.config())?;
    let format = match preset {
        SensorPreset::Nuscenes => ScanFormat::NuScenes,
        SensorPreset::Kitti => ScanFormat::Kitti,
    };
    super::paths::check_output_dir("--out", &a.out)?;
    let dir = if a.scans.join("velodyne").is_dir() {
        a.scans.join("velodyne")
    } else {
        a.scans.clone()
    };
    let rd = std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, e))?;
    let mut files = Vec::new();
    for e in rd {
        let e = e.map_err(|err| Error::io(&dir, err))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let wanted = match format {
            ScanFormat::Kitti => name.ends_with(".bin"),
            ScanFormat::NuScenes => name.ends_with(".pcd.bin"),
        };
        if wanted && !name.starts_with('.') && e.path().is_file() {
            files.push(e.path());
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(Error::format(
            &dir,
            format!("no {} scans in this folder", format_name(format)),
        ));
    }
    // Built in a temporary folder and moved into place at the end, so an interrupted
    // run never leaves a half-filled range/ that looks complete.
    let tmp = crate::data::temp_dir_beside(&a.out)?;
    let result = write_all(&files, format, &cfg, &tmp, a.quiet)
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
        files.len(),
        a.out.display(),
        100.0 * pixels as f64 / (files.len() * h * w) as f64,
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
    files: &[PathBuf],
    format: ScanFormat,
    cfg: &crate::SensorConfig,
    out: &std::path::Path,
    quiet: bool,
) -> Result<(usize, usize)> {
    for sub in SUBDIRS {
        let d = out.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    }
    let (h, w) = (cfg.height, cfg.width);
    let mut dropped = 0usize;
    let mut pixels = 0usize;
    let bar = progress(files.len(), quiet);
    for (i, f) in files.iter().enumerate() {
        bar.inc(1);
        let mut scan = read_scan(f, format)?;
        dropped += scan.non_finite();
        let precision = match format {
            ScanFormat::Kitti => Precision::F32,
            ScanFormat::NuScenes => {
                nuscenes_to_reference_axes(&mut scan);
                Precision::F64
            }
        };
        let img = project_with(&scan.points, cfg, precision);
        pixels += img.valid_pixels();
        let name = format!("{i:06}.npy");
        write_npy_f32(&out.join("range").join(&name), &[h, w], &img.range)?;
        write_npy_f32(&out.join("xyz").join(&name), &[h, w, 4], &img.xyz)?;
        write_npy_f32(&out.join("intensity").join(&name), &[h, w], &img.intensity)?;
    }
    bar.finish_and_clear();
    Ok((dropped, pixels))
}
