//! ATPPNet inference on wgpu.

pub mod config;
pub mod error;
pub mod gpu;
pub mod sim;

pub use config::SensorConfig;
pub use error::{Error, Result};
pub use gpu::Context;
