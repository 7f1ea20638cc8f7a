//! `atppnet bench`: headless forward benchmark with numbers, never a pass/fail test.

use std::path::PathBuf;

use clap::Args;

use super::Cli;
use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::model::synth::{random_checkpoint, ArchSpec};
use crate::model::{Model, ModelOptions};
use crate::session::Session;
use crate::tensors::TensorFile;

/// Flags of `atppnet bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Size preset: kitti (64x2048) or nuscenes (32x1024).
    #[arg(long, default_value = "kitti")]
    pub preset: String,
    /// Override the preset's height.
    #[arg(long)]
    pub height: Option<usize>,
    /// Override the preset's width.
    #[arg(long)]
    pub width: Option<usize>,
    /// Batch size.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Timed iterations.
    #[arg(long, default_value_t = 5)]
    pub iters: usize,
    /// Untimed warm-up runs.
    #[arg(long, default_value_t = 1)]
    pub warmup: usize,
    /// Checkpoint; random weights of the KITTI architecture when absent.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Benchmark the exact GPU Chamfer distance on one full-scale pair instead.
    #[arg(long)]
    pub chamfer: bool,
    /// Points per cloud for --chamfer.
    #[arg(long, default_value_t = 120_000)]
    pub points: usize,
    /// Also time every dispatch on its own and print the time per kernel and stage
    /// (host-timed, each with one submission's overhead; JSON field `kernels`).
    #[arg(long)]
    pub kernels: bool,
    /// Kernel choices: `auto` (by adapter), `gpu` (one pixel per invocation), `cpu`
    /// (four, with the subgroup row kernels where the device has subgroups) or
    /// `cpu-nosg` (four, without them), to compare them on one adapter.
    #[arg(long, default_value = "auto")]
    pub tuning: String,
}

