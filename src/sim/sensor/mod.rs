//! The spinning LiDAR: beam geometry, ray casting and the return model.
//!
//! All rays of a scan start at the sensor origin, and all beams of one column share the
//! same horizontal direction. The caster exploits both: per column it walks a 2D uniform
//! grid once (a DDA from the origin) and intersects each nearby solid's *footprint* with
//! the horizontal ray, giving an interval of horizontal distance `rho`; per beam it only
//! resolves height (`z = rho * tan(elevation)`) against those intervals, in order of
//! distance, stopping at the first surface. Boxes and cylinders need no further
//! arithmetic; spheres and cones get an exact 3D quadratic. The walk stops early behind
//! a ground-standing solid tall enough to stop every beam of the column (a facade).

use std::f64::consts::PI;

use super::scene::{Prim, Shape};
use crate::config::SensorConfig;
use crate::error::{Error, Result};
use crate::formats::SensorPreset;
use crate::rng::{hash3, normal_from_bits, unit_f64};

/// Geometry and return model of a spinning multi-beam LiDAR.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorModel {
    /// Number of beams (range-image rows).
    pub beams: usize,
    /// Firings per revolution (range-image columns).
    pub columns: usize,
    /// Elevation of the top edge of the vertical field of view, degrees.
    pub fov_up_deg: f64,
    /// Elevation of the bottom edge of the vertical field of view, degrees (negative).
    pub fov_down_deg: f64,
    /// Height of the optical centre above the ground, metres.
    pub mount_height: f64,
    /// Revolutions (scans) per second.
    pub rate_hz: f64,
    /// Surfaces farther than this give no return, metres.
    pub max_range: f64,
    /// Surfaces nearer than this give no return (the sensor's blind zone), metres.
    pub min_range: f64,
    /// Standard deviation of the Gaussian range noise, metres.
    pub range_noise: f64,
    /// Probability that a ray which hit something still returns nothing.
    pub dropout: f64,
}

impl SensorModel {
    /// Velodyne HDL-64E as mounted on the KITTI car: 64 beams over +3..-25 deg, 2048
    /// columns, 10 Hz, 1.73 m above the ground, 120 m reach, 2 cm noise
    /// ([`SensorPreset::sim_model`]).
    pub fn kitti() -> Self {
        SensorPreset::Kitti.sim_model()
    }

    /// Velodyne HDL-32E as on the nuScenes car: 32 beams over +10..-30 deg, 1024
    /// columns, 20 Hz, 1.84 m above the ground, 100 m reach ([`SensorPreset::sim_model`]).
    pub fn nuscenes() -> Self {
        SensorPreset::NuScenes.sim_model()
    }

    /// The range-image geometry of `cfg` (rows, columns, field of view) with KITTI's
    /// mounting and return model; this is how a checkpoint's sensor is simulated.
    pub fn from_sensor_config(cfg: &SensorConfig) -> Self {
        Self {
            beams: cfg.height,
            columns: cfg.width,
            fov_up_deg: f64::from(cfg.fov_up),
            fov_down_deg: f64::from(cfg.fov_down),
            ..Self::kitti()
        }
    }

    /// Checks that the model describes a real sensor.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Config(format!("sensor model: {m}")));
        if self.beams == 0 || self.columns == 0 || self.beams > 4096 || self.columns > 1 << 16 {
            return bad(format!("{} beams x {} columns", self.beams, self.columns));
        }
        // Written so that NaN fails every check (a NaN comparison is false).
        let fov_ok = self.fov_up_deg < 90.0
            && self.fov_down_deg > -90.0
            && self.fov_up_deg > self.fov_down_deg;
        if !fov_ok {
            return bad(format!(
                "field of view {}..{} deg",
                self.fov_down_deg, self.fov_up_deg
            ));
        }
        if !(self.mount_height > 0.0 && self.mount_height < 10.0) {
            return bad(format!("mount height {} m", self.mount_height));
        }
        if !(self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return bad(format!("rate {} Hz", self.rate_hz));
        }
        if !(self.max_range > self.min_range && self.min_range >= 0.0 && self.max_range <= 1000.0) {
            return bad(format!("range {}..{} m", self.min_range, self.max_range));
        }
        if !(self.range_noise >= 0.0 && self.range_noise < 1.0) {
            return bad(format!("range noise {} m", self.range_noise));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(format!("dropout {}", self.dropout));
        }
        Ok(())
    }

    /// Elevation of beam `k` (0 = top) in radians: beams sit at the *centres* of the
    /// `beams` equal bins of the field of view, so that the reference projection
    /// (`v = floor((1 - (pitch + |fov_down|) / fov) * H)`) puts beam `k` in row `k`
    /// with half a row of margin for noise.
    pub fn elevation(&self, k: usize) -> f64 {
        let fov = self.fov_up_deg - self.fov_down_deg;
        (self.fov_up_deg - (k as f64 + 0.5) * fov / self.beams as f64).to_radians()
    }

    /// Azimuth `atan2(y, x)` of column `j` in radians, likewise at the centre of the
    /// reference projection's column `j` (`u = floor(0.5 (1 - azimuth/pi) W)`): column 0
    /// looks backwards on the left, the middle column forward, as in KITTI range images.
    pub fn azimuth(&self, j: usize) -> f64 {
        PI * (1.0 - (2.0 * j as f64 + 1.0) / self.columns as f64)
    }
}

