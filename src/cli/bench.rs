//! `atppnet bench`: headless forward benchmark with numbers, never a pass/fail test.

use std::path::PathBuf;

use clap::Args;

use super::device_json::{adapter_json, limits_json};
use super::{GpuArgs, KernelArgs};
use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::model::synth::{random_checkpoint, ArchSpec};
use crate::model::{Model, ModelOptions};
use crate::plan::StageTimes;
use crate::session::Session;
use crate::stream::{summarize_costs, Quantiles, ScanCost, ScanInput, StreamPredictor};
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
    /// (host-timed, each with one submission's overhead; JSON field `kernels`), with
    /// each kernel's share of the adapter's roofline (measured in the same run, see
    /// --roofline).
    #[arg(long)]
    pub kernels: bool,
    /// Measure the adapter's roofline instead: multiply-add GFLOP/s with and without
    /// WGSL fma(), at f32 and f16, and storage-copy bandwidth.
    #[arg(long)]
    pub roofline: bool,
    #[command(flatten)]
    pub kernel: KernelArgs,
    #[command(flatten)]
    pub gpu: GpuArgs,
    /// Also time the streaming predictor (one scan in, the clouds out; batch 1),
    /// interleaved with the plain forward: per-scan latency and stage medians.
    #[arg(long)]
    pub stream: bool,
    /// Benchmark the odometry instead (frames per second over whole drives; see
    /// --scans, --frames, --kiss-icp).
    #[arg(long)]
    pub odometry: bool,
    /// With --odometry: the scans (a folder of velodyne/*.bin, e.g. `atppnet simulate`
    /// output); default: a simulated 64x2048 city drive.
    #[arg(long, requires = "odometry")]
    pub scans: Option<PathBuf>,
    /// With --odometry: scans per round (the first of --scans).
    #[arg(long, default_value_t = 50)]
    pub frames: usize,
    /// With --odometry: worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub odometry_threads: usize,
    /// With --odometry --scans: this Python (with tools/reference/requirements-odometry.txt)
    /// runs KISS-ICP on the same scans after each round (run from the repository root).
    #[arg(long, requires = "scans")]
    pub kiss_icp: Option<PathBuf>,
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

