//! Scan formats and sources: the one place that knows what a raw scan file is.
//!
//! - [`ScanFormat`] owns a file format (one file per format: [`kitti`], [`nuscenes`]):
//!   how its files are named, how a point is decoded (floats per point, little-endian
//!   f32), which [`Projection`] it needs (axes and arithmetic precision of the
//!   reference's preprocessing), its stamps and its sensor (period, preset).
//! - [`ScanFormat::read`] (also [`read_scan`]) is the one reader of raw scan files: a
//!   size cap ([`MAX_SCAN_BYTES`]), errors naming the file.
//! - [`find_scans`] is the one rule that finds a folder's scans and picks their format,
//!   [`ScanFolder`] a folder of them split into scenes, and [`open_scans`] the one rule
//!   that opens a `--scans` path as a [`ScanSource`] (`predict --scans`, `preprocess`;
//!   `data::Sequence::open` uses [`find_scans`]).
//! - [`SensorEstimate`] / [`check_sensor_fit`] tell whether a source's scans fit the
//!   sensor configuration in force (field of view, beams; `--force-sensor` skips it).
//! - [`SensorPreset`] owns a sensor preset: its `SensorConfig`, its simulator model, its
//!   period and its native format.
//!
//! To add a scan format: a file beside `kitti.rs` with its [`FormatSpec`], a
//! [`ScanFormat`] variant, its arm in `ScanFormat::spec` and its place in
//! [`ScanFormat::ALL`]. To add a sensor preset: a variant and its arms in `sensor.rs`.

pub mod kitti;
pub mod nuscenes;

mod fit;
mod folder;
mod sensor;
mod source;

use std::path::{Path, PathBuf};

pub use fit::{check_sensor_fit, SensorEstimate, BIN_DEG, FIT_CLOUDS, FOV_TOLERANCE_DEG};
pub(crate) use folder::{expected_scans, sorted_files};
pub use folder::{find_scans, scenes_from_list, windows_in_scenes, ScanFolder, ScanWindow};
pub use nuscenes::timestamp_us;
pub use sensor::SensorPreset;
pub use source::{open_scans, ScanOptions, ScanSource};

use crate::config::SensorConfig;
use crate::data::{project_with, Precision, RangeImage, Scan};
use crate::error::{Error, Result};

/// nuScenes' LiDAR sweep period (20 Hz), microseconds.
pub const NUSCENES_SWEEP_US: u64 = SensorPreset::NuScenes.period_us();

/// Largest scan read: 256 MiB (~16M KITTI points; a real scan has ~120k), so a wrong
/// path such as `/dev/zero` fails at once instead of filling memory.
pub const MAX_SCAN_BYTES: u64 = 1 << 28;

/// How a scan's points become the reference's range image: the axes to bring them into
/// the reference's convention and the arithmetic precision of the projection.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Projection {
    /// Swap x and y before projecting (nuScenes: see [`nuscenes`]).
    pub swap_xy: bool,
    /// Arithmetic of [`crate::data::project_with`].
    pub precision: Precision,
}

impl Projection {
    /// Points already in the reference's axes, projected in float32: KITTI scans, and
    /// any source whose points come in the sensor's own x-forward, z-up frame.
    pub const SENSOR_F32: Projection = Projection {
        swap_xy: false,
        precision: Precision::F32,
    };

    /// Brings `points` into the reference's axes in place.
    pub fn to_reference_axes(self, points: &mut [[f32; 4]]) {
        if self.swap_xy {
            for p in points {
                p.swap(0, 1);
            }
        }
    }

    /// Projects `points` (as stored) into a `cfg` range image as the reference's
    /// preprocessing of their format does.
    pub fn project(self, points: &[[f32; 4]], cfg: &SensorConfig) -> RangeImage {
        if self.swap_xy {
            let mut moved = points.to_vec();
            self.to_reference_axes(&mut moved);
            project_with(&moved, cfg, self.precision)
        } else {
            project_with(points, cfg, self.precision)
        }
    }
}