impl Default for SensorModel {
    fn default() -> Self {
        Self::kitti()
    }
}

/// Solids in the sensor frame (x forward, y left, z up, origin at the optical centre) and
/// the ground: a height field `terrain` when set, else the optional plane `z = ground_z`.
#[derive(Clone, Debug, Default)]
pub struct LocalScene {
    /// The solids.
    pub prims: Vec<Prim>,
    /// Height of the flat ground in the sensor frame (`-mount_height`), or `None`.
    pub ground_z: Option<f64>,
    /// A ground that is not a plane (the realistic model); it replaces `ground_z`.
    pub terrain: Option<LocalTerrain>,
}

/// Ground reflectivity (asphalt).
const GROUND_ALBEDO: f64 = 0.3;
/// Most worker threads one scan uses.
const MAX_THREADS: usize = 64;
/// Cell size of the per-scan 2D grid, metres.
const CELL: f64 = 2.0;

/// The per-scan acceleration grid: a square of cells centred on the sensor, each listing
/// the solids whose footprint bounds overlap it (CSR layout).
struct Grid {
    n: usize,
    origin: f64,
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    fn build(prims: &[Prim], reach: f64) -> Self {
        // An odd cell count centres the sensor inside a cell, so the walk never starts
        // on a cell boundary.
        let n = (2.0 * reach / CELL).ceil() as usize | 1;
        let origin = -(n as f64) * CELL / 2.0;
        let cell_range = |b: [f64; 4]| -> Option<[usize; 4]> {
            let lo = |v: f64| ((v - origin) / CELL).floor();
            let (x0, y0, x1, y1) = (lo(b[0]), lo(b[1]), lo(b[2]), lo(b[3]));
            let top = (n - 1) as f64;
            if x1 < 0.0 || y1 < 0.0 || x0 > top || y0 > top {
                return None;
            }
            Some([
                x0.clamp(0.0, top) as usize,
                y0.clamp(0.0, top) as usize,
                x1.clamp(0.0, top) as usize,
                y1.clamp(0.0, top) as usize,
            ])
        };
        let mut count = vec![0u32; n * n + 1];
        let ranges: Vec<Option<[usize; 4]>> = prims
            .iter()
            .map(|p| cell_range(p.shape.bounds_xy()))
            .collect();
        for r in ranges.iter().flatten() {
            for cy in r[1]..=r[3] {
                for cx in r[0]..=r[2] {
                    count[cy * n + cx + 1] += 1;
                }
            }
        }
        for i in 1..count.len() {
            count[i] += count[i - 1];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; count[n * n] as usize];
        for (i, r) in ranges.iter().enumerate() {
            let Some(r) = r else { continue };
            for cy in r[1]..=r[3] {
                for cx in r[0]..=r[2] {
                    let c = cy * n + cx;
                    items[fill[c] as usize] = i as u32;
                    fill[c] += 1;
                }
            }
        }
        Self {
            n,
            origin,
            start: count,
            items,
        }
    }

    fn cell(&self, cx: usize, cy: usize) -> &[u32] {
        let c = cy * self.n + cx;
        &self.items[self.start[c] as usize..self.start[c + 1] as usize]
    }
}