fn tuning(name: &str, ctx: &crate::Context) -> Result<crate::Tuning> {
    match name {
        "auto" => Ok(crate::Tuning::for_context(ctx)),
        "gpu" => Ok(crate::Tuning::default()),
        "cpu" => Ok(crate::Tuning::for_device(
            wgpu::DeviceType::Cpu,
            ctx.features(),
            ctx.info(),
        )),
        "cpu-nosg" => Ok(crate::Tuning::for_device_type(wgpu::DeviceType::Cpu)),
        other => Err(Error::Input(format!(
            "--tuning {other}: expected auto, gpu, cpu or cpu-nosg"
        ))),
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

fn run_chamfer(cli: &Cli, a: &BenchArgs) -> Result<()> {
    let ctx = super::context(&cli.adapter)?;
    let t = crate::metrics::bench_chamfer(&ctx, a.points)?;
    let info = ctx.info();
    if a.json {
        let js = serde_json::json!({
            "adapter": info.name,
            "backend": format!("{:?}", info.backend),
            "points": a.points,
            "first_call_s": t.first_call_s,
            "median_s": t.median_s,
            "chamfer_distance": t.result.total,
        });
        println!("{js}");
    } else {
        println!("adapter        {} ({:?})", info.name, info.backend);
        println!("Chamfer        {} x {} points: median {:.3} s (first call {:.3} s, includes pipeline compilation)", a.points, a.points, t.median_s, t.first_call_s);
        println!("value          {:.6} m^2", t.result.total);
    }
    Ok(())
}

/// Runs `bench`.
pub fn run(cli: &Cli, a: &BenchArgs) -> Result<()> {
    if a.chamfer {
        return run_chamfer(cli, a);
    }
    let mut sensor = SensorConfig::preset(&a.preset)?;
    if let Some(h) = a.height {
        sensor.height = h;
    }
    if let Some(w) = a.width {
        sensor.width = w;
    }
    if a.iters == 0 {
        return Err(Error::Config("--iters must be at least 1".into()));
    }
    let model = match &a.weights {
        Some(p) => Model::load_with(
            p,
            &ModelOptions {
                sensor: Some(sensor.clone()),
            },
        )?,
        None => {
            let bytes = random_checkpoint(&ArchSpec::kitti(), &sensor, 7)?;
            let f = TensorFile::from_bytes(&bytes, std::path::Path::new("<random KITTI weights>"))?;
            Model::from_file(&f, &ModelOptions::default())?
        }
    };
    let ctx = super::context(&cli.adapter)?;
    let (h, w) = (sensor.height, sensor.width);
    let m = model.n_past();
    let tuning = tuning(&a.tuning, &ctx)?;
    let opts = crate::SessionOptions {
        tuning: Some(tuning),
        ..Default::default()
    };
    let mut sess = Session::with_options(&ctx, &model, a.batch, h, w, &opts)?;
    // A plausible input: ranges 2..60 m with 10% holes, deterministic.
    let n = a.batch * m * h * w;
    let mut rng = crate::rng::SplitMix64::new(1);
    let past: Vec<f32> = (0..n)
        .map(|_| {
            let r = rng.next_u64();
            if r % 10 == 0 {
                -1.0
            } else {
                2.0 + (r >> 40) as f32 / (1u64 << 24) as f32 * 58.0
            }
        })
        .collect();
    for _ in 0..a.warmup {
        sess.predict(&past)?;
    }
    let mut lat = Vec::with_capacity(a.iters);
    let mut stages: Vec<(String, f64)> = Vec::new();
    let mut gpu_ts = false;
    for _ in 0..a.iters {
        let t = std::time::Instant::now();
        let (_, st) = sess.predict_timed(&past)?;
        lat.push(t.elapsed().as_secs_f64() * 1e3);
        if st.gpu_timestamps {
            gpu_ts = true;
            crate::plan::add_stage_times(&mut stages, &st.stages);
        }
    }
    if gpu_ts {
        for s in &mut stages {
            s.1 /= a.iters as f64;
        }
    } else {
        stages = sess.profile_stages(&past)?;
    }
    let kernels = if a.kernels {
        sess.profile_kernels(&past)?
    } else {
        Vec::new()
    };
    lat.sort_by(|x, y| x.total_cmp(y));
    let median = percentile(&lat, 0.5);
    let p95 = percentile(&lat, 0.95);
    let flops = sess.flops() as f64;
    let gflop_per_sample = flops / 1e9 / a.batch as f64;
    let gflops = flops / 1e9 / (median / 1e3);
    let info = ctx.info();
    if a.json {
        let st: serde_json::Map<String, serde_json::Value> = stages
            .iter()
            .map(|(k, v)| (k.clone(), serde_json::json!(v)))
            .collect();
        let js = serde_json::json!({
            "adapter": info.name,
            "backend": format!("{:?}", info.backend),
            "device_type": format!("{:?}", info.device_type),
            "driver": info.driver_info,
            "preset": a.preset,
            "height": h,
            "width": w,
            "batch": a.batch,
            "chunk": sess.chunk(),
            "tuning": {"lstm_pixels": tuning.lstm_pixels, "conv_pixels": tuning.conv_pixels, "subgroups": tuning.subgroups},
            "iters": a.iters,
            "latency_ms": {"median": median, "p95": p95, "all": lat},
            "gflop_per_sample": gflop_per_sample,
            "gflops": gflops,
            "gpu_memory_bytes": sess.gpu_bytes(),
            "dispatches": sess.dispatch_count(),
            "stage_timing": if gpu_ts { "gpu-timestamps" } else { "host-per-stage-submission" },
            "stages": st,
            "kernels": kernels.iter().map(|k| serde_json::json!({
                "stage": k.stage, "kernel": k.kernel, "dispatches": k.count,
                "ms": k.ms, "gflop": k.flops as f64 / 1e9,
            })).collect::<Vec<_>>(),
            "weights": a.weights.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "random-kitti".into()),
        });
        println!("{js}");
    } else {
        println!(
            "adapter        {} ({:?}, {:?})",
            info.name, info.backend, info.device_type
        );
        println!(
            "preset         {} {}x{}, batch {} ({} per pass)",
            a.preset,
            h,
            w,
            a.batch,
            sess.chunk()
        );
        println!(
            "latency        median {median:.1} ms, p95 {p95:.1} ms over {} runs",
            a.iters
        );
        println!("work           {gflop_per_sample:.2} GFLOP/sample, {gflops:.2} GFLOP/s");
        println!(
            "GPU memory     {:.1} MiB, {} dispatches",
            sess.gpu_bytes() as f64 / 1048576.0,
            sess.dispatch_count()
        );
        println!(
            "stages ({})",
            if gpu_ts {
                "GPU timestamps"
            } else {
                "host timing, one submission per stage"
            }
        );
        for (k, v) in &stages {
            println!("  {k:<12} {v:>10.1} ms");
        }
        if !kernels.is_empty() {
            println!("kernels (host timing, one submission per dispatch)");
            for k in &kernels {
                println!(
                    "  {:<10} {:<32} {:>5} x {:>9.1} ms {:>7.2} GFLOP/s",
                    k.stage,
                    k.kernel,
                    k.count,
                    k.ms,
                    k.flops as f64 / 1e6 / k.ms.max(1e-9)
                );
            }
        }
    }
    Ok(())
}
