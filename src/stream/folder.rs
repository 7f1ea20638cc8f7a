//! A folder of raw scans walked as a stream: sorted scans, split into scenes so that no
//! window of M consecutive scans crosses a scene boundary.
//!
//! Scenes come from, in this order of preference:
//! - a scene list file ([`scenes_from_list`]): one line per scan, either the scene name
//!   alone (lines in the scans' sorted order) or `<scan file name> <scene name>` (any
//!   order); the scene names are the nuScenes devkit's (`scene-0061`, ...);
//! - time gaps ([`scene_breaks_from_gaps`]): nuScenes file names end in the sweep's
//!   timestamp in microseconds (`..._LIDAR_TOP__1533151603547590.pcd.bin`); a gap of
//!   more than 3 sweep periods (20 Hz: 150 ms) starts a new scene;
//! - otherwise the folder is one scene (KITTI sequences).

use std::path::{Path, PathBuf};

use crate::data::{ScanFormat, Sequence, SequenceLayout};
use crate::error::{Error, Result};

/// nuScenes' LiDAR sweep period (20 Hz), microseconds.
pub const NUSCENES_SWEEP_US: u64 = 50_000;

/// Sorted raw scans of one folder and the scene of each.
#[derive(Clone, Debug)]
pub struct ScanFolder {
    /// Scan files in sorted file-name order.
    pub files: Vec<PathBuf>,
    /// Their format.
    pub format: ScanFormat,
    /// Scene number of each file (non-decreasing, from 0).
    pub scenes: Vec<usize>,
}

/// M consecutive scans of one scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScanWindow {
    /// Index (in [`ScanFolder::files`]) of the oldest scan.
    pub first: usize,
    /// Index of the newest scan: the frame the prediction is made from.
    pub last: usize,
}

impl ScanFolder {
    /// Lists `velodyne/*.bin`, `*.pcd.bin` or `*.bin` in `dir` (like
    /// [`Sequence::open`]); a nuScenes folder is split at time gaps, a KITTI one is a
    /// single scene. A folder of processed `.npy` images is an error naming it.
    pub fn open(dir: &Path) -> Result<Self> {
        let seq = Sequence::open(dir)?;
        let format = match seq.layout {
            SequenceLayout::Raw(f) => f,
            SequenceLayout::Processed => {
                return Err(Error::format(
                    dir,
                    "holds processed range/*.npy images; --scans takes raw scans (velodyne/*.bin or *.pcd.bin)",
                ))
            }
        };
        let scenes = match format {
            ScanFormat::NuScenes => {
                let stamps: Option<Vec<u64>> = seq.files.iter().map(|p| timestamp_us(p)).collect();
                stamps.map_or_else(
                    || vec![0; seq.files.len()],
                    |s| scene_breaks_from_gaps(&s, NUSCENES_SWEEP_US),
                )
            }
            ScanFormat::Kitti => vec![0; seq.files.len()],
        };
        Ok(Self {
            files: seq.files,
            format,
            scenes,
        })
    }

    /// Replaces the scenes with those of a scene list file (see the module docs).
    pub fn with_scene_list(mut self, list: &Path) -> Result<Self> {
        self.scenes = scenes_from_list(list, &self.files)?;
        Ok(self)
    }

    /// Number of scans.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether there are no scans.
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// Number of scenes.
    pub fn scene_count(&self) -> usize {
        self.scenes.last().map_or(0, |s| s + 1)
    }

    /// Every window of `m` consecutive scans inside one scene, in order.
    pub fn windows(&self, m: usize) -> Vec<ScanWindow> {
        let mut out = Vec::new();
        let mut start = 0;
        for i in 0..self.files.len() {
            if self.scenes[i] != self.scenes[start] {
                start = i;
            }
            if m > 0 && i + 1 >= start + m {
                out.push(ScanWindow {
                    first: i + 1 - m,
                    last: i,
                });
            }
        }
        out
    }

