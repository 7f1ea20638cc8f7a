//! A `--scans` path opened as a sequence of scans, whatever holds them: [`open_scans`]
//! is the one rule every command that takes `--scans` uses.
//!
//! Robot logs are one more [`ScanSource`] (`crate::robotlog`, the `logs` feature): an
//! `.mcap` file or a rosbag2 folder (`metadata.yaml`) is recognised first in
//! [`open_scans`] (a `.db3` or ROS 1 `.bag` too, refused there with its conversion
//! command) and opened for `opts.topic`; label: the topic and stamp, stamp: the
//! header's, scenes: from stamp gaps, projection: [`Projection::SENSOR_F32`].

use std::path::{Path, PathBuf};

use super::{Projection, ScanFolder, ScanWindow, SensorPreset};
use crate::config::SensorConfig;
use crate::data::{RangeImage, Scan};
use crate::error::{Error, Result};

/// How [`open_scans`] opens a path.
#[derive(Clone, Debug, Default)]
pub struct ScanOptions {
    /// A scene list file (`predict --scenes`, see [`super::scenes_from_list`]) replacing
    /// the source's own scenes.
    pub scene_list: Option<PathBuf>,
    /// The point-cloud topic of a robot log (`--topic`); an error for a folder.
    pub topic: Option<String>,
}

/// Scans in order, each with its points, a label, an optional stamp and a scene.
#[derive(Clone, Debug)]
pub enum ScanSource {
    /// A folder of raw scan files.
    Folder(ScanFolder),
    /// A robot log's PointCloud2 topic (`crate::robotlog`).
    #[cfg(feature = "logs")]
    Log(std::sync::Arc<crate::robotlog::RobotLog>),
}

/// Whether `path` is a robot log (an `.mcap` file, a folder with `metadata.yaml`, or a
/// `.db3` / ROS 1 `.bag` that the log reader refuses with its conversion command).
fn is_log(path: &Path) -> bool {
    if path.is_dir() {
        return path.join("metadata.yaml").is_file();
    }
    let name = path.file_name().map(|n| n.to_string_lossy().to_lowercase());
    let name = name.unwrap_or_default();
    [".mcap", ".db3", ".bag", "metadata.yaml"]
        .iter()
        .any(|s| name.ends_with(s))
}

#[cfg(feature = "logs")]
fn open_log(path: &Path, opts: &ScanOptions) -> Result<ScanSource> {
    if let Some(list) = &opts.scene_list {
        return Err(Error::Input(format!(
            "--scenes {}: {} is a robot log, split into scenes at stamp gaps; a scene list is for scan folders",
            list.display(),
            path.display()
        )));
    }
    let log = crate::robotlog::RobotLog::open(path, opts.topic.as_deref())?;
    Ok(ScanSource::Log(std::sync::Arc::new(log)))
}

#[cfg(not(feature = "logs"))]
fn open_log(path: &Path, _opts: &ScanOptions) -> Result<ScanSource> {
    Err(Error::format(
        path,
        "is a robot log; this build has no `logs` feature to read it",
    ))
}

/// Opens the scans at `path`: today a folder of raw scans ([`ScanFolder::open`]: the
/// format from the file names, scenes from the format's stamps), then `opts` applied.
/// Errors name the path.
pub fn open_scans(path: &Path, opts: &ScanOptions) -> Result<ScanSource> {
    // Robot logs are recognised here, before the folders (see the module docs).
    if is_log(path) {
        return open_log(path, opts);
    }
    let folder = ScanFolder::open(path)?;
    if let Some(topic) = &opts.topic {
        return Err(Error::Input(format!(
            "--topic {topic}: {} is a folder of {} scans; a topic names the point clouds of a robot log",
            path.display(),
            folder.format.describe()
        )));
    }
    let folder = match &opts.scene_list {
        Some(list) => folder.with_scene_list(list)?,
        None => folder,
    };
    Ok(ScanSource::Folder(folder))
}

impl ScanSource {
    /// Number of scans.
    pub fn len(&self) -> usize {
        match self {
            ScanSource::Folder(f) => f.len(),
            #[cfg(feature = "logs")]
            ScanSource::Log(l) => l.len(),
        }
    }

    /// Whether there are no scans.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// What the scans are, for messages (`KITTI .bin scans`).
    pub fn describe(&self) -> String {
        match self {
            ScanSource::Folder(f) => format!("{} scans", f.format.describe()),
            #[cfg(feature = "logs")]
            ScanSource::Log(l) => format!("PointCloud2 scans of {}", l.topic()),
        }
    }

