//! Raw LiDAR scans: KITTI velodyne `.bin` (4 f32 per point) and nuScenes `.pcd.bin`
//! (5 f32 per point), both little-endian, no header.

use std::path::Path;

use crate::error::{Error, Result};

/// A raw scan: `(x, y, z, intensity)` per point, in file order.
///
/// Points are kept exactly as stored, non-finite ones included: [`super::project`]
/// drops points whose coordinates are not finite (as the reference's depth filter
/// does, since `NaN > 0` is false), and [`Scan::non_finite`] counts them for reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scan {
    /// `(x, y, z, intensity)` per point.
    pub points: Vec<[f32; 4]>,
}

impl Scan {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the scan has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Number of points with a NaN or infinite coordinate.
    pub fn non_finite(&self) -> usize {
        self.points
            .iter()
            .filter(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()))
            .count()
    }
}

/// The raw file layouts this crate reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanFormat {
    /// KITTI velodyne `.bin`: `x, y, z, intensity` as f32.
    Kitti,
    /// nuScenes `.pcd.bin`: `x, y, z, intensity, ring` as f32.
    NuScenes,
}

impl ScanFormat {
    /// Floats per point in the file.
    pub fn floats_per_point(self) -> usize {
        match self {
            ScanFormat::Kitti => 4,
            ScanFormat::NuScenes => 5,
        }
    }
}

/// Largest scan read: 256 MiB (~16M KITTI points; a real scan has ~120k), so a wrong
/// path such as `/dev/zero` fails at once instead of filling memory.
pub const MAX_SCAN_BYTES: u64 = 1 << 28;

/// Reads a scan file of `format`. An empty file is an empty scan; a size that is not a
/// whole number of points is an [`Error::Format`] naming the file.
pub fn read_scan(path: &Path, format: ScanFormat) -> Result<Scan> {
    let bytes = super::atomic::read_capped(path, MAX_SCAN_BYTES, "a scan")?;
    let k = format.floats_per_point();
    let point_bytes = 4 * k;
    if bytes.len() % point_bytes != 0 {
        return Err(Error::format(
            path,
            format!(
                "{} bytes is not a whole number of {}-byte points ({} f32 each); is this a {:?} scan?",
                bytes.len(),
                point_bytes,
                k,
                format
            ),
        ));
    }
    let points = bytes
        .chunks_exact(point_bytes)
        .map(|c| {
            let f =
                |i: usize| f32::from_le_bytes([c[4 * i], c[4 * i + 1], c[4 * i + 2], c[4 * i + 3]]);
            [f(0), f(1), f(2), f(3)]
        })
        .collect();
    Ok(Scan { points })
}

/// Reads a KITTI velodyne `.bin`.
pub fn read_kitti_bin(path: &Path) -> Result<Scan> {
    read_scan(path, ScanFormat::Kitti)
}

/// Reads a nuScenes `.pcd.bin` (the ring index, the 5th float, is dropped). Axes are as
/// stored; see [`nuscenes_to_reference_axes`] for the reference's convention.
pub fn read_nuscenes_bin(path: &Path) -> Result<Scan> {
    read_scan(path, ScanFormat::NuScenes)
}

/// The authors' nuScenes preprocessing swaps x and y before projecting (their
/// `points[:, :4] @ [[0,1,0,0],[1,0,0,0],[0,0,1,0],[0,0,0,1]]`); this applies the same swap.
pub fn nuscenes_to_reference_axes(scan: &mut Scan) {
    for p in &mut scan.points {
        p.swap(0, 1);
    }
}