    /// The raw floats of scan `i` (`[n, 4]` KITTI or `[n, 5]` nuScenes, flattened).
    pub fn read(&self, i: usize) -> Result<Vec<f32>> {
        let path = self.files.get(i).ok_or_else(|| {
            Error::Input(format!("scan {i} is past the end ({} scans)", self.len()))
        })?;
        // The same size cap as every scan reader (`data::read_scan`): a huge or endless
        // file is refused before it is read into memory.
        let bytes = crate::data::read_capped(path, crate::data::MAX_SCAN_BYTES, "a scan")?;
        let k = 4 * self.format.floats_per_point();
        if bytes.len() % k != 0 {
            return Err(Error::format(
                path,
                format!(
                    "{} bytes is not a whole number of {k}-byte points; is this a {:?} scan?",
                    bytes.len(),
                    self.format
                ),
            ));
        }
        Ok(bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
}

/// The microsecond timestamp a nuScenes sweep's file name ends with
/// (`..._LIDAR_TOP__<us>.pcd.bin`), if it has one.
pub fn timestamp_us(path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?;
    let stem = name.strip_suffix(".pcd.bin").unwrap_or(name);
    let digits = stem.rsplit("__").next()?;
    (!digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse().ok())
        .flatten()
}

/// Scene numbers for scans with these timestamps (sorted order): a new scene starts
/// where the time to the previous scan is more than 3 `period`s (or runs backwards).
pub fn scene_breaks_from_gaps(stamps: &[u64], period: u64) -> Vec<usize> {
    let mut scene = 0;
    let mut out = Vec::with_capacity(stamps.len());
    for (i, &t) in stamps.iter().enumerate() {
        if i > 0 {
            let prev = stamps[i - 1];
            if t < prev || t - prev > 3 * period {
                scene += 1;
            }
        }
        out.push(scene);
    }
    out
}

/// Reads a scene list for `files` (see the module docs): scene numbers, one per file.
/// Blank lines and lines starting with `#` are skipped. Errors name the list, the line
/// and the scan.
pub fn scenes_from_list(list: &Path, files: &[PathBuf]) -> Result<Vec<usize>> {
    let text = std::fs::read_to_string(list).map_err(|e| Error::io(list, e))?;
    let mut names: Vec<Option<String>> = vec![None; files.len()];
    let mut next = 0usize;
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let parts: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .collect();
        let (idx, scene) = match parts.as_slice() {
            [scene] => {
                next += 1;
                (next - 1, *scene)
            }
            [file, scene] => {
                let i = files
                    .iter()
                    .position(|f| f.file_name().and_then(|n| n.to_str()) == Some(*file));
                let i = i.ok_or_else(|| {
                    Error::format(list, format!("line {}: no scan named `{file}`", ln + 1))
                })?;
                (i, *scene)
            }
            _ => {
                return Err(Error::format(
                    list,
                    format!(
                        "line {}: expected `<scene>` or `<scan file> <scene>`",
                        ln + 1
                    ),
                ))
            }
        };
        let slot = names.get_mut(idx).ok_or_else(|| {
            Error::format(
                list,
                format!(
                    "line {}: more scenes than the {} scans",
                    ln + 1,
                    files.len()
                ),
            )
        })?;
        *slot = Some(scene.to_string());
    }
    let mut out = Vec::with_capacity(files.len());
    for (i, n) in names.iter().enumerate() {
        let n = n.as_ref().ok_or_else(|| {
            Error::format(
                list,
                format!("names no scene for scan {}", files[i].display()),
            )
        })?;
        // A scene name seen before but not just before: the list interleaves scenes,
        // which sorted scans of whole scenes never do; a new number keeps windows apart.
        let same = i > 0 && names[i - 1].as_deref() == Some(n.as_str());
        let prev = out.last().copied().unwrap_or(0);
        out.push(if i == 0 || same { prev } else { prev + 1 });
    }
    Ok(out)
}
