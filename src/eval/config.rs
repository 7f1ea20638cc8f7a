//! The reference's run configuration (`config/parameters.yml` / a run's `hparams.yaml`):
//! the sensor part through [`SensorConfig::from_yaml`], plus the keys `test.py` reads to
//! build its test set.

use std::path::Path;

use crate::config::{parse_yaml, SensorConfig};
use crate::error::{Error, Result};

/// What an evaluation takes from the reference's YAML. Absent keys are `None` / empty, so
/// the model's own metadata or the command-line flags decide.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// `DATA_CONFIG` (size, field of view, ranges) and `MODEL.MASK_THRESHOLD`.
    pub sensor: SensorConfig,
    /// `MODEL.N_PAST_STEPS`.
    pub n_past: Option<usize>,
    /// `MODEL.N_FUTURE_STEPS`.
    pub n_future: Option<usize>,
    /// `TEST.N_DOWNSAMPLED_POINTS_CD`: `Some(None)` for `-1` (all points), `Some(Some(k))`
    /// for the sampled variant, `None` when the key is absent.
    pub cd_samples: Option<Option<usize>>,
    /// `DATA_CONFIG.SPLIT.TEST`: the sequence numbers `test.py` pools.
    pub test_sequences: Vec<u32>,
}

impl RunConfig {
    /// Reads `path`; errors name the file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_yaml(&text).map_err(|e| Error::format(path, e.to_string()))
    }

    /// Parses the YAML text.
    pub fn from_yaml(text: &str) -> Result<Self> {
        let sensor = SensorConfig::from_yaml(text)?;
        let doc = parse_yaml(text)?;
        let model = doc.get("MODEL");
        let n_past = steps(model, "N_PAST_STEPS")?;
        let n_future = steps(model, "N_FUTURE_STEPS")?;
        let cd_samples = match doc
            .get("TEST")
            .and_then(|t| t.get("N_DOWNSAMPLED_POINTS_CD"))
        {
            None | Some(serde_norway::Value::Null) => None,
            Some(v) => match v.as_i64() {
                Some(-1) => Some(None),
                Some(k) if k > 0 => Some(Some(k as usize)),
                _ => {
                    return Err(Error::Config(format!(
                        "`TEST.N_DOWNSAMPLED_POINTS_CD` must be -1 or a positive integer, got {v:?}"
                    )))
                }
            },
        };
        let split = doc
            .get("DATA_CONFIG")
            .and_then(|d| d.get("SPLIT"))
            .and_then(|s| s.get("TEST"));
        let test_sequences = match split {
            None | Some(serde_norway::Value::Null) => Vec::new(),
            Some(serde_norway::Value::Sequence(items)) => items
                .iter()
                .map(sequence_number)
                .collect::<Result<Vec<u32>>>()?,
            Some(v) => {
                return Err(Error::Config(format!(
                    "`DATA_CONFIG.SPLIT.TEST` must be a list of sequence numbers, got {v:?}"
                )))
            }
        };
        Ok(Self {
            sensor,
            n_past,
            n_future,
            cd_samples,
            test_sequences,
        })
    }

    /// Checks `MODEL.N_PAST_STEPS` / `N_FUTURE_STEPS`, where given, against what the
    /// weights `what` were built for.
    pub fn check_steps(&self, n_past: usize, n_future: usize, what: &str) -> Result<()> {
        for (key, want, have) in [
            ("N_PAST_STEPS", self.n_past, n_past),
            ("N_FUTURE_STEPS", self.n_future, n_future),
        ] {
            if let Some(w) = want.filter(|&w| w != have) {
                return Err(Error::Config(format!(
                    "the config has MODEL.{key} = {w}, but {what} has {have}"
                )));
            }
        }
        Ok(())
    }
}

fn steps(model: Option<&serde_norway::Value>, key: &str) -> Result<Option<usize>> {
    match model.and_then(|m| m.get(key)) {
        None | Some(serde_norway::Value::Null) => Ok(None),
        Some(v) => match v.as_u64() {
            Some(n) if n >= 1 => Ok(Some(n as usize)),
            _ => Err(Error::Config(format!(
                "`MODEL.{key}` must be a positive integer, got {v:?}"
            ))),
        },
    }
}

/// A sequence number as the reference writes them: `8` or `"08"`.
fn sequence_number(v: &serde_norway::Value) -> Result<u32> {
    let n = match v {
        serde_norway::Value::Number(n) => n.as_u64(),
        serde_norway::Value::String(s) => s.trim().parse::<u64>().ok(),
        _ => None,
    };
    n.and_then(|n| u32::try_from(n).ok()).ok_or_else(|| {
        Error::Config(format!(
            "`DATA_CONFIG.SPLIT.TEST` entry {v:?} is not a sequence number"
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_reference_keys() {
        let c = RunConfig::from_yaml(
            "DATA_CONFIG:\n  HEIGHT: 16\n  WIDTH: 128\n  SPLIT:\n    TEST:\n      - 8\n      - '09'\n      - 10\nMODEL:\n  N_PAST_STEPS: 5\n  N_FUTURE_STEPS: 3\nTEST:\n  N_DOWNSAMPLED_POINTS_CD: -1\n",
        )
        .unwrap();
        assert_eq!((c.sensor.height, c.sensor.width), (16, 128));
        assert_eq!((c.n_past, c.n_future), (Some(5), Some(3)));
        assert_eq!(c.cd_samples, Some(None));
        assert_eq!(c.test_sequences, [8, 9, 10]);
        let empty = RunConfig::from_yaml("{}\n").unwrap();
        assert_eq!((empty.n_past, empty.cd_samples), (None, None));
        assert!(empty.test_sequences.is_empty());
        assert!(c.check_steps(5, 3, "w").is_ok());
        let e = c
            .check_steps(5, 5, "w.safetensors")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("N_FUTURE_STEPS = 3") && e.contains("w.safetensors"),
            "{e}"
        );
    }

    #[test]
    fn bad_values_are_errors() {
        for text in [
            "MODEL:\n  N_PAST_STEPS: 0\n",
            "MODEL:\n  N_FUTURE_STEPS: two\n",
            "TEST:\n  N_DOWNSAMPLED_POINTS_CD: 0\n",
            "DATA_CONFIG:\n  SPLIT:\n    TEST: 8\n",
            "DATA_CONFIG:\n  SPLIT:\n    TEST: [x]\n",
        ] {
            assert!(RunConfig::from_yaml(text).is_err(), "{text}");
        }
    }
}