fn run_chamfer(a: &BenchArgs) -> Result<()> {
    let ctx = a.gpu.context()?;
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
pub fn run(a: &BenchArgs) -> Result<()> {
    if a.chamfer {
        return run_chamfer(a);
    }
    if a.odometry {
        return super::bench_odometry::run(a);
    }
    if a.roofline {
        return super::bench_roofline::run(a);
    }
    if a.iters == 0 {
        return Err(Error::Config("--iters must be at least 1".into()));
    }
    if a.stream && a.batch != 1 {
        return Err(Error::Config(
            "--stream compares batch-1 forwards with one scan at a time: drop --batch".into(),
        ));
    }
    let (model, sensor) = bench_model(a)?;
    let ctx = a.gpu.context()?;
    let opts = a.kernel.session_options(&ctx);
    let tuning = crate::Tuning::for_plan(&ctx, opts.tuning, opts.precision)?;
    let mut sess =
        Session::with_options(&ctx, &model, a.batch, sensor.height, sensor.width, &opts)?;
    if a.stream {
        return run_stream(a, &ctx, &model, &sensor, &mut sess, tuning);
    }
    let past = random_frames(a.batch * model.n_past(), &sensor);
    let fwd = time_forwards(a, &mut sess, &past)?;
    let (kernels, roof) = if a.kernels {
        let k = sess.profile_kernels(&past)?;
        (k, Some(crate::gpu::roofline::measure(&ctx)?))
    } else {
        (Vec::new(), None)
    };
    let k = (kernels.as_slice(), roof.as_ref());
    if a.json {
        print_forward_json(a, &ctx, &sess, &fwd, k, tuning);
    } else {
        print_forward_table(a, &ctx, &sess, &fwd, k, tuning);
    }
    Ok(())
}

/// The preset's sensor (with overrides) and the checkpoint, or random KITTI weights.
fn bench_model(a: &BenchArgs) -> Result<(Model, SensorConfig)> {
    let mut sensor = SensorConfig::preset(&a.preset)?;
    if let Some(h) = a.height {
        sensor.height = h;
    }
    if let Some(w) = a.width {
        sensor.width = w;
    }
    let opts = ModelOptions {
        sensor: Some(sensor.clone()),
        winograd: a.kernel.winograd_weights(),
    };
    let model = match &a.weights {
        Some(p) => Model::load_with(p, &opts)?,
        None => {
            let bytes = random_checkpoint(&ArchSpec::kitti(), &sensor, 7)?;
            let f = TensorFile::from_bytes(&bytes, std::path::Path::new("<random KITTI weights>"))?;
            Model::from_file(
                &f,
                &ModelOptions {
                    sensor: None,
                    ..opts
                },
            )?
        }
    };
    Ok((model, sensor))
}

/// `frames` plausible range frames: 2..60 m with 10% holes, deterministic.
fn random_frames(frames: usize, sensor: &SensorConfig) -> Vec<f32> {
    let mut rng = crate::rng::SplitMix64::new(1);
    (0..frames * sensor.height * sensor.width)
        .map(|_| {
            let r = rng.next_u64();
            if r % 10 == 0 {
                -1.0
            } else {
                2.0 + (r >> 40) as f32 / (1u64 << 24) as f32 * 58.0
            }
        })
        .collect()
}

/// Forward latencies (sorted, ms) and per-stage times.
struct ForwardTimes {
    lat: Vec<f64>,
    stages: Vec<(String, f64)>,
    gpu_ts: bool,
}

impl ForwardTimes {
    fn quantiles(&self) -> Quantiles {
        Quantiles {
            median: percentile(&self.lat, 0.5),
            p95: percentile(&self.lat, 0.95),
        }
    }

    fn stage(&self, name: &str) -> f64 {
        self.stages
            .iter()
            .find(|s| s.0 == name)
            .map_or(0.0, |s| s.1)
    }
}

/// One timed forward; its stage times are added to `acc` when they are GPU timestamps.
fn timed_forward(sess: &mut Session, past: &[f32], acc: &mut ForwardTimes) -> Result<()> {
    let t = std::time::Instant::now();
    let (_, st): (_, StageTimes) = sess.predict_timed(past)?;
    acc.lat.push(t.elapsed().as_secs_f64() * 1e3);
    if st.gpu_timestamps {
        acc.gpu_ts = true;
        crate::plan::add_stage_times(&mut acc.stages, &st.stages);
    }
    Ok(())
}

/// Sorts the latencies and turns summed GPU stage times into means, or profiles the
/// stages on the host (one submission each) where the adapter has no timestamps.
fn finish_forwards(mut f: ForwardTimes, sess: &Session, past: &[f32]) -> Result<ForwardTimes> {
    if f.gpu_ts {
        let n = f.lat.len() as f64;
        for s in &mut f.stages {
            s.1 /= n;
        }
    } else {
        f.stages = sess.profile_stages(past)?;
    }
    f.lat.sort_by(|x, y| x.total_cmp(y));
    Ok(f)
}

fn time_forwards(a: &BenchArgs, sess: &mut Session, past: &[f32]) -> Result<ForwardTimes> {
    for _ in 0..a.warmup {
        sess.predict(past)?;
    }
    let mut f = ForwardTimes {
        lat: Vec::with_capacity(a.iters),
        stages: Vec::new(),
        gpu_ts: false,
    };
    for _ in 0..a.iters {
        timed_forward(sess, past, &mut f)?;
    }
    finish_forwards(f, sess, past)
}

fn stage_label(gpu_ts: bool) -> &'static str {
    if gpu_ts {
        "gpu-timestamps"
    } else {
        "host-per-stage-submission"
    }
}

