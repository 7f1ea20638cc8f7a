//! The `atppnet` command line: a thin layer over the library. Every subcommand parses
//! its flags, calls library functions and prints; errors come back as [`crate::Error`]
//! and `main` prints them and exits non-zero.

mod bench;
mod bench_odometry;
mod bench_roofline;
mod demo;
mod device_json;
mod eval;
mod info;
mod merge_stats;
mod odometry;
pub mod paths;
mod predict;
mod preprocess;
mod simulate;

use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::gpu::{Context, ContextOptions};

pub use eval::EvalArgs;
pub use preprocess::PreprocessArgs;

/// ATPPNet LiDAR range-image prediction on any GPU (wgpu).
#[derive(Parser, Debug)]
#[command(name = "atppnet", version, about)]
pub struct Cli {
    /// The subcommand; none runs the demo with its defaults.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The adapter choice of the commands that open a GPU.
#[derive(Args, Debug, Clone, Default)]
pub struct GpuArgs {
    /// Adapter name substring (overrides WGPU_ADAPTER_NAME).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Device limits to request: `adapter` (all it offers) or `default`
    /// (wgpu::Limits::default(), which every GPU has: what runs so runs anywhere).
    #[arg(long, value_enum, default_value_t = LimitsArg::Adapter)]
    pub limits: LimitsArg,
}

/// `--limits` values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum LimitsArg {
    /// Everything the adapter offers.
    #[default]
    Adapter,
    /// wgpu::Limits::default() (16 KiB workgroup memory, 8 storage buffers per stage,
    /// 256 invocations per workgroup, 128 MiB per binding).
    Default,
}

impl LimitsArg {
    /// The library's choice.
    pub fn choice(self) -> crate::gpu::LimitsChoice {
        match self {
            LimitsArg::Adapter => crate::gpu::LimitsChoice::Adapter,
            LimitsArg::Default => crate::gpu::LimitsChoice::Default,
        }
    }
}

impl GpuArgs {
    /// Opens the GPU context the command runs on.
    pub fn context(&self) -> Result<Context> {
        let ctx = Context::with_options(&ContextOptions {
            adapter_name: self.adapter.clone(),
            backends: None,
            limits: self.limits.choice(),
        })?;
        log::info!("running on {} ({:?})", ctx.info().name, ctx.info().backend);
        Ok(ctx)
    }
}

/// `--sensor` values: the library's presets (clap's `ValueEnum` is derived there).
pub use crate::formats::SensorPreset;

/// `--precision` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ValueEnum)]
pub enum PrecisionArg {
    /// 32-bit activations (every kernel form).
    #[default]
    F32,
    /// 16-bit activations, f32 accumulation (needs SHADER_F16; runs the GPU forms).
    F16,
}

impl PrecisionArg {
    /// The library's precision.
    pub fn precision(self) -> crate::Precision {
        match self {
            PrecisionArg::F32 => crate::Precision::F32,
            PrecisionArg::F16 => crate::Precision::F16,
        }
    }
}

/// Kernel choices and precision of the commands that plan a forward (`predict`, `bench`).
#[derive(Args, Debug, Clone, Default)]
pub struct KernelArgs {
    /// Kernel choices: `auto` (by adapter), `gpu` (the GPU forms: implicit GEMM, one
    /// dispatch per op), `cpu` (four pixels per invocation, with the subgroup row kernels
    /// where the device has subgroups) or `cpu-nosg` (four, without them).
    #[arg(long, value_enum, default_value_t = TuningArg::Auto)]
    pub tuning: TuningArg,
    /// Activation precision: f32, or f16 (needs SHADER_F16; runs the GPU forms, whose
    /// tolerance against the f64 reference README "Command line" states).
    #[arg(long, value_enum, default_value_t = PrecisionArg::F32)]
    pub precision: PrecisionArg,
    /// Winograd forms for the 3x3 convs: `auto` (by adapter: F(2x2,3x3) for the CPU
    /// forms' Conv-LSTM cells), `off` (the direct forms), `f2` (F(2x2,3x3) wherever a
    /// form has it) or `f4` (F(4x4,3x3): no form has it yet, an error).
    #[arg(long, value_enum, default_value_t = WinogradArg::Auto)]
    pub winograd: WinogradArg,
}

/// `--winograd` values (see [`crate::plan::tuning::Winograd`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ValueEnum)]
pub enum WinogradArg {
    /// By adapter.
    #[default]
    Auto,
    /// The direct forms only.
    Off,
    /// F(2x2,3x3) where a form has it.
    F2,
    /// F(4x4,3x3) (no form yet).
    F4,
}

impl WinogradArg {
    /// Whether a model must be loaded with the Winograd forms' weights
    /// ([`crate::ModelOptions::winograd`]): when `f2` forces them.
    pub fn needs_weights(self) -> bool {
        self == Self::F2
    }

    /// The library's choice this flag value names.
    pub fn choice(self) -> crate::plan::tuning::Winograd {
        use crate::plan::tuning::Winograd as W;
        match self {
            Self::Auto => W::Auto,
            Self::Off => W::Off,
            Self::F2 => W::F2,
            Self::F4 => W::F4,
        }
    }
}

impl KernelArgs {
    /// Whether the model must be loaded with the Winograd forms' weights
    /// ([`WinogradArg::needs_weights`]).
    pub fn winograd_weights(&self) -> bool {
        self.winograd.needs_weights()
    }

