//! A loaded checkpoint: architecture, folded parameters and sensor configuration.

pub mod arch;
pub mod fold;
pub mod pack;
pub mod params;
pub mod schema;
pub mod synth;

use std::collections::HashSet;
use std::path::Path;
use std::sync::Arc;

pub use arch::Architecture;
pub use params::Params;

use crate::config::{parse_yaml, SensorConfig};
use crate::error::{Error, Result};
use crate::tensors::TensorFile;

/// Overrides applied on top of the checkpoint's `config` metadata.
#[derive(Clone, Debug, Default)]
pub struct ModelOptions {
    /// Replace the sensor configuration entirely (e.g. from CLI flags).
    pub sensor: Option<SensorConfig>,
    /// Also pack the weights of the Winograd forms (`--winograd f2`; see
    /// [`crate::plan::tuning::Winograd`]), which a session that forces them needs: the
    /// Conv-LSTM cells' transformed filters, 16/9 of their weights again (+16.4 MiB for
    /// the KITTI architecture). Off by default, as no adapter picks them by default.
    pub winograd: bool,
}

struct Inner {
    arch: Architecture,
    params: Params,
    sensor: SensorConfig,
    config_yaml: Option<String>,
    parameter_count: usize,
}

/// An ATPPNet checkpoint ready to run. Cheap to clone and `Send + Sync`: one loaded
/// model serves any number of [`crate::Session`]s on any threads.
#[derive(Clone)]
pub struct Model {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("arch", &self.inner.arch)
            .field("sensor", &self.inner.sensor)
            .finish()
    }
}

/// Tensors a real checkpoint carries that inference does not use.
fn ignored(name: &str) -> bool {
    name == "mean" || name == "std" || name.ends_with("num_batches_tracked")
}

impl Model {
    /// Loads a safetensors checkpoint (original state-dict names; F32, F16 or BF16).
    pub fn load(path: &Path) -> Result<Self> {
        Self::load_with(path, &ModelOptions::default())
    }

    /// Loads with overrides.
    pub fn load_with(path: &Path, opts: &ModelOptions) -> Result<Self> {
        let f = TensorFile::read(path)?;
        Self::from_file(&f, opts)
    }

    /// Builds a model from an already parsed file.
    pub fn from_file(f: &TensorFile, opts: &ModelOptions) -> Result<Self> {
        let arch = Architecture::infer(f)?;
        let config_yaml = f.metadata("config").map(str::to_string);
        let mut sensor = match &config_yaml {
            Some(y) => SensorConfig::from_yaml(y)
                .map_err(|e| Error::format(f.path(), format!("metadata `config`: {e}")))?,
            None => SensorConfig::kitti(),
        };
        if let Some(y) = &config_yaml {
            check_yaml_against_arch(y, &arch)
                .map_err(|e| Error::format(f.path(), format!("metadata `config`: {e}")))?;
        }
        if let Some(s) = &opts.sensor {
            sensor = s.clone();
        }
        sensor.validate()?;
        let params = Params::load_with(f, &arch, opts.winograd)?;
        let used = params_names(f, &arch);
        let unknown: Vec<&str> = f
            .names()
            .into_iter()
            .filter(|n| !ignored(n) && !used.contains(*n))
            .collect();
        if !unknown.is_empty() {
            let shown: Vec<&str> = unknown.iter().take(5).copied().collect();
            return Err(Error::tensor(
                shown[0],
                format!(
                    "in {} is not part of an ATPPNet checkpoint ({} unexpected tensor(s): {}{})",
                    f.path().display(),
                    unknown.len(),
                    shown.join(", "),
                    if unknown.len() > 5 { ", ..." } else { "" }
                ),
            ));
        }
        let parameter_count = f
            .names()
            .into_iter()
            .filter(|n| !ignored(n))
            .filter_map(|n| f.shape(n))
            .map(|s| s.iter().product::<usize>())
            .sum();
        Ok(Self {
            inner: Arc::new(Inner {
                arch,
                params,
                sensor,
                config_yaml,
                parameter_count,
            }),
        })
    }

