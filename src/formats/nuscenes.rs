//! nuScenes LiDAR sweeps: `*.pcd.bin`, no header, 5 little-endian f32 per point
//! (`x, y, z, intensity, ring`; the ring index is not used), in the sensor's axes as the
//! devkit stores them. The file name ends in the sweep's timestamp in microseconds
//! (`n008-..._LIDAR_TOP__1533151603547590.pcd.bin`), so a folder of sweeps from several
//! scenes splits where the stamps jump by more than 3 sweep periods (20 Hz: 150 ms).
//!
//! Projection as the authors' nuScenes preprocessing: it multiplies the points by
//! `[[0,1,0,0],[1,0,0,0],[0,0,1,0],[0,0,0,1]]` (x and y swapped, this format's
//! `swap_xy`), and because that matrix is an integer array numpy upcasts the product to
//! float64, so nuScenes images come from float64 arithmetic (`Precision::F64`); the
//! pixels whose angle falls within an ulp of a pixel edge depend on it.

use std::path::Path;

use super::{FormatSpec, Projection, ScanFormat, SensorPreset};
use crate::data::{Precision, Scan};
use crate::error::Result;

/// What a nuScenes `.pcd.bin` is.
pub(super) const SPEC: FormatSpec = FormatSpec {
    name: "nuScenes",
    suffix: ".pcd.bin",
    floats_per_point: 5,
    projection: Projection {
        swap_xy: true,
        precision: Precision::F64,
    },
    sensor: SensorPreset::NuScenes,
    stamp_us: timestamp_us,
};

/// Reads a nuScenes `.pcd.bin` ([`ScanFormat::read`]: the ring index is dropped, axes as
/// stored; [`Projection::to_reference_axes`] gives the reference's).
pub fn read(path: &Path) -> Result<Scan> {
    ScanFormat::NuScenes.read(path)
}

/// The microsecond timestamp a nuScenes sweep's file name ends with
/// (`..._LIDAR_TOP__<us>.pcd.bin`), if it has one.
pub fn timestamp_us(path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?;
    let stem = name.strip_suffix(SPEC.suffix).unwrap_or(name);
    let digits = stem.rsplit("__").next()?;
    (!digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse().ok())
        .flatten()
}
