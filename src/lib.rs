//! ATPPNet inference on wgpu.
// The built-in LiDAR simulator (KITTI-like sequences without a dataset download).
pub mod sim;

pub mod config;
pub mod error;
pub mod gpu;

pub use config::SensorConfig;
pub use error::{Error, Result};
pub use gpu::Context;
