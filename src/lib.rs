//! ATPPNet inference on wgpu.

pub mod cloud;
pub mod config;
pub mod data;
pub mod error;
pub mod gpu;
pub mod metrics;

pub use config::SensorConfig;
pub use error::{Error, Result};
pub use gpu::Context;
