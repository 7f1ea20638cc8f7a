//! The sensor presets, one row each: the range-image configuration a model of that
//! sensor is trained with ([`SensorConfig`]), the simulator's model of it
//! ([`SensorModel`]), its scan period and the file format its datasets ship in.
//! `SensorConfig::kitti()` / `nuscenes()` / `preset()` and `SensorModel::kitti()` /
//! `nuscenes()` read these rows; the command line's `--sensor` values are this enum
//! (clap's `ValueEnum`, derived when the `cli` feature is on).

use super::ScanFormat;
use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::sim::SensorModel;

/// A sensor preset by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum SensorPreset {
    /// Velodyne HDL-64E (KITTI): 64 x 2048, +3..-25 deg, 1..85 m, 10 Hz.
    Kitti,
    /// Velodyne HDL-32E (nuScenes): 32 x 1024, +10..-30 deg, 1..70 m, 20 Hz.
    #[cfg_attr(feature = "cli", value(name = "nuscenes"))]
    NuScenes,
}

impl SensorPreset {
    /// Every preset.
    pub const ALL: [SensorPreset; 2] = [SensorPreset::Kitti, SensorPreset::NuScenes];

    /// The name `--sensor` and [`SensorPreset::from_name`] take.
    pub fn name(self) -> &'static str {
        match self {
            SensorPreset::Kitti => "kitti",
            SensorPreset::NuScenes => "nuscenes",
        }
    }

    /// The sensor in words, for messages (`Velodyne HDL-64E (KITTI)`).
    pub fn describe(self) -> &'static str {
        match self {
            SensorPreset::Kitti => "Velodyne HDL-64E (KITTI)",
            SensorPreset::NuScenes => "Velodyne HDL-32E (nuScenes)",
        }
    }

    /// A preset by name (case-insensitive): `kitti` or `nuscenes`.
    pub fn from_name(name: &str) -> Result<Self> {
        let lower = name.to_ascii_lowercase();
        Self::ALL
            .into_iter()
            .find(|p| p.name() == lower)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|p| p.name()).collect();
                Error::Config(format!(
                    "unknown sensor `{lower}` (expected {})",
                    names.join(" or ")
                ))
            })
    }

    /// The range-image configuration (the reference's `DATA_CONFIG` for this sensor).
    pub fn config(self) -> SensorConfig {
        match self {
            SensorPreset::Kitti => SensorConfig {
                height: 64,
                width: 2048,
                fov_up: 3.0,
                fov_down: -25.0,
                min_range: 1.0,
                max_range: 85.0,
                mask_threshold: 0.5,
            },
            SensorPreset::NuScenes => SensorConfig {
                height: 32,
                width: 1024,
                fov_up: 10.0,
                fov_down: -30.0,
                min_range: 1.0,
                max_range: 70.0,
                mask_threshold: 0.5,
            },
        }
    }

    /// Scan period in microseconds (one revolution): KITTI 10 Hz, nuScenes 20 Hz.
    pub const fn period_us(self) -> u64 {
        match self {
            SensorPreset::Kitti => 100_000,
            SensorPreset::NuScenes => 50_000,
        }
    }

    /// The simulator's model: beams, columns and field of view as [`Self::config`],
    /// the rate of [`Self::period_us`], the mounting and return model of the car.
    pub fn sim_model(self) -> SensorModel {
        let cfg = self.config();
        let (beams, columns) = (cfg.height, cfg.width);
        let (fov_up_deg, fov_down_deg) = (f64::from(cfg.fov_up), f64::from(cfg.fov_down));
        let rate_hz = 1e6 / self.period_us() as f64;
        match self {
            // On the KITTI car: 1.73 m above the ground, 120 m reach, 2 cm noise.
            SensorPreset::Kitti => SensorModel {
                beams,
                columns,
                fov_up_deg,
                fov_down_deg,
                mount_height: 1.73,
                rate_hz,
                max_range: 120.0,
                min_range: 0.9,
                range_noise: 0.02,
                dropout: 0.005,
            },
            // On the nuScenes car: 1.84 m above the ground, 100 m reach.
            SensorPreset::NuScenes => SensorModel {
                beams,
                columns,
                fov_up_deg,
                fov_down_deg,
                mount_height: 1.84,
                rate_hz,
                max_range: 100.0,
                ..SensorPreset::Kitti.sim_model()
            },
        }
    }

    /// The file format this sensor's datasets ship in.
    pub fn native_format(self) -> ScanFormat {
        match self {
            SensorPreset::Kitti => ScanFormat::Kitti,
            SensorPreset::NuScenes => ScanFormat::NuScenes,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_and_formats_name_each_other() {
        for p in SensorPreset::ALL {
            assert_eq!(p.native_format().sensor(), p);
            assert_eq!(
                SensorPreset::from_name(&p.name().to_uppercase()).unwrap(),
                p
            );
            p.config().validate().unwrap();
            p.sim_model().validate().unwrap();
        }
        for f in ScanFormat::ALL {
            assert!(SensorPreset::ALL.contains(&f.sensor()));
        }
        let e = SensorPreset::from_name("velodyne").unwrap_err().to_string();
        assert!(e.contains("kitti or nuscenes"), "{e}");
        // The simulator's sensors as they were written before the presets held them.
        let k = SensorPreset::Kitti.sim_model();
        assert_eq!((k.beams, k.columns, k.rate_hz), (64, 2048, 10.0));
        assert_eq!((k.fov_up_deg, k.fov_down_deg), (3.0, -25.0));
        let n = SensorPreset::NuScenes.sim_model();
        assert_eq!((n.beams, n.columns, n.rate_hz), (32, 1024, 20.0));
        assert_eq!(
            (n.fov_up_deg, n.fov_down_deg, n.range_noise),
            (10.0, -30.0, 0.02)
        );
    }
}
