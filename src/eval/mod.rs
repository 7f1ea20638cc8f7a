//! Evaluation as the reference's `test.py` runs it: a test set pooled from one or more
//! sequences ([`EvalSet`]), predictions from the model or the copy-last baseline
//! ([`Predictor`]), the reference's metrics per sample ([`evaluate_samples`]), its
//! statistics file ([`RunStats`], [`write_stats`]), its point-cloud layout
//! ([`ArtifactWriter`]), and shards of one run that pool back into it
//! ([`Shard`], [`merge_shards`]).
//!
//! ```no_run
//! # fn main() -> atppnet::Result<()> {
//! use atppnet::eval::*;
//! let ctx = atppnet::Context::new()?;
//! let cfg = RunConfig::read("parameters.yml".as_ref())?;
//! let set = EvalSet::open_root("/data/processed".as_ref(), &cfg.test_sequences)?;
//! let model = atppnet::Model::load("model.safetensors".as_ref())?;
//! let mut pred = Predictor::model(&ctx, model, 2);
//! let opts = EvalOptions::default();
//! let (samples, _) = select_samples(&set, pred.n_past(), pred.n_future(), &opts)?;
//! let results =
//!     evaluate_samples(&ctx, &set, &samples, &mut pred, &cfg.sensor, &opts, &mut |_| {})?;
//! write_stats("out/test".as_ref(), &results, None)?;
//! # Ok(()) }
//! ```

mod artifacts;
mod config;
mod dataset;
mod files;
pub mod pose_error;
mod predictor;
mod run;
mod stats_file;
mod yaml_out;

pub use artifacts::{ArtifactWriter, SampleImages};
pub use config::RunConfig;
pub use dataset::{data_root, EvalSample, EvalSequence, EvalSet, Shard, DATA_ROOT_ENV};
pub use files::{evaluate_files, FilePredictions};
pub use pose_error::{
    image_pose_errors, pose_errors_of, summarize_pose, window_pose_errors, window_trajectories,
    PoseSummary, WindowClouds, WindowPoseErrors, WindowTrajectories,
};
pub use predictor::{copy_last, Predictor, COPY_LAST_LOGIT};
pub use run::{drop_invalid, evaluate_samples, select_samples, EvalOptions, SampleResult};
pub use stats_file::{
    merge_shards, read_shard, stats_file_name, write_stats, RunStats, ShardResults,
};
pub use yaml_out::{py_float, Yaml};

use crate::error::Result;
use crate::metrics::{summarize, Summary};

/// [`Summary`] of results (any order; they are taken in pooled order).
pub fn summarize_results(results: &[SampleResult], cd_samples: Option<usize>) -> Result<Summary> {
    let mut sorted: Vec<&SampleResult> = results.iter().collect();
    sorted.sort_by_key(|r| r.index);
    let metrics: Vec<_> = sorted.iter().map(|r| r.metrics.clone()).collect();
    let mut summary = summarize(&metrics, cd_samples)?;
    let poses: Vec<&WindowPoseErrors> = sorted.iter().filter_map(|r| r.pose.as_ref()).collect();
    if !poses.is_empty() && poses.len() != sorted.len() {
        return Err(crate::Error::Input(format!(
            "{} of {} samples have pose errors: mixing runs with and without --odometry",
            poses.len(),
            sorted.len()
        )));
    }
    summary.pose = summarize_pose(&poses);
    Ok(summary)
}
