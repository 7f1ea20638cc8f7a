//! Reading f32 tensors and the `config` metadata from safetensors files, with errors
//! that name the file and the tensor.

use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors};

use crate::config::SensorConfig;
use crate::error::{Error, Result};

/// A safetensors file read into memory.
pub struct TensorFile {
    pub path: PathBuf,
    bytes: Vec<u8>,
}

impl TensorFile {
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        SafeTensors::deserialize(&bytes)
            .map_err(|e| Error::format(path, format!("not a safetensors file: {e}")))?;
        Ok(Self {
            path: path.to_path_buf(),
            bytes,
        })
    }

    fn st(&self) -> Result<SafeTensors<'_>> {
        SafeTensors::deserialize(&self.bytes)
            .map_err(|e| Error::format(&self.path, format!("not a safetensors file: {e}")))
    }

    /// The `config` metadata entry parsed as a sensor configuration, if present.
    pub fn config(&self) -> Result<Option<SensorConfig>> {
        let (_, meta) = SafeTensors::read_metadata(&self.bytes)
            .map_err(|e| Error::format(&self.path, format!("safetensors header: {e}")))?;
        match meta.metadata().as_ref().and_then(|m| m.get("config")) {
            Some(text) => SensorConfig::from_yaml(text)
                .map(Some)
                .map_err(|e| Error::format(&self.path, format!("metadata `config`: {e}"))),
            None => Ok(None),
        }
    }

    /// Tensor `name` as f32 (F32 as is, F64/F16/BF16 converted) with its shape, which
    /// must have `rank` dimensions.
    pub fn f32(&self, name: &str, rank: usize) -> Result<(Vec<usize>, Vec<f32>)> {
        let st = self.st()?;
        let t = st
            .tensor(name)
            .map_err(|_| Error::tensor(name, format!("not found in {}", self.path.display())))?;
        let shape = t.shape().to_vec();
        if shape.len() != rank {
            return Err(Error::tensor(
                name,
                format!(
                    "{}: shape {shape:?}, expected {rank} dimensions",
                    self.path.display()
                ),
            ));
        }
        let d = t.data();
        let v: Vec<f32> = match t.dtype() {
            Dtype::F32 => d
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            Dtype::F64 => d
                .chunks_exact(8)
                .map(|c| {
                    f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32
                })
                .collect(),
            Dtype::F16 => d
                .chunks_exact(2)
                .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
            Dtype::BF16 => d
                .chunks_exact(2)
                .map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
            other => {
                return Err(Error::tensor(
                    name,
                    format!(
                        "{}: dtype {other:?} is not a float type",
                        self.path.display()
                    ),
                ))
            }
        };
        Ok((shape, v))
    }
}
