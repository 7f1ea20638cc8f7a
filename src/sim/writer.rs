//! Writing a simulated drive as a KITTI odometry sequence.
//!
//! Layout (what KITTI loaders expect, plus a metadata file):
//! `velodyne/000000.bin ...` (float32 little-endian `x y z intensity` per point),
//! `poses.txt` (12 numbers per line, row-major 3x4, sensor frame of frame 0),
//! `times.txt` (seconds), `calib.txt` (`Tr` = identity: the poses already are LiDAR poses)
//! and `sim.json` (the configuration, for reproducibility).
//!
//! The sequence is written into a hidden sibling directory and renamed into place only
//! when complete, so an error (or a full disk) never leaves a half-written sequence
//! under the requested name.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use super::{SimConfig, Simulator};
use crate::error::{Error, Result};

/// What to do when the output directory already exists.
#[derive(Clone, Debug, Default)]
pub struct WriteOptions {
    /// Replace an existing non-empty directory (otherwise that is an error).
    pub overwrite: bool,
}

/// What was written.
#[derive(Clone, Debug)]
pub struct SequenceInfo {
    /// The sequence directory.
    pub dir: PathBuf,
    /// Points in each scan.
    pub points: Vec<usize>,
}

/// Simulates `cfg` and writes it to `dir` (created; must not exist or be empty).
pub fn write_sequence(dir: &Path, cfg: &SimConfig) -> Result<SequenceInfo> {
    write_sequence_with(dir, cfg, &WriteOptions::default(), |_, _| {})
}

/// [`write_sequence`] with options and a progress callback `(frames_done, frames)`.
pub fn write_sequence_with(
    dir: &Path,
    cfg: &SimConfig,
    opts: &WriteOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<SequenceInfo> {
    let sim = Simulator::new(cfg.clone())?;
    let name = dir
        .file_name()
        .ok_or_else(|| {
            Error::io(
                dir,
                io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "output path has no directory name",
                ),
            )
        })?
        .to_string_lossy()
        .into_owned();
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let existing = match fs::metadata(dir) {
        Ok(m) if !m.is_dir() => {
            return Err(Error::io(
                dir,
                io::Error::new(
                    io::ErrorKind::AlreadyExists,
                    "exists and is not a directory",
                ),
            ))
        }
        Ok(_) => {
            let empty = fs::read_dir(dir)
                .map_err(|e| Error::io(dir, e))?
                .next()
                .is_none();
            if !empty && !opts.overwrite {
                return Err(Error::io(
                    dir,
                    io::Error::new(
                        io::ErrorKind::AlreadyExists,
                        "directory is not empty (pass overwrite / --force to replace it)",
                    ),
                ));
            }
            Some(empty)
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => None,
        Err(e) => return Err(Error::io(dir, e)),
    };
    fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
    let tag = format!(
        "{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    );
    let tmp = parent.join(format!(".{name}.partial-{tag}"));
    fs::create_dir(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let result = fill(&tmp, &sim, &mut progress).and_then(|points| {
        publish(&tmp, dir, &parent, &name, &tag, existing)?;
        Ok(SequenceInfo {
            dir: dir.to_path_buf(),
            points,
        })
    });
    if result.is_err() {
        // Best effort: the error being returned matters more than a failed cleanup.
        let _ = fs::remove_dir_all(&tmp);
    }
    result
}

/// Writes every file of the sequence into `tmp`.
fn fill(
    tmp: &Path,
    sim: &Simulator,
    progress: &mut impl FnMut(usize, usize),
) -> Result<Vec<usize>> {
    let velo = tmp.join("velodyne");
    fs::create_dir(&velo).map_err(|e| Error::io(&velo, e))?;
    let n = sim.frames();
    let rate = sim.config().sensor.rate_hz;
    let mut poses = String::new();
    let mut times = String::new();
    let mut points = Vec::with_capacity(n);
    for k in 0..n {
        let scan = sim.scan(k)?;
        let mut bytes = Vec::with_capacity(scan.len() * 16);
        for p in &scan {
            for v in p {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        let path = velo.join(format!("{k:06}.bin"));
        fs::write(&path, &bytes).map_err(|e| Error::io(&path, e))?;
        points.push(scan.len());
        let pose = sim.pose(k)?;
        let line: Vec<String> = pose.iter().flatten().map(|v| format!("{v:.9e}")).collect();
        poses.push_str(&line.join(" "));
        poses.push('\n');
        times.push_str(&format!("{:.6e}\n", k as f64 / rate));
        progress(k + 1, n);
    }
    let write = |file: &str, text: &str| -> Result<()> {
        let path = tmp.join(file);
        fs::write(&path, text).map_err(|e| Error::io(&path, e))
    };
    write("poses.txt", &poses)?;
    write("times.txt", &times)?;
    write("calib.txt", "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n")?;
    let cfg = sim.config();
    let s = &cfg.sensor;
    let meta = serde_json::json!({
        "generator": concat!("atppnet ", env!("CARGO_PKG_VERSION"), " simulate"),
        "seed": cfg.seed,
        "frames": cfg.frames,
        "scenario": cfg.scenario.name(),
        "realism": cfg.realism.name(),
        "sensor": {
            "beams": s.beams, "columns": s.columns,
            "fov_up_deg": s.fov_up_deg, "fov_down_deg": s.fov_down_deg,
            "mount_height_m": s.mount_height, "rate_hz": s.rate_hz,
            "min_range_m": s.min_range, "max_range_m": s.max_range,
            "range_noise_m": s.range_noise, "dropout": s.dropout,
        },
        "points": points,
    });
    write("sim.json", &format!("{meta:#}\n"))?;
    Ok(points)
}

/// Moves the finished `tmp` to `dir`, replacing what was there (`existing`: `None` when
/// absent, `Some(empty)` otherwise) only once the new sequence is complete.
fn publish(
    tmp: &Path,
    dir: &Path,
    parent: &Path,
    name: &str,
    tag: &str,
    existing: Option<bool>,
) -> Result<()> {
    match existing {
        None => fs::rename(tmp, dir).map_err(|e| Error::io(dir, e)),
        Some(true) => {
            // Renaming onto an empty directory is not portable; remove it first.
            fs::remove_dir(dir).map_err(|e| Error::io(dir, e))?;
            fs::rename(tmp, dir).map_err(|e| Error::io(dir, e))
        }
        Some(false) => {
            let old = parent.join(format!(".{name}.old-{tag}"));
            fs::rename(dir, &old).map_err(|e| Error::io(dir, e))?;
            if let Err(e) = fs::rename(tmp, dir) {
                // Put the previous sequence back so the caller is left where it started.
                let _ = fs::rename(&old, dir);
                return Err(Error::io(dir, e));
            }
            fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))
        }
    }
}
