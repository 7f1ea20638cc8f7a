//! `eval --odometry`: the paper's pose error on predicted clouds, by this protocol.
//!
//! Per window (t = the last past scan): a fresh [`Odometry`] registers the M past true
//! clouds; its state is cloned into branches that each register N clouds: A the true
//! future clouds, B the predicted ones (the clouds the Chamfer distance uses: the
//! truth's stored points of pixels with range > 0, the prediction re-projected where
//! sigmoid(mask) >= MASK_THRESHOLD), C (copy-last) the last past true cloud N times.
//! `p^tau`, `p_hat^tau` are the x, y of `T_t^-1 T_tau` in a branch;
//! `L_P^tau = |p_hat^tau - p^tau|^2` (B or C against A), averaged over windows. Where the
//! dataset has poses (`poses.txt` beside the scans), branch A's `T_t^-1 T_tau` is also
//! compared with the truth's `G_t^-1 G_tau`: `odometry_ape_m` is the RMSE of that
//! translation difference over windows and steps (the odometry's own error).
//! A scan that cannot be registered (no point, too few pairs) keeps the
//! constant-velocity prediction ([`Odometry::coast`]) and is counted in
//! `pose_coasted`.

use super::artifacts::SampleImages;
use crate::config::SensorConfig;
use crate::data::{masked_range, reproject, target_points};
use crate::error::Result;
use crate::odometry::{pose_error_xy, Odometry, OdometryConfig, Pose};

/// One window's pose errors, per future step.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WindowPoseErrors {
    /// `L_P` of the model's clouds (absent under `--baseline`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<Vec<f64>>,
    /// `L_P` of copy-last.
    pub copy_last: Vec<f64>,
    /// Branch A against the dataset's poses: squared 3D translation error per step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odometry_sq: Option<Vec<f64>>,
    /// Scans of this window that could not be registered.
    #[serde(default)]
    pub coasted: usize,
}

/// The pose-error keys of `eval --json` (and of the stats file).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PoseSummary {
    /// Mean `L_P` per step (m^2): the model's, or copy-last's under `--baseline`.
    pub pose_error: Vec<f64>,
    /// Whose `pose_error` is: `model` or `copy-last`.
    pub pose_error_of: &'static str,
    /// Mean of `pose_error` over the steps.
    pub pose_error_mean: f64,
    /// Mean `L_P` of copy-last per step.
    pub pose_error_copy_last: Vec<f64>,
    /// Mean of `pose_error_copy_last`.
    pub pose_error_copy_last_mean: f64,
    /// Branch A against the dataset's poses, RMSE over windows and steps (metres);
    /// `null` when the data has no poses.
    pub odometry_ape_m: Option<f64>,
    /// Scans that could not be registered and kept the constant-velocity guess.
    pub pose_coasted: usize,
}

