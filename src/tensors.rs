//! safetensors files: reading named f32 tensors (stored as F32, F16 or BF16) with errors
//! that name the file and tensor, and writing outputs atomically.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors};

use crate::error::{Error, Result};

/// A tensor converted to f32, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// `shape.iter().product()` values.
    pub data: Vec<f32>,
}

impl Tensor {
    /// A tensor from its shape and data (lengths must agree).
    pub fn new(shape: Vec<usize>, data: Vec<f32>) -> Result<Self> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(Error::Shape(format!(
                "shape {shape:?} holds {n} values, data has {}",
                data.len()
            )));
        }
        Ok(Self { shape, data })
    }
}

/// Storage type of a tensor in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StoredType {
    /// 32-bit float.
    F32,
    /// IEEE half.
    F16,
    /// bfloat16.
    BF16,
    /// Anything else (integers such as `num_batches_tracked`).
    Other,
}

/// A tensor as stored: type, shape, and its values when floating point.
type Stored = (StoredType, Vec<usize>, Option<Vec<f32>>);

/// All tensors of one safetensors file, parsed and validated up front.
#[derive(Clone, Debug)]
pub struct TensorFile {
    path: PathBuf,
    tensors: HashMap<String, Stored>,
    metadata: HashMap<String, String>,
}

impl TensorFile {
    /// Reads and parses `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(&bytes, path)
    }

    /// Parses an in-memory file; `origin` is used in error messages.
    pub fn from_bytes(bytes: &[u8], origin: &Path) -> Result<Self> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| Error::format(origin, format!("not a valid safetensors file: {e}")))?;
        let (_, meta) = SafeTensors::read_metadata(bytes)
            .map_err(|e| Error::format(origin, format!("not a valid safetensors file: {e}")))?;
        let metadata = meta.metadata().clone().unwrap_or_default();
        let mut tensors = HashMap::new();
        for (name, view) in st.iter() {
            let shape = view.shape().to_vec();
            let raw = view.data();
            let (ty, data) = match view.dtype() {
                Dtype::F32 => (
                    StoredType::F32,
                    Some(
                        raw.chunks_exact(4)
                            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                            .collect(),
                    ),
                ),
                Dtype::F16 => (
                    StoredType::F16,
                    Some(
                        raw.chunks_exact(2)
                            .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
                            .collect(),
                    ),
                ),
                Dtype::F64 => (
                    StoredType::F32,
                    Some(
                        raw.chunks_exact(8)
                            .map(|c| {
                                f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])
                                    as f32
                            })
                            .collect(),
                    ),
                ),
                Dtype::BF16 => (
                    StoredType::BF16,
                    Some(
                        raw.chunks_exact(2)
                            .map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32())
                            .collect(),
                    ),
                ),
                _ => (StoredType::Other, None),
            };
            tensors.insert(name.to_string(), (ty, shape, data));
        }
        Ok(Self {
            path: origin.to_path_buf(),
            tensors,
            metadata,
        })
    }

    /// The file this came from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A metadata entry (`__metadata__` in the header).
    pub fn metadata(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    /// All metadata entries.
    pub fn metadata_map(&self) -> &HashMap<String, String> {
        &self.metadata
    }

    /// Whether a tensor of that name exists (any dtype).
    pub fn contains(&self, name: &str) -> bool {
        self.tensors.contains_key(name)
    }

    /// Names of all tensors, sorted.
    pub fn names(&self) -> Vec<&str> {
        let mut v: Vec<&str> = self.tensors.keys().map(String::as_str).collect();
        v.sort_unstable();
        v
    }

    /// Shape of a tensor, if present.
    pub fn shape(&self, name: &str) -> Option<&[usize]> {
        self.tensors.get(name).map(|(_, s, _)| s.as_slice())
    }

    /// Storage type of a tensor, if present.
    pub fn stored_type(&self, name: &str) -> Option<StoredType> {
        self.tensors.get(name).map(|(t, _, _)| *t)
    }

    /// A floating-point tensor as f32; errors name the file and tensor.
    pub fn f32(&self, name: &str) -> Result<Tensor> {
        let (_, shape, data) = self
            .tensors
            .get(name)
            .ok_or_else(|| Error::tensor(name, format!("missing from {}", self.path.display())))?;
        let data = data.as_ref().ok_or_else(|| {
            Error::tensor(
                name,
                format!("in {} is not F32/F16/BF16", self.path.display()),
            )
        })?;
        Ok(Tensor {
            shape: shape.clone(),
            data: data.clone(),
        })
    }

    /// A floating-point tensor with its shape, which must have `rank` dimensions.
    pub fn f32_rank(&self, name: &str, rank: usize) -> Result<(Vec<usize>, Vec<f32>)> {
        let t = self.f32(name)?;
        if t.shape.len() != rank {
            return Err(Error::tensor(
                name,
                format!(
                    "{}: shape {:?}, expected {rank} dimensions",
                    self.path.display(),
                    t.shape
                ),
            ));
        }
        Ok((t.shape, t.data))
    }

    /// The `config` metadata entry parsed as a sensor configuration, if present.
    pub fn sensor_config(&self) -> Result<Option<crate::config::SensorConfig>> {
        match self.metadata("config") {
            None => Ok(None),
            Some(text) => crate::config::SensorConfig::from_yaml(text)
                .map(Some)
                .map_err(|e| Error::format(&self.path, format!("metadata `config`: {e}"))),
        }
    }

    /// Like [`TensorFile::f32`] but also checks the shape.
    pub fn f32_shaped(&self, name: &str, shape: &[usize]) -> Result<Tensor> {
        let t = self.f32(name)?;
        if t.shape != shape {
            return Err(Error::tensor(
                name,
                format!(
                    "in {} has shape {:?}, expected {:?}",
                    self.path.display(),
                    t.shape,
                    shape
                ),
            ));
        }
        Ok(t)
    }
}

/// Writes f32 tensors to `path` atomically: a temporary file in the same directory is
/// renamed over the target, so a failure never leaves a half-written output.
pub fn write_f32(
    path: &Path,
    tensors: &[(&str, &[usize], &[f32])],
    metadata: &HashMap<String, String>,
) -> Result<()> {
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
        .iter()
        .map(|(name, shape, data)| {
            safetensors::tensor::TensorView::new(
                Dtype::F32,
                shape.to_vec(),
                bytemuck::cast_slice(data),
            )
            .map(|v| (name.to_string(), v))
            .map_err(|e| Error::tensor(*name, format!("cannot be serialised: {e}")))
        })
        .collect::<Result<_>>()?;
    let bytes = safetensors::serialize(views, Some(metadata.clone()))
        .map_err(|e| Error::format(path, format!("serialising: {e}")))?;
    write_atomic(path, &bytes)
}

/// Writes bytes to `path` through a temporary sibling file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| Error::format(path, "output path has no file name"))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    if let Err(e) = std::fs::write(&tmp, bytes) {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}