    /// The architecture read off the tensor shapes.
    pub fn arch(&self) -> &Architecture {
        &self.inner.arch
    }

    /// Folded, packed parameters.
    pub fn params(&self) -> &Params {
        &self.inner.params
    }

    /// Sensor configuration (metadata `config`, KITTI defaults, overrides).
    pub fn sensor(&self) -> &SensorConfig {
        &self.inner.sensor
    }

    /// The checkpoint's YAML config text, if it had one.
    pub fn config_yaml(&self) -> Option<&str> {
        self.inner.config_yaml.as_deref()
    }

    /// Past frames `M`.
    pub fn n_past(&self) -> usize {
        self.inner.arch.n_past
    }

    /// Future frames `N`.
    pub fn n_future(&self) -> usize {
        self.inner.arch.n_future
    }

    /// Number of parameters in the checkpoint (excluding `num_batches_tracked`, `mean`, `std`).
    pub fn parameter_count(&self) -> usize {
        self.inner.parameter_count
    }

    /// Checks that `[B, M, C, H, W]` input can run through this model.
    pub fn check_shape(
        &self,
        batch: usize,
        m: usize,
        channels: usize,
        height: usize,
        width: usize,
    ) -> Result<()> {
        let a = &self.inner.arch;
        if batch == 0 {
            return Err(Error::Shape("batch size is 0".into()));
        }
        if m != a.n_past {
            return Err(Error::Shape(format!(
                "input has {m} past frames, the model was trained with M = {}",
                a.n_past
            )));
        }
        if channels < a.in_channels {
            return Err(Error::Shape(format!(
                "input has {channels} channels, the model reads {}",
                a.in_channels
            )));
        }
        let (dh, dw) = a.size_divisors();
        if height == 0 || width == 0 || height % dh != 0 || width % dw != 0 {
            return Err(Error::Shape(format!(
                "range image {height}x{width}: H must be a positive multiple of {dh} and W of {dw} \
                 ({} down blocks divide H by 2 and W by 4 each)",
                a.n_down() + a.blocks3d.len()
            )));
        }
        Ok(())
    }
}

/// The YAML may state CHANNELS / N_PAST_STEPS / N_FUTURE_STEPS; when it does, they must
/// agree with the tensor shapes (the shapes win for everything else).
fn check_yaml_against_arch(yaml: &str, arch: &Architecture) -> Result<()> {
    let doc = parse_yaml(yaml)?;
    let model = doc.get("MODEL");
    let get = |k: &str| model.and_then(|m| m.get(k)).and_then(|v| v.as_u64());
    if let Some(n) = get("N_FUTURE_STEPS") {
        if n as usize != arch.n_past {
            return Err(Error::Config(format!(
                "N_FUTURE_STEPS = {n} but the model has M = {} past frames; ATPPNet requires N == M",
                arch.n_past
            )));
        }
    }
    if let Some(n) = get("N_PAST_STEPS") {
        if n as usize != arch.n_past {
            return Err(Error::Config(format!(
                "N_PAST_STEPS = {n} disagrees with norm.weight ({} frames)",
                arch.n_past
            )));
        }
    }
    if let Some(list) = model
        .and_then(|m| m.get("CHANNELS"))
        .and_then(|v| v.as_sequence())
    {
        let chans: Vec<usize> = list
            .iter()
            .filter_map(|v| v.as_u64())
            .map(|v| v as usize)
            .collect();
        if chans != arch.channels {
            return Err(Error::Config(format!(
                "CHANNELS {chans:?} disagree with the tensor shapes {:?}",
                arch.channels
            )));
        }
    }
    Ok(())
}

/// Every tensor name the schema of `arch` lists, read or tolerated (to reject
/// unexpected ones).
fn params_names(f: &TensorFile, arch: &Architecture) -> HashSet<String> {
    let schema = schema::Schema::of(arch);
    let mut names: HashSet<String> = schema.tensors().into_iter().map(|t| t.name).collect();
    for part in &schema.unused {
        let tensors = part.tensors();
        if f.contains(&tensors[0].name) {
            names.extend(tensors.into_iter().map(|t| t.name));
        }
    }
    names
}
