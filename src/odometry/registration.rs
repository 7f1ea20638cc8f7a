//! Point-to-point ICP as KISS-ICP runs it: the frame's registration points, moved by the
//! initial guess, are paired with their closest map point within `max_distance`; one
//! Gauss-Newton step of the robust (Geman-McClure, scale `kernel`) least squares moves
//! them; repeated until the step is below `convergence` (its 6-vector's length) or
//! `max_iterations` ran out. Everything in f64.
//!
//! Threads split the points into fixed chunks; each chunk's linear system is summed on
//! its own and the chunks are added in chunk order, so the result has the same bits
//! whatever the number of threads.
//!
//! [`check_not_planar`] refuses a scan that is a single plane (a flat floor: height,
//! roll and pitch are fixed, x, y and yaw are not; point-to-point ICP would return a
//! pose there, but not a meaningful one). Other degenerate scenes (a featureless
//! tunnel) are not detected.

use std::sync::atomic::{AtomicUsize, Ordering};

use super::se3::{hat, Pose};
use super::voxel_map::VoxelMap;
use crate::error::{Error, Result};

/// Points per chunk of the parallel pass (fixed: the sum order depends on it only).
const CHUNK: usize = 256;

/// A scan whose points lie within this fraction of a voxel (RMS) of one plane is refused
/// as degenerate: 0.085 m at KITTI's 0.85 m voxels, above range noise (~2 cm) and far
/// below any street (a car or a wall in a few % of the points moves the RMS by dm).
pub const PLANAR_FRACTION: f64 = 0.1;

/// How ICP iterates.
#[derive(Clone, Copy, Debug)]
pub struct IcpSettings {
    /// Most Gauss-Newton steps (KISS-ICP: 500).
    pub max_iterations: usize,
    /// Stop when the step's 6-vector is shorter than this (KISS-ICP: 1e-4).
    pub convergence: f64,
    /// Worker threads (at least 1).
    pub threads: usize,
    /// Refuse a registration that does not converge or a degenerate scene (else return
    /// the last iterate, as KISS-ICP does).
    pub strict: bool,
}

/// A converged registration.
#[derive(Clone, Copy, Debug)]
pub struct Alignment {
    /// The frame's pose in the map.
    pub pose: Pose,
    /// Gauss-Newton steps taken.
    pub iterations: usize,
    /// Pairs in the last step.
    pub correspondences: usize,
}

/// 6x6 normal equations (upper triangle used) and right-hand side.
#[derive(Clone, Copy, Default)]
struct System {
    a: [[f64; 6]; 6],
    b: [f64; 6],
    pairs: usize,
}

impl System {
    fn add(&mut self, o: &System) {
        for i in 0..6 {
            for j in i..6 {
                self.a[i][j] += o.a[i][j];
            }
            self.b[i] += o.b[i];
        }
        self.pairs += o.pairs;
    }

    /// Adds `w J^T J` and `w J^T r` for one pair, `J = [I, -hat(s)]`, `r = s - t`.
    #[inline]
    fn accumulate(&mut self, s: [f64; 3], r: [f64; 3], w: f64) {
        let m = hat(s);
        for (k, &rk) in r.iter().enumerate() {
            let mut row = [0.0; 6];
            row[k] = 1.0;
            row[3] = -m[k][0];
            row[4] = -m[k][1];
            row[5] = -m[k][2];
            for i in 0..6 {
                let wi = w * row[i];
                if wi == 0.0 {
                    continue;
                }
                for j in i..6 {
                    self.a[i][j] += wi * row[j];
                }
                self.b[i] += wi * rk;
            }
        }
        self.pairs += 1;
    }
}

/// Runs `f(chunk_index, chunk)` over fixed chunks of `points` on `threads` threads and
/// returns the results in chunk order.
fn par_chunks<T: Send + Default + Clone>(
    points: &[[f64; 3]],
    threads: usize,
    f: &(dyn Fn(&[[f64; 3]]) -> T + Sync),
) -> Vec<T> {
    let chunks: Vec<&[[f64; 3]]> = points.chunks(CHUNK).collect();
    let threads = threads.clamp(1, chunks.len().max(1));
    if threads == 1 {
        return chunks.iter().map(|c| f(c)).collect();
    }
    let next = AtomicUsize::new(0);
    let mut parts: Vec<Vec<(usize, T)>> = Vec::new();
    std::thread::scope(|sc| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                sc.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(c) = chunks.get(i) else { break };
                        mine.push((i, f(c)));
                    }
                    mine
                })
            })
            .collect();
        for h in handles {
            // A worker only panics on a bug; re-raise it on this thread.
            parts.push(h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        }
    });
    let mut out = vec![T::default(); chunks.len()];
    for (i, v) in parts.into_iter().flatten() {
        out[i] = v;
    }
    out
}

/// The linear system of `source` (already moved) against `map`.
fn build_system(
    source: &[[f64; 3]],
    map: &VoxelMap,
    max_distance: f64,
    kernel: f64,
    threads: usize,
) -> System {
    let k2 = kernel * kernel;
    let parts = par_chunks(source, threads, &|chunk| {
        let mut sys = System::default();
        for &s in chunk {
            let Some((t, d)) = map.closest(s) else {
                continue;
            };
            if d >= max_distance {
                continue;
            }
            let r = [s[0] - t[0], s[1] - t[1], s[2] - t[2]];
            let e = kernel + d * d;
            sys.accumulate(s, r, k2 / (e * e));
        }
        sys
    });
    let mut sum = System::default();
    for p in &parts {
        sum.add(p);
    }
    sum
}

