//! A sequence folder as the reference dataset walks it: sorted scans, and sample `s`
//! made of past scans `s .. s+M` and future scans `s+M .. s+M+N` (the reference's
//! `scan_idx = M + s - 1`, past `scan_idx-M+1 ..= scan_idx`, future
//! `scan_idx+1 ..= scan_idx+N`), `max(0, len - M - N + 1)` samples in all.

use std::path::{Path, PathBuf};

use super::npy::read_npy_f32;
use super::projection::RangeImage;
use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::formats::{find_scans, sorted_files, ScanFormat};

/// What a sequence folder holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SequenceLayout {
    /// Raw scans (`velodyne/*.bin`, or `*.bin` / `*.pcd.bin` directly in the folder),
    /// projected on load.
    Raw(ScanFormat),
    /// The reference's preprocessed layout: `range/*.npy` `[H,W]` and `xyz/*.npy`
    /// `[H,W,4]` in this folder (or in its `processed/` subfolder).
    Processed,
}

/// One frame as the data loader gives it: `[4, H, W]` channels range, x, y, z.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// `[4, H, W]`: range (`-1` empty), then x, y, z (`-1` empty).
    pub channels: Vec<f32>,
}

impl From<&RangeImage> for Frame {
    fn from(img: &RangeImage) -> Self {
        Frame {
            height: img.height,
            width: img.width,
            channels: img.channels(),
        }
    }
}

/// One sample of a sequence: file indices of its past and future frames.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Window {
    /// Sample number `s` (0-based).
    pub sample: usize,
    /// `s .. s+M`.
    pub past: Vec<usize>,
    /// `s+M .. s+M+N`.
    pub future: Vec<usize>,
}

/// A sequence folder: its layout and its frames in sorted file-name order.
#[derive(Clone, Debug)]
pub struct Sequence {
    /// The folder given to [`Sequence::open`].
    pub root: PathBuf,
    /// What the folder holds.
    pub layout: SequenceLayout,
    /// Raw scan files, or the `range/*.npy` files, sorted.
    pub files: Vec<PathBuf>,
    /// The `xyz/*.npy` files matching `files` (processed layout only).
    pub xyz_files: Vec<PathBuf>,
}

/// The folder of `root` holding the reference's processed layout (`range/` beside
/// `xyz/`): `root/processed` or `root` itself, whichever has a `range/` folder.
pub(crate) fn processed_dir(root: &Path) -> Option<PathBuf> {
    [root.join("processed"), root.to_path_buf()]
        .into_iter()
        .find(|p| p.join("range").is_dir())
}

impl Sequence {
    /// Detects the layout of `root`: `processed/range/*.npy` or `range/*.npy`, else raw
    /// scans as [`crate::formats::find_scans`] finds them (`velodyne/*.bin`, `*.pcd.bin`,
    /// `*.bin`).
    pub fn open(root: &Path) -> Result<Self> {
        if !root.is_dir() {
            return Err(Error::io(
                root,
                std::io::Error::new(std::io::ErrorKind::NotFound, "not a directory"),
            ));
        }
        if let Some(processed) = processed_dir(root) {
            let npy = |n: &str| n.ends_with(".npy");
            let files = sorted_files(&processed.join("range"), npy)?;
            let xyz_files = sorted_files(&processed.join("xyz"), npy)
                .map_err(|_| Error::format(&processed, "has range/ but no readable xyz/ folder"))?;
            if xyz_files.len() != files.len() {
                return Err(Error::format(
                    &processed,
                    format!(
                        "range/ has {} files but xyz/ has {}",
                        files.len(),
                        xyz_files.len()
                    ),
                ));
            }
            return Ok(Self {
                root: root.to_path_buf(),
                layout: SequenceLayout::Processed,
                files,
                xyz_files,
            });
        }
        let Some((format, files)) = find_scans(root)? else {
            return Err(Error::format(
                root,
                format!(
                    "no scans found (expected {}, in this folder or its velodyne/ subfolder, or range/*.npy or processed/range/*.npy)",
                    crate::formats::expected_scans()
                ),
            ));
        };
        Ok(Self {
            root: root.to_path_buf(),
            layout: SequenceLayout::Raw(format),
            files,
            xyz_files: Vec::new(),
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether there are no frames.
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// The samples of `m` past and `n` future frames, in order.
    pub fn windows(&self, m: usize, n: usize) -> Vec<Window> {
        windows(self.len(), m, n)
    }

    /// Loads frame `i`: projects a raw scan with `cfg` as its format's reference
    /// preprocessing does ([`ScanFormat::project`]), or reads the processed images and
    /// checks they are `cfg.height x cfg.width`.
    pub fn frame(&self, i: usize, cfg: &SensorConfig) -> Result<Frame> {
        let path = self.files.get(i).ok_or_else(|| {
            Error::Input(format!("frame {i} is past the end ({} frames)", self.len()))
        })?;
        match &self.layout {
            SequenceLayout::Raw(format) => {
                let scan = format.read(path)?;
                if scan.is_empty() {
                    // An empty scan would make every Chamfer term of its windows inf.
                    return Err(Error::format(path, "is an empty scan (0 points)"));
                }
                Ok(Frame::from(&format.project(&scan.points, cfg)))
            }
            SequenceLayout::Processed => {
                let (h, w) = (cfg.height, cfg.width);
                let range = read_npy_f32(path)?;
                if range.shape != [h, w] {
                    return Err(Error::format(
                        path,
                        format!("range image shape {:?}, expected [{h}, {w}]", range.shape),
                    ));
                }
                let xyz_path = &self.xyz_files[i];
                let xyz = read_npy_f32(xyz_path)?;
                if xyz.shape.len() != 3 || xyz.shape[..2] != [h, w] || xyz.shape[2] < 3 {
                    return Err(Error::format(
                        xyz_path,
                        format!("xyz image shape {:?}, expected [{h}, {w}, 4]", xyz.shape),
                    ));
                }
                let c = xyz.shape[2];
                let n = h * w;
                let mut channels = range.data;
                channels.reserve(3 * n);
                for k in 0..3 {
                    channels.extend((0..n).map(|p| xyz.data[p * c + k]));
                }
                Ok(Frame {
                    height: h,
                    width: w,
                    channels,
                })
            }
        }
    }
}

/// The windows of a sequence of `len` frames with `m` past and `n` future frames.
pub fn windows(len: usize, m: usize, n: usize) -> Vec<Window> {
    let count = (len + 1).saturating_sub(m + n);
    (0..count)
        .map(|s| Window {
            sample: s,
            past: (s..s + m).collect(),
            future: (s + m..s + m + n).collect(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_match_the_reference_index_mapping() {
        // Reference: n_samples = max(0, len - M - N + 1); scan_idx = M + s - 1;
        // past = scan_idx-M+1 ..= scan_idx; future = scan_idx+1 ..= scan_idx+N.
        for len in 0..14 {
            for (m, n) in [(5, 5), (1, 1), (3, 2)] {
                let ws = windows(len, m, n);
                let expected = (len as isize - m as isize - n as isize + 1).max(0) as usize;
                assert_eq!(ws.len(), expected);
                for w in &ws {
                    let scan_idx = m + w.sample - 1;
                    assert_eq!(w.past, (scan_idx + 1 - m..=scan_idx).collect::<Vec<_>>());
                    assert_eq!(w.future, (scan_idx + 1..=scan_idx + n).collect::<Vec<_>>());
                }
            }
        }
    }
}
