//! ATPPNet inference on wgpu.

pub mod config;
pub mod error;
pub mod sim;
pub mod gpu;

pub use config::SensorConfig;
pub use error::{Error, Result};
pub use gpu::Context;
