//! Where predictions come from: the model on the GPU, or the copy-last baseline.

use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::model::Model;
use crate::session::Session;

/// Logit the copy-last baseline gives its mask: sigmoid(20) rounds to 1 in f32, so the
/// baseline is "certain" wherever the last scan had a point.
pub const COPY_LAST_LOGIT: f32 = 20.0;

/// The copy-last baseline ("no motion"): the last past range image of each sample as
/// every one of `n_future` steps, its valid pixels as the mask. `past` is
/// `[B, M, C, H, W]` with range in channel 0; returns `rv`, `mask_logits` `[B, N, H, W]`.
pub fn copy_last(
    past: &[f32],
    samples: usize,
    m: usize,
    c: usize,
    hw: usize,
    n_future: usize,
) -> (Vec<f32>, Vec<f32>) {
    let mut rv = Vec::with_capacity(samples * n_future * hw);
    let mut ml = Vec::with_capacity(rv.capacity());
    for b in 0..samples {
        let last = &past[((b * m + m - 1) * c) * hw..][..hw];
        for _ in 0..n_future {
            rv.extend(last.iter().map(|&r| r.max(0.0)));
            ml.extend(last.iter().map(|&r| {
                if r > 0.0 {
                    COPY_LAST_LOGIT
                } else {
                    -COPY_LAST_LOGIT
                }
            }));
        }
    }
    (rv, ml)
}

/// A source of predictions for batches of samples.
pub enum Predictor {
    /// The network, planned on first use for the data's channel count and image size.
    Model {
        /// The weights.
        model: Box<Model>,
        /// The GPU.
        ctx: Context,
        /// Samples per forward (the last, short batch is padded by [`Session`]).
        batch: usize,
        /// The session for (channels, height, width), once planned.
        session: Option<((usize, usize, usize), Box<Session>)>,
    },
    /// [`copy_last`]: windows of `n_past` past frames, the last repeated `n_future` times.
    CopyLast {
        /// Past steps of a window (only the last is used).
        n_past: usize,
        /// Future steps.
        n_future: usize,
    },
}

impl Predictor {
    /// The model, `batch` samples per forward.
    pub fn model(ctx: &Context, model: Model, batch: usize) -> Self {
        Predictor::Model {
            model: Box::new(model),
            ctx: ctx.clone(),
            batch: batch.max(1),
            session: None,
        }
    }

    /// Plans for at most `n` samples per forward (an evaluation of 2 samples with
    /// `--batch 1000000` must not plan, or pad to, a million). Before the first predict.
    pub fn limit_batch(&mut self, n: usize) {
        if let Predictor::Model { batch, session, .. } = self {
            *batch = (*batch).min(n.max(1));
            *session = None;
        }
    }

    /// Samples per forward.
    pub fn batch(&self) -> usize {
        match self {
            Predictor::Model { batch, .. } => *batch,
            Predictor::CopyLast { .. } => 16,
        }
    }

    /// Past steps `M` a sample needs.
    pub fn n_past(&self) -> usize {
        match self {
            Predictor::Model { model, .. } => model.n_past(),
            Predictor::CopyLast { n_past, .. } => *n_past,
        }
    }

    /// Future steps `N` it predicts.
    pub fn n_future(&self) -> usize {
        match self {
            Predictor::Model { model, .. } => model.n_future(),
            Predictor::CopyLast { n_future, .. } => *n_future,
        }
    }

    /// Predicts `samples` samples of `past` (`[samples, M, C, H, W]`); returns `rv` and
    /// `mask_logits` `[samples, N, H, W]`.
    pub fn predict(
        &mut self,
        past: &[f32],
        samples: usize,
        c: usize,
        h: usize,
        w: usize,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let m = self.n_past();
        let n = self.n_future();
        if samples == 0 || past.len() != samples * m * c * h * w {
            return Err(Error::Shape(format!(
                "past has {} values, expected [{samples}, {m}, {c}, {h}, {w}]",
                past.len()
            )));
        }
        match self {
            Predictor::CopyLast { .. } => Ok(copy_last(past, samples, m, c, h * w, n)),
            Predictor::Model {
                model,
                ctx,
                batch,
                session,
            } => {
                let key = (c, h, w);
                if session.as_ref().map(|(k, _)| *k) != Some(key) {
                    let s = Session::with_channels(ctx, model, *batch, c, h, w)?;
                    *session = Some((key, Box::new(s)));
                }
                let Some((_, sess)) = session.as_mut() else {
                    return Err(Error::Gpu("no session".into()));
                };
                let mut out = (Vec::new(), Vec::new());
                for (i, part) in past.chunks(*batch * m * c * h * w).enumerate() {
                    let p = sess.predict_samples(part)?;
                    if (p.steps, p.height, p.width) != (n, h, w) {
                        return Err(Error::Shape(format!(
                            "prediction of chunk {i} is [{}, {}, {}, {}], expected [_, {n}, {h}, {w}]",
                            p.batch, p.steps, p.height, p.width
                        )));
                    }
                    out.0.extend_from_slice(&p.rv);
                    out.1.extend_from_slice(&p.mask_logits);
                }
                Ok(out)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copy_last_repeats_the_last_range_image() {
        // 1 sample, M = 2, C = 1, 3 pixels; N = 2.
        let past = [9.0, 9.0, 9.0, 4.0, -1.0, 0.5];
        let (rv, ml) = copy_last(&past, 1, 2, 1, 3, 2);
        assert_eq!(rv, [4.0, 0.0, 0.5, 4.0, 0.0, 0.5]);
        assert_eq!(ml, [20.0, -20.0, 20.0, 20.0, -20.0, 20.0]);
    }
}