    /// Scan `i` in messages and output names: its file name.
    pub fn label(&self, i: usize) -> String {
        match self {
            ScanSource::Folder(f) => f.files.get(i).map_or_else(
                || format!("scan {i}"),
                |p| {
                    p.file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .into_owned()
                },
            ),
            #[cfg(feature = "logs")]
            ScanSource::Log(l) => match i < l.len() {
                true => format!(
                    "{} {}",
                    l.topic(),
                    crate::robotlog::format_stamp(l.stamp_ns(i))
                ),
                false => format!("scan {i}"),
            },
        }
    }

    /// The time scan `i` was taken, nanoseconds, where the source has stamps
    /// (nuScenes file names; KITTI folders have none).
    pub fn stamp_ns(&self, i: usize) -> Option<u64> {
        match self {
            ScanSource::Folder(f) => f
                .files
                .get(i)
                .and_then(|p| f.format.stamp_us(p))
                .and_then(|us| us.checked_mul(1000)),
            #[cfg(feature = "logs")]
            ScanSource::Log(l) => (i < l.len()).then(|| l.stamp_ns(i)),
        }
    }

    /// Scene number of each scan (non-decreasing, from 0).
    pub fn scenes(&self) -> &[usize] {
        match self {
            ScanSource::Folder(f) => &f.scenes,
            #[cfg(feature = "logs")]
            ScanSource::Log(l) => l.scenes(),
        }
    }

    /// Number of scenes.
    pub fn scene_count(&self) -> usize {
        self.scenes().last().map_or(0, |s| s + 1)
    }

    /// Every window of `m` consecutive scans inside one scene, in order.
    pub fn windows(&self, m: usize) -> Vec<ScanWindow> {
        super::windows_in_scenes(self.scenes(), m)
    }

    /// The points of scan `i`, axes as the source stores them (see
    /// [`ScanSource::projection`]).
    pub fn read(&self, i: usize) -> Result<Scan> {
        match self {
            ScanSource::Folder(f) => f.read(i),
            #[cfg(feature = "logs")]
            ScanSource::Log(l) => l.read(i),
        }
    }

    /// How this source's points are projected (its format's axes and precision).
    pub fn projection(&self) -> Projection {
        match self {
            ScanSource::Folder(f) => f.format.projection(),
            // ROS sensor frames (REP 103: x forward, z up) are KITTI's velodyne axes.
            #[cfg(feature = "logs")]
            ScanSource::Log(_) => Projection::SENSOR_F32,
        }
    }

    /// Reads scan `i` and projects it as its format's reference preprocessing does.
    pub fn project(&self, i: usize, cfg: &SensorConfig) -> Result<RangeImage> {
        Ok(self.projection().project(&self.read(i)?.points, cfg))
    }

    /// Whether the scans' sensor fits `cfg` ([`super::check_sensor_fit`] over the first
    /// [`super::FIT_CLOUDS`] scans): `Ok(None)` when it does or when `force`
    /// (`--force-sensor`), else a warning for a folder (what worked before keeps
    /// working); a robot log's arm refuses with the same words.
    pub fn check_sensor(&self, cfg: &SensorConfig, force: bool) -> Result<Option<String>> {
        if force {
            return Ok(None);
        }
        let scans = (0..self.len().min(super::FIT_CLOUDS))
            .map(|i| self.read(i))
            .collect::<Result<Vec<_>>>()?;
        let clouds = scans.iter().map(|s| s.points.as_slice());
        let Some(est) = super::SensorEstimate::from_clouds(clouds, cfg.max_range) else {
            return Ok(None);
        };
        let (what, strict) = match self {
            ScanSource::Folder(f) => (
                f.files
                    .first()
                    .and_then(|p| p.parent())
                    .map_or_else(String::new, |d| d.display().to_string()),
                false,
            ),
            // A log has no working behaviour to keep: a misfit is refused (issue 18).
            #[cfg(feature = "logs")]
            ScanSource::Log(log) => (log.path().display().to_string(), true),
        };
        super::check_sensor_fit(&what, &est, cfg, strict)
    }

    /// The sensor preset the source's format implies, if any (a folder's format does).
    pub fn native_sensor(&self) -> Option<SensorPreset> {
        match self {
            ScanSource::Folder(f) => Some(f.format.sensor()),
            #[cfg(feature = "logs")]
            ScanSource::Log(_) => None,
        }
    }
}
