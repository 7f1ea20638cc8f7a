//! Does a source's sensor fit the model's range image? From the first clouds of a
//! source, the vertical field of view and the number of beams are estimated and
//! compared with the [`SensorConfig`] in force (the checkpoint's, after `--sensor` and
//! the range flags), so a scan is never projected silently into rows of another sensor.
//!
//! Estimates (over the finite points with `0 < depth < MAX_RANGE`, the points the
//! projection keeps; elevation = `asin(z / depth)` from the sensor origin):
//! - field of view: the 0.5% and 99.5% elevation percentiles (nearest rank), so a few
//!   stray returns (rain, a mirror, a multipath) do not move it;
//! - beams: the peaks of an elevation histogram with [`BIN_DEG`] bins (finer than
//!   every common sensor's ring spacing, HDL-64: 0.33-0.5 deg, VLP-16: 2 deg): a peak
//!   is a run that rises to at least 2% of the tallest bin and at least twice the last
//!   valley, and ends where the count falls to half its top, so a ring smeared over a
//!   few bins counts once and two rings count twice only where a dip separates them.
//!
//! Thresholds ([`FOV_TOLERANCE_DEG`] = 3 deg):
//! - the scans reach more than 3 deg above the image's top edge (`fov_up`): refused;
//!   the top may be lower by any amount, since upper beams that see only sky return
//!   nothing (a KITTI drive on an open road);
//! - the lowest beam is more than 3 deg away from the bottom edge (`fov_down`), either
//!   way: refused (the lower beams always see the ground, so a gap there is the sensor);
//! - fewer beams than half the image's rows: refused (every other row would stay
//!   empty); more beams than rows is fine (the projection keeps the nearest point per
//!   pixel, so a 64-beam scan into a 16-row model is subsampled as in training).
//!
//! "Refused" is an error for robot logs and a warning for scan folders (so what worked
//! before keeps working); `--force-sensor` skips the check.

use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::formats::SensorPreset;

/// Clouds the estimate looks at (the first ones of a source).
pub const FIT_CLOUDS: usize = 10;

/// Either end of the field of view further off than this (see the module docs), degrees.
pub const FOV_TOLERANCE_DEG: f32 = 3.0;

/// Elevation histogram bin of the beam count, degrees.
pub const BIN_DEG: f64 = 0.05;

/// What the first clouds of a source say about its sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorEstimate {
    /// Clouds looked at.
    pub clouds: usize,
    /// Points used (finite, inside the projection's range).
    pub points: usize,
    /// 99.5% elevation percentile, degrees.
    pub fov_up: f32,
    /// 0.5% elevation percentile, degrees.
    pub fov_down: f32,
    /// Distinct elevation rows (histogram peaks, see the module docs).
    pub beams: usize,
}

