//! A robot's loop: scans arrive at the sensor rate, each goes through the streaming
//! predictor on the application's own wgpu device, and the next N scans come back as
//! point clouds. Prints the per-scan latency (the push: scan in, clouds out) p50 / p95,
//! the deadlines missed (pushes longer than the sensor period, so the next scan waited)
//! and how far behind the sensor the loop ended (every scan is processed, none dropped:
//! dropping one would break the window).
//!
//! `cargo run --release --example stream [-- --nuscenes] [--log LOG [--topic T]]
//! [--frames N] [--weights W]`
//! Default: a simulated KITTI drive (HDL-64 at 10 Hz) through the shipped demo weights;
//! `--nuscenes` simulates an HDL-32 at 20 Hz (nuScenes' rate) and feeds it as
//! nuScenes `[n, 5]` points; `--log` replays a robot log's PointCloud2 topic (an `.mcap`
//! file or a rosbag2 folder, e.g. from `atppnet simulate --out drive.mcap`) at its own
//! stamps: scan i arrives `stamp_i - stamp_0` after the start.

use std::time::{Duration, Instant};

use atppnet::robotlog::RobotLog;
use atppnet::sim::{Scenario, SimConfig, Simulator};
use atppnet::{Context, Model, ScanInput, SensorPreset, StreamPredictor};

struct Args {
    nuscenes: bool,
    log: Option<String>,
    topic: Option<String>,
    frames: usize,
    weights: Option<String>,
}

/// What the loop is fed: scans flattened as the driver hands them over, when each
/// arrives (after the first) and the sensor period.
struct Feed {
    scans: Vec<Vec<f32>>,
    arrivals: Vec<Duration>,
    period: Duration,
}

impl Args {
    /// The simulated sensor (its model and its rate).
    fn preset(&self) -> SensorPreset {
        if self.nuscenes {
            SensorPreset::NuScenes
        } else {
            SensorPreset::Kitti
        }
    }
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        nuscenes: false,
        log: None,
        topic: None,
        frames: 30,
        weights: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        match flag.as_str() {
            "--nuscenes" => a.nuscenes = true,
            "--frames" => {
                let v = it.next().ok_or("--frames needs a number")?;
                a.frames = v
                    .parse()
                    .map_err(|_| format!("--frames {v}: not a number"))?;
            }
            "--weights" => a.weights = Some(it.next().ok_or("--weights needs a path")?),
            "--log" => a.log = Some(it.next().ok_or("--log needs a path")?),
            "--topic" => a.topic = Some(it.next().ok_or("--topic needs a name")?),
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(a)
}

/// The application's own device, handed to the engine.
fn own_context() -> Result<Context, Box<dyn std::error::Error>> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("robot"),
        required_limits: adapter.limits(),
        required_features: adapter.features()
            & (wgpu::Features::SUBGROUP | wgpu::Features::TIMESTAMP_QUERY),
        ..Default::default()
    }))?;
    Ok(Context::from_device(device, queue, adapter.get_info()))
}

/// The first `--frames` scans of the log, at their stamps (ROS sensor frames are KITTI's
/// axes: `[n, 4]`).
fn replay(a: &Args, path: &str) -> Result<Feed, Box<dyn std::error::Error>> {
    let log = RobotLog::open(path.as_ref(), a.topic.as_deref())?;
    let n = a.frames.min(log.len());
    let scans = (0..n)
        .map(|i| Ok(atppnet::robotlog::scan_input(&log.read(i)?.points)))
        .collect::<Result<Vec<_>, atppnet::Error>>()?;
    let t0 = log.stamp_ns(0);
    let arrivals = (0..n)
        .map(|i| Duration::from_nanos(log.stamp_ns(i).saturating_sub(t0)))
        .collect();
    let period = Duration::from_nanos(log.period_ns().ok_or("the log has too few scans")?);
    Ok(Feed {
        scans,
        arrivals,
        period,
    })
}

/// A simulated drive, or the log of `--log`.
fn feed(a: &Args) -> Result<Feed, Box<dyn std::error::Error>> {
    if let Some(path) = &a.log {
        return replay(a, path);
    }
    let period = Duration::from_micros(a.preset().period_us());
    let scans = drive(a)?;
    Ok(Feed {
        arrivals: (0..scans.len()).map(|i| period * i as u32).collect(),
        scans,
        period,
    })
}

/// Scans of a simulated drive, flattened as the sensor driver would hand them over:
/// KITTI `[n, 4]`, or nuScenes `[n, 5]` with the x/y axes of a `.pcd.bin` and ring 0.
fn drive(a: &Args) -> Result<Vec<Vec<f32>>, Box<dyn std::error::Error>> {
    let sim = Simulator::new(SimConfig {
        seed: 9200,
        // The car needs a few seconds to get going.
        frames: 30 + a.frames,
        scenario: Scenario::City,
        sensor: a.preset().sim_model(),
        threads: 0,
        // The model the demo weights were trained on.
        realism: atppnet::sim::Realism::Ideal,
    })?;
    (30..30 + a.frames)
        .map(|f| {
            let s = sim.scan(f)?;
            Ok(if a.nuscenes {
                // The reference swaps x and y when projecting nuScenes; undo it here so
                // the stream's swap gives the simulator's frame back.
                s.iter()
                    .flat_map(|p| [p[1], p[0], p[2], p[3], 0.0])
                    .collect()
            } else {
                s.iter().flatten().copied().collect()
            })
        })
        .collect()
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a = args()?;
    let ctx = own_context()?;
    let weights = match &a.weights {
        Some(w) => w.into(),
        None => atppnet::demo::default_weights()?,
    };
    let model = Model::load(&weights)?;
    let mut stream = StreamPredictor::new(&ctx, &model, model.sensor())?;
    let Feed {
        scans,
        arrivals,
        period,
    } = feed(&a)?;
    println!(
        "{} scans at {:.0} Hz through {}x{} on {}",
        scans.len(),
        1.0 / period.as_secs_f64(),
        model.sensor().height,
        model.sensor().width,
        ctx.info().name
    );
    let start = Instant::now();
    let (mut lat, mut missed, mut points) = (Vec::new(), 0usize, 0usize);
    for (i, scan) in scans.iter().enumerate() {
        // Scan i arrives at start + arrivals[i]; if we are late it is already waiting.
        let arrival = start + arrivals[i];
        if let Some(wait) = arrival.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let input = if a.nuscenes && a.log.is_none() {
            ScanInput::NuScenes(scan)
        } else {
            ScanInput::Kitti(scan)
        };
        let t = Instant::now();
        let Some(pred) = stream.push(input, i as u64)? else {
            continue;
        };
        let took = t.elapsed();
        lat.push(took.as_secs_f64() * 1e3);
        missed += usize::from(took > period);
        points += pred.steps.iter().map(|s| s.points.len()).sum::<usize>();
    }
    let last_arrival = start + arrivals.last().copied().unwrap_or_default();
    let behind = last_arrival.elapsed().as_secs_f64();
    lat.sort_by(f64::total_cmp);
    println!(
        "per-scan latency p50 {:.1} ms, p95 {:.1} ms over {} predictions; {} of {} deadlines ({} ms) missed; {:.2} s behind the sensor at the end; {} predicted points",
        quantile(&lat, 0.5),
        quantile(&lat, 0.95),
        lat.len(),
        missed,
        lat.len(),
        period.as_millis(),
        behind,
        points
    );
    Ok(())
}
