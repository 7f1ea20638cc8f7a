//! ATPPNet inference on wgpu.

pub mod cli;
pub mod config;
pub mod error;
pub mod gpu;
pub mod model;
pub mod plan;
pub mod session;
pub mod sim;
pub mod tensors;

pub use config::SensorConfig;
pub use error::{Error, Result};
pub use gpu::Context;
pub use model::{Model, ModelOptions};
pub use session::{Prediction, Session};
