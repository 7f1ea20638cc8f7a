//! `.npy` files (the reference's preprocessed range/xyz/intensity images) through the
//! `npyz` crate, which handles every header version, both byte orders and Fortran order.

use std::path::Path;

use npyz::WriterBuilder;

use super::atomic::{atomic_write_with, read_capped};
use crate::error::{Error, Result};

/// A float32 array read from a `.npy` file, in C (row-major) order.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub data: Vec<f32>,
}

/// Largest `.npy` read: 1 GiB, 16x a float64 `[64, 2048, 4]` vertex image.
const MAX_NPY_BYTES: u64 = 1 << 30;

/// Reads a `.npy` array of float32 or float64 (converted) into row-major f32.
pub fn read_npy_f32(path: &Path) -> Result<NpyArray> {
    let bytes = read_capped(path, MAX_NPY_BYTES, "a .npy image")?;
    let npy = npyz::NpyFile::new(&bytes[..])
        .map_err(|e| Error::format(path, format!("not a .npy file: {e}")))?;
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    let order = npy.order();
    let type_str = match npy.dtype() {
        npyz::DType::Plain(t) => t,
        other => {
            return Err(Error::format(
                path,
                format!("dtype {other:?} is not a plain float array"),
            ))
        }
    };
    let data: Vec<f32> = match (type_str.type_char(), type_str.size_field()) {
        (npyz::TypeChar::Float, 4) => npy.into_vec::<f32>(),
        (npyz::TypeChar::Float, 8) => npy
            .into_vec::<f64>()
            .map(|v| v.into_iter().map(|x| x as f32).collect()),
        _ => {
            return Err(Error::format(
                path,
                format!("dtype `{type_str}` is not float32/float64"),
            ))
        }
    }
    .map_err(|e| Error::format(path, format!("npy data: {e}")))?;
    let expected: usize = shape.iter().product();
    if data.len() != expected {
        return Err(Error::format(
            path,
            format!(
                "shape {shape:?} needs {expected} values, file has {}",
                data.len()
            ),
        ));
    }
    let data = if order == npyz::Order::Fortran && shape.len() > 1 {
        fortran_to_c(&data, &shape)
    } else {
        data
    };
    Ok(NpyArray { shape, data })
}

fn fortran_to_c(data: &[f32], shape: &[usize]) -> Vec<f32> {
    // Fortran order: the first index varies fastest. Walk C-order indices and compute
    // the Fortran offset of each.
    let n = data.len();
    let mut out = Vec::with_capacity(n);
    let mut idx = vec![0usize; shape.len()];
    for _ in 0..n {
        let mut off = 0usize;
        let mut stride = 1usize;
        for (d, &i) in idx.iter().enumerate() {
            off += i * stride;
            stride *= shape[d];
        }
        out.push(data[off]);
        for d in (0..shape.len()).rev() {
            idx[d] += 1;
            if idx[d] < shape[d] {
                break;
            }
            idx[d] = 0;
        }
    }
    out
}

/// Writes row-major f32 `data` of `shape` as a little-endian C-order `.npy` (what
/// `np.save` writes), atomically.
pub fn write_npy_f32(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    let expected: usize = shape.iter().product();
    if data.len() != expected {
        return Err(Error::Shape(format!(
            "{}: shape {shape:?} needs {expected} values, got {}",
            path.display(),
            data.len()
        )));
    }
    let shape64: Vec<u64> = shape.iter().map(|&d| d as u64).collect();
    atomic_write_with(path, |w| {
        let mut writer = npyz::WriteOptions::new()
            .dtype(npyz::DType::Plain(
                "<f4"
                    .parse()
                    .map_err(|e| std::io::Error::other(format!("dtype: {e}")))?,
            ))
            .shape(&shape64)
            .writer(w)
            .begin_nd()?;
        writer.extend(data.iter().copied())?;
        writer.finish()
    })
}
