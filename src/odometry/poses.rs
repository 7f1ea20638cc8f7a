//! KITTI pose files: one pose per line, the 12 numbers of the top 3x4 of the 4x4
//! matrix, row-major, separated by spaces (what `evo_ape kitti` reads). KITTI's
//! ground truth is of the left camera; `calib.txt`'s `Tr` (LiDAR -> camera) turns it
//! into LiDAR poses as `Tr^-1 P Tr`.

use std::io::Write;
use std::path::Path;

use super::se3::Pose;
use crate::data::{atomic_write_with, read_capped};
use crate::error::{Error, Result};

/// Largest pose or calibration file read (a KITTI sequence's is ~500 KiB).
const MAX_POSE_FILE_BYTES: u64 = 1 << 28;

fn read_text(path: &Path, what: &str) -> Result<String> {
    let bytes = read_capped(path, MAX_POSE_FILE_BYTES, what)?;
    String::from_utf8(bytes).map_err(|_| Error::format(path, "is not UTF-8 text"))
}

fn parse_12(path: &Path, line_no: usize, fields: &[&str]) -> Result<Pose> {
    if fields.len() != 12 {
        return Err(Error::format(
            path,
            format!("line {line_no}: {} numbers, a pose has 12", fields.len()),
        ));
    }
    let mut m = [0.0f64; 12];
    for (v, f) in m.iter_mut().zip(fields) {
        *v = f
            .parse()
            .ok()
            .filter(|x: &f64| x.is_finite())
            .ok_or_else(|| {
                Error::format(
                    path,
                    format!("line {line_no}: `{f}` is not a finite number"),
                )
            })?;
    }
    Ok(Pose::from_row_major(&m))
}

/// Reads a KITTI pose file (blank lines ignored; an error names the file and line).
pub fn read_kitti_poses(path: &Path) -> Result<Vec<Pose>> {
    let text = read_text(path, "a pose file")?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if !fields.is_empty() {
            out.push(parse_12(path, i + 1, &fields)?);
        }
    }
    Ok(out)
}

/// Writes `poses` as a KITTI pose file, atomically.
pub fn write_kitti_poses(path: &Path, poses: &[Pose]) -> Result<()> {
    atomic_write_with(path, |w: &mut dyn Write| {
        for p in poses {
            let line: Vec<String> = p
                .to_row_major()
                .iter()
                .map(|v| format!("{v:.12e}"))
                .collect();
            writeln!(w, "{}", line.join(" "))?;
        }
        Ok(())
    })
}

/// The `Tr:` (LiDAR -> camera) line of a KITTI `calib.txt`.
pub fn read_calib_tr(path: &Path) -> Result<Pose> {
    let text = read_text(path, "a calibration file")?;
    for (i, line) in text.lines().enumerate() {
        if let Some(rest) = line.trim_start().strip_prefix("Tr:") {
            let fields: Vec<&str> = rest.split_whitespace().collect();
            return parse_12(path, i + 1, &fields);
        }
    }
    Err(Error::format(path, "has no `Tr:` line (LiDAR -> camera)"))
}

/// Camera poses to LiDAR poses: `Tr^-1 P Tr` each.
pub fn camera_to_lidar(poses: &[Pose], tr: &Pose) -> Vec<Pose> {
    let inv = tr.inverse();
    poses.iter().map(|p| inv.compose(p).compose(tr)).collect()
}

/// Reads ground-truth poses for the LiDAR: `poses` converted by `calib`'s `Tr` when a
/// calibration file is given.
pub fn read_lidar_poses(poses: &Path, calib: Option<&Path>) -> Result<Vec<Pose>> {
    let p = read_kitti_poses(poses)?;
    Ok(match calib {
        Some(c) => camera_to_lidar(&p, &read_calib_tr(c)?),
        None => p,
    })
}

/// The LiDAR poses of a scan folder, if it has them, and the file they came from:
/// `poses.txt` in the folder (or, for a folder named `velodyne`, beside it), converted by
/// the `calib.txt` next to it when there is one (KITTI's are camera poses; the
/// simulator's `Tr` is the identity).
pub fn poses_beside_scans(dir: &Path) -> Result<Option<(Vec<Pose>, std::path::PathBuf)>> {
    let beside = dir
        .parent()
        .filter(|_| dir.file_name().is_some_and(|n| n == "velodyne"));
    for d in [Some(dir), beside].into_iter().flatten() {
        let p = d.join("poses.txt");
        if p.is_file() {
            let calib = d.join("calib.txt");
            let poses = read_lidar_poses(&p, calib.is_file().then_some(calib.as_path()))?;
            return Ok(Some((poses, p)));
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let dir = std::env::temp_dir().join(format!("atppnet-poses-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("p.txt");
        let poses = vec![Pose::IDENTITY, Pose::exp(&[1.0, 2.0, 3.0, 0.1, 0.2, 0.3])];
        write_kitti_poses(&f, &poses).unwrap();
        let back = read_kitti_poses(&f).unwrap();
        for (a, b) in poses.iter().zip(&back) {
            for (x, y) in a.to_row_major().iter().zip(b.to_row_major()) {
                assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0));
            }
        }
        std::fs::write(&f, "1 0 0 0 0 1 0 0 0 0 1\n").unwrap();
        let e = read_kitti_poses(&f).unwrap_err().to_string();
        assert!(
            e.contains("p.txt") && e.contains("line 1") && e.contains("11 numbers"),
            "{e}"
        );
        // Tr^-1 P Tr with Tr = a pure translation leaves rotation-free poses unchanged.
        let tr = Pose::exp(&[0.3, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let p = Pose::exp(&[5.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(camera_to_lidar(&[p], &tr)[0].t, p.t);
        std::fs::remove_dir_all(&dir).ok();
    }
}