/// What a scan file format is; one `const` per format file.
#[derive(Clone, Copy, Debug)]
pub struct FormatSpec {
    /// The format in messages (`KITTI`).
    pub name: &'static str,
    /// File name suffix (`.bin`); a file is a scan of this format when its name ends so.
    pub suffix: &'static str,
    /// Little-endian f32 per point; the first four are `x, y, z, intensity`.
    pub floats_per_point: usize,
    /// Axes and precision of the reference's projection.
    pub projection: Projection,
    /// The sensor the format's datasets record (its period splits scenes).
    pub sensor: SensorPreset,
    /// A scan's timestamp in microseconds from its path, where the format has one;
    /// scans with stamps are split into scenes at gaps ([`scene_breaks_from_gaps`]).
    pub stamp_us: fn(&Path) -> Option<u64>,
}

/// The raw scan file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScanFormat {
    /// KITTI velodyne `.bin` ([`kitti`]).
    Kitti,
    /// nuScenes `.pcd.bin` ([`nuscenes`]).
    NuScenes,
}

impl ScanFormat {
    /// Every format, in detection order: a format whose suffix ends with another's
    /// (`.pcd.bin` ends with `.bin`) comes before it, so [`find_scans`] tries it first.
    pub const ALL: [ScanFormat; 2] = [ScanFormat::NuScenes, ScanFormat::Kitti];

    /// The format's description.
    pub fn spec(self) -> &'static FormatSpec {
        match self {
            ScanFormat::Kitti => &kitti::SPEC,
            ScanFormat::NuScenes => &nuscenes::SPEC,
        }
    }

    /// Short name for messages (`KITTI`, `nuScenes`).
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// Name and suffix for messages (`KITTI .bin`, `nuScenes .pcd.bin`).
    pub fn describe(self) -> String {
        format!("{} {}", self.spec().name, self.spec().suffix)
    }

    /// Whether `file_name` is named like a scan of this format.
    pub fn matches(self, file_name: &str) -> bool {
        file_name.ends_with(self.spec().suffix)
    }

    /// Floats per point in the file.
    pub fn floats_per_point(self) -> usize {
        self.spec().floats_per_point
    }

    /// Axes and precision of its projection.
    pub fn projection(self) -> Projection {
        self.spec().projection
    }

    /// The sensor its datasets record.
    pub fn sensor(self) -> SensorPreset {
        self.spec().sensor
    }

    /// The sensor's nominal scan period, microseconds.
    pub fn period_us(self) -> u64 {
        self.sensor().period_us()
    }

    /// The timestamp of the scan at `path` in microseconds, where the format has one.
    pub fn stamp_us(self, path: &Path) -> Option<u64> {
        (self.spec().stamp_us)(path)
    }

    /// Scene numbers of `files` (sorted scans of this format): split at stamp gaps of
    /// more than 3 periods where every file has a stamp, one scene otherwise.
    pub fn scenes(self, files: &[PathBuf]) -> Vec<usize> {
        let stamps: Option<Vec<u64>> = files.iter().map(|p| self.stamp_us(p)).collect();
        stamps.map_or_else(
            || vec![0; files.len()],
            |s| scene_breaks_from_gaps(&s, self.period_us()),
        )
    }

    /// Reads the scan file at `path`: `(x, y, z, intensity)` per point in file order,
    /// axes as stored. An empty file is an empty scan; a size that is not a whole number
    /// of points is an [`Error::Format`] naming the file; a file over
    /// [`MAX_SCAN_BYTES`] is refused before it is read.
    pub fn read(self, path: &Path) -> Result<Scan> {
        let bytes = crate::data::read_capped(path, MAX_SCAN_BYTES, "a scan")?;
        let k = self.floats_per_point();
        let point_bytes = 4 * k;
        if bytes.len() % point_bytes != 0 {
            return Err(Error::format(
                path,
                format!(
                    "{} bytes is not a whole number of {point_bytes}-byte points ({k} f32 each); is this a {} scan?",
                    bytes.len(),
                    self.name()
                ),
            ));
        }
        let f = |c: &[u8], i: usize| {
            f32::from_le_bytes([c[4 * i], c[4 * i + 1], c[4 * i + 2], c[4 * i + 3]])
        };
        let points = bytes
            .chunks_exact(point_bytes)
            .map(|c| [f(c, 0), f(c, 1), f(c, 2), f(c, 3)])
            .collect();
        Ok(Scan { points })
    }

    /// The points of a flattened `[n, floats_per_point]` array of this format (what an
    /// embedder holds in memory), axes as stored; a length that is not a whole number of
    /// points is an [`Error::Shape`].
    pub fn decode_floats(self, data: &[f32]) -> Result<Vec<[f32; 4]>> {
        let k = self.floats_per_point();
        if data.len() % k != 0 {
            return Err(Error::Shape(format!(
                "{} scan has {} floats, not a whole number of {k}-float points",
                self.name(),
                data.len()
            )));
        }
        Ok(data
            .chunks_exact(k)
            .map(|p| [p[0], p[1], p[2], p[3]])
            .collect())
    }

    /// Projects `points` of this format (as stored) as the reference does.
    pub fn project(self, points: &[[f32; 4]], cfg: &SensorConfig) -> RangeImage {
        self.projection().project(points, cfg)
    }
}

