//! `atppnet demo` (also what `cargo run --release` runs with no arguments).

use std::path::PathBuf;

use clap::Args;

use super::simulate::{RealismArg, ScenarioArg};
use super::GpuArgs;
use crate::demo::{self, DemoOptions};
use crate::error::Result;
use crate::model::Model;
use crate::sim::Scenario;

/// Flags of `atppnet demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Seed of the simulated drive (training used 1000-1019).
    #[arg(long, default_value_t = 9100)]
    pub seed: u64,
    /// Kind of street.
    #[arg(long, value_enum, default_value_t = ScenarioArg::City)]
    pub scenario: ScenarioArg,
    /// Simulator model: `ideal` (what the shipped weights were trained on) or `real`.
    #[arg(long, value_enum, default_value_t = RealismArg::Ideal)]
    pub realism: RealismArg,
    /// Prediction windows along the drive (at least 1).
    #[arg(long, default_value_t = 3, value_parser = super::at_least_one)]
    pub windows: usize,
    /// Output folder for PNG range images and PLY clouds.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Write no files.
    #[arg(long)]
    pub no_save: bool,
    /// Weights (default: the shipped demo model in weights/).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Print no progress (the results still go to stdout).
    #[arg(long, short)]
    pub quiet: bool,
    #[command(flatten)]
    pub gpu: GpuArgs,
}

impl DemoArgs {
    /// The defaults, as if `atppnet demo` had been given no flags.
    pub fn parse_defaults() -> Self {
        #[derive(clap::Parser)]
        struct Wrap {
            #[command(flatten)]
            d: DemoArgs,
        }
        <Wrap as clap::Parser>::parse_from(["demo"]).d
    }
}

fn row(name: &str, v: &[f64]) -> String {
    let cells: Vec<String> = v.iter().map(|x| format!("{x:>8.3}")).collect();
    format!("{name:<24}{}", cells.join(""))
}

/// Runs `demo`.
pub fn run(a: &DemoArgs) -> Result<()> {
    if !a.no_save {
        super::paths::check_output_dir("--out", &a.out)?;
    }
    let weights = match &a.weights {
        Some(p) => p.clone(),
        None => demo::default_weights()?,
    };
    let model = Model::load(&weights)?;
    let scenario: Scenario = a.scenario.into();
    let ctx = a.gpu.context()?;
    if !a.json && !a.quiet {
        eprintln!(
            "demo: simulating drive {} ({}), predicting {} windows with {} on {}",
            a.seed,
            scenario.name(),
            a.windows,
            weights.display(),
            ctx.info().name
        );
    }
    let opts = DemoOptions {
        seed: a.seed,
        scenario,
        windows: a.windows,
        realism: a.realism.into(),
        out: (!a.no_save).then(|| a.out.clone()),
    };
    let r = demo::run(&ctx, &model, &opts)?;
    if a.json {
        let js = serde_json::json!({
            "seed": r.seed,
            "windows": r.windows,
            "height": r.height,
            "width": r.width,
            "adapter": r.adapter,
            "predict_seconds": r.predict_seconds,
            "total_seconds": r.total_seconds,
            "model": r.model,
            "baseline_copy_last": r.baseline_copy_last,
            "out": r.out,
        });
        println!("{js}");
        return Ok(());
    }
    let steps: Vec<String> = (1..=r.model.steps)
        .map(|s| format!("{:>8}", format!("t+{s}")))
        .collect();
    println!(
        "\n{:<24}{}",
        format!("{}x{}, {} windows", r.height, r.width, r.windows),
        steps.join("")
    );
    println!("{}", row("Chamfer (m^2) model", &r.model.chamfer_distance));
    println!(
        "{}",
        row(
            "Chamfer (m^2) copy-last",
            &r.baseline_copy_last.chamfer_distance
        )
    );
    println!("{}", row("range L1 (m) model", &r.model.range_l1));
    println!(
        "{}",
        row("range L1 (m) copy-last", &r.baseline_copy_last.range_l1)
    );
    if let Some(p) = &r.model.pose {
        println!("{}", row("pose L_P (m^2) model", &p.pose_error));
        println!(
            "{}",
            row("pose L_P (m^2) copy-last", &p.pose_error_copy_last)
        );
    }
    println!(
        "\nmean Chamfer: model {:.3}, copy-last {:.3} m^2; network {:.1} s, total {:.1} s on {}",
        r.model.mean_chamfer_distance,
        r.baseline_copy_last.mean_chamfer_distance,
        r.predict_seconds,
        r.total_seconds,
        r.adapter
    );
    if let Some(out) = &r.out {
        println!(
            "wrote range/{seed}/<frame>.png (truth | prediction | error per step) and PLY clouds\n(point_clouds/{seed}/gt, pred/<frame>: the reference's layout) to {}",
            out.display(),
            seed = r.seed
        );
    }
    Ok(())
}