fn print_forward_json(
    a: &BenchArgs,
    ctx: &crate::Context,
    sess: &Session,
    f: &ForwardTimes,
    (kernels, roof): Kernels<'_>,
    tuning: crate::Tuning,
) {
    let q = f.quantiles();
    let flops = sess.flops() as f64;
    let st: serde_json::Map<String, serde_json::Value> = f
        .stages
        .iter()
        .map(|(k, v)| (k.clone(), serde_json::json!(v)))
        .collect();
    let [_, _, _, h, w] = sess.input_shape();
    let mut js = adapter_json(ctx);
    let extra = serde_json::json!({
        "preset": a.preset,
        "height": h,
        "width": w,
        "batch": a.batch,
        "chunk": sess.chunk(),
        "tuning": {"name": a.kernel.tuning.name(), "gemm": tuning.gemm, "lstm_pixels": tuning.lstm_pixels, "conv_pixels": tuning.conv_pixels, "subgroups": tuning.subgroups, "winograd": tuning.winograd_form().name()},
        "precision": sess.precision().name(),
        "limits": limits_json(a.gpu.limits.choice(), ctx),
        "dispatches_per_stage": sess
            .stage_dispatches()
            .into_iter()
            .map(|(s, n)| (s, serde_json::json!(n)))
            .collect::<serde_json::Map<_, _>>(),
        "iters": a.iters,
        "latency_ms": {"median": q.median, "p95": q.p95, "all": f.lat},
        "gflop_per_sample": flops / 1e9 / a.batch as f64,
        "gmult_dense_per_sample": flops / 2e9 / a.batch as f64,
        "gmult_per_sample": sess.mults() as f64 / 1e9 / a.batch as f64,
        "gflops": flops / 1e9 / (q.median / 1e3),
        "gpu_memory_bytes": sess.gpu_bytes(),
        "dispatches": sess.dispatch_count(),
        "stage_timing": stage_label(f.gpu_ts),
        "stages": st,
        "kernels": super::bench_roofline::kernels_json(kernels, roof, sess.precision()),
        "roofline": roof,
        "weights": weights_name(a),
    });
    merge(&mut js, extra);
    println!("{js}");
}

fn weights_name(a: &BenchArgs) -> String {
    a.weights
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| "random-kitti".into())
}

fn merge(into: &mut serde_json::Value, from: serde_json::Value) {
    if let (Some(a), serde_json::Value::Object(b)) = (into.as_object_mut(), from) {
        a.extend(b);
    }
}

fn print_forward_table(
    a: &BenchArgs,
    ctx: &crate::Context,
    sess: &Session,
    f: &ForwardTimes,
    (kernels, roof): Kernels<'_>,
    tuning: crate::Tuning,
) {
    let info = ctx.info();
    let q = f.quantiles();
    let flops = sess.flops() as f64;
    let [_, _, _, h, w] = sess.input_shape();
    println!(
        "adapter        {} ({:?}, {:?})",
        info.name, info.backend, info.device_type
    );
    println!(
        "preset         {} {h}x{w}, batch {} ({} per pass)",
        a.preset,
        a.batch,
        sess.chunk()
    );
    println!(
        "latency        median {:.1} ms, p95 {:.1} ms over {} runs",
        q.median, q.p95, a.iters
    );
    println!(
        "work           {:.2} GFLOP/sample, {:.2} GFLOP/s; {:.2} G multiplies/sample (winograd {})",
        flops / 1e9 / a.batch as f64,
        flops / 1e9 / (q.median / 1e3),
        sess.mults() as f64 / 1e9 / a.batch as f64,
        tuning.winograd_form().name()
    );
    println!(
        "GPU memory     {:.1} MiB, {} dispatches",
        sess.gpu_bytes() as f64 / 1048576.0,
        sess.dispatch_count()
    );
    print_stages(&f.stages, f.gpu_ts);
    super::bench_roofline::print_kernels(kernels, roof, sess.precision());
}

