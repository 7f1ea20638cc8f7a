//! The crate's error type: every failure names the file, tensor, shape or limit involved.

use std::path::PathBuf;

/// Result alias used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong while loading, planning, running or evaluating.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No adapter matched the request (backend or name filter), or none exists.
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    /// The adapter refused to create a device.
    #[error("could not create a device on `{adapter}`: {message}")]
    RequestDevice {
        /// Adapter name.
        adapter: String,
        /// wgpu's reason.
        message: String,
    },
    /// A WGSL source failed naga validation; `line`/`column` are 1-based in `file`.
    #[error("shader {file}:{line}:{column}: {message}")]
    Shader {
        /// File under `shaders/`.
        file: String,
        /// 1-based line (0 when naga gave no location).
        line: usize,
        /// 1-based column.
        column: usize,
        /// naga's message, with its source excerpt.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file is not the format it should be (safetensors header, npy, bin, ...).
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A tensor is missing, has the wrong dtype or the wrong shape.
    #[error("tensor `{name}`: {message}")]
    Tensor {
        /// Tensor name (state-dict key or io tensor name).
        name: String,
        /// What is wrong.
        message: String,
    },
    /// Shapes that cannot be run (H/W not divisible, M mismatch, ...).
    #[error("shape: {0}")]
    Shape(String),
    /// The configuration (YAML metadata, overrides) is invalid.
    #[error("config: {0}")]
    Config(String),
    /// The input data is invalid (NaN, inf, ...).
    #[error("input: {0}")]
    Input(String),
    /// A buffer or dispatch would exceed one of the adapter's limits.
    #[error("adapter limit `{limit}` is {have}, but {what} needs {need}")]
    Limit {
        /// Name of the `wgpu::Limits` field.
        limit: &'static str,
        /// The adapter's value.
        have: u64,
        /// The value needed.
        need: u64,
        /// Which tensor or dispatch needs it.
        what: String,
    },
    /// The odometry could not register a scan (no points left, no convergence, a
    /// degenerate scene).
    #[error("odometry: {0}")]
    Odometry(String),
    /// wgpu reported an error at run time (validation, out of memory, lost device, map failure).
    #[error("GPU: {0}")]
    Gpu(String),
}

impl Error {
    /// Shorthand for [`Error::Tensor`].
    pub fn tensor(name: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Tensor {
            name: name.into(),
            message: message.into(),
        }
    }

    /// Shorthand for [`Error::Format`].
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            message: message.into(),
        }
    }

    /// Shorthand for [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
