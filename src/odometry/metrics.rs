//! Trajectory errors. Both trajectories are taken relative to their own first pose
//! (both start at the first scan) and are not aligned otherwise.
//! - APE: RMSE over poses of the translation difference `|t_est - t_gt|`.
//! - RPE, frame to frame: `E_i = (G_i^-1 G_{i+1})^-1 (P_i^-1 P_{i+1})`, its translation
//!   length (metres) and rotation angle (degrees), as median and mean.
//! - The paper's pose error `L_P = |p_hat - p|^2` of two poses' x, y ([`pose_error_xy`]).

use super::se3::Pose;
use crate::error::{Error, Result};

/// Median and mean of a set of errors.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MedianMean {
    /// Median (mean of the middle two for an even count).
    pub median: f64,
    /// Arithmetic mean.
    pub mean: f64,
}

impl MedianMean {
    /// Of `v` (zeros when it is empty).
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let n = s.len();
        let median = if n % 2 == 1 {
            s[n / 2]
        } else {
            0.5 * (s[n / 2 - 1] + s[n / 2])
        };
        MedianMean {
            median,
            mean: s.iter().sum::<f64>() / n as f64,
        }
    }
}

/// An estimated trajectory's errors against the truth.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrajectoryErrors {
    /// APE: RMSE of the translation difference (metres).
    pub ape_rmse_m: f64,
    /// RPE frame to frame, translation (metres).
    pub rpe_translation_m: MedianMean,
    /// RPE frame to frame, rotation (degrees).
    pub rpe_rotation_deg: MedianMean,
    /// Length of the true path (metres), for APE as a share of it.
    pub distance_m: f64,
}

fn rebase(p: &[Pose]) -> Vec<Pose> {
    let inv = p.first().map(|f| f.inverse()).unwrap_or_default();
    p.iter().map(|x| inv.compose(x)).collect()
}

/// Errors of `est` against `gt` (same length, at least 2 poses: else an error naming
/// both counts).
pub fn trajectory_errors(est: &[Pose], gt: &[Pose]) -> Result<TrajectoryErrors> {
    if est.len() != gt.len() || est.len() < 2 {
        return Err(Error::Input(format!(
            "trajectory errors need two trajectories of the same length >= 2: estimate has {} poses, truth {}",
            est.len(),
            gt.len()
        )));
    }
    let (e, g) = (rebase(est), rebase(gt));
    let sq: f64 = e
        .iter()
        .zip(&g)
        .map(|(a, b)| {
            let d = [a.t[0] - b.t[0], a.t[1] - b.t[1], a.t[2] - b.t[2]];
            d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        })
        .sum();
    let mut rt = Vec::with_capacity(e.len() - 1);
    let mut rr = Vec::with_capacity(e.len() - 1);
    let mut dist = 0.0;
    for i in 0..e.len() - 1 {
        let de = e[i].inverse().compose(&e[i + 1]);
        let dg = g[i].inverse().compose(&g[i + 1]);
        let err = dg.inverse().compose(&de);
        rt.push(err.translation_norm());
        rr.push(err.angle().to_degrees());
        dist += dg.translation_norm();
    }
    Ok(TrajectoryErrors {
        ape_rmse_m: (sq / e.len() as f64).sqrt(),
        rpe_translation_m: MedianMean::of(&rt),
        rpe_rotation_deg: MedianMean::of(&rr),
        distance_m: dist,
    })
}

/// The paper's `L_P`: the squared distance of the x, y of two poses.
pub fn pose_error_xy(estimate: &Pose, truth: &Pose) -> f64 {
    let (dx, dy) = (estimate.t[0] - truth.t[0], estimate.t[1] - truth.t[1]);
    dx * dx + dy * dy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_of_a_scaled_straight_line() {
        // Truth moves 1 m per frame, the estimate 0.9 m: APE grows linearly, RPE is 0.1 m.
        let gt: Vec<Pose> = (0..5)
            .map(|i| Pose::exp(&[i as f64, 0.0, 0.0, 0.0, 0.0, 0.0]))
            .collect();
        let est: Vec<Pose> = (0..5)
            .map(|i| Pose::exp(&[0.9 * i as f64, 0.0, 0.0, 0.0, 0.0, 0.0]))
            .collect();
        let e = trajectory_errors(&est, &gt).unwrap();
        let want = ((0.01 + 0.04 + 0.09 + 0.16) / 5.0f64).sqrt();
        assert!((e.ape_rmse_m - want).abs() < 1e-12);
        assert!((e.rpe_translation_m.median - 0.1).abs() < 1e-12);
        assert!((e.distance_m - 4.0).abs() < 1e-12);
        assert_eq!(e.rpe_rotation_deg.mean, 0.0);
        assert!(trajectory_errors(&est[..4], &gt).is_err());
        assert!((pose_error_xy(&est[2], &gt[2]) - 0.04).abs() < 1e-12);
    }
}
