//! Evaluation of tensors in files: `future` from a data file, predictions from a
//! predictions file or from a [`Predictor`] run on the data file's `past`.

use std::path::Path;

use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::metrics::{evaluate_batch, ChamferOptions, Dims};
use crate::tensors::TensorFile;

use super::artifacts::{ArtifactWriter, SampleImages};
use super::predictor::Predictor;
use super::run::SampleResult;

/// Where the predictions of [`evaluate_files`] come from.
pub enum FilePredictions<'a> {
    /// A safetensors file with `rv` and `mask_logits` `[B, N, H, W]`.
    File(&'a Path),
    /// Run on the data file's `past` `[B, M, C, H, W]`.
    Predictor(&'a mut Predictor),
}

/// Evaluates the samples of the data file `data` (`future` `[B, N, 4, H, W]`).
/// `resolve` turns the files' (or the model's) `config` metadata into the sensor
/// geometry; the image size always comes from the tensors. Samples are named after
/// the data file, numbered `0..B` (their `frame`); artifacts go to `sample_<b>/`.
pub fn evaluate_files(
    ctx: &Context,
    data: &Path,
    predictions: FilePredictions<'_>,
    resolve: &dyn Fn(Option<SensorConfig>) -> Result<SensorConfig>,
    chamfer: &ChamferOptions,
    save: Option<&ArtifactWriter>,
) -> Result<Vec<SampleResult>> {
    let df = TensorFile::read(data)?;
    let (fshape, future) = df.f32_rank("future", 5)?;
    if fshape[2] != 4 {
        return Err(Error::tensor(
            "future",
            format!(
                "{}: shape {fshape:?}, expected [B, N, 4, H, W]",
                data.display()
            ),
        ));
    }
    let (b, n, h, w) = (fshape[0], fshape[1], fshape[3], fshape[4]);
    let (rv, ml, meta) = match predictions {
        FilePredictions::File(pp) => {
            let pf = TensorFile::read(pp)?;
            let (rs, rv) = pf.f32_rank("rv", 4)?;
            let (ms, ml) = pf.f32_rank("mask_logits", 4)?;
            if rs != [b, n, h, w] || ms != rs {
                return Err(Error::Shape(format!(
                    "{}: rv {rs:?} and mask_logits {ms:?} must both be [{b}, {n}, {h}, {w}] like `future` in {}",
                    pp.display(),
                    data.display()
                )));
            }
            (rv, ml, pf.sensor_config()?.or(df.sensor_config()?))
        }
        FilePredictions::Predictor(pred) => {
            let (rv, ml) = predict_past(&df, data, pred, [b, n, h, w])?;
            let meta = match pred {
                Predictor::Model { model, .. } => Some(model.sensor().clone()),
                Predictor::CopyLast { .. } => None,
            };
            (rv, ml, meta.or(df.sensor_config()?))
        }
    };
    let mut cfg = resolve(meta)?;
    // The tensors decide the image size; the config gives the angles and ranges.
    cfg.height = h;
    cfg.width = w;
    let dims = Dims {
        batch: b,
        steps: n,
        height: h,
        width: w,
    };
    let metrics = evaluate_batch(ctx, &rv, &ml, &future, dims, &cfg, chamfer, 0)?;
    let name = data
        .file_stem()
        .map_or_else(|| "data".into(), |s| s.to_string_lossy().into_owned());
    let hw = h * w;
    let mut out = Vec::with_capacity(b);
    for (i, m) in metrics.into_iter().enumerate() {
        if let Some(wr) = save {
            let images = SampleImages {
                rv: &rv[i * n * hw..][..n * hw],
                mask_logits: &ml[i * n * hw..][..n * hw],
                future: &future[i * n * 4 * hw..][..n * 4 * hw],
                steps: n,
                height: h,
                width: w,
            };
            wr.write(&format!("sample_{i:06}"), 0, &images, &cfg)?;
        }
        out.push(SampleResult {
            index: i,
            sequence: name.clone(),
            frame: i,
            metrics: m,
            pose: None,
        });
    }
    Ok(out)
}

/// Runs `pred` on the data file's `past`, checked against `future`'s `[B, N, H, W]`.
fn predict_past(
    df: &TensorFile,
    data: &Path,
    pred: &mut Predictor,
    [b, n, h, w]: [usize; 4],
) -> Result<(Vec<f32>, Vec<f32>)> {
    let (pshape, past) = df.f32_rank("past", 5)?;
    let (m, c) = (pshape[1], pshape[2]);
    if m == 0 || c == 0 {
        return Err(Error::tensor(
            "past",
            format!(
                "{}: shape {pshape:?} has no frames or channels",
                data.display()
            ),
        ));
    }
    if pshape[0] != b || pshape[3] != h || pshape[4] != w {
        return Err(Error::Shape(format!(
            "{}: past {pshape:?} does not match future [{b}, {n}, 4, {h}, {w}]",
            data.display()
        )));
    }
    if let Predictor::CopyLast { .. } = pred {
        // The baseline takes its steps from the file.
        return Ok(super::predictor::copy_last(&past, b, m, c, h * w, n));
    }
    if pred.n_past() != m || pred.n_future() != n {
        return Err(Error::Shape(format!(
            "the model takes {} past and gives {} future steps; {} has past {pshape:?} and {n} future steps",
            pred.n_past(),
            pred.n_future(),
            data.display()
        )));
    }
    pred.predict(&past, b, c, h, w)
}