/// `bench --kernels`' per-kernel times and the roofline they are a share of.
type Kernels<'a> = (
    &'a [crate::plan::KernelTime],
    Option<&'a crate::gpu::roofline::Roofline>,
);

fn print_stages(stages: &[(String, f64)], gpu_ts: bool) {
    let how = ["host timing, one submission per stage", "GPU timestamps"];
    println!("stages ({})", how[gpu_ts as usize]);
    for (k, v) in stages {
        println!("  {k:<12} {v:>10.1} ms");
    }
}

/// Raw KITTI-layout points of each frame (its pixels re-projected, intensity 0), so the
/// streaming path pays a real projection.
fn frames_as_points(frames: &[f32], sensor: &SensorConfig) -> Vec<Vec<f32>> {
    let hw = sensor.height * sensor.width;
    frames
        .chunks_exact(hw)
        .map(|f| {
            crate::data::reproject(f, sensor.height, sensor.width, sensor)
                .iter()
                .flat_map(|p| [p[0], p[1], p[2], 0.0])
                .collect()
        })
        .collect()
}

/// `--stream`: batch-1 forwards and streaming pushes, interleaved one for one.
fn run_stream(
    a: &BenchArgs,
    ctx: &crate::Context,
    model: &Model,
    sensor: &SensorConfig,
    sess: &mut Session,
    tuning: crate::Tuning,
) -> Result<()> {
    let m = model.n_past();
    let total = m - 1 + a.warmup + a.iters;
    let scans = frames_as_points(&random_frames(total, sensor), sensor);
    let opts = crate::StreamOptions {
        tuning: Some(tuning),
        precision: sess.precision(),
        ..Default::default()
    };
    let mut stream = StreamPredictor::with_options(ctx, model, sensor, &opts)?;
    // The forward's input: the first window's frames, re-projected like the stream's.
    let mut past = Vec::new();
    for s in &scans[..m] {
        let pts: Vec<[f32; 4]> = s
            .chunks_exact(4)
            .map(|p| [p[0], p[1], p[2], p[3]])
            .collect();
        past.extend(crate::data::project(&pts, sensor).range);
    }
    let mut fwd = ForwardTimes {
        lat: Vec::new(),
        stages: Vec::new(),
        gpu_ts: false,
    };
    let mut costs: Vec<ScanCost> = Vec::new();
    // Per timed pair: push minus forward, run back to back, so load drift cancels.
    let mut diffs: Vec<f64> = Vec::new();
    for (i, scan) in scans.iter().enumerate() {
        let timed = i >= m - 1 + a.warmup;
        if i + 1 >= m && !timed {
            sess.predict(&past)?;
        }
        // Alternate which of the pair runs first (ABBA), so neither always follows
        // the other.
        let forward_first = i % 2 == 0;
        if timed && forward_first {
            timed_forward(sess, &past, &mut fwd)?;
        }
        let p = stream.push(ScanInput::Kitti(scan), i as u64)?;
        if timed && !forward_first {
            timed_forward(sess, &past, &mut fwd)?;
        }
        if timed && p.is_some() {
            let c = stream.last_cost();
            diffs.push(c.total_ms() - fwd.lat.last().copied().unwrap_or(f64::NAN));
            costs.push(c);
        }
    }
    let fwd = finish_forwards(fwd, sess, &past)?;
    let mut report = StreamReport::new(&fwd, &costs, m);
    report.paired_diff = Quantiles::of(&diffs);
    if a.json {
        let mut js = adapter_json(ctx);
        merge(&mut js, report.json(a, sensor, &fwd, stream.gpu_bytes()));
        println!("{js}");
    } else {
        report.print(a, ctx, sensor, &fwd);
    }
    Ok(())
}

/// The streaming numbers beside the forward's, and the target.
struct StreamReport {
    per_scan: Quantiles,
    forward: Quantiles,
    stages: ScanCost,
    /// Forward median minus (M-1)/M of its encoder stage.
    target_ms: f64,
    /// Per-scan median without projection and re-projection.
    network_ms: f64,
    /// Projection + re-projection over the forward median.
    host_share: f64,
    /// Push minus forward, per back-to-back pair.
    paired_diff: Quantiles,
}

