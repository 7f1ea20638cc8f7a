//! ATPPNet inference on wgpu.

pub mod cli;
pub mod cloud;
pub mod config;
pub mod data;
pub mod demo;
pub mod error;
pub mod gpu;
pub mod metrics;
pub mod model;
pub mod plan;
pub mod rng;
pub mod session;
pub mod sim;
pub mod stream;
pub mod tensors;
pub mod viz;

pub use config::SensorConfig;
pub use error::{Error, Result};
pub use gpu::Context;
pub use model::{Model, ModelOptions};
pub use plan::graph::Tuning;
pub use session::{Prediction, Session, SessionOptions};
pub use stream::{ScanInput, StreamOptions, StreamPrediction, StreamPredictor};
