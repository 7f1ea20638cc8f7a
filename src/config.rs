//! Sensor and model configuration: the reference YAML (`hparams.yaml` / `parameters.yml`)
//! as stored in a checkpoint's safetensors metadata entry `config`, with KITTI defaults.

use crate::error::{Error, Result};
use crate::formats::SensorPreset;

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
    /// KITTI (Velodyne HDL-64): 64 x 2048, FOV +3 / -25 deg, range 1..85 m
    /// ([`SensorPreset::Kitti`]).
    pub fn kitti() -> Self {
        SensorPreset::Kitti.config()
    }

    /// nuScenes (HDL-32E): 32 x 1024, FOV +10 / -30 deg, range 1..70 m
    /// ([`SensorPreset::NuScenes`]).
    pub fn nuscenes() -> Self {
        SensorPreset::NuScenes.config()
    }

    /// A preset by name: `kitti` or `nuscenes` ([`SensorPreset::from_name`]).
    pub fn preset(name: &str) -> Result<Self> {
        SensorPreset::from_name(name).map(SensorPreset::config)
    }

    /// Total vertical field of view in radians (`|fov_up| + |fov_down|`).
    pub fn fov_rad(&self) -> f32 {
        (self.fov_up.abs() + self.fov_down.abs()).to_radians()
    }

    /// Reads `DATA_CONFIG` / `MODEL.MASK_THRESHOLD` from the reference YAML; keys that
    /// are absent keep their KITTI defaults. The whole document is validated (see
    /// [`ReferenceConfig::from_yaml`]): a bad `MODEL.N_FUTURE_STEPS` is an error here too.
    pub fn from_yaml(text: &str) -> Result<Self> {
        Ok(ReferenceConfig::from_yaml(text)?.sensor)
    }

    /// Checks the values are usable, naming the config key and the value: positive
    /// sizes, a finite field of view with up above down, finite ranges with
    /// `0 <= MIN_RANGE < MAX_RANGE <= 10 km`, a mask threshold in (0, 1).
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, v: &dyn std::fmt::Display, why: &str| {
            Err(Error::Config(format!("`{key}` = {v}: {why}")))
        };
        if self.height == 0 {
            return bad("DATA_CONFIG.HEIGHT", &self.height, "must be at least 1");
        }
        if self.width == 0 {
            return bad("DATA_CONFIG.WIDTH", &self.width, "must be at least 1");
        }
        for (key, v) in [
            ("DATA_CONFIG.FOV_UP", self.fov_up),
            ("DATA_CONFIG.FOV_DOWN", self.fov_down),
        ] {
            if !(v.is_finite() && v.abs() <= 90.0) {
                return bad(key, &v, "must be an angle in -90..90 degrees");
            }
        }
        if self.fov_up <= self.fov_down {
            return bad(
                "DATA_CONFIG.FOV_UP",
                &self.fov_up,
                &format!("must be above FOV_DOWN = {}", self.fov_down),
            );
        }
        if !(self.min_range.is_finite() && self.min_range >= 0.0) {
            return bad(
                "DATA_CONFIG.MIN_RANGE",
                &self.min_range,
                "must be a finite range of at least 0 m",
            );
        }
        // No LiDAR measures 10 km; a larger value is a units slip, and values near f32's
        // limit overflow the rv head's `MIN + (MAX - MIN) * sigmoid` to inf.
        if !(self.max_range.is_finite() && self.max_range <= MAX_PLAUSIBLE_RANGE) {
            return bad(
                "DATA_CONFIG.MAX_RANGE",
                &self.max_range,
                &format!("must be a finite range of at most {MAX_PLAUSIBLE_RANGE} m"),
            );
        }
        if self.max_range <= self.min_range {
            return bad(
                "DATA_CONFIG.MAX_RANGE",
                &self.max_range,
                &format!("must be above MIN_RANGE = {}", self.min_range),
            );
        }
        if !(0.0 < self.mask_threshold && self.mask_threshold < 1.0) {
            return bad(
                "MODEL.MASK_THRESHOLD",
                &self.mask_threshold,
                "must be in (0, 1)",
            );
        }
        Ok(())
    }
}

/// The largest `MAX_RANGE` accepted, in metres (see [`SensorConfig::validate`]).
pub const MAX_PLAUSIBLE_RANGE: f32 = 10_000.0;

impl Default for SensorConfig {
    fn default() -> Self {
        Self::kitti()
    }
}

/// What the engine reads from the reference YAML (`hparams.yaml` / `parameters.yml`),
/// validated as a whole: the sensor geometry plus the model's step counts and channels
/// where the file states them. Keys the engine does not use are ignored; keys it uses
/// must have the right type (a number, a positive integer, a list) or loading fails
/// with an error naming the key and the value, instead of falling back to a default.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceConfig {
    /// `DATA_CONFIG.*` and `MODEL.MASK_THRESHOLD` over the KITTI defaults.
    pub sensor: SensorConfig,
    /// `MODEL.N_PAST_STEPS`, if stated.
    pub n_past: Option<usize>,
    /// `MODEL.N_FUTURE_STEPS`, if stated.
    pub n_future: Option<usize>,
    /// `MODEL.CHANNELS`, if stated.
    pub channels: Option<Vec<usize>>,
}

