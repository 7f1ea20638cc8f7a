//! `atppnet preprocess`: raw scans -> the reference's `range/`, `xyz/`, `intensity/`
//! `.npy` files, numbered in sorted input order.

use std::path::PathBuf;

use super::SensorArgs;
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
    /// Sensor geometry (`--sensor` is required here: it also picks the file format).
    #[command(flatten)]
    pub sensor: SensorArgs,
}

/// Runs `atppnet preprocess`.
pub fn run(a: &PreprocessArgs) -> Result<()> {
    let preset = a
        .sensor
        .sensor
        .as_deref()
        .ok_or_else(|| Error::Config("--sensor kitti|nuscenes is required".into()))?;
    let cfg = a.sensor.resolve(None)?;
    let format = if preset == "nuscenes" {
        ScanFormat::NuScenes
    } else {
        ScanFormat::Kitti
    };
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
            format!("no {format:?} scans in this folder"),
        ));
    }
    // Built in a temporary folder and moved into place at the end, so an interrupted
    // run never leaves a half-filled range/ that looks complete.
    let tmp = crate::data::temp_dir_beside(&a.out)?;
    let result = write_all(&files, format, &cfg, &tmp)
        .and_then(|stats| crate::data::install_dirs(&tmp, &a.out, &SUBDIRS).map(|()| stats));
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    let (dropped, pixels) = result?;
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
) -> Result<(usize, usize)> {
    for sub in SUBDIRS {
        let d = out.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    }
    let (h, w) = (cfg.height, cfg.width);
    let mut dropped = 0usize;
    let mut pixels = 0usize;
    for (i, f) in files.iter().enumerate() {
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
    Ok((dropped, pixels))
}
