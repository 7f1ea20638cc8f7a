//! ATPPNet inference on wgpu.

pub mod cli;
pub mod cloud;
pub mod config;
pub mod data;
pub mod error;
pub mod gpu;
pub mod metrics;
pub mod viz;

// Placeholder for the lead's engine: replace these two lines with the real module.
mod engine_stub;
pub use engine_stub::{Model, Prediction, Session};

pub use config::SensorConfig;
pub use error::{Error, Result};
pub use gpu::Context;
