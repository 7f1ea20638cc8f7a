//! The `atppnet` command line: a thin layer over the library. Every subcommand parses
//! its flags, calls library functions and prints; errors come back as [`crate::Error`]
//! and `main` prints them and exits non-zero.

mod bench;
mod demo;
mod eval;
mod info;
mod merge_stats;
mod predict;
mod preprocess;
mod simulate;

use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::gpu::{Context, ContextOptions};

pub use eval::EvalArgs;
pub use preprocess::PreprocessArgs;

/// ATPPNet LiDAR range-image prediction on any GPU (wgpu).
#[derive(Parser, Debug)]
#[command(name = "atppnet", version, about)]
pub struct Cli {
    /// Adapter name substring (overrides WGPU_ADAPTER_NAME).
    #[arg(long, global = true)]
    pub adapter: Option<String>,
    /// The subcommand (none: the demo).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// The built-in demo (the default): simulate a drive, predict, score against the truth
    /// and the copy-last baseline, write pictures and clouds.
    Demo(demo::DemoArgs),
    /// Predict the next N range images from M past ones.
    Predict(predict::PredictArgs),
    /// Print a checkpoint's architecture, parameter count and FLOPs per sample.
    Info(info::InfoArgs),
    /// Benchmark a forward pass (median/p95 latency, per-stage time, GFLOP/s).
    Bench(bench::BenchArgs),
    /// Write a simulated KITTI-format sequence (velodyne/*.bin, poses.txt).
    Simulate(simulate::SimulateArgs),
    /// Project raw scans into the reference's preprocessed layout (range/, xyz/, intensity/ .npy).
    Preprocess(PreprocessArgs),
    /// Compute the reference's metrics (Chamfer distance, range L1, mask BCE) of predictions.
    Eval(Box<EvalArgs>),
    /// Pool the stats files of `eval --shard K/N` runs into the statistics of one run.
    MergeStats(merge_stats::MergeStatsArgs),
}

/// Sensor overrides shared by several subcommands (applied over the checkpoint's config).
#[derive(Args, Debug, Clone, Default)]
pub struct SensorArgs {
    /// Start from a preset instead of the checkpoint's config: kitti or nuscenes.
    #[arg(long)]
    pub sensor: Option<String>,
    /// Range image height.
    #[arg(long)]
    pub height: Option<usize>,
    /// Range image width.
    #[arg(long)]
    pub width: Option<usize>,
    /// Upper field of view, degrees.
    #[arg(long, allow_negative_numbers = true)]
    pub fov_up: Option<f32>,
    /// Lower field of view, degrees (negative).
    #[arg(long, allow_negative_numbers = true)]
    pub fov_down: Option<f32>,
    /// Minimum range of the rv head, metres.
    #[arg(long)]
    pub min_range: Option<f32>,
    /// Maximum range (rv head and projection cut-off), metres.
    #[arg(long)]
    pub max_range: Option<f32>,
    /// Mask threshold on sigmoid(mask_logits).
    #[arg(long)]
    pub mask_threshold: Option<f32>,
}

impl SensorArgs {
    /// Whether any override is given.
    pub fn any(&self) -> bool {
        self.sensor.is_some()
            || self.height.is_some()
            || self.width.is_some()
            || self.fov_up.is_some()
            || self.fov_down.is_some()
            || self.min_range.is_some()
            || self.max_range.is_some()
            || self.mask_threshold.is_some()
    }

    /// `base` (from metadata, else KITTI) with the preset, then the single flags, applied.
    pub fn resolve(&self, base: Option<SensorConfig>) -> Result<SensorConfig> {
        self.apply(&base.unwrap_or_default())
    }

    /// `base` (or the named preset) with the given fields replaced.
    pub fn apply(&self, base: &SensorConfig) -> Result<SensorConfig> {
        let mut s = match &self.sensor {
            Some(name) => SensorConfig::preset(name)?,
            None => base.clone(),
        };
        if let Some(v) = self.height {
            s.height = v;
        }
        if let Some(v) = self.width {
            s.width = v;
        }
        if let Some(v) = self.fov_up {
            s.fov_up = v;
        }
        if let Some(v) = self.fov_down {
            s.fov_down = v;
        }
        if let Some(v) = self.min_range {
            s.min_range = v;
        }
        if let Some(v) = self.max_range {
            s.max_range = v;
        }
        if let Some(v) = self.mask_threshold {
            s.mask_threshold = v;
        }
        s.validate()?;
        Ok(s)
    }
}

/// Opens the GPU context the CLI runs on.
pub fn context(adapter: &Option<String>) -> Result<Context> {
    Context::with_options(&ContextOptions {
        adapter_name: adapter.clone(),
        backends: None,
    })
}

/// Parses `args` (program name first) and runs the subcommand. Help and version are
/// printed by clap and come back as an empty [`Error::Input`].
pub fn run<I, T>(args: I) -> Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = Cli::try_parse_from(args).map_err(|e| match e.kind() {
        clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion => {
            let _ = e.print();
            Error::Input(String::new())
        }
        _ => Error::Input(e.render().to_string()),
    })?;
    match &cli.command {
        Some(Command::Demo(a)) => demo::run(&cli, a),
        Some(Command::Predict(a)) => predict::run(&cli, a),
        Some(Command::Info(a)) => info::run(a),
        Some(Command::Bench(a)) => bench::run(&cli, a),
        Some(Command::Simulate(a)) => simulate::run_simulate(a),
        Some(Command::Preprocess(a)) => preprocess::run(a),
        Some(Command::Eval(a)) => eval::run(&cli, a),
        Some(Command::MergeStats(a)) => merge_stats::run(a),
        None => {
            // No subcommand: the demo with its defaults (what `cargo run --release` does).
            let d = demo::DemoArgs::parse_defaults();
            demo::run(&cli, &d)
        }
    }
}

/// The binary's entry point: runs the command line and turns an error into its
/// message on stderr and a failing exit code.
pub fn main() -> ExitCode {
    match run(std::env::args_os()) {
        Ok(()) => ExitCode::SUCCESS,
        // Help and version were printed by clap and carry no message.
        Err(Error::Input(m)) if m.is_empty() => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.to_string().trim_end());
            ExitCode::FAILURE
        }
    }
}
