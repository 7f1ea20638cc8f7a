//! `atppnet odometry`: LiDAR odometry over the scans of `--scans` ([`crate::odometry`];
//! opened by [`crate::formats::open_scans`], the rule every `--scans` follows), poses
//! written in KITTI's layout, errors against ground truth when there is one.

use std::path::PathBuf;

use crate::error::{Error, Result};
use crate::formats::{open_scans, ScanOptions};
use crate::odometry::{
    odometry_over_scans, poses_beside_scans, read_lidar_poses, trajectory_errors,
    write_kitti_poses, OdometryConfig, Pose, TrajectoryErrors,
};

/// Arguments of `atppnet odometry`.
#[derive(Debug, Clone, clap::Args)]
pub struct OdometryArgs {
    /// The scans: a folder of raw scans (`velodyne/*.bin`, `*.pcd.bin` or `*.bin`, as
    /// `atppnet simulate` writes them) or a robot log (`.mcap`, a rosbag2 folder), the
    /// same rule as every `--scans`.
    #[arg(long)]
    pub scans: PathBuf,
    /// The point-cloud topic of a robot log (default: its only PointCloud2 topic).
    #[arg(long)]
    pub topic: Option<String>,
    /// Where to write the poses: one line of 12 numbers per scan (the LiDAR's pose
    /// relative to the first scan, row-major 3x4; what `evo_ape kitti` reads).
    #[arg(long)]
    pub output: PathBuf,
    /// Ground-truth poses (KITTI layout) to score against; default: a `poses.txt` in
    /// the scan folder (or beside `velodyne/`), turned into LiDAR poses with the
    /// `calib.txt` next to it (`Tr^-1 P Tr`).
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Calibration for --gt (its `Tr:` line, LiDAR -> camera); without it --gt is taken
    /// as LiDAR poses.
    #[arg(long, requires = "gt")]
    pub calib: Option<PathBuf>,
    /// Points this far or farther are dropped, and the map keeps this radius (metres).
    #[arg(long, default_value_t = 85.0)]
    pub max_range: f64,
    /// Points this near or nearer are dropped (metres).
    #[arg(long, default_value_t = 0.0)]
    pub min_range: f64,
    /// Voxel size in metres (default: --max-range / 100, as KISS-ICP).
    #[arg(long)]
    pub voxel: Option<f64>,
    /// Worker threads (0: all cores). The poses do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print one JSON object instead of the text summary.
    #[arg(long)]
    pub json: bool,
    /// Print no progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs `atppnet odometry`.
pub fn run(a: &OdometryArgs) -> Result<()> {
    let mut cfg = OdometryConfig::for_max_range(a.max_range);
    cfg.min_range = a.min_range;
    cfg.threads = a.threads;
    if let Some(v) = a.voxel {
        cfg.voxel_size = v;
    }
    cfg.validate()?;
    super::paths::check_output_file("--output", &a.output)?;
    // Ground truth first: a wrong file fails before minutes of registration.
    let gt = match &a.gt {
        Some(p) => Some((read_lidar_poses(p, a.calib.as_deref())?, p.clone())),
        None => poses_beside_scans(&a.scans)?,
    };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} scans [{elapsed_precise} < {eta}]",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if a.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let source = open_scans(
        &a.scans,
        &ScanOptions {
            topic: a.topic.clone(),
            ..ScanOptions::default()
        },
    )?;
    let start = std::time::Instant::now();
    let run = odometry_over_scans(&source, &cfg, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let errors = match &gt {
        Some((poses, path)) => {
            if poses.len() != run.poses.len() {
                return Err(Error::format(
                    path,
                    format!(
                        "has {} poses but {} holds {} scans",
                        poses.len(),
                        a.scans.display(),
                        run.poses.len()
                    ),
                ));
            }
            Some(trajectory_errors(&run.poses, poses)?)
        }
        None => None,
    };
    write_kitti_poses(&a.output, &run.poses)?;
    let plot = match &gt {
        Some((truth, _)) => Some(write_plot(&a.output, &run.poses, truth)?),
        None => None,
    };
    let n = run.poses.len();
    if a.json {
        let mut j = serde_json::json!({
            "scans": n,
            "output": a.output,
            "seconds": secs,
            "frames_per_second": n as f64 / secs.max(1e-9),
            "voxel_size_m": cfg.voxel_size,
            "max_range_m": cfg.max_range,
        });
        if let (Some(e), Some((_, p))) = (&errors, &gt) {
            j["gt"] = serde_json::json!(p);
            j["ape_rmse_m"] = serde_json::json!(e.ape_rmse_m);
            j["rpe_translation_m"] = serde_json::json!(e.rpe_translation_m);
            j["rpe_rotation_deg"] = serde_json::json!(e.rpe_rotation_deg);
            j["distance_m"] = serde_json::json!(e.distance_m);
            j["plot"] = serde_json::json!(plot);
        }
        let text =
            serde_json::to_string_pretty(&j).map_err(|e| Error::Input(format!("JSON: {e}")))?;
        println!("{text}");
    } else {
        println!(
            "wrote {n} poses to {} ({:.1} scans/s, voxel {} m)",
            a.output.display(),
            n as f64 / secs.max(1e-9),
            cfg.voxel_size
        );
        if let (Some(e), Some((_, p))) = (&errors, &gt) {
            print!("{}", error_text(e, &p.display().to_string()));
        }
        if let Some(p) = &plot {
            println!("wrote {} (top view, estimate vs truth)", p.display());
        }
    }
    Ok(())
}

fn error_text(e: &TrajectoryErrors, gt: &str) -> String {
    let pct = if e.distance_m > 0.0 {
        100.0 * e.ape_rmse_m / e.distance_m
    } else {
        0.0
    };
    format!(
        "against {gt} ({:.1} m driven):\n  APE RMSE {:.4} m ({pct:.2}% of the distance)\n  \
         RPE per frame: translation median {:.4} m, mean {:.4} m; rotation median {:.4} deg, mean {:.4} deg\n",
        e.distance_m,
        e.ape_rmse_m,
        e.rpe_translation_m.median,
        e.rpe_translation_m.mean,
        e.rpe_rotation_deg.median,
        e.rpe_rotation_deg.mean,
    )
}

/// `OUTPUT.png` beside the poses: the estimate and the truth from above, axes in metres.
fn write_plot(output: &std::path::Path, est: &[Pose], truth: &[Pose]) -> Result<PathBuf> {
    let mut path = output.with_extension("png");
    if path == output {
        path = PathBuf::from(format!("{}.png", output.display()));
    }
    let xy = |p: &[Pose]| -> Vec<[f64; 2]> {
        let inv = p.first().map(|f| f.inverse()).unwrap_or_default();
        p.iter()
            .map(|x| inv.compose(x))
            .map(|x| [x.t[0], x.t[1]])
            .collect()
    };
    let (e, t) = (xy(est), xy(truth));
    crate::viz::write_trajectory_png(
        &path,
        "LiDAR odometry: estimate vs truth (top view, first scan at the origin)",
        &[
            crate::viz::Track {
                xy: &t,
                color: [40, 40, 40],
                label: "truth",
            },
            crate::viz::Track {
                xy: &e,
                color: [220, 60, 30],
                label: "atppnet odometry",
            },
        ],
    )?;
    Ok(path)
}