/// Pools windows' errors, each window weighing the same (give them in pooled order:
/// the sums are taken in that order, so shards merged give one run's bits); `None` when
/// none has pose errors.
pub fn summarize_pose(windows: &[&WindowPoseErrors]) -> Option<PoseSummary> {
    let first = windows.first()?;
    let steps = first.copy_last.len();
    let mean_by_step = |get: &dyn Fn(&WindowPoseErrors) -> Option<&Vec<f64>>| -> Option<Vec<f64>> {
        let rows: Option<Vec<&Vec<f64>>> = windows.iter().map(|w| get(w)).collect();
        let rows = rows?;
        Some(
            (0..steps)
                .map(|k| {
                    rows.iter()
                        .map(|r| r.get(k).copied().unwrap_or(f64::NAN))
                        .sum::<f64>()
                        / rows.len() as f64
                })
                .collect(),
        )
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let copy = mean_by_step(&|w| Some(&w.copy_last))?;
    let model = mean_by_step(&|w| w.model.as_ref());
    let ape = mean_by_step(&|w| w.odometry_sq.as_ref()).map(|v| mean(&v).sqrt());
    let pose_error_of = if model.is_some() {
        "model"
    } else {
        "copy-last"
    };
    let pose_error = model.unwrap_or_else(|| copy.clone());
    Some(PoseSummary {
        pose_error_of,
        pose_error_mean: mean(&pose_error),
        pose_error,
        pose_error_copy_last_mean: mean(&copy),
        pose_error_copy_last: copy,
        odometry_ape_m: ape,
        pose_coasted: windows.iter().map(|w| w.coasted).sum(),
    })
}

/// The clouds of one window, as `eval` reads them.
pub struct WindowClouds<'a> {
    /// The M past true clouds, oldest first.
    pub past: &'a [Vec<[f32; 3]>],
    /// The N true future clouds.
    pub future: &'a [Vec<[f32; 3]>],
    /// The N predicted clouds (`None` under `--baseline`: copy-last alone).
    pub predicted: Option<&'a [Vec<[f32; 3]>]>,
    /// The truth's poses of the window's last past frame and of its N future frames.
    pub truth: Option<(Pose, &'a [Pose])>,
}

/// The true clouds of `[4, H, W]` frames (range, x, y, z), concatenated.
pub fn frame_clouds(
    frames: &[f32],
    count: usize,
    height: usize,
    width: usize,
) -> Vec<Vec<[f32; 3]>> {
    let hw = 4 * height * width;
    (0..count)
        .map(|k| {
            target_points(
                frames.get(k * hw..(k + 1) * hw).unwrap_or(&[]),
                height,
                width,
            )
        })
        .collect()
}

/// Registers `cloud` or, when that fails, coasts; returns the pose and whether it coasted.
fn step(odo: &mut Odometry, cloud: &[[f32; 3]]) -> (Pose, bool) {
    match odo.register(cloud) {
        Ok(p) => (p, false),
        Err(_) => (odo.coast(), true),
    }
}

/// Each branch's poses of one window, `T_t^-1 T_tau` per future step.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowTrajectories {
    /// Branch A: the true future clouds.
    pub truth: Vec<Pose>,
    /// Branch B: the predicted clouds (`None` under `--baseline`).
    pub predicted: Option<Vec<Pose>>,
    /// Branch C: copy-last.
    pub copy_last: Vec<Pose>,
    /// Scans that could not be registered (kept the constant-velocity guess).
    pub coasted: usize,
}

/// Runs the odometry part of the protocol (module doc) over one window.
pub fn window_trajectories(cfg: &OdometryConfig, w: &WindowClouds) -> Result<WindowTrajectories> {
    let mut coasted = 0;
    let mut odo = Odometry::new(OdometryConfig {
        strict: false,
        ..*cfg
    })?;
    for c in w.past {
        coasted += step(&mut odo, c).1 as usize;
    }
    let t_inv = odo.pose().inverse();
    let mut branch = |clouds: &mut dyn Iterator<Item = &[[f32; 3]]>| -> Vec<Pose> {
        let mut b = odo.clone();
        clouds
            .map(|c| {
                let (p, c) = step(&mut b, c);
                coasted += c as usize;
                t_inv.compose(&p)
            })
            .collect()
    };
    let truth = branch(&mut w.future.iter().map(|c| c.as_slice()));
    let last = w.past.last().map(|c| c.as_slice()).unwrap_or(&[]);
    let copy_last = branch(&mut std::iter::repeat_n(last, w.future.len()));
    let predicted = w
        .predicted
        .map(|p| branch(&mut p.iter().map(|c| c.as_slice())));
    Ok(WindowTrajectories {
        truth,
        predicted,
        copy_last,
        coasted,
    })
}

/// Runs the protocol (module doc) over one window.
pub fn window_pose_errors(cfg: &OdometryConfig, w: &WindowClouds) -> Result<WindowPoseErrors> {
    Ok(pose_errors_of(&window_trajectories(cfg, w)?, w.truth))
}

/// The errors of a window's trajectories (`truth`: the data's poses, as in
/// [`WindowClouds::truth`]).
pub fn pose_errors_of(t: &WindowTrajectories, truth: Option<(Pose, &[Pose])>) -> WindowPoseErrors {
    let a = &t.truth;
    let lp = |est: &[Pose]| -> Vec<f64> {
        est.iter()
            .zip(a)
            .map(|(e, t)| pose_error_xy(e, t))
            .collect()
    };
    let odometry_sq = truth.map(|(g_t, g)| {
        let inv = g_t.inverse();
        a.iter()
            .zip(g)
            .map(|(p, gt)| {
                let r = inv.compose(gt);
                (0..3).map(|i| (p.t[i] - r.t[i]).powi(2)).sum()
            })
            .collect()
    });
    WindowPoseErrors {
        model: t.predicted.as_deref().map(lp),
        copy_last: lp(&t.copy_last),
        odometry_sq,
        coasted: t.coasted,
    }
}