/// A solid that the horizontal ray of one column crosses, with its `rho` interval.
#[derive(Clone, Copy)]
struct Candidate {
    rho_in: f64,
    rho_out: f64,
    prim: u32,
    /// Outward horizontal normal where the ray enters a box's side.
    side: [f64; 2],
}

/// Per-beam constants.
#[derive(Clone, Copy)]
struct Beam {
    tan: f64,
    cos: f64,
    sin: f64,
}

/// Horizontal interval where the ray `rho * (ux, uy)` crosses a circle.
fn circle_interval(c: [f64; 2], r: f64, ux: f64, uy: f64) -> Option<(f64, f64)> {
    let b = c[0] * ux + c[1] * uy;
    // Distance of the centre from the ray's line, squared.
    let perp = c[0] * uy - c[1] * ux;
    let disc = r * r - perp * perp;
    if disc < 0.0 {
        return None;
    }
    let h = disc.sqrt();
    Some((b - h, b + h))
}

/// The footprint interval of `shape` along the horizontal direction `(ux, uy)`.
fn footprint(shape: &Shape, ux: f64, uy: f64) -> Option<(f64, f64, [f64; 2])> {
    match *shape {
        Shape::Box {
            center, yaw, half, ..
        } => {
            let (s, c) = yaw.sin_cos();
            // Ray origin and direction in the box frame.
            let o = [
                -(center[0] * c + center[1] * s),
                center[0] * s - center[1] * c,
            ];
            let d = [ux * c + uy * s, -ux * s + uy * c];
            let mut t_in = f64::NEG_INFINITY;
            let mut t_out = f64::INFINITY;
            let mut side = [0.0, 0.0];
            for a in 0..2 {
                if d[a].abs() < 1e-12 {
                    if o[a].abs() > half[a] {
                        return None;
                    }
                    continue;
                }
                let t1 = (-half[a] - o[a]) / d[a];
                let t2 = (half[a] - o[a]) / d[a];
                let (lo, hi) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
                if lo > t_in {
                    t_in = lo;
                    // The entered face's outward normal opposes the direction.
                    let sgn = -d[a].signum();
                    side = if a == 0 {
                        [sgn * c, sgn * s]
                    } else {
                        [-sgn * s, sgn * c]
                    };
                }
                t_out = t_out.min(hi);
            }
            (t_in <= t_out).then_some((t_in, t_out, side))
        }
        Shape::Cylinder { center, radius, .. } | Shape::Cone { center, radius, .. } => {
            circle_interval(center, radius, ux, uy).map(|(a, b)| (a, b, [0.0, 0.0]))
        }
        Shape::Sphere { center, radius } => {
            circle_interval([center[0], center[1]], radius, ux, uy).map(|(a, b)| (a, b, [0.0, 0.0]))
        }
    }
}

/// Whether a solid stops every beam of a column at or before `rho_in`: it stands on the
/// ground (its bottom at or below `ground(rho_in)`, the lowest the ground can be there)
/// and is taller than the top beam at that distance.
fn blocks_all(
    shape: &Shape,
    rho_in: f64,
    ground: impl Fn(f64) -> Option<f64>,
    top_tan: f64,
) -> bool {
    let (Shape::Box { z, .. } | Shape::Cylinder { z, .. }) = *shape else {
        return false;
    };
    if rho_in < 0.0 || z[1] < rho_in * top_tan {
        return false;
    }
    ground(rho_in).is_some_and(|g| z[0] <= g + 1e-6)
}

/// The first hit of beam `b` on candidate `c`: `(rho, normal)`.
fn hit(shape: &Shape, c: &Candidate, b: &Beam, ux: f64, uy: f64) -> Option<(f64, [f64; 3])> {
    match *shape {
        Shape::Box { z, .. } | Shape::Cylinder { z, .. } => {
            let rho0 = c.rho_in.max(0.0);
            let z_in = b.tan * rho0;
            if z_in >= z[0] && z_in <= z[1] {
                if c.rho_in < 0.0 {
                    // The sensor is inside the solid: ignore it rather than return 0 m.
                    return None;
                }
                let n = match *shape {
                    Shape::Cylinder { center, radius, .. } => [
                        (rho0 * ux - center[0]) / radius,
                        (rho0 * uy - center[1]) / radius,
                        0.0,
                    ],
                    _ => [c.side[0], c.side[1], 0.0],
                };
                return Some((rho0, n));
            }
            if z_in > z[1] && b.tan < 0.0 {
                let rho = z[1] / b.tan;
                return (rho <= c.rho_out).then_some((rho, [0.0, 0.0, 1.0]));
            }
            if z_in < z[0] && b.tan > 0.0 {
                let rho = z[0] / b.tan;
                return (rho <= c.rho_out).then_some((rho, [0.0, 0.0, -1.0]));
            }
            None
        }
        Shape::Sphere { center, radius } => hit_sphere(center, radius, b, ux, uy),
        Shape::Cone { center, radius, z } => hit_cone(center, radius, z, b, ux, uy),
    }
}

