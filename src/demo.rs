//! The out-of-the-box demo: simulate a held-out drive, predict the next N scans from the
//! last M with the shipped weights, and score the prediction against the simulated truth
//! and against the copy-the-last-scan baseline, with the reference's metrics.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::config::SensorConfig;
use crate::data::project;
use crate::error::{Error, Result};
use crate::eval::{copy_last, image_pose_errors, summarize_pose, ArtifactWriter, SampleImages};
use crate::gpu::Context;
use crate::metrics::{evaluate_batch, summarize, ChamferOptions, Dims, SampleMetrics, Summary};
use crate::model::Model;
use crate::odometry::{OdometryConfig, Pose};
use crate::session::Session;
use crate::sim::{Realism, Scenario, SensorModel, SimConfig, Simulator};

/// The weights `cargo run --release` uses when none are given.
pub const DEFAULT_WEIGHTS: &str = "weights/atppnet_sim_16x512.safetensors";

/// What the demo runs.
#[derive(Clone, Debug)]
pub struct DemoOptions {
    /// Seed of the simulated drive (training used seeds 1000-1019; keep clear of them).
    pub seed: u64,
    /// Street type.
    pub scenario: Scenario,
    /// Prediction windows along the drive (each M past + N future scans).
    pub windows: usize,
    /// The simulator's model; the shipped weights were trained on [`Realism::Ideal`]
    /// drives, so that is the default.
    pub realism: Realism,
    /// Where pictures and clouds go (`None`: write nothing), in the layout of
    /// [`ArtifactWriter`] with the drive's seed as the sequence name.
    pub out: Option<PathBuf>,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            seed: 9100,
            scenario: Scenario::City,
            windows: 3,
            realism: Realism::Ideal,
            out: Some(PathBuf::from("out/demo")),
        }
    }
}

/// The demo's result.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DemoReport {
    /// Drive seed.
    pub seed: u64,
    /// Windows evaluated.
    pub windows: usize,
    /// Range image size the model ran at.
    pub height: usize,
    /// Range image width.
    pub width: usize,
    /// The model's metrics.
    pub model: Summary,
    /// Copy-the-last-scan baseline's metrics.
    pub baseline_copy_last: Summary,
    /// Adapter name and backend.
    pub adapter: String,
    /// Seconds spent in the network (all windows).
    pub predict_seconds: f64,
    /// Seconds for the whole demo.
    pub total_seconds: f64,
    /// Output folder, if written.
    pub out: Option<PathBuf>,
}

/// Finds the default weights: relative to the working directory, else to the crate
/// root this binary was built from (so `cargo run` works from any folder of the repo).
pub fn default_weights() -> Result<PathBuf> {
    let rel = PathBuf::from(DEFAULT_WEIGHTS);
    if rel.is_file() {
        return Ok(rel);
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join(DEFAULT_WEIGHTS);
    if built.is_file() {
        return Ok(built);
    }
    Err(Error::io(
        rel,
        std::io::Error::new(
            std::io::ErrorKind::NotFound,
            "demo weights not found (pass --weights)",
        ),
    ))
}

/// Runs the demo on `ctx` with `model`.
pub fn run(ctx: &Context, model: &Model, opts: &DemoOptions) -> Result<DemoReport> {
    let t_all = Instant::now();
    if opts.windows == 0 {
        return Err(Error::Config("--windows must be at least 1".into()));
    }
    let sensor: SensorConfig = model.sensor().clone();
    let (m, n) = (model.n_past(), model.n_future());
    let (h, w) = (sensor.height, sensor.width);
    // The car needs a few seconds to get going; windows are 2 s apart.
    let start = 30;
    let stride = 20;
    let frames = start + (opts.windows - 1) * stride + m + n;
    // The simulated sensor is a full KITTI HDL-64 (64 x 2048); its scans are projected to
    // the model's range-image size exactly as the training data was.
    let sim = Simulator::new(SimConfig {
        seed: opts.seed,
        frames,
        scenario: opts.scenario,
        sensor: SensorModel::kitti(),
        threads: 0,
        realism: opts.realism,
    })?;
    let mut session = Session::with_channels(ctx, model, 1, 4, h, w)?;
    if let Some(dir) = &opts.out {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let writer = opts.out.as_deref().map(ArtifactWriter::new);
    let hw = h * w;
    let dims = Dims {
        batch: 1,
        steps: n,
        height: h,
        width: w,
    };
    let cd = ChamferOptions::default();
    let mut model_samples: Vec<SampleMetrics> = Vec::new();
    let mut base_samples: Vec<SampleMetrics> = Vec::new();
    let mut predict_seconds = 0.0;
    let odometry = OdometryConfig::for_sensor(&sensor);
    let mut poses = Vec::with_capacity(opts.windows);
    for k in 0..opts.windows {
        let t0 = start + k * stride;
        let mut images = Vec::with_capacity(m + n);
        for f in t0..t0 + m + n {
            images.push(project(&sim.scan(f)?, &sensor).channels());
        }
        let past: Vec<f32> = images[..m].concat();
        let future: Vec<f32> = images[m..].concat();
        let t = Instant::now();
        let pred = session.predict(&past)?;
        predict_seconds += t.elapsed().as_secs_f64();
        // Copy-last: the last past range image as every future step.
        let (b_rv, b_ml) = copy_last(&past, 1, m, 4, hw, n);
        model_samples.extend(evaluate_batch(
            ctx,
            &pred.rv,
            &pred.mask_logits,
            &future,
            dims,
            &sensor,
            &cd,
            k,
        )?);
        base_samples.extend(evaluate_batch(
            ctx, &b_rv, &b_ml, &future, dims, &sensor, &cd, k,
        )?);
        let images = SampleImages {
            rv: &pred.rv,
            mask_logits: &pred.mask_logits,
            future: &future,
            steps: n,
            height: h,
            width: w,
        };
        let truth: Vec<Pose> = (t0 + m - 1..t0 + m + n)
            .map(|f| sim.pose(f).map(|p| Pose::from_rows(&p)))
            .collect::<Result<_>>()?;
        poses.push(image_pose_errors(
            &odometry,
            &past,
            m,
            &images,
            false,
            &sensor,
            Some((truth[0], &truth[1..])),
            None,
        )?);
        if let Some(wr) = &writer {
            // The reference names a prediction after its last past frame.
            wr.write(&opts.seed.to_string(), t0 + m - 1, &images, &sensor)?;
        }
    }
    Ok(DemoReport {
        seed: opts.seed,
        windows: opts.windows,
        height: h,
        width: w,
        model: Summary {
            pose: summarize_pose(&poses.iter().collect::<Vec<_>>()),
            ..summarize(&model_samples, None)?
        },
        baseline_copy_last: summarize(&base_samples, None)?,
        adapter: format!("{} ({:?})", ctx.info().name, ctx.info().backend),
        predict_seconds,
        total_seconds: t_all.elapsed().as_secs_f64(),
        out: opts.out.clone(),
    })
}