impl StreamReport {
    fn new(fwd: &ForwardTimes, costs: &[ScanCost], m: usize) -> Self {
        let sum = summarize_costs(costs);
        let forward = fwd.quantiles();
        let enc = fwd.stage("encoder2d");
        let net: Vec<f64> = costs
            .iter()
            .map(|c| c.total_ms() - c.projection_ms - c.reprojection_ms)
            .collect();
        let s = sum.stages;
        Self {
            per_scan: sum.per_scan_ms,
            forward,
            stages: s,
            target_ms: forward.median - (m - 1) as f64 / m as f64 * enc,
            network_ms: Quantiles::of(&net).median,
            host_share: (s.projection_ms + s.reprojection_ms) / forward.median,
            paired_diff: Quantiles::default(),
        }
    }

    fn meets_target(&self) -> bool {
        self.network_ms <= self.target_ms && self.host_share <= 0.05
    }

    fn json(
        &self,
        a: &BenchArgs,
        sensor: &SensorConfig,
        fwd: &ForwardTimes,
        gpu_bytes: u64,
    ) -> serde_json::Value {
        let fst: serde_json::Map<String, serde_json::Value> = fwd
            .stages
            .iter()
            .map(|(k, v)| (k.clone(), serde_json::json!(v)))
            .collect();
        serde_json::json!({
            "mode": "stream",
            "preset": a.preset,
            "height": sensor.height,
            "width": sensor.width,
            "iters": a.iters,
            "per_scan_ms": self.per_scan,
            "forward_ms": self.forward,
            "stages": self.stages,
            "forward_stages": fst,
            "forward_stage_timing": stage_label(fwd.gpu_ts),
            "per_scan_network_ms": self.network_ms,
            "per_scan_minus_forward_ms": self.paired_diff,
            "target_ms": self.target_ms,
            "projection_share": self.host_share,
            "meets_target": self.meets_target(),
            "stream_gpu_memory_bytes": gpu_bytes,
            "weights": weights_name(a),
        })
    }

    fn print(
        &self,
        a: &BenchArgs,
        ctx: &crate::Context,
        sensor: &SensorConfig,
        fwd: &ForwardTimes,
    ) {
        let info = ctx.info();
        println!(
            "adapter        {} ({:?}, {:?})",
            info.name, info.backend, info.device_type
        );
        println!(
            "preset         {} {}x{}, streaming vs batch-1 forward, interleaved, {} runs each",
            a.preset, sensor.height, sensor.width, a.iters
        );
        println!(
            "forward        median {:.1} ms, p95 {:.1} ms",
            self.forward.median, self.forward.p95
        );
        println!(
            "per scan       median {:.1} ms, p95 {:.1} ms",
            self.per_scan.median, self.per_scan.p95
        );
        let s = &self.stages;
        for (k, v) in [
            ("projection", s.projection_ms),
            ("upload", s.upload_ms),
            ("encoder", s.encoder_ms),
            ("recurrent", s.recurrent_ms),
            ("readback", s.readback_ms),
            ("reprojection", s.reprojection_ms),
        ] {
            println!("  {k:<12} {v:>10.1} ms (median)");
        }
        println!(
            "target         network part {:.1} ms <= {:.1} ms (forward - (M-1)/M encoder), projection + re-projection {:.1}% <= 5% of the forward: {}",
            self.network_ms,
            self.target_ms,
            100.0 * self.host_share,
            if self.meets_target() { "met" } else { "NOT met" }
        );
        println!(
            "paired         push - forward: median {:.1} ms, p95 {:.1} ms",
            self.paired_diff.median, self.paired_diff.p95
        );
        println!("forward stages");
        print_stages(&fwd.stages, fwd.gpu_ts);
    }
}
