//! Scan -> range image (the reference preprocessing) and range image -> points (the
//! reference's re-projection), as in ATPPNET_SPEC.md "Range projection and re-projection".

use crate::config::SensorConfig;

/// Arithmetic precision of [`project_with`].
///
/// The reference's KITTI preprocessing computes everything in float32 (its scan is a
/// float32 array and every constant is a Python float, which numpy applies in float32).
/// Its nuScenes preprocessing multiplies the scan by an integer axis-swap matrix first,
/// which upcasts to float64, so nuScenes images come from float64 arithmetic. Matching
/// the precision matters for the pixels whose angle falls within an ulp of a pixel edge.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// float32 throughout (KITTI reference).
    #[default]
    F32,
    /// float64 throughout, stored as float32 (nuScenes reference).
    F64,
}

/// A projected scan: the reference's `range`, `xyz` and `intensity` images.
#[derive(Clone, Debug, PartialEq)]
pub struct RangeImage {
    /// Rows (beams).
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// `[H, W]` range in metres, `-1` where empty.
    pub range: Vec<f32>,
    /// `[H, W, 4]` `(x, y, z, 1)` of the point in each pixel, all four `-1` where empty.
    pub xyz: Vec<f32>,
    /// `[H, W]` intensity, `-1` where empty.
    pub intensity: Vec<f32>,
    /// `[H, W]` index of the winning point in the input scan, `-1` where empty.
    pub index: Vec<i64>,
}

impl RangeImage {
    /// An image with every pixel empty.
    pub fn empty(height: usize, width: usize) -> Self {
        let n = height * width;
        Self {
            height,
            width,
            range: vec![-1.0; n],
            xyz: vec![-1.0; n * 4],
            intensity: vec![-1.0; n],
            index: vec![-1; n],
        }
    }

    /// Number of non-empty pixels.
    pub fn valid_pixels(&self) -> usize {
        self.range.iter().filter(|&&r| r != -1.0).count()
    }

    /// The data loader's 4-channel frame `[4, H, W]`: range, x, y, z (what `past` and
    /// `future` hold per time step).
    pub fn channels(&self) -> Vec<f32> {
        let n = self.height * self.width;
        let mut out = Vec::with_capacity(4 * n);
        out.extend_from_slice(&self.range);
        for c in 0..3 {
            out.extend((0..n).map(|p| self.xyz[4 * p + c]));
        }
        out
    }
}

/// Projects `points` (`x, y, z, intensity`) into a range image with the reference's
/// float32 arithmetic; see [`project_with`].
pub fn project(points: &[[f32; 4]], cfg: &SensorConfig) -> RangeImage {
    project_with(points, cfg, Precision::F32)
}

/// Projects `points` into a `cfg.height x cfg.width` range image exactly like the
/// reference preprocessing: points with depth `<= 0`, `>= MAX_RANGE` or a non-finite
/// coordinate are dropped; `yaw = -atan2(y, x)`, `pitch = asin(z / depth)`,
/// `u = floor(0.5 (yaw/pi + 1) W)`, `v = floor((1 - (pitch + |fov_down|)/fov) H)`, both
/// clamped into the image; the nearest point wins each pixel (among exactly equal
/// depths the later point in the input wins, which is what a stable decreasing-depth
/// write order gives). An empty scan gives an all-empty image.
pub fn project_with(points: &[[f32; 4]], cfg: &SensorConfig, precision: Precision) -> RangeImage {
    let (h, w) = (cfg.height, cfg.width);
    let mut img = RangeImage::empty(h, w);
    if h == 0 || w == 0 {
        return img;
    }
    // Python evaluates these in float64 from the YAML values.
    let fov_up = cfg.fov_up as f64 / 180.0 * std::f64::consts::PI;
    let fov_down = cfg.fov_down as f64 / 180.0 * std::f64::consts::PI;
    let fov = fov_down.abs() + fov_up.abs();
    let max_range = cfg.max_range as f64;
    let mut best = vec![f64::INFINITY; h * w];
    for (i, p) in points.iter().enumerate() {
        let (x, y, z) = (p[0], p[1], p[2]);
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            continue;
        }
        let (depth, u, v) = match precision {
            Precision::F32 => {
                let depth = (x * x + y * y + z * z).sqrt();
                if !(depth > 0.0 && (depth as f64) < max_range) {
                    continue;
                }
                let yaw = -y.atan2(x);
                let pitch = (z / depth).asin();
                let pi = std::f32::consts::PI;
                let u = 0.5f32 * (yaw / pi + 1.0) * w as f32;
                let v = (1.0f32 - (pitch + fov_down.abs() as f32) / fov as f32) * h as f32;
                (depth as f64, u.floor() as f64, v.floor() as f64)
            }
            Precision::F64 => {
                let (x, y, z) = (x as f64, y as f64, z as f64);
                let depth = (x * x + y * y + z * z).sqrt();
                if !(depth > 0.0 && depth < max_range) {
                    continue;
                }
                let yaw = -y.atan2(x);
                let pitch = (z / depth).asin();
                let u = 0.5 * (yaw / std::f64::consts::PI + 1.0) * w as f64;
                let v = (1.0 - (pitch + fov_down.abs()) / fov) * h as f64;
                (depth, u.floor(), v.floor())
            }
        };
        let u = u.clamp(0.0, (w - 1) as f64) as usize;
        let v = v.clamp(0.0, (h - 1) as f64) as usize;
        let pix = v * w + u;
        // `<=`: a later point of equal depth overwrites, as in a stable sort by
        // decreasing depth written in order.
        if depth <= best[pix] {
            best[pix] = depth;
            img.index[pix] = i as i64;
        }
    }
    for (pix, &depth) in best.iter().enumerate() {
        let idx = img.index[pix];
        if idx < 0 {
            continue;
        }
        let p = points[idx as usize];
        img.range[pix] = depth as f32;
        img.xyz[4 * pix..4 * pix + 4].copy_from_slice(&[p[0], p[1], p[2], 1.0]);
        img.intensity[pix] = p[3];
    }
    img
}

