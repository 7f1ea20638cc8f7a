//! Synthetic checkpoints: every state-dict name and shape of an ATPPNet configuration,
//! filled with seeded random weights (for `atppnet bench` without `--weights`, and for
//! tests of the loader). The values are scaled by 1/sqrt(fan_in) and BatchNorms are
//! identity, so activations stay O(1); they are not trained and predict nothing useful.

use std::collections::HashMap;

use super::arch::{Architecture, Block3d, LSTM_LAYERS};
use super::schema::{Role, Schema, TensorSpec};
use crate::error::{Error, Result};

/// The configuration keys that decide the architecture.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ArchSpec {
    /// `MODEL.CHANNELS`.
    pub channels: Vec<usize>,
    /// `MODEL.SKIP_IF_CHANNEL_SIZE`.
    pub skips: Vec<usize>,
    /// `MODEL.3D_CHANNELS`.
    pub channels_3d: Vec<usize>,
    /// `MODEL.TEMPORAL_KERNEL_SIZE` (one per 3D down block).
    pub temporal_kernels: Vec<usize>,
    /// `MODEL.N_PAST_STEPS` (= N_FUTURE_STEPS).
    pub n_past: usize,
}

impl ArchSpec {
    /// The published KITTI / nuScenes architecture.
    pub fn kitti() -> Self {
        Self {
            channels: vec![16, 32, 64, 128],
            skips: vec![32, 64],
            channels_3d: vec![256],
            temporal_kernels: vec![2],
            n_past: 5,
        }
    }

    /// The architecture these keys build (one input channel: range only; the
    /// reference's [`LSTM_LAYERS`]-layer Conv-LSTM stacks).
    pub fn architecture(&self) -> Architecture {
        let ch = &self.channels;
        let n_down = ch.len() - 1;
        let d = &self.channels_3d;
        Architecture {
            in_channels: 1,
            channels: ch.clone(),
            levels: (0..n_down)
                .filter(|&i| i + 1 == n_down || self.skips.contains(&ch[i + 1]))
                .collect(),
            n_past: self.n_past,
            n_future: self.n_past,
            d3_first: d[0],
            blocks3d: (0..d.len() - 1)
                .map(|k| Block3d {
                    cin: d[k],
                    cout: d[k + 1],
                    t: self.temporal_kernels.get(k).copied().unwrap_or(2),
                })
                .collect(),
            lstm_layers: LSTM_LAYERS,
        }
    }

    /// Every tensor of the state dict (without `num_batches_tracked`), from the schema.
    pub fn tensors(&self) -> Vec<TensorSpec> {
        Schema::of(&self.architecture()).tensors()
    }

    /// Every `(name, shape)` of the state dict (without `num_batches_tracked`).
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        self.tensors()
            .into_iter()
            .map(|t| (t.name, t.shape))
            .collect()
    }

    /// The reference-style YAML config for this architecture and a sensor.
    pub fn yaml(&self, sensor: &crate::SensorConfig) -> String {
        let list = |v: &[usize]| {
            let items: Vec<String> = v.iter().map(|x| x.to_string()).collect();
            format!("[{}]", items.join(", "))
        };
        format!(
            "DATA_CONFIG:\n  HEIGHT: {}\n  WIDTH: {}\n  FOV_UP: {}\n  FOV_DOWN: {}\n  MIN_RANGE: {}\n  MAX_RANGE: {}\n\
             MODEL:\n  N_PAST_STEPS: {}\n  N_FUTURE_STEPS: {}\n  MASK_THRESHOLD: {}\n  CHANNELS: {}\n  SKIP_IF_CHANNEL_SIZE: {}\n  \
             3D_CHANNELS: {}\n  SKIP_IF_3D_CHANNEL_SIZE: []\n  TEMPORAL_KERNEL_SIZE: {}\n  CIRCULAR_PADDING: true\n  NORM: batch\n",
            sensor.height,
            sensor.width,
            sensor.fov_up,
            sensor.fov_down,
            sensor.min_range,
            sensor.max_range,
            self.n_past,
            self.n_past,
            sensor.mask_threshold,
            list(&self.channels),
            list(&self.skips),
            list(&self.channels_3d),
            list(&self.temporal_kernels),
        )
    }
}

/// A safetensors file (bytes) with seeded random weights for `spec`, config metadata
/// for `sensor`.
pub fn random_checkpoint(
    spec: &ArchSpec,
    sensor: &crate::SensorConfig,
    seed: u64,
) -> Result<Vec<u8>> {
    let mut rng = crate::rng::SplitMix64::new(seed);
    let mut data: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    for TensorSpec { name, shape, role } in spec.tensors() {
        let n: usize = shape.iter().product();
        let fan_in: usize = shape.iter().skip(1).product::<usize>().max(1);
        let vals: Vec<f32> = match role {
            Role::BnWeight | Role::BnVar => vec![1.0; n],
            Role::BnBias | Role::BnMean => vec![0.0; n],
            Role::Weight | Role::Bias => {
                let scale = 1.0 / (fan_in as f32).sqrt();
                (0..n)
                    .map(|_| {
                        let u = (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
                        (2.0 * u - 1.0) * scale
                    })
                    .collect()
            }
        };
        data.push((name, shape, vals));
    }
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = data
        .iter()
        .map(|(n, s, v)| {
            safetensors::tensor::TensorView::new(
                safetensors::Dtype::F32,
                s.clone(),
                bytemuck::cast_slice(v),
            )
            .map(|t| (n.clone(), t))
            .map_err(|e| Error::tensor(n.as_str(), e.to_string()))
        })
        .collect::<Result<_>>()?;
    let mut meta = HashMap::new();
    meta.insert("config".to_string(), spec.yaml(sensor));
    safetensors::serialize(views, Some(meta))
        .map_err(|e| Error::Config(format!("serialising: {e}")))
}