/// The first intersection of beam `b` (horizontal direction `(ux, uy)`) with a sphere:
/// `(horizontal distance, outward normal)`.
fn hit_sphere(
    center: [f64; 3],
    radius: f64,
    b: &Beam,
    ux: f64,
    uy: f64,
) -> Option<(f64, [f64; 3])> {
    let d = [b.cos * ux, b.cos * uy, b.sin];
    let bb = d[0] * center[0] + d[1] * center[1] + d[2] * center[2];
    // |C|^2 - (d.C)^2 is the squared distance from the centre to the ray's line.
    let cc = center[0] * center[0] + center[1] * center[1] + center[2] * center[2];
    let disc = radius * radius - (cc - bb * bb);
    if disc < 0.0 {
        return None;
    }
    let t = bb - disc.sqrt();
    if t < 0.0 {
        return None;
    }
    let p = [t * d[0], t * d[1], t * d[2]];
    let n = [
        (p[0] - center[0]) / radius,
        (p[1] - center[1]) / radius,
        (p[2] - center[2]) / radius,
    ];
    Some((t * b.cos, n))
}

/// The first intersection of beam `b` with an upright cone (apex up, base at `z[0]`):
/// the lateral surface below the apex or the base disc.
fn hit_cone(
    center: [f64; 2],
    radius: f64,
    z: [f64; 2],
    b: &Beam,
    ux: f64,
    uy: f64,
) -> Option<(f64, [f64; 3])> {
    let h = z[1] - z[0];
    let k = radius / h;
    let k2 = k * k;
    let a = [b.cos * ux, b.cos * uy];
    // |t a - c|^2 = k^2 (z1 - t sin)^2, a quadratic in t.
    let qa = a[0] * a[0] + a[1] * a[1] - k2 * b.sin * b.sin;
    let qb = -2.0 * (a[0] * center[0] + a[1] * center[1] - k2 * z[1] * b.sin);
    let qc = center[0] * center[0] + center[1] * center[1] - k2 * z[1] * z[1];
    let mut best: Option<(f64, [f64; 3])> = None;
    let mut consider = |t: f64, n: [f64; 3]| {
        if t > 0.0 && best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, n));
        }
    };
    let side_normal = |t: f64| {
        let (px, py) = (t * a[0] - center[0], t * a[1] - center[1]);
        let q = (px * px + py * py).sqrt().max(1e-12);
        let n = [px / q, py / q, k];
        let l = (1.0 + k2).sqrt();
        [n[0] / l, n[1] / l, n[2] / l]
    };
    let mut roots = [f64::NAN; 2];
    if qa.abs() > 1e-12 {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            roots = [(-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)];
        }
    } else if qb.abs() > 1e-12 {
        roots[0] = -qc / qb;
    }
    for t in roots {
        if t.is_finite() {
            let zt = t * b.sin;
            // Only the nappe below the apex, above the base.
            if zt >= z[0] && zt <= z[1] {
                consider(t, side_normal(t));
            }
        }
    }
    if b.sin.abs() > 1e-12 {
        let t = z[0] / b.sin;
        let (px, py) = (t * a[0] - center[0], t * a[1] - center[1]);
        if px * px + py * py <= radius * radius {
            consider(t, [0.0, 0.0, -1.0]);
        }
    }
    best.map(|(t, n)| (t * b.cos, n))
}

mod cast;
mod firing;
mod ground;
pub use cast::{cast_scan, cast_scan_with};
pub use firing::{tilt_matrix, Firing};
pub use ground::{LocalTerrain, LocalWave};
