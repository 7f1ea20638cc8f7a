//! The data side of evaluation: scans in memory, the reference's preprocessed
//! range images, projecting scans into range images exactly like the reference
//! preprocessing, re-projecting predicted range images into points, and walking a
//! sequence into (past, future) windows like the reference dataset.
//!
//! Conventions shared by the whole module (they are the reference's):
//! - a range image is row-major `[H, W]`, `-1.0` marks an empty pixel;
//! - the stored vertex image is `[H, W, 4]` holding `(x, y, z, 1)`, `-1` where empty;
//! - a window of sample `s` in a sequence of sorted scans is `past = s .. s+M`,
//!   `future = s+M .. s+M+N` (file indices).

mod atomic;
mod npy;
mod projection;
mod scan;
mod sequence;

pub(crate) use atomic::read_capped;
pub use atomic::{atomic_write, atomic_write_with, install_dirs, temp_dir_beside, AtomicFile};
pub use npy::{read_npy_f32, write_npy_f32, NpyArray};
pub use projection::{
    masked_range, predicted_points, project, project_with, reproject, target_points, Precision,
    RangeImage,
};
pub use scan::Scan;
pub(crate) use sequence::processed_dir;
pub use sequence::{Frame, Sequence, SequenceLayout, Window};
// The scan formats and their one reader live in `crate::formats`; these names stay here
// for callers of the data API.
pub use crate::formats::kitti::read as read_kitti_bin;
pub use crate::formats::nuscenes::read as read_nuscenes_bin;
pub use crate::formats::{read_scan, ScanFormat, MAX_SCAN_BYTES};
