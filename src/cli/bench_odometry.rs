//! `atppnet bench --odometry`: frames per second of [`crate::odometry`] over whole
//! drives of 64x2048 clouds, optionally interleaved with KISS-ICP (the pinned
//! `tools/reference/odometry_ref.py kiss`) on the same clouds in the same run.

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::bench::BenchArgs;
use crate::error::{Error, Result};
use crate::formats::{open_scans, ScanOptions};
use crate::odometry::{Odometry, OdometryConfig};

/// The clouds: `--scans` (its first `--frames` scans) or a simulated KITTI city drive.
fn clouds(a: &BenchArgs) -> Result<(Vec<Vec<[f32; 3]>>, String)> {
    let xyz = |pts: &[[f32; 4]]| pts.iter().map(|p| [p[0], p[1], p[2]]).collect::<Vec<_>>();
    if let Some(dir) = &a.scans {
        // The one `--scans` rule (folders and robot logs), as `atppnet odometry`.
        let source = open_scans(dir, &ScanOptions::default())?;
        let out: Result<Vec<_>> = (0..source.len().min(a.frames))
            .map(|i| source.read(i).map(|s| xyz(&s.points)))
            .collect();
        return Ok((out?, dir.display().to_string()));
    }
    let sim = crate::sim::Simulator::new(crate::sim::SimConfig {
        seed: 20,
        frames: a.frames,
        ..Default::default()
    })?;
    let out: Result<Vec<_>> = (0..a.frames)
        .map(|k| sim.scan(k).map(|s| xyz(&s)))
        .collect();
    Ok((
        out?,
        format!("simulated city drive (seed 20, {} frames)", a.frames),
    ))
}

/// One KISS-ICP run through the reference script: its frames per second.
fn kiss_fps(python: &Path, dir: &Path, frames: usize) -> Result<f64> {
    let script = Path::new("tools/reference/odometry_ref.py");
    let out = std::process::Command::new(python)
        .arg(script)
        .args([
            "kiss",
            &dir.to_string_lossy(),
            "--frames",
            &frames.to_string(),
        ])
        .output()
        .map_err(|e| Error::io(python, e))?;
    if !out.status.success() {
        return Err(Error::Input(format!(
            "{} {} failed (run from the repository root): {}",
            python.display(),
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        )));
    }
    let j: serde_json::Value = serde_json::from_slice(&out.stdout)
        .map_err(|e| Error::Input(format!("kiss-icp output is not JSON: {e}")))?;
    j["fps"]
        .as_f64()
        .ok_or_else(|| Error::Input("kiss-icp output has no `fps`".into()))
}

/// Runs `bench --odometry`.
pub fn run(a: &BenchArgs) -> Result<()> {
    if a.frames < 2 || a.iters == 0 {
        return Err(Error::Config(
            "--frames must be at least 2 and --iters at least 1".into(),
        ));
    }
    let kiss_dir: Option<PathBuf> = match (&a.kiss_icp, &a.scans) {
        (Some(_), None) => {
            return Err(Error::Config(
                "--kiss-icp needs --scans (the same clouds for both)".into(),
            ))
        }
        (Some(_), Some(d)) => Some(d.clone()),
        _ => None,
    };
    let (clouds, what) = clouds(a)?;
    let points = clouds.iter().map(|c| c.len()).sum::<usize>() / clouds.len().max(1);
    let mut cfg = OdometryConfig::for_max_range(85.0);
    cfg.threads = a.odometry_threads;
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for _ in 0..a.iters {
        let mut odo = Odometry::new(cfg)?;
        let t = Instant::now();
        for c in &clouds {
            odo.register(c)?;
        }
        ours.push(clouds.len() as f64 / t.elapsed().as_secs_f64());
        if let (Some(py), Some(d)) = (&a.kiss_icp, &kiss_dir) {
            theirs.push(kiss_fps(py, d, clouds.len())?);
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    let (mo, mt) = (med(&mut ours), med(&mut theirs));
    if a.json {
        let j = serde_json::json!({
            "clouds": what,
            "frames": clouds.len(),
            "points_per_cloud": points,
            "voxel_size_m": cfg.voxel_size,
            "threads": cfg.threads,
            "rounds": a.iters,
            "fps": ours,
            "fps_median": mo,
            "kiss_icp_fps": theirs,
            "kiss_icp_fps_median": mt,
        });
        println!("{j}");
    } else {
        println!(
            "odometry over {what}: {} frames, {points} points per cloud, voxel {} m",
            clouds.len(),
            cfg.voxel_size
        );
        println!(
            "atppnet   {:.2} frames/s (median of {} rounds: {:?})",
            mo.unwrap_or(f64::NAN),
            a.iters,
            ours
        );
        if let Some(t) = mt {
            println!("kiss-icp  {t:.2} frames/s (median, same clouds, interleaved: {theirs:?})");
        }
    }
    Ok(())
}