/// Reads a scan file of `format` ([`ScanFormat::read`]).
pub fn read_scan(path: &Path, format: ScanFormat) -> Result<Scan> {
    format.read(path)
}

/// Scene numbers for scans with these timestamps (sorted order): a new scene starts
/// where the time to the previous scan is more than 3 `period`s (or runs backwards).
/// Any unit, the same for both.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nuscenes_rule_swaps_and_projects_in_f64() {
        let mut cfg = SensorConfig::nuscenes();
        (cfg.height, cfg.width) = (8, 32);
        let pts: Vec<[f32; 4]> = (0..40)
            .map(|i| {
                let a = i as f32 * 0.7;
                [10.0 * a.cos(), 7.0 * a.sin(), -1.0 + 0.05 * i as f32, 1.0]
            })
            .collect();
        let swapped: Vec<[f32; 4]> = pts.iter().map(|p| [p[1], p[0], p[2], p[3]]).collect();
        assert_eq!(
            ScanFormat::NuScenes.project(&pts, &cfg),
            project_with(&swapped, &cfg, Precision::F64)
        );
        assert_eq!(
            ScanFormat::Kitti.project(&pts, &cfg),
            project_with(&pts, &cfg, Precision::F32)
        );
        let five: Vec<f32> = pts
            .iter()
            .flat_map(|p| [p[0], p[1], p[2], p[3], 9.0])
            .collect();
        assert_eq!(ScanFormat::NuScenes.decode_floats(&five).unwrap(), pts);
        let e = ScanFormat::NuScenes.decode_floats(&five[1..]).unwrap_err();
        assert!(e.to_string().contains("5-float"), "{e}");
    }

    #[test]
    fn names_and_stamps() {
        assert_eq!(ScanFormat::NuScenes.describe(), "nuScenes .pcd.bin");
        assert!(ScanFormat::Kitti.matches("000001.bin"));
        assert!(!ScanFormat::NuScenes.matches("000001.bin"));
        let p = Path::new("/d/n008-2018-08-01__LIDAR_TOP__1533151603547590.pcd.bin");
        assert_eq!(
            ScanFormat::NuScenes.stamp_us(p),
            Some(1_533_151_603_547_590)
        );
        assert_eq!(ScanFormat::Kitti.stamp_us(p), None);
        assert_eq!(timestamp_us(Path::new("x__12a.pcd.bin")), None);
        assert_eq!(NUSCENES_SWEEP_US, 50_000);
    }
}
