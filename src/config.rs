//! Sensor and model configuration: the reference YAML (`hparams.yaml` / `parameters.yml`)
//! as stored in a checkpoint's safetensors metadata entry `config`, with KITTI defaults.

use crate::error::{Error, Result};

/// Range-image geometry and the output range/mask parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorConfig {
    /// Range image height (beams), `DATA_CONFIG.HEIGHT`.
    pub height: usize,
    /// Range image width (columns), `DATA_CONFIG.WIDTH`.
    pub width: usize,
    /// Upper field of view in degrees, `DATA_CONFIG.FOV_UP`.
    pub fov_up: f32,
    /// Lower field of view in degrees (negative), `DATA_CONFIG.FOV_DOWN`.
    pub fov_down: f32,
    /// `DATA_CONFIG.MIN_RANGE` in metres: the rv head's lower bound.
    pub min_range: f32,
    /// `DATA_CONFIG.MAX_RANGE` in metres: rv head's upper bound and projection cut-off.
    pub max_range: f32,
    /// `MODEL.MASK_THRESHOLD`: a pixel is a point when sigmoid(mask_logit) >= this.
    pub mask_threshold: f32,
}

impl SensorConfig {
    /// KITTI (Velodyne HDL-64): 64 x 2048, FOV +3 / -25 deg, range 1..85 m.
    pub fn kitti() -> Self {
        Self {
            height: 64,
            width: 2048,
            fov_up: 3.0,
            fov_down: -25.0,
            min_range: 1.0,
            max_range: 85.0,
            mask_threshold: 0.5,
        }
    }

    /// nuScenes (HDL-32E): 32 x 1024, FOV +10 / -30 deg, range 1..70 m.
    pub fn nuscenes() -> Self {
        Self {
            height: 32,
            width: 1024,
            fov_up: 10.0,
            fov_down: -30.0,
            min_range: 1.0,
            max_range: 70.0,
            mask_threshold: 0.5,
        }
    }

    /// A preset by name: `kitti` or `nuscenes`.
    pub fn preset(name: &str) -> Result<Self> {
        match name.to_ascii_lowercase().as_str() {
            "kitti" => Ok(Self::kitti()),
            "nuscenes" => Ok(Self::nuscenes()),
            other => Err(Error::Config(format!(
                "unknown sensor `{other}` (expected kitti or nuscenes)"
            ))),
        }
    }

    /// Total vertical field of view in radians (`|fov_up| + |fov_down|`).
    pub fn fov_rad(&self) -> f32 {
        (self.fov_up.abs() + self.fov_down.abs()).to_radians()
    }

    /// Reads `DATA_CONFIG` / `MODEL.MASK_THRESHOLD` from the reference YAML; keys that
    /// are absent keep their KITTI defaults.
    pub fn from_yaml(text: &str) -> Result<Self> {
        let doc = parse_yaml(text)?;
        let mut s = Self::kitti();
        let data = doc.get("DATA_CONFIG");
        let num = |v: Option<&serde_norway::Value>, key: &str| -> Result<Option<f64>> {
            match v.and_then(|d| d.get(key)) {
                None | Some(serde_norway::Value::Null) => Ok(None),
                Some(x) => x
                    .as_f64()
                    .map(Some)
                    .ok_or_else(|| Error::Config(format!("`{key}` is not a number: {x:?}"))),
            }
        };
        if let Some(v) = num(data, "HEIGHT")? {
            s.height = positive_int(v, "DATA_CONFIG.HEIGHT")?;
        }
        if let Some(v) = num(data, "WIDTH")? {
            s.width = positive_int(v, "DATA_CONFIG.WIDTH")?;
        }
        if let Some(v) = num(data, "FOV_UP")? {
            s.fov_up = v as f32;
        }
        if let Some(v) = num(data, "FOV_DOWN")? {
            s.fov_down = v as f32;
        }
        if let Some(v) = num(data, "MIN_RANGE")? {
            s.min_range = v as f32;
        }
        if let Some(v) = num(data, "MAX_RANGE")? {
            s.max_range = v as f32;
        }
        if let Some(v) = num(doc.get("MODEL"), "MASK_THRESHOLD")? {
            s.mask_threshold = v as f32;
        }
        s.validate()?;
        Ok(s)
    }

    /// Checks the values are usable (positive sizes, a non-empty FOV and range).
    pub fn validate(&self) -> Result<()> {
        if self.height == 0 || self.width == 0 {
            return Err(Error::Config(format!(
                "range image size {}x{} is empty",
                self.height, self.width
            )));
        }
        if !(self.fov_rad() > 0.0) || !self.fov_up.is_finite() || !self.fov_down.is_finite() {
            return Err(Error::Config(format!(
                "field of view {}..{} deg is empty",
                self.fov_down, self.fov_up
            )));
        }
        if !(self.max_range > self.min_range) || !self.min_range.is_finite() {
            return Err(Error::Config(format!(
                "range {}..{} m is empty",
                self.min_range, self.max_range
            )));
        }
        if !(self.mask_threshold > 0.0 && self.mask_threshold < 1.0) {
            return Err(Error::Config(format!(
                "MASK_THRESHOLD {} is not in (0, 1)",
                self.mask_threshold
            )));
        }
        Ok(())
    }
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self::kitti()
    }
}

/// Parses YAML text into a generic value, mapping errors to [`Error::Config`].
pub fn parse_yaml(text: &str) -> Result<serde_norway::Value> {
    serde_norway::from_str(text).map_err(|e| Error::Config(format!("config YAML: {e}")))
}

fn positive_int(v: f64, key: &str) -> Result<usize> {
    if v >= 1.0 && v.fract() == 0.0 && v < 1e9 {
        Ok(v as usize)
    } else {
        Err(Error::Config(format!(
            "`{key}` must be a positive integer, got {v}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_overrides_defaults() {
        let s = SensorConfig::from_yaml(
            "DATA_CONFIG:\n  HEIGHT: 16\n  WIDTH: 128\n  FOV_UP: 10.0\n  FOV_DOWN: -30.0\n  MAX_RANGE: 70.0\nMODEL:\n  MASK_THRESHOLD: 0.5\n",
        )
        .unwrap();
        assert_eq!(
            (s.height, s.width, s.fov_up, s.fov_down),
            (16, 128, 10.0, -30.0)
        );
        assert_eq!((s.min_range, s.max_range), (1.0, 70.0));
    }

    #[test]
    fn bad_yaml_is_an_error() {
        assert!(SensorConfig::from_yaml("DATA_CONFIG: [").is_err());
        assert!(SensorConfig::from_yaml("DATA_CONFIG:\n  HEIGHT: -3\n").is_err());
        assert!(SensorConfig::from_yaml("DATA_CONFIG:\n  HEIGHT: abc\n").is_err());
    }
}
