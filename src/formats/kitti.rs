//! KITTI velodyne scans: `velodyne/000000.bin ...`, no header, 4 little-endian f32 per
//! point (`x, y, z, intensity`), already in the reference's axes (x forward, y left, z
//! up), projected in float32 like the reference's KITTI preprocessing (its scan is a
//! float32 array and every constant a Python float, which numpy applies in float32).
//! No per-scan stamp: a KITTI folder is one scene.

use std::path::Path;

use super::{FormatSpec, Projection, ScanFormat, SensorPreset};
use crate::data::{Precision, Scan};
use crate::error::Result;

/// What a KITTI `.bin` is.
pub(super) const SPEC: FormatSpec = FormatSpec {
    name: "KITTI",
    suffix: ".bin",
    floats_per_point: 4,
    projection: Projection {
        swap_xy: false,
        precision: Precision::F32,
    },
    sensor: SensorPreset::Kitti,
    stamp_us: |_| None,
};

/// Reads a KITTI velodyne `.bin` ([`ScanFormat::read`]).
pub fn read(path: &Path) -> Result<Scan> {
    ScanFormat::Kitti.read(path)
}
