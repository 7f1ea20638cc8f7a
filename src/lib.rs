//! ATPPNet inference on wgpu.

#![warn(missing_docs)]

#[cfg(feature = "cli")]
pub mod cli;
pub mod cloud;
pub mod config;
pub mod data;
pub mod demo;
pub mod error;
pub mod eval;
pub mod formats;
pub mod gpu;
pub mod metrics;
pub mod model;
pub mod odometry;
pub mod plan;
pub mod rng;
#[cfg(feature = "logs")]
pub mod robotlog;
pub mod session;
pub mod sim;
pub mod stream;
pub mod tensors;
#[cfg(feature = "images")]
pub mod viz;

pub use config::SensorConfig;
pub use error::{Error, Result};
pub use formats::{open_scans, ScanFormat, ScanSource, SensorPreset};
pub use gpu::{Context, LimitsChoice, Precision};
pub use model::{Model, ModelOptions};
pub use plan::tuning::Tuning;
pub use session::{Prediction, Session, SessionOptions};
pub use stream::{ScanInput, StreamOptions, StreamPrediction, StreamPredictor};

/// The README's code, compiled by `cargo test --doc` so its library example stays true.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