/// [`window_pose_errors`] of one window given as images: `past` the M past frames
/// `[M, 4, H, W]`, `images` the truth and the prediction; `baseline`: copy-last alone.
#[allow(clippy::too_many_arguments)]
pub fn image_pose_errors(
    oc: &OdometryConfig,
    past: &[f32],
    m: usize,
    images: &SampleImages,
    baseline: bool,
    cfg: &SensorConfig,
    truth: Option<(Pose, &[Pose])>,
    picture: Option<&std::path::Path>,
) -> Result<WindowPoseErrors> {
    let (h, w, n) = (images.height, images.width, images.steps);
    let hw = h * w;
    let past_clouds = frame_clouds(past, m, h, w);
    let future_clouds = frame_clouds(images.future, n, h, w);
    let predicted: Option<Vec<Vec<[f32; 3]>>> = (!baseline).then(|| {
        (0..n)
            .map(|k| {
                let r = images.rv.get(k * hw..(k + 1) * hw).unwrap_or(&[]);
                let ml = images.mask_logits.get(k * hw..(k + 1) * hw).unwrap_or(&[]);
                reproject(&masked_range(r, ml, cfg.mask_threshold), h, w, cfg)
            })
            .collect()
    });
    let w = WindowClouds {
        past: &past_clouds,
        future: &future_clouds,
        predicted: predicted.as_deref(),
        truth,
    };
    let t = window_trajectories(oc, &w)?;
    if let Some(path) = picture {
        write_window_png(path, &w, &t)?;
    }
    Ok(pose_errors_of(&t, truth))
}

/// The window's bird's-eye picture: true and predicted clouds at t+1 and t+N (frame of
/// t+1 and t+N each moved into the frame of t by branch A's poses) and both estimated
/// trajectories (from t, branch A on the truth, branch B on the prediction).
#[cfg(feature = "images")]
fn write_window_png(
    path: &std::path::Path,
    w: &WindowClouds,
    t: &WindowTrajectories,
) -> Result<()> {
    use crate::viz::{write_birds_eye_png, Layer, Track};
    let n = w.future.len();
    let moved = |c: &[[f32; 3]], p: &Pose| -> Vec<[f32; 3]> {
        c.iter()
            .map(|q| {
                let r = p.apply([q[0] as f64, q[1] as f64, q[2] as f64]);
                [r[0] as f32, r[1] as f32, r[2] as f32]
            })
            .collect()
    };
    let (Some(first), Some(last)) = (t.truth.first(), t.truth.last()) else {
        return Ok(());
    };
    let empty = Vec::new();
    let pred = w.predicted.unwrap_or(&[]);
    let layers_pts = [
        moved(w.future.first().unwrap_or(&empty), first),
        moved(pred.first().unwrap_or(&empty), first),
        moved(w.future.last().unwrap_or(&empty), last),
        moved(pred.last().unwrap_or(&empty), last),
    ];
    let labels = [
        "truth t+1".to_string(),
        "prediction t+1".to_string(),
        format!("truth t+{n}"),
        format!("prediction t+{n}"),
    ];
    let colors = [[120, 120, 120], [230, 120, 40], [30, 30, 30], [200, 30, 30]];
    let layers: Vec<Layer> = (0..4)
        .map(|i| Layer {
            points: &layers_pts[i],
            color: colors[i],
            label: &labels[i],
        })
        .collect();
    let xy = |p: &[Pose]| -> Vec<[f64; 2]> {
        std::iter::once([0.0, 0.0])
            .chain(p.iter().map(|x| [x.t[0], x.t[1]]))
            .collect()
    };
    let a = xy(&t.truth);
    let b = xy(t.predicted.as_deref().unwrap_or(&[]));
    let mut tracks = vec![Track {
        xy: &a,
        color: [20, 90, 220],
        label: "odometry on the truth",
    }];
    if t.predicted.is_some() {
        tracks.push(Track {
            xy: &b,
            color: [220, 40, 160],
            label: "odometry on the prediction",
        });
    }
    write_birds_eye_png(
        path,
        "clouds at t+1 and t+N in the frame of t, with both odometry tracks",
        &layers,
        &tracks,
    )
}

#[cfg(not(feature = "images"))]
fn write_window_png(_: &std::path::Path, _: &WindowClouds, _: &WindowTrajectories) -> Result<()> {
    Ok(())
}