/// The nearest-rank `q` quantile of `v` (reorders `v`).
fn quantile(v: &mut [f64], q: f64) -> f64 {
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// Peaks of `hist` (see the module docs).
fn count_peaks(hist: &[u32]) -> usize {
    let tallest = hist.iter().copied().max().unwrap_or(0);
    let floor = (tallest / 50).max(2);
    let (mut peaks, mut top, mut valley, mut in_peak) = (0, 0u32, 0u32, false);
    for &c in hist {
        if in_peak {
            top = top.max(c);
            if 2 * c <= top {
                (in_peak, valley) = (false, c);
            }
        } else {
            valley = valley.min(c);
            if c >= floor && c >= 2 * valley.max(1) {
                (in_peak, top) = (true, c);
                peaks += 1;
            }
        }
    }
    peaks
}

impl SensorEstimate {
    /// Estimates from `clouds` (`x, y, z, intensity` points in any x/y convention: the
    /// elevation needs only z and the depth); `None` when no point is usable.
    pub fn from_clouds<'a>(
        clouds: impl IntoIterator<Item = &'a [[f32; 4]]>,
        max_range: f32,
    ) -> Option<Self> {
        let mut elev = Vec::new();
        let mut count = 0;
        for cloud in clouds {
            count += 1;
            for p in cloud {
                let [x, y, z] = [p[0], p[1], p[2]].map(f64::from);
                let depth = (x * x + y * y + z * z).sqrt();
                // As the projection: `NaN > 0` is false, so non-finite points drop.
                if depth > 0.0 && depth < f64::from(max_range) {
                    elev.push((z / depth).clamp(-1.0, 1.0).asin().to_degrees());
                }
            }
        }
        if elev.is_empty() {
            return None;
        }
        let lo = quantile(&mut elev, 0.005);
        let hi = quantile(&mut elev, 0.995);
        let bins = ((hi - lo) / BIN_DEG).floor() as usize + 1;
        let mut hist = vec![0u32; bins];
        for &e in &elev {
            if (lo..=hi).contains(&e) {
                hist[(((e - lo) / BIN_DEG) as usize).min(bins - 1)] += 1;
            }
        }
        Some(Self {
            clouds: count,
            points: elev.len(),
            fov_up: hi as f32,
            fov_down: lo as f32,
            beams: count_peaks(&hist),
        })
    }

    /// What disagrees with `cfg` (empty when the scans fit), one phrase each.
    pub fn mismatches(&self, cfg: &SensorConfig) -> Vec<String> {
        let tol = FOV_TOLERANCE_DEG;
        let mut out = Vec::new();
        if self.fov_up > cfg.fov_up + tol {
            out.push(format!(
                "the scans reach {:+.1} deg, above the image's top edge at {:+.1} deg",
                self.fov_up, cfg.fov_up
            ));
        }
        if (self.fov_down - cfg.fov_down).abs() > tol {
            out.push(format!(
                "the lowest beam is at {:+.1} deg, the image's bottom edge at {:+.1} deg",
                self.fov_down, cfg.fov_down
            ));
        }
        if 2 * self.beams < cfg.height {
            out.push(format!(
                "about {} beams for {} image rows (fewer than half)",
                self.beams, cfg.height
            ));
        }
        out
    }

    /// The estimate in words.
    pub fn describe(&self) -> String {
        format!(
            "{:+.1}..{:+.1} deg with about {} beams (first {} clouds)",
            self.fov_up, self.fov_down, self.beams, self.clouds
        )
    }
}

/// `cfg` in words, naming the preset it is when it is one.
fn describe_config(cfg: &SensorConfig) -> String {
    let preset = SensorPreset::ALL.into_iter().find(|p| {
        let c = p.config();
        (c.fov_up, c.fov_down, c.height) == (cfg.fov_up, cfg.fov_down, cfg.height)
    });
    format!(
        "{:+.1}..{:+.1} deg in {} rows{}",
        cfg.fov_up,
        cfg.fov_down,
        cfg.height,
        preset.map_or_else(String::new, |p| format!(" ({})", p.describe()))
    )
}

