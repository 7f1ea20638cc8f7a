//! `atppnet info`: architecture, parameter count, FLOPs per sample.

use std::path::PathBuf;

use clap::Args;

use super::SensorArgs;
use crate::error::Result;
use crate::plan::network;

/// Flags of `atppnet info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Checkpoint (safetensors).
    #[arg(long)]
    pub weights: PathBuf,
    #[command(flatten)]
    pub sensor: SensorArgs,
}

/// Runs `info`.
pub fn run(a: &InfoArgs) -> Result<()> {
    let model = super::predict::load_model(&a.weights, &a.sensor)?;
    let arch = model.arch();
    let s = model.sensor();
    println!("checkpoint      {}", a.weights.display());
    println!("channels        {:?}", arch.channels);
    let lv: Vec<String> = (0..arch.levels.len())
        .map(|i| format!("{} ch", arch.level_channels(i)))
        .collect();
    println!("levels          {}", lv.join(", "));
    let d3: Vec<usize> = std::iter::once(arch.d3_first)
        .chain(arch.blocks3d.iter().map(|b| b.cout))
        .collect();
    println!("3D channels     {d3:?}");
    println!(
        "frames          M = {} past, N = {} future",
        arch.n_past, arch.n_future
    );
    println!("parameters      {}", model.parameter_count());
    println!(
        "sensor          {}x{}, FOV {} / {} deg, range {}..{} m, mask threshold {}",
        s.height, s.width, s.fov_up, s.fov_down, s.min_range, s.max_range, s.mask_threshold
    );
    match model.check_shape(1, arch.n_past, arch.in_channels, s.height, s.width) {
        Ok(()) => {
            let (g, _) = network::build(&model, 1, arch.in_channels, s.height, s.width);
            let (_, sizes) = crate::plan::graph::assign_buffers(&g);
            let act: u64 = sizes.iter().map(|&n| n as u64 * 4).sum();
            println!(
                "FLOPs/sample    {:.2} GFLOP at {}x{}",
                g.flops() as f64 / 1e9,
                s.height,
                s.width
            );
            println!("dispatches      {}", g.ops.len());
            println!(
                "GPU memory      {:.1} MiB activations + {:.1} MiB weights (batch 1)",
                act as f64 / 1048576.0,
                model.params().data.len() as f64 * 4.0 / 1048576.0
            );
        }
        Err(e) => println!("FLOPs/sample    n/a: {e}"),
    }
    Ok(())
}
