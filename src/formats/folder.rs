//! Folders of raw scans: which files are scans and of which format ([`find_scans`]),
//! and a folder walked as a stream, split into scenes so that no window of M
//! consecutive scans crosses a scene boundary ([`ScanFolder`]).
//!
//! Scenes come from, in this order of preference:
//! - a scene list file ([`scenes_from_list`]): one line per scan, either the scene name
//!   alone (lines in the scans' sorted order) or `<scan file name> <scene name>` (any
//!   order); the scene names are the nuScenes devkit's (`scene-0061`, ...);
//! - the format's stamps ([`ScanFormat::scenes`]): nuScenes file names end in the
//!   sweep's timestamp, and a gap of more than 3 sweep periods starts a new scene;
//! - otherwise the folder is one scene (KITTI sequences).

use std::path::{Path, PathBuf};

use super::ScanFormat;
use crate::data::Scan;
use crate::error::{Error, Result};

/// The non-hidden files of `dir` whose name passes `pred`, sorted.
pub(crate) fn sorted_files(dir: &Path, pred: impl Fn(&str) -> bool) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if entry.path().is_file() && !name.starts_with('.') && pred(&name) {
            out.push(entry.path());
        }
    }
    out.sort();
    Ok(out)
}

/// The scans of a folder and their format: the files of `root/velodyne/` if that is a
/// folder (a KITTI sequence), else of `root`, named like the first format of
/// [`ScanFormat::ALL`] that has any, sorted by name. `None` when no file is a scan.
pub fn find_scans(root: &Path) -> Result<Option<(ScanFormat, Vec<PathBuf>)>> {
    let velodyne = root.join("velodyne");
    let dir = if velodyne.is_dir() { &velodyne } else { root };
    for format in ScanFormat::ALL {
        let files = sorted_files(dir, |n| format.matches(n))?;
        if !files.is_empty() {
            return Ok(Some((format, files)));
        }
    }
    Ok(None)
}

/// What [`find_scans`] looks for, for messages: `KITTI .bin scans (*.bin) or ...`.
pub(crate) fn expected_scans() -> String {
    let mut kinds: Vec<String> = ScanFormat::ALL
        .iter()
        .map(|f| format!("{} scans (*{})", f.describe(), f.spec().suffix))
        .collect();
    // Most common first in messages (detection order is most specific first).
    kinds.reverse();
    kinds.join(" or ")
}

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
    /// Index (in the source's scan order) of the oldest scan.
    pub first: usize,
    /// Index of the newest scan: the frame the prediction is made from.
    pub last: usize,
}

/// Every window of `m` consecutive scans inside one scene, in order, for scans with
/// these (non-decreasing) scene numbers.
pub fn windows_in_scenes(scenes: &[usize], m: usize) -> Vec<ScanWindow> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 0..scenes.len() {
        if scenes[i] != scenes[start] {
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

impl ScanFolder {
    /// Lists the scans of `dir` ([`find_scans`]) and splits them into scenes by their
    /// format's stamps. A folder without raw scans is an error naming it (and saying so
    /// when it holds processed `.npy` images instead; beside raw scans they are ignored).
    pub fn open(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            return Err(Error::io(
                dir,
                std::io::Error::new(std::io::ErrorKind::NotFound, "not a directory"),
            ));
        }
        let Some((format, files)) = find_scans(dir)? else {
            if crate::data::processed_dir(dir).is_some() {
                return Err(Error::format(
                    dir,
                    "holds processed range/*.npy images; --scans takes raw scans (velodyne/*.bin or *.pcd.bin)",
                ));
            }
            return Err(Error::format(
                dir,
                format!(
                    "no {} in this folder or its velodyne/ subfolder",
                    expected_scans()
                ),
            ));
        };
        let scenes = format.scenes(&files);
        Ok(Self {
            files,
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
        windows_in_scenes(&self.scenes, m)
    }

    /// Reads scan `i` ([`ScanFormat::read`]: axes as stored).
    pub fn read(&self, i: usize) -> Result<Scan> {
        let path = self.files.get(i).ok_or_else(|| {
            Error::Input(format!("scan {i} is past the end ({} scans)", self.len()))
        })?;
        self.format.read(path)
    }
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