/// Checks `est` (the scans of `what`) against `cfg`. Fits: `Ok(None)`. Does not fit:
/// with `strict` an [`Error::Config`] saying both sensors and how to override, else
/// `Ok(Some(warning))` with the same words.
pub fn check_sensor_fit(
    what: &str,
    est: &SensorEstimate,
    cfg: &SensorConfig,
    strict: bool,
) -> Result<Option<String>> {
    let problems = est.mismatches(cfg);
    if problems.is_empty() {
        return Ok(None);
    }
    let fits = SensorPreset::ALL
        .into_iter()
        .find(|p| est.mismatches(&p.config()).is_empty());
    let msg = format!(
        "{what}: the scans' sensor ({}) does not fit the model's range image ({}): {}; {}give the scans' geometry with --sensor / --fov-up / --fov-down / --height if the model was trained for them, or --force-sensor to project them anyway",
        est.describe(),
        describe_config(cfg),
        problems.join("; "),
        fits.map_or_else(String::new, |p| format!("the scans fit --sensor {}; ", p.name()))
    );
    if strict {
        Err(Error::Config(msg))
    } else {
        Ok(Some(msg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Scenario, SensorModel, SimConfig, Simulator};

    /// Rings at `elev` degrees, `cols` azimuths each, at 5..35 m.
    fn rings(elev: &[f64], cols: usize) -> Vec<[f32; 4]> {
        let mut out = Vec::new();
        for (k, &e) in elev.iter().enumerate() {
            for c in 0..cols {
                let az = c as f64 / cols as f64 * std::f64::consts::TAU;
                let r = 5.0 + ((c * 7 + k * 3) % 31) as f64;
                let (h, z) = (r * e.to_radians().cos(), r * e.to_radians().sin());
                out.push([(h * az.cos()) as f32, (h * az.sin()) as f32, z as f32, 0.0]);
            }
        }
        out
    }

    fn linspace(top: f64, bottom: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| top + (bottom - top) * i as f64 / (n - 1) as f64)
            .collect()
    }

    fn estimate(cloud: &[[f32; 4]]) -> SensorEstimate {
        SensorEstimate::from_clouds([cloud], 85.0).unwrap()
    }

    #[test]
    fn a_vlp16_is_refused_by_a_kitti_model() {
        let mut cloud = rings(&linspace(15.0, -15.0, 16), 900);
        // Stray returns far outside the beams move neither end (0.5% / 99.5%).
        cloud.extend((0..20).map(|i| [1.0, 0.1 * i as f32, 3.0, 0.0]));
        let est = estimate(&cloud);
        assert!((est.fov_up - 15.0).abs() < 0.01 && (est.fov_down + 15.0).abs() < 0.01);
        assert_eq!(est.beams, 16);
        let kitti = SensorConfig::kitti();
        let e = check_sensor_fit("drive", &est, &kitti, true)
            .unwrap_err()
            .to_string();
        for want in [
            "drive",
            "+15.0",
            "+3.0",
            "-25.0",
            "16 beams",
            "HDL-64E",
            "--force-sensor",
        ] {
            assert!(e.contains(want), "{want}: {e}");
        }
        let w = check_sensor_fit("drive", &est, &kitti, false)
            .unwrap()
            .unwrap();
        assert!(w.contains("--force-sensor"), "{w}");
        // The same FOV with 64 rows: still too few beams.
        let same = SensorConfig {
            fov_up: 15.0,
            fov_down: -15.0,
            ..kitti
        };
        let m = est.mismatches(&same);
        assert_eq!(m.len(), 1, "{m:?}");
        assert!(m[0].contains("fewer than half"), "{m:?}");
        assert!(est
            .mismatches(&SensorConfig { height: 32, ..same })
            .is_empty());
    }

    #[test]
    fn hdl64_scans_fit_kitti_and_the_16_row_model_not_nuscenes() {
        let est = estimate(&rings(&linspace(2.0, -24.8, 64), 512));
        assert_eq!(est.beams, 64);
        let kitti = SensorConfig::kitti();
        assert_eq!(check_sensor_fit("d", &est, &kitti, true).unwrap(), None);
        let demo = SensorConfig {
            height: 16,
            width: 512,
            ..kitti
        };
        assert_eq!(check_sensor_fit("d", &est, &demo, true).unwrap(), None);
        // Narrower at the top (upper beams seeing only sky) is not a misfit.
        let sky = estimate(&rings(&linspace(-4.0, -24.8, 48), 512));
        assert!(
            sky.mismatches(&kitti).is_empty(),
            "{:?}",
            sky.mismatches(&kitti)
        );
        // The bottom 5 deg off: a misfit; the message names the preset that fits.
        let nus = check_sensor_fit("d", &est, &SensorConfig::nuscenes(), true)
            .unwrap_err()
            .to_string();
        assert!(
            nus.contains("-24.8") && nus.contains("--sensor kitti"),
            "{nus}"
        );
    }

    #[test]
    fn simulated_kitti_scans_fit_the_kitti_model() {
        let sensor = SensorModel {
            columns: 256,
            ..SensorModel::kitti()
        };
        let sim = Simulator::new(SimConfig {
            seed: 5,
            frames: 3,
            scenario: Scenario::City,
            sensor,
            threads: 1,
            ..SimConfig::default()
        })
        .unwrap();
        let scans: Vec<_> = (0..3).map(|f| sim.scan(f).unwrap()).collect();
        let est = SensorEstimate::from_clouds(scans.iter().map(|s| s.as_slice()), 85.0).unwrap();
        let kitti = SensorConfig::kitti();
        assert!(est.mismatches(&kitti).is_empty(), "{est:?}");
        assert!(est.beams >= 48, "{est:?}");
    }
}