impl ReferenceConfig {
    /// Parses and validates the YAML text. The top level must be a mapping, and so
    /// must `DATA_CONFIG` and `MODEL` where present.
    pub fn from_yaml(text: &str) -> Result<Self> {
        let doc = parse_yaml(text)?;
        let top = doc.as_mapping().ok_or_else(|| {
            Error::Config(format!(
                "the top level is {}, expected a mapping with DATA_CONFIG / MODEL",
                describe(&doc)
            ))
        })?;
        let data = Section::new(top, "DATA_CONFIG")?;
        let model = Section::new(top, "MODEL")?;
        let mut s = SensorConfig::kitti();
        if let Some(v) = data.positive_int("HEIGHT")? {
            s.height = v;
        }
        if let Some(v) = data.positive_int("WIDTH")? {
            s.width = v;
        }
        let set = |field: &mut f32, sec: &Section, key: &str| -> Result<()> {
            if let Some(v) = sec.number(key)? {
                *field = v as f32;
            }
            Ok(())
        };
        set(&mut s.fov_up, &data, "FOV_UP")?;
        set(&mut s.fov_down, &data, "FOV_DOWN")?;
        set(&mut s.min_range, &data, "MIN_RANGE")?;
        set(&mut s.max_range, &data, "MAX_RANGE")?;
        set(&mut s.mask_threshold, &model, "MASK_THRESHOLD")?;
        s.validate()?;
        Ok(Self {
            sensor: s,
            n_past: model.positive_int("N_PAST_STEPS")?,
            n_future: model.positive_int("N_FUTURE_STEPS")?,
            channels: model.positive_ints("CHANNELS")?,
        })
    }
}

/// One top-level section of the YAML (`DATA_CONFIG`, `MODEL`); absent is empty.
struct Section<'a> {
    name: &'static str,
    map: Option<&'a serde_norway::Mapping>,
}

impl<'a> Section<'a> {
    fn new(top: &'a serde_norway::Mapping, name: &'static str) -> Result<Self> {
        let map = match top.get(name) {
            None | Some(serde_norway::Value::Null) => None,
            Some(v) => Some(v.as_mapping().ok_or_else(|| {
                Error::Config(format!("`{name}` is {}, expected a mapping", describe(v)))
            })?),
        };
        Ok(Self { name, map })
    }

    fn get(&self, key: &str) -> Option<&'a serde_norway::Value> {
        self.map.and_then(|m| m.get(key)).filter(|v| !v.is_null())
    }

    fn error(&self, key: &str, v: &serde_norway::Value, want: &str) -> Error {
        Error::Config(format!(
            "`{}.{key}` = {}: expected {want}",
            self.name,
            describe(v)
        ))
    }

    /// A finite number that fits f32 (the engine computes in f32: `1e300` would be inf).
    fn number(&self, key: &str) -> Result<Option<f64>> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        match v.as_f64() {
            Some(x) if x.is_finite() && (x as f32).is_finite() => Ok(Some(x)),
            _ => Err(self.error(key, v, "a finite number")),
        }
    }

    fn positive_int(&self, key: &str) -> Result<Option<usize>> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        as_positive_int(v)
            .map(Some)
            .ok_or_else(|| self.error(key, v, "a positive integer"))
    }

    fn positive_ints(&self, key: &str) -> Result<Option<Vec<usize>>> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        let want = "a list of positive integers";
        let list = v.as_sequence().ok_or_else(|| self.error(key, v, want))?;
        list.iter()
            .map(|x| as_positive_int(x).ok_or_else(|| self.error(key, v, want)))
            .collect::<Result<Vec<_>>>()
            .map(Some)
    }
}

/// An integer from 1 to 1e9 (written as an integer or as a float like `64.0`).
fn as_positive_int(v: &serde_norway::Value) -> Option<usize> {
    let x = v.as_f64()?;
    (x >= 1.0 && x.fract() == 0.0 && x <= 1e9).then_some(x as usize)
}

/// A YAML value as it appears in an error: scalars as written, containers by kind.
fn describe(v: &serde_norway::Value) -> String {
    use serde_norway::Value;
    match v {
        Value::Null => "empty".into(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => match n.as_f64() {
            Some(x) if x.is_infinite() => if x > 0.0 { "inf" } else { "-inf" }.into(),
            _ => n.to_string(),
        },
        Value::String(s) => format!("the string {s:?}"),
        Value::Sequence(_) => "a list".into(),
        Value::Mapping(_) => "a mapping".into(),
        Value::Tagged(t) => format!("a value tagged {}", t.tag),
    }
}

/// Parses YAML text into a generic value, mapping errors to [`Error::Config`].
pub fn parse_yaml(text: &str) -> Result<serde_norway::Value> {
    serde_norway::from_str(text).map_err(|e| Error::Config(format!("config YAML: {e}")))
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
