//! The odometry over a folder of scans (`atppnet odometry`): every scan in file-name
//! order through [`Odometry`]; a scan that cannot be read or registered is an error
//! naming its file.

use std::path::{Path, PathBuf};

use super::{Odometry, OdometryConfig, Pose};
use crate::data::{read_scan, Sequence, SequenceLayout};
use crate::error::{Error, Result};

/// The poses of a folder's scans.
#[derive(Clone, Debug)]
pub struct FolderOdometry {
    /// The scan files, in the order registered.
    pub files: Vec<PathBuf>,
    /// The LiDAR pose of each, relative to the first scan.
    pub poses: Vec<Pose>,
}

/// Runs `cfg`'s odometry over the raw scans of `dir` (`velodyne/*.bin`, `*.pcd.bin` or
/// `*.bin`, as [`Sequence::open`] finds them); `progress(done, total)` after each scan.
pub fn odometry_over_folder(
    dir: &Path,
    cfg: &OdometryConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<FolderOdometry> {
    let seq = Sequence::open(dir)?;
    let SequenceLayout::Raw(format) = seq.layout else {
        return Err(Error::format(
            dir,
            "holds processed range/*.npy images; the odometry reads raw scans (velodyne/*.bin or *.pcd.bin)",
        ));
    };
    let mut odo = Odometry::new(*cfg)?;
    let mut poses = Vec::with_capacity(seq.files.len());
    for (i, f) in seq.files.iter().enumerate() {
        let scan = read_scan(f, format)?;
        if scan.is_empty() {
            return Err(Error::format(f, "is an empty scan (no points)"));
        }
        let pts: Vec<[f32; 3]> = scan.points.iter().map(|p| [p[0], p[1], p[2]]).collect();
        let pose = odo
            .register(&pts)
            .map_err(|e| Error::format(f, e.to_string()))?;
        poses.push(pose);
        progress(i + 1, seq.files.len());
    }
    Ok(FolderOdometry {
        files: seq.files,
        poses,
    })
}
