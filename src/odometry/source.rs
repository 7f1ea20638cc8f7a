//! The odometry over a stream of scans (`atppnet odometry`): every scan of a
//! [`ScanSource`] (opened by [`crate::formats::open_scans`], the one `--scans` rule:
//! KITTI / simulator folders, nuScenes sweeps, robot logs) in order through
//! [`Odometry`]; a scan that cannot be read or registered is an error naming it.

use super::{Odometry, OdometryConfig, Pose};
use crate::error::{Error, Result};
use crate::formats::ScanSource;

/// The poses of a source's scans.
#[derive(Clone, Debug)]
pub struct SourceOdometry {
    /// Each scan's label ([`ScanSource::label`]: its file name, or a log's topic and
    /// stamp), in the order registered.
    pub labels: Vec<String>,
    /// The LiDAR pose of each, relative to the first scan.
    pub poses: Vec<Pose>,
}

/// An error about scan `i` of `source`: named by its file for a folder, by its label
/// (topic and stamp) for a robot log.
fn scan_error(source: &ScanSource, i: usize, message: String) -> Error {
    match source {
        ScanSource::Folder(f) => match f.files.get(i) {
            Some(p) => Error::format(p, message),
            None => Error::Input(format!("scan {i}: {message}")),
        },
        #[cfg(feature = "logs")]
        ScanSource::Log(_) => Error::Input(format!("{}: {message}", source.label(i))),
    }
}

/// Runs `cfg`'s odometry over every scan of `source` (points as the source stores
/// them, in the sensor's frame); `progress(done, total)` after each scan.
pub fn odometry_over_scans(
    source: &ScanSource,
    cfg: &OdometryConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<SourceOdometry> {
    let mut odo = Odometry::new(*cfg)?;
    let total = source.len();
    let mut poses = Vec::with_capacity(total);
    let mut labels = Vec::with_capacity(total);
    for i in 0..total {
        // Read errors of a folder already name the file.
        let scan = source.read(i)?;
        if scan.is_empty() {
            return Err(scan_error(source, i, "is an empty scan (no points)".into()));
        }
        let pts: Vec<[f32; 3]> = scan.points.iter().map(|p| [p[0], p[1], p[2]]).collect();
        let pose = odo
            .register(&pts)
            .map_err(|e| scan_error(source, i, e.to_string()))?;
        poses.push(pose);
        labels.push(source.label(i));
        progress(i + 1, total);
    }
    Ok(SourceOdometry { labels, poses })
}
