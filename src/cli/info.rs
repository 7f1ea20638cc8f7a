//! `atppnet info`: architecture, parameter count, FLOPs per sample.

use std::path::PathBuf;

use clap::Args;

use super::{GpuArgs, SensorArgs, TuningArg, WinogradArg};
use crate::error::Result;
use crate::model::Model;
use crate::plan::network;
use crate::Tuning;

/// Flags of `atppnet info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Checkpoint (safetensors).
    #[arg(long)]
    pub weights: PathBuf,
    #[command(flatten)]
    pub sensor: SensorArgs,
    /// Kernel choices the dispatch count is given for. `auto` and `cpu` open the
    /// adapter (only to read its type and features, as a run would); `gpu` and
    /// `cpu-nosg` need no GPU.
    #[arg(long, value_enum, default_value_t = TuningArg::Auto)]
    pub tuning: TuningArg,
    /// Winograd forms the multiplication count is given for (as `bench --winograd`).
    #[arg(long, value_enum, default_value_t = WinogradArg::Auto)]
    pub winograd: WinogradArg,
    #[command(flatten)]
    pub gpu: GpuArgs,
}

/// The tuning `info` reports for, and where it came from. Without an adapter, `auto`
/// falls back to the GPU tuning and says so: info stays usable on a machine with none.
fn tuning(a: &InfoArgs) -> (Tuning, String) {
    if !a.tuning.needs_adapter() {
        return (a.tuning.resolve_offline(), a.tuning.name());
    }
    match a.gpu.context() {
        Ok(ctx) => (
            a.tuning.resolve(&ctx),
            format!("{} on {}", a.tuning.name(), ctx.info().name),
        ),
        Err(e) => (Tuning::default(), format!("gpu, as no adapter opened: {e}")),
    }
}

fn print_plan(model: &Model, a: &InfoArgs) {
    let arch = model.arch();
    let s = model.sensor();
    if let Err(e) = model.check_shape(1, arch.n_past, arch.in_channels, s.height, s.width) {
        println!("FLOPs/sample    n/a: {e}");
        return;
    }
    let (t, from) = tuning(a);
    let t = Tuning {
        winograd: a.winograd.choice(),
        ..t
    };
    if let Err(e) = t.check_winograd() {
        println!("multiplies      n/a: {e}");
        return;
    }
    let (g, _) = network::build_tuned(model, 1, arch.in_channels, s.height, s.width, t);
    let layout = crate::plan::graph::assign_buffers(&g);
    let act: u64 = layout.sizes.iter().map(|&n| n as u64).sum();
    println!(
        "FLOPs/sample    {:.2} GFLOP at {}x{}",
        g.flops() as f64 / 1e9,
        s.height,
        s.width
    );
    println!(
        "multiplies      {:.2} G/sample ({:.2} G dense; winograd {})",
        g.mults() as f64 / 1e9,
        g.flops() as f64 / 2e9,
        t.winograd_form().name()
    );
    println!("dispatches      {} (tuning {from})", g.ops.len());
    println!(
        "GPU memory      {:.1} MiB activations + {:.1} MiB weights (batch 1)",
        act as f64 / 1048576.0,
        model.params().data.len() as f64 * 4.0 / 1048576.0
    );
}

/// Runs `info`.
pub fn run(a: &InfoArgs) -> Result<()> {
    let model = super::predict::load_model(&a.weights, &a.sensor, a.winograd.needs_weights())?;
    let arch = model.arch();
    let s = model.sensor();
    println!("checkpoint      {}", a.weights.display());
    println!("channels        {:?}", arch.channels);
    let lv: Vec<String> = arch
        .level_channel_list()
        .iter()
        .map(|c| format!("{c} ch"))
        .collect();
    println!("levels          {}", lv.join(", "));
    println!("3D channels     {:?}", arch.channels_3d());
    println!(
        "frames          M = {} past, N = {} future",
        arch.n_past, arch.n_future
    );
    println!("parameters      {}", model.parameter_count());
    println!(
        "sensor          {}x{}, FOV {} / {} deg, range {}..{} m, mask threshold {}",
        s.height, s.width, s.fov_up, s.fov_down, s.min_range, s.max_range, s.mask_threshold
    );
    print_plan(&model, a);
    Ok(())
}
