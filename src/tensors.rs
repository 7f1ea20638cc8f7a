//! safetensors files: reading named f32 tensors (stored as F32, F16 or BF16) with errors
//! that name the file and tensor, and writing outputs atomically.

use std::collections::{BTreeMap, HashMap};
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
    /// Stored dtype of every tensor that is not floating point, for messages.
    dtypes: HashMap<String, String>,
}

impl TensorFile {
    /// Reads and parses `path`.
    ///
    /// The header is read and checked first and then exactly the bytes it describes,
    /// so an endless or huge input (`/dev/zero`, a pipe, a crafted header) fails at
    /// once with an error naming the file instead of filling memory.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = read_bounded(path)?;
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
        let mut dtypes = HashMap::new();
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
                other => {
                    dtypes.insert(name.to_string(), format!("{other:?}"));
                    (StoredType::Other, None)
                }
            };
            tensors.insert(name.to_string(), (ty, shape, data));
        }
        Ok(Self {
            path: origin.to_path_buf(),
            tensors,
            metadata,
            dtypes,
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
        let data =
            data.as_ref().ok_or_else(|| {
                Error::tensor(
                    name,
                    format!(
                    "in {} is stored as {}; expected a floating-point type (F32, F16, BF16 or F64)",
                    self.path.display(),
                    self.dtypes.get(name).map(String::as_str).unwrap_or("a non-float type")
                ),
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

/// Largest header read: the safetensors parser's own limit.
const MAX_HEADER: u64 = 100_000_000;

/// Largest file read from something whose size cannot be checked first (a pipe, a
/// device): 4 GiB, eight times a KITTI batch of 64 inputs.
pub const MAX_STREAM_BYTES: u64 = 1 << 32;

/// The bytes of safetensors file `path`, read as its header describes them.
fn read_bounded(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    // A directory opens on Unix and then fails every read: say what it is.
    if f.metadata().is_ok_and(|m| m.is_dir()) {
        return Err(Error::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                "is a directory, not a safetensors file",
            ),
        ));
    }
    let mut len8 = [0u8; 8];
    f.read_exact(&mut len8).map_err(|_| {
        Error::format(
            path,
            "not a safetensors file: shorter than its 8-byte header length",
        )
    })?;
    let n = u64::from_le_bytes(len8);
    if n == 0 || n > MAX_HEADER {
        return Err(Error::format(
            path,
            format!("not a safetensors file: header length {n} is not within 1..={MAX_HEADER}"),
        ));
    }
    let mut bytes = len8.to_vec();
    bytes.resize(8 + n as usize, 0);
    f.read_exact(&mut bytes[8..]).map_err(|_| {
        Error::format(
            path,
            format!("not a safetensors file: ends inside its {n}-byte header"),
        )
    })?;
    let end = data_end(&bytes[8..]).map_err(|m| Error::format(path, m))?;
    let total = 8 + n + end;
    let meta = f.metadata().map_err(|e| Error::io(path, e))?;
    if meta.is_file() && meta.len() != total {
        return Err(Error::format(
            path,
            format!(
                "is {} bytes but its header describes {total} (truncated or trailing data)",
                meta.len()
            ),
        ));
    }
    if !meta.is_file() && total > MAX_STREAM_BYTES {
        return Err(Error::format(
            path,
            format!("header describes {total} bytes, over the {MAX_STREAM_BYTES}-byte limit for a stream"),
        ));
    }
    bytes.reserve_exact(end as usize);
    let got = f
        .take(end)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
    if (got as u64) < end {
        return Err(Error::format(
            path,
            format!("truncated: {got} of the header's {end} data bytes"),
        ));
    }
    Ok(bytes)
}

/// The end of the data section a safetensors header describes (largest data offset).
fn data_end(header: &[u8]) -> std::result::Result<u64, String> {
    let v: serde_json::Value = serde_json::from_slice(header)
        .map_err(|e| format!("not a valid safetensors header: {e}"))?;
    let obj = v
        .as_object()
        .ok_or("not a valid safetensors header: not a JSON object")?;
    let mut end = 0u64;
    for (name, info) in obj {
        if name == "__metadata__" {
            continue;
        }
        let e = info
            .get("data_offsets")
            .and_then(|o| o.get(1))
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| {
                format!("not a valid safetensors header: tensor `{name}` has no data_offsets")
            })?;
        end = end.max(e);
    }
    Ok(end)
}

/// Writes f32 tensors to `path` atomically (through [`crate::data::atomic_write`]).
/// The bytes depend only on the arguments: metadata keys are written sorted, tensors
/// in the order given, so identical runs give identical files.
pub fn write_f32(
    path: &Path,
    tensors: &[(&str, &[usize], &[f32])],
    metadata: &HashMap<String, String>,
) -> Result<()> {
    let bytes = serialize_f32(tensors, metadata)?;
    crate::data::atomic_write(path, &bytes)
}

/// The safetensors bytes of f32 `tensors` with `metadata`: header keys sorted
/// (`__metadata__` and the tensor names), data in the order given, header padded with
/// spaces to 8 bytes as the format asks.
pub fn serialize_f32(
    tensors: &[(&str, &[usize], &[f32])],
    metadata: &HashMap<String, String>,
) -> Result<Vec<u8>> {
    use serde_json::{json, Value};
    let mut header: BTreeMap<String, Value> = BTreeMap::new();
    if !metadata.is_empty() {
        let sorted: BTreeMap<&String, &String> = metadata.iter().collect();
        header.insert("__metadata__".into(), json!(sorted));
    }
    let mut offset = 0usize;
    for (name, shape, data) in tensors {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(Error::tensor(
                *name,
                format!("shape {shape:?} holds {n} values, data has {}", data.len()),
            ));
        }
        let end = offset + 4 * n;
        let info = json!({"dtype": "F32", "shape": shape, "data_offsets": [offset, end]});
        if header.insert(name.to_string(), info).is_some() || *name == "__metadata__" {
            return Err(Error::tensor(*name, "appears twice in one output"));
        }
        offset = end;
    }
    let mut head = serde_json::to_vec(&header)
        .map_err(|e| Error::Input(format!("serialising a safetensors header: {e}")))?;
    head.resize(head.len().next_multiple_of(8), b' ');
    let mut out = Vec::with_capacity(8 + head.len() + offset);
    out.extend_from_slice(&(head.len() as u64).to_le_bytes());
    out.extend_from_slice(&head);
    for (_, _, data) in tensors {
        for v in data.iter() {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    Ok(out)
}