/// The predicted range with pixels whose mask probability is below `threshold` set to
/// `-1` (the reference's `get_masked_range_view`). The probability is computed like
/// torch in float32, `1 / (1 + exp(-x))`, so logits within ~6e-8 below 0 still count as
/// points at threshold 0.5, as they do in the reference.
pub fn masked_range(rv: &[f32], mask_logits: &[f32], threshold: f32) -> Vec<f32> {
    rv.iter()
        .zip(mask_logits)
        .map(|(&r, &m)| {
            let p = 1.0f32 / (1.0f32 + (-m).exp());
            if p < threshold {
                -1.0
            } else {
                r
            }
        })
        .collect()
}

/// Re-projects an `[H, W]` range image into points: pixel `(h, w)` has
/// `yaw = pi (1 - 2w/W)`, `pitch = (1 - h/H) fov - |fov_down|` (pixel corners), and
/// `(x, y, z) = r (cos(pitch) cos(yaw), cos(pitch) sin(yaw), sin(pitch))`. Only pixels
/// with `r > 0` (finite) give points, in row-major pixel order. Float32 like the reference.
pub fn reproject(range: &[f32], height: usize, width: usize, cfg: &SensorConfig) -> Vec<[f32; 3]> {
    let fov_up = cfg.fov_up as f64 / 180.0 * std::f64::consts::PI;
    let fov_down = cfg.fov_down as f64 / 180.0 * std::f64::consts::PI;
    let fov = (fov_down.abs() + fov_up.abs()) as f32;
    let fd = fov_down.abs() as f32;
    let pi = std::f32::consts::PI;
    let mut out = Vec::new();
    for hh in 0..height {
        let pitch = (1.0f32 - hh as f32 / height as f32) * fov - fd;
        let (sp, cp) = (pitch.sin(), pitch.cos());
        for ww in 0..width {
            let Some(&r) = range.get(hh * width + ww) else {
                return out;
            };
            if !(r > 0.0 && r.is_finite()) {
                continue;
            }
            let yaw = pi * (1.0f32 - 2.0f32 * ww as f32 / width as f32);
            out.push([r * cp * yaw.cos(), r * cp * yaw.sin(), r * sp]);
        }
    }
    out
}

/// The predicted cloud of one `[H, W]` step: the pixels whose mask passes `cfg`'s
/// threshold ([`masked_range`]), re-projected ([`reproject`]), as the reference's loss
/// builds its prediction for the Chamfer distance.
pub fn predicted_points(
    rv: &[f32],
    mask_logits: &[f32],
    height: usize,
    width: usize,
    cfg: &SensorConfig,
) -> Vec<[f32; 3]> {
    let masked = masked_range(rv, mask_logits, cfg.mask_threshold);
    reproject(&masked, height, width, cfg)
}

/// The target cloud of one future frame as the reference builds it: the *stored* xyz
/// of pixels whose range is `> 0`. `frame` is `[4, H, W]` (range, x, y, z).
pub fn target_points(frame: &[f32], height: usize, width: usize) -> Vec<[f32; 3]> {
    let n = height * width;
    if frame.len() < 4 * n {
        return Vec::new();
    }
    (0..n)
        .filter(|&p| frame[p] > 0.0)
        .map(|p| [frame[n + p], frame[2 * n + p], frame[3 * n + p]])
        .collect()
}
