//! The `atppnet` command line (clap derive). Each subcommand lives in its own file;
//! [`main`] is what the binary calls.

use std::process::ExitCode;

use clap::Parser;

use crate::config::SensorConfig;
use crate::error::{Error, Result};

mod eval;
mod preprocess;
mod tensors;

pub use eval::EvalArgs;
pub use preprocess::PreprocessArgs;

/// ATPPNet LiDAR range-image prediction on any GPU (wgpu).
#[derive(Debug, Parser)]
#[command(name = "atppnet", version, about)]
pub enum Cli {
    /// Project raw scans into the reference's preprocessed layout (range/, xyz/, intensity/ .npy).
    Preprocess(PreprocessArgs),
    /// Compute the reference's metrics (Chamfer distance, range L1, mask BCE) of predictions.
    Eval(EvalArgs),
}

/// Sensor geometry flags shared by the subcommands; each one overrides the value from
/// the file's `config` metadata (or the preset).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SensorArgs {
    /// Sensor preset (kitti: 64x2048, +3/-25 deg, 85 m; nuscenes: 32x1024, +10/-30 deg, 70 m).
    #[arg(long, value_parser = ["kitti", "nuscenes"])]
    pub sensor: Option<String>,
    /// Range image height (beams).
    #[arg(long)]
    pub height: Option<usize>,
    /// Range image width (columns).
    #[arg(long)]
    pub width: Option<usize>,
    /// Upper field of view, degrees.
    #[arg(long, allow_negative_numbers = true)]
    pub fov_up: Option<f32>,
    /// Lower field of view, degrees (negative).
    #[arg(long, allow_negative_numbers = true)]
    pub fov_down: Option<f32>,
    /// Maximum range, metres (projection cut-off).
    #[arg(long)]
    pub max_range: Option<f32>,
    /// Mask threshold on sigmoid(mask_logits).
    #[arg(long)]
    pub mask_threshold: Option<f32>,
}

impl SensorArgs {
    /// `base` (from metadata, or KITTI) with the preset, then the single flags, applied.
    pub fn resolve(&self, base: Option<SensorConfig>) -> Result<SensorConfig> {
        let mut c = match &self.sensor {
            Some(name) => SensorConfig::preset(name)?,
            None => base.unwrap_or_default(),
        };
        if let Some(v) = self.height {
            c.height = v;
        }
        if let Some(v) = self.width {
            c.width = v;
        }
        if let Some(v) = self.fov_up {
            c.fov_up = v;
        }
        if let Some(v) = self.fov_down {
            c.fov_down = v;
        }
        if let Some(v) = self.max_range {
            c.max_range = v;
        }
        if let Some(v) = self.mask_threshold {
            c.mask_threshold = v;
        }
        c.validate()?;
        Ok(c)
    }
}

/// Parses `args` (program name first) and runs the subcommand.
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
    match cli {
        Cli::Preprocess(a) => preprocess::run(&a),
        Cli::Eval(a) => eval::run(&a),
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