    /// The tuning these flags mean on `ctx` (`--tuning` with `--winograd`).
    pub fn tuning(&self, ctx: &Context) -> crate::Tuning {
        crate::Tuning {
            winograd: self.winograd.choice(),
            ..self.tuning.resolve(ctx)
        }
    }

    /// The session options these flags mean on `ctx`.
    pub fn session_options(&self, ctx: &Context) -> crate::SessionOptions {
        crate::SessionOptions {
            tuning: Some(self.tuning(ctx)),
            precision: self.precision.precision(),
            ..Default::default()
        }
    }
}

/// Kernel choices, to compare them on one adapter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, ValueEnum)]
pub enum TuningArg {
    /// What the adapter gets by default (by its type and features).
    #[default]
    Auto,
    /// The GPU forms: implicit-GEMM tiles, one dispatch per op (hardware GPUs).
    Gpu,
    /// Four pixels per invocation, with the subgroup row kernels where the device has subgroups.
    Cpu,
    /// Four pixels per invocation, without the subgroup row kernels.
    CpuNosg,
}

impl TuningArg {
    /// The library's choice this flag value names.
    pub fn choice(self) -> crate::plan::tuning::TuningChoice {
        use crate::plan::tuning::TuningChoice as C;
        match self {
            TuningArg::Auto => C::Auto,
            TuningArg::Gpu => C::Gpu,
            TuningArg::Cpu => C::Cpu,
            TuningArg::CpuNosg => C::CpuNosg,
        }
    }

    /// The flag value as typed (`cpu-nosg`).
    pub fn name(self) -> String {
        self.choice().name().to_string()
    }

    /// Whether the choice depends on the adapter (so naming it needs one).
    pub fn needs_adapter(self) -> bool {
        self.choice().needs_adapter()
    }

    /// See [`crate::plan::tuning::TuningChoice::resolve_offline`].
    pub fn resolve_offline(self) -> crate::Tuning {
        self.choice().resolve_offline()
    }

    /// The tuning this choice means on `ctx`'s adapter.
    pub fn resolve(self, ctx: &Context) -> crate::Tuning {
        self.choice().resolve(ctx)
    }
}

/// Parses a count that must be at least 1 (clap value parser), so a zero is refused
/// with the usage message before any work starts.
pub fn at_least_one(s: &str) -> std::result::Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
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
    /// LiDAR odometry (KISS-ICP's method) over a folder of scans: KITTI poses, and
    /// APE / RPE against ground truth.
    Odometry(odometry::OdometryArgs),
}

/// Sensor overrides shared by several subcommands (applied over the checkpoint's config).
#[derive(Args, Debug, Clone, Default)]
pub struct SensorArgs {
    /// Start from a preset instead of the checkpoint's config.
    #[arg(long, value_enum)]
    pub sensor: Option<SensorPreset>,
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
        let mut s = match self.sensor {
            Some(p) => p.config(),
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

/// Parses `args` (program name first) and runs the subcommand. Help and version are
/// printed by clap and come back as an empty [`Error::Input`]; a parse error comes back
/// as an [`Error::Input`] holding clap's message.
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
    execute(&cli)
}

/// Runs a parsed command line.
pub fn execute(cli: &Cli) -> Result<()> {
    match &cli.command {
        Some(Command::Demo(a)) => demo::run(a),
        Some(Command::Predict(a)) => predict::run(a),
        Some(Command::Info(a)) => info::run(a),
        Some(Command::Bench(a)) => bench::run(a),
        Some(Command::Simulate(a)) => simulate::run_simulate(a),
        Some(Command::Preprocess(a)) => preprocess::run(a),
        Some(Command::Eval(a)) => eval::run(a),
        Some(Command::MergeStats(a)) => merge_stats::run(a),
        Some(Command::Odometry(a)) => odometry::run(a),
        None => {
            // No subcommand: the demo with its defaults (what `cargo run --release` does).
            demo::run(&demo::DemoArgs::parse_defaults())
        }
    }
}

/// The binary's entry point: sets up `RUST_LOG` logging, parses the command line
/// (clap's own message and exit code 2 on a parse error, 0 after help or version),
/// runs it and turns an error into its message on stderr and exit code 1.
pub fn main() -> ExitCode {
    // Silent unless RUST_LOG asks (wgpu logs EGL probing failures as errors on every run;
    // the engine reports its own failures as `Error`s): `RUST_LOG=info`, `RUST_LOG=wgpu_hal=debug`.
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("off"))
        .format_timestamp(None)
        .init();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
        }
    };
    match execute(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.to_string().trim_end());
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The flag values clap derives are the names the library parses (the Python
    /// package takes the library's), so `--tuning cpu-nosg` and `tuning="cpu-nosg"` agree.
    #[test]
    fn flag_values_are_the_library_names() {
        let clap_name = |v: Option<clap::builder::PossibleValue>| {
            v.map(|v| v.get_name().to_string()).unwrap_or_default()
        };
        for t in TuningArg::value_variants() {
            let name = clap_name(t.to_possible_value());
            assert_eq!(name, t.choice().name());
            assert_eq!(
                crate::plan::tuning::TuningChoice::parse(&name).ok(),
                Some(t.choice())
            );
        }
        for p in PrecisionArg::value_variants() {
            let name = clap_name(p.to_possible_value());
            assert_eq!(crate::Precision::parse(&name).ok(), Some(p.precision()));
        }
        for l in LimitsArg::value_variants() {
            let name = clap_name(l.to_possible_value());
            assert_eq!(crate::LimitsChoice::parse(&name).ok(), Some(l.choice()));
        }
    }
}