/// Solves `A x = b` (symmetric, upper triangle given) by Cholesky; `None` when `A` is
/// not positive definite.
fn solve6(a: &[[f64; 6]; 6], b: &[f64; 6]) -> Option<[f64; 6]> {
    let mut l = [[0.0f64; 6]; 6];
    for j in 0..6 {
        let mut d = a[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        l[j][j] = d.sqrt();
        for i in j + 1..6 {
            let mut v = a[j][i];
            for k in 0..j {
                v -= l[i][k] * l[j][k];
            }
            l[i][j] = v / l[j][j];
        }
    }
    let mut y = [0.0; 6];
    for i in 0..6 {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i][k] * y[k];
        }
        y[i] = v / l[i][i];
    }
    let mut x = [0.0; 6];
    for i in (0..6).rev() {
        let mut v = y[i];
        for k in i + 1..6 {
            v -= l[k][i] * x[k];
        }
        x[i] = v / l[i][i];
    }
    Some(x)
}

/// Aligns `points` (sensor frame) to `map` from `guess`, pairs within `max_distance`,
/// Geman-McClure scale `kernel`. An empty map returns the guess (the first frame).
pub fn align(
    points: &[[f64; 3]],
    map: &VoxelMap,
    guess: &Pose,
    max_distance: f64,
    kernel: f64,
    settings: &IcpSettings,
) -> Result<Alignment> {
    if map.is_empty() {
        return Ok(Alignment {
            pose: *guess,
            iterations: 0,
            correspondences: 0,
        });
    }
    let mut source: Vec<[f64; 3]> = points.iter().map(|&p| guess.apply(p)).collect();
    let mut icp = Pose::IDENTITY;
    for it in 1..=settings.max_iterations {
        let sys = build_system(&source, map, max_distance, kernel, settings.threads);
        if sys.pairs < 6 {
            return Err(Error::Odometry(format!(
                "registration did not converge: {} of {} points are within {max_distance:.2} m of the map",
                sys.pairs,
                points.len()
            )));
        }
        let neg_b = sys.b.map(|v| -v);
        let Some(dx) = solve6(&sys.a, &neg_b) else {
            return Err(Error::Odometry(format!(
                "registration did not converge: the normal equations of {} pairs are singular",
                sys.pairs
            )));
        };
        let step = Pose::exp(&dx);
        for p in source.iter_mut() {
            *p = step.apply(*p);
        }
        icp = step.compose(&icp);
        if dx.iter().map(|v| v * v).sum::<f64>().sqrt() < settings.convergence {
            return Ok(Alignment {
                pose: icp.compose(guess),
                iterations: it,
                correspondences: sys.pairs,
            });
        }
    }
    if !settings.strict {
        return Ok(Alignment {
            pose: icp.compose(guess),
            iterations: settings.max_iterations,
            correspondences: 0,
        });
    }
    Err(Error::Odometry(format!(
        "registration did not converge in {} iterations",
        settings.max_iterations
    )))
}

/// Refuses a scan that is one plane (a flat floor without structure): the RMS distance
/// of `points` to their best-fit plane is below `PLANAR_FRACTION` of a voxel. Point-to-
/// point ICP returns a pose there, but x, y and yaw are unconstrained.
pub fn check_not_planar(points: &[[f64; 3]], voxel: f64) -> Result<()> {
    let n = points.len() as f64;
    if points.len() < 3 {
        return Ok(());
    }
    let mut m = [0.0; 3];
    for p in points {
        for k in 0..3 {
            m[k] += p[k] / n;
        }
    }
    let mut c = [[0.0; 3]; 3];
    for p in points {
        let d = [p[0] - m[0], p[1] - m[1], p[2] - m[2]];
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] += d[i] * d[j] / n;
            }
        }
    }
    let (vals, _) = jacobi(c);
    let rms = vals.iter().fold(f64::MAX, |a, &v| a.min(v)).max(0.0).sqrt();
    let limit = PLANAR_FRACTION * voxel;
    if rms < limit {
        return Err(Error::Odometry(format!(
            "registration did not converge: the scan is one plane ({rms:.3} m RMS off its \
             best-fit plane, under {limit:.3} m): a flat floor without structure leaves x, y \
             and yaw unconstrained"
        )));
    }
    Ok(())
}

/// Cyclic Jacobi eigen-decomposition of a symmetric matrix: eigenvalues and the
/// eigenvectors as columns.
fn jacobi<const N: usize>(mut a: [[f64; N]; N]) -> ([f64; N], [[f64; N]; N]) {
    let mut v = [[0.0; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..50 {
        let off: f64 = (0..N)
            .flat_map(|i| (0..N).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let diag: f64 = (0..N).map(|i| a[i][i] * a[i][i]).sum();
        if off <= 1e-30 * diag.max(f64::MIN_POSITIVE) {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..N {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..N {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut vals = [0.0; N];
    for (i, x) in vals.iter_mut().enumerate() {
        *x = a[i][i];
    }
    (vals, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve_and_eigen() {
        let mut a = [[0.0; 6]; 6];
        for i in 0..6 {
            a[i][i] = (i + 1) as f64;
        }
        a[0][1] = 0.5;
        a[1][0] = 0.5;
        let x = solve6(&a, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        assert!((x[0] * 1.0 + 0.5 * x[1] - 1.0).abs() < 1e-12);
        assert!((0.5 * x[0] + 2.0 * x[1] - 2.0).abs() < 1e-12);
        assert!((x[5] - 1.0).abs() < 1e-12);
        let mut ev = jacobi(a).0;
        ev.sort_by(f64::total_cmp);
        // [[1, .5], [.5, 2]] has eigenvalues 1.5 -/+ sqrt(0.5).
        assert!((ev[0] - (1.5 - 0.5f64.sqrt())).abs() < 1e-12);
        assert!((ev[5] - 6.0).abs() < 1e-12);
    }
}
