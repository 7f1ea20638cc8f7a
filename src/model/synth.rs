//! Synthetic checkpoints: every state-dict name and shape of an ATPPNet configuration,
//! filled with seeded random weights (for `atppnet bench` without `--weights`, and for
//! tests of the loader). The values are scaled by 1/sqrt(fan_in) and BatchNorms are
//! identity, so activations stay O(1); they are not trained and predict nothing useful.

use std::collections::HashMap;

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

    /// Every `(name, shape)` of the state dict (without `num_batches_tracked`).
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let mut v: Vec<(String, Vec<usize>)> = Vec::new();
        let bn = |v: &mut Vec<(String, Vec<usize>)>, p: String, c: usize| {
            for s in ["weight", "bias", "running_mean", "running_var"] {
                v.push((format!("{p}.{s}"), vec![c]));
            }
        };
        let ch = &self.channels;
        v.push(("input_layer.conv.weight".into(), vec![ch[0], 1, 1, 1]));
        v.push(("input_layer.conv.bias".into(), vec![ch[0]]));
        for i in 0..ch.len() - 1 {
            v.push((
                format!("DownLayers.{i}.conv0.conv.weight"),
                vec![ch[i], ch[i], 3, 3],
            ));
            bn(&mut v, format!("DownLayers.{i}.norm0.norm"), ch[i]);
            v.push((
                format!("DownLayers.{i}.conv1.conv.weight"),
                vec![ch[i + 1], ch[i], 2, 4],
            ));
            bn(&mut v, format!("DownLayers.{i}.norm1.norm"), ch[i + 1]);
        }
        let n_down = ch.len() - 1;
        for j in 0..n_down {
            let i = n_down - 1 - j;
            let c = ch[i + 1];
            if self.skips.contains(&c) && i + 1 < n_down {
                v.push((
                    format!("UpLayers.{j}.conv_skip.conv.weight"),
                    vec![c, 2 * c, 3, 3],
                ));
                bn(&mut v, format!("UpLayers.{j}.norm_skip.norm"), c);
            }
            v.push((format!("UpLayers.{j}.conv0.weight"), vec![c, c, 2, 4]));
            bn(&mut v, format!("UpLayers.{j}.norm0.norm"), c);
            v.push((
                format!("UpLayers.{j}.conv1.conv.weight"),
                vec![ch[i], c, 3, 3],
            ));
            bn(&mut v, format!("UpLayers.{j}.norm1.norm"), ch[i]);
        }
        let cl = ch[n_down];
        v.push(("conv_skip.conv.weight".into(), vec![cl, 2 * cl, 3, 3]));
        v.push(("output_layer.conv.weight".into(), vec![2, ch[0], 1, 1]));
        v.push(("output_layer.conv.bias".into(), vec![2]));
        let d = &self.channels_3d;
        v.push((
            "CNN3D_block.input_layer.conv.weight".into(),
            vec![d[0], cl, 1, 1, 1],
        ));
        v.push(("CNN3D_block.input_layer.conv.bias".into(), vec![d[0]]));
        for k in 0..d.len() - 1 {
            let t = self.temporal_kernels.get(k).copied().unwrap_or(2);
            let p = format!("CNN3D_block.DownLayers.{k}");
            v.push((format!("{p}.conv0.conv.weight"), vec![d[k], d[k], 3, 3, 3]));
            bn(&mut v, format!("{p}.norm0.norm"), d[k]);
            v.push((
                format!("{p}.conv1.conv.weight"),
                vec![d[k + 1], d[k], t, 2, 4],
            ));
            bn(&mut v, format!("{p}.norm1.norm"), d[k + 1]);
        }
        for j in 0..d.len() - 1 {
            let k = d.len() - 2 - j;
            let t = self.temporal_kernels.get(k).copied().unwrap_or(2);
            let p = format!("CNN3D_block.UpLayers.{j}");
            v.push((
                format!("{p}.conv0.weight"),
                vec![d[k + 1], d[k + 1], t, 2, 4],
            ));
            bn(&mut v, format!("{p}.norm0.norm"), d[k + 1]);
            v.push((
                format!("{p}.conv1.conv.weight"),
                vec![d[k], d[k + 1], 3, 3, 3],
            ));
            bn(&mut v, format!("{p}.norm1.norm"), d[k]);
        }
        v.push((
            "CNN3D_block.output_layer.conv.weight".into(),
            vec![cl, d[0], 1, 1, 1],
        ));
        v.push(("CNN3D_block.output_layer.conv.bias".into(), vec![cl]));
        let levels: Vec<usize> = (0..n_down)
            .filter(|&i| i + 1 == n_down || self.skips.contains(&ch[i + 1]))
            .map(|i| ch[i + 1])
            .collect();
        for (s, &c) in levels.iter().enumerate() {
            for k in 0..3 {
                v.push((
                    format!("encoder.{s}.cell_list.{k}.conv.weight"),
                    vec![4 * c, 2 * c, 3, 3],
                ));
                v.push((format!("encoder.{s}.cell_list.{k}.conv.bias"), vec![4 * c]));
                let cin = if k == 0 { 3 * c } else { 2 * c };
                v.push((
                    format!("decoder.{s}.cell_list.{k}.conv.weight"),
                    vec![4 * c, cin, 3, 3],
                ));
                v.push((format!("decoder.{s}.cell_list.{k}.conv.bias"), vec![4 * c]));
            }
            let a = format!("attention.{s}");
            let r = 2 * c / 8;
            for (n, shape) in [
                ("W_l", vec![c, c, 1, 1]),
                ("W_g", vec![c, c, 1, 1]),
                ("gate_c.gate_c_fc_reduce0", vec![c, 2 * c, 1]),
                ("gate_s.gate_s_conv_reduce0", vec![r, 2 * c, 1, 1]),
                ("gate_s.gate_s_conv_reduce_di_0", vec![r, r, 3, 3]),
                ("gate_s.gate_s_conv_final", vec![1, r, 1, 1]),
            ] {
                let out = shape[0];
                v.push((format!("{a}.{n}.weight"), shape));
                v.push((format!("{a}.{n}.bias"), vec![out]));
            }
        }
        bn(&mut v, "norm".into(), self.n_past);
        v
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
    let shapes = spec.tensor_shapes();
    let mut data: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    for (name, shape) in shapes {
        let n: usize = shape.iter().product();
        let fan_in: usize = shape.iter().skip(1).product::<usize>().max(1);
        let vals: Vec<f32> = if name.ends_with("running_var")
            || (name.contains("norm") && name.ends_with(".weight"))
        {
            vec![1.0; n]
        } else if name.ends_with("running_mean")
            || (name.contains("norm") && name.ends_with(".bias"))
        {
            vec![0.0; n]
        } else {
            let scale = 1.0 / (fan_in as f32).sqrt();
            (0..n)
                .map(|_| {
                    let u = (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
                    (2.0 * u - 1.0) * scale
                })
                .collect()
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
