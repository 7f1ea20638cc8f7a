//! BatchNorm folding at load, in f64: an eval-mode BatchNorm is an affine map per
//! channel, so it folds into the conv before it (one pass and one rounding fewer), and
//! the 3D branch's two 1x1x1 convs with nothing between fold into one.

use crate::error::{Error, Result};

/// PyTorch's default BatchNorm epsilon (the reference never changes it).
pub const BN_EPS: f64 = 1e-5;

/// `(scale, shift)` per channel of an eval-mode BatchNorm:
/// `y = (x - mean) / sqrt(var + eps) * gamma + beta = scale * x + shift`.
/// `var_name` names the variance tensor in the error for a negative variance.
pub fn bn_affine(
    gamma: &[f32],
    beta: &[f32],
    mean: &[f32],
    var: &[f32],
    var_name: &str,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let c = gamma.len();
    let mut scale = Vec::with_capacity(c);
    let mut shift = Vec::with_capacity(c);
    for i in 0..c {
        if var[i] < 0.0 {
            return Err(Error::tensor(
                var_name,
                format!("negative variance {} at {i}", var[i]),
            ));
        }
        let s = gamma[i] as f64 / (var[i] as f64 + BN_EPS).sqrt();
        scale.push(s);
        shift.push(beta[i] as f64 - mean[i] as f64 * s);
    }
    Ok((scale, shift))
}

/// A conv's weights (`shape`, PyTorch layout) scaled per output channel: `w' = w * s`.
/// `transposed`: the weight is `[in, out, ...]` and the output channel is dim 1.
pub fn scale_outputs(w: &[f32], shape: &[usize], scale: &[f64], transposed: bool) -> Vec<f32> {
    let cout = if transposed { shape[1] } else { shape[0] };
    let inner: usize = shape[2..].iter().product();
    w.iter()
        .enumerate()
        .map(|(idx, v)| {
            let o = if transposed {
                (idx / inner) % cout
            } else {
                idx / (inner * shape[1])
            };
            (*v as f64 * scale[o]) as f32
        })
        .collect()
}

/// `out(in(x))` of two 1x1 convs with nothing between (`wi` `[d, c]`, `wo` `[c, d]`) as
/// one `c x c` conv: `W = W_out W_in`, `b = W_out b_in + b_out`.
pub fn compose_1x1(wi: &[f32], bi: &[f32], wo: &[f32], bo: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let (c, d) = (bo.len(), bi.len());
    let mut w = vec![0f32; c * c];
    let mut b = vec![0f32; c];
    for o in 0..c {
        let mut acc_b = bo[o] as f64;
        for k in 0..d {
            acc_b += wo[o * d + k] as f64 * bi[k] as f64;
        }
        b[o] = acc_b as f32;
        for i in 0..c {
            let mut acc = 0f64;
            for k in 0..d {
                acc += wo[o * d + k] as f64 * wi[k * c + i] as f64;
            }
            w[o * c + i] = acc as f32;
        }
    }
    (w, b)
}
