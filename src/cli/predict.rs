//! `atppnet predict`: past range images in, rv and mask logits out.

use std::collections::HashMap;
use std::path::PathBuf;

use clap::Args;

use super::{Cli, SensorArgs};
use crate::error::{Error, Result};
use crate::model::{Model, ModelOptions};
use crate::session::Session;
use crate::tensors::{write_f32, TensorFile};

/// Flags of `atppnet predict`.
#[derive(Args, Debug)]
pub struct PredictArgs {
    /// Checkpoint (safetensors, original state-dict names).
    #[arg(long)]
    pub weights: PathBuf,
    /// Input safetensors holding `past` f32 [B, M, C, H, W] (channel 0 = range, -1 = empty).
    #[arg(long)]
    pub input: PathBuf,
    /// Output safetensors: `rv` and `mask_logits` f32 [B, N, H, W], config in metadata.
    #[arg(long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub sensor: SensorArgs,
}

/// Loads a model applying CLI sensor overrides.
pub fn load_model(weights: &std::path::Path, sensor: &SensorArgs) -> Result<Model> {
    let base = Model::load(weights)?;
    if !sensor.any() {
        return Ok(base);
    }
    let s = sensor.apply(base.sensor())?;
    Model::load_with(weights, &ModelOptions { sensor: Some(s) })
}

/// Runs `predict`.
pub fn run(cli: &Cli, a: &PredictArgs) -> Result<()> {
    let model = load_model(&a.weights, &a.sensor)?;
    let input = TensorFile::read(&a.input)?;
    let past = input.f32("past")?;
    if past.shape.len() != 5 {
        return Err(Error::tensor(
            "past",
            format!(
                "in {} has shape {:?}, expected [B, M, C, H, W]",
                a.input.display(),
                past.shape
            ),
        ));
    }
    let s = &past.shape;
    check_size_flags(a, s)?;
    model
        .check_shape(s[0], s[1], s[2], s[3], s[4])
        .map_err(|e| Error::tensor("past", format!("in {}: {e}", a.input.display())))?;
    if let Some(i) = past.data.iter().position(|v| !v.is_finite()) {
        return Err(Error::tensor(
            "past",
            format!(
                "in {} holds {} at flat index {i}",
                a.input.display(),
                past.data[i]
            ),
        ));
    }
    let ctx = super::context(&cli.adapter)?;
    let mut sess = Session::with_channels(&ctx, &model, s[0], s[2], s[3], s[4])?;
    let pred = sess.predict(&past.data)?;
    let shape = pred.shape();
    let mut meta = HashMap::new();
    let yaml = model
        .config_yaml()
        .map(str::to_string)
        .unwrap_or_else(|| crate::model::synth::ArchSpec::kitti().yaml(model.sensor()));
    meta.insert("config".to_string(), yaml);
    let sn = model.sensor();
    meta.insert(
        "sensor".to_string(),
        format!(
            "{{\"fov_up\":{},\"fov_down\":{},\"min_range\":{},\"max_range\":{},\"mask_threshold\":{}}}",
            sn.fov_up, sn.fov_down, sn.min_range, sn.max_range, sn.mask_threshold
        ),
    );
    meta.insert(
        "adapter".to_string(),
        format!("{} ({:?})", ctx.info().name, ctx.info().backend),
    );
    write_f32(
        &a.output,
        &[
            ("rv", &shape, &pred.rv),
            ("mask_logits", &shape, &pred.mask_logits),
        ],
        &meta,
    )?;
    eprintln!(
        "wrote {} (rv, mask_logits {:?}) on {}",
        a.output.display(),
        shape,
        ctx.info().name
    );
    Ok(())
}

/// `--height` / `--width` cannot change the image size here (it is `past`'s shape), so
/// they must agree with it instead of being silently ignored.
fn check_size_flags(a: &PredictArgs, shape: &[usize]) -> Result<()> {
    for (flag, v, have) in [
        ("--height", a.sensor.height, shape[3]),
        ("--width", a.sensor.width, shape[4]),
    ] {
        if let Some(v) = v.filter(|&v| v != have) {
            return Err(Error::Config(format!(
                "{flag} {v} disagrees with `past` in {} ({shape:?}): predict takes the image size from the input",
                a.input.display()
            )));
        }
    }
    Ok(())
}
