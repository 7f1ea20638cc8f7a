//! PNG pictures of range images: truth, prediction and absolute error, stacked per
//! future step, with perceptual colormaps (`turbo` for range, `inferno` for error;
//! invalid pixels black).

use std::path::Path;

use crate::data::atomic_write_with;
use crate::error::{Error, Result};

/// How range values map to colours.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeScale {
    /// Range drawn at the low end of the colormap (metres).
    pub min_range: f32,
    /// Range drawn at the high end.
    pub max_range: f32,
    /// Absolute error drawn at the high end of the error colormap (metres).
    pub max_error: f32,
    /// Each image row is repeated this many times: a 64 x 2048 image is unreadably
    /// flat at 1:1.
    pub row_repeat: usize,
}

impl RangeScale {
    /// Range `min..max`, errors up to 10 m, rows repeated so the image is at least
    /// 1/8 as tall as wide.
    pub fn new(min_range: f32, max_range: f32, height: usize, width: usize) -> Self {
        Self {
            min_range,
            max_range,
            max_error: 10.0,
            row_repeat: (width / (8 * height.max(1))).max(1),
        }
    }
}

/// An RGB image being assembled.
struct Canvas {
    width: usize,
    rows: Vec<[u8; 3]>,
}

fn color(map: colorous::Gradient, t: f32) -> [u8; 3] {
    let c = map.eval_continuous(t.clamp(0.0, 1.0) as f64);
    [c.r, c.g, c.b]
}

impl Canvas {
    fn push_image(
        &mut self,
        values: &[f32],
        height: usize,
        repeat: usize,
        pix: impl Fn(f32) -> [u8; 3],
    ) {
        for h in 0..height {
            let row: Vec<[u8; 3]> = values[h * self.width..(h + 1) * self.width]
                .iter()
                .map(|&v| pix(v))
                .collect();
            for _ in 0..repeat {
                self.rows.extend_from_slice(&row);
            }
        }
    }

    fn push_gap(&mut self, rows: usize) {
        self.rows
            .extend(std::iter::repeat_n([255u8, 255, 255], rows * self.width));
    }
}

/// Writes one PNG with, for each step, three panels: true range, predicted range and
/// `|pred - true|` on pixels valid in both (black elsewhere). `truth` and `prediction`
/// are `[steps, H, W]`, `-1` (or any value `<= 0`) marking an empty pixel. Written
/// atomically.
pub fn write_range_comparison_png(
    path: &Path,
    truth: &[f32],
    prediction: &[f32],
    steps: usize,
    height: usize,
    width: usize,
    scale: &RangeScale,
) -> Result<()> {
    let n = steps * height * width;
    if truth.len() != n || prediction.len() != n {
        return Err(Error::Shape(format!(
            "{}: truth has {} and prediction {} values, expected {n} for [{steps}, {height}, {width}]",
            path.display(),
            truth.len(),
            prediction.len()
        )));
    }
    if n == 0 {
        return Err(Error::Shape(format!("{}: empty image", path.display())));
    }
    let span = (scale.max_range - scale.min_range).max(1e-6);
    let range_px = |v: f32| {
        if v > 0.0 && v.is_finite() {
            color(colorous::TURBO, (v - scale.min_range) / span)
        } else {
            [0, 0, 0]
        }
    };
    let err_px = |v: f32| {
        if v >= 0.0 && v.is_finite() {
            color(colorous::INFERNO, v / scale.max_error.max(1e-6))
        } else {
            [0, 0, 0]
        }
    };
    let mut c = Canvas {
        width,
        rows: Vec::new(),
    };
    let hw = height * width;
    let rep = scale.row_repeat.max(1);
    for s in 0..steps {
        let t = &truth[s * hw..(s + 1) * hw];
        let p = &prediction[s * hw..(s + 1) * hw];
        let err: Vec<f32> = t
            .iter()
            .zip(p)
            .map(|(&a, &b)| {
                if a > 0.0 && b > 0.0 {
                    (a - b).abs()
                } else {
                    -1.0
                }
            })
            .collect();
        if s > 0 {
            c.push_gap(2 * rep);
        }
        c.push_image(t, height, rep, range_px);
        c.push_gap(1);
        c.push_image(p, height, rep, range_px);
        c.push_gap(1);
        c.push_image(&err, height, rep, err_px);
    }
    let rows = c.rows.len() / width;
    let data: Vec<u8> = c.rows.iter().flatten().copied().collect();
    atomic_write_with(path, |w| {
        let mut enc = png::Encoder::new(w, width as u32, rows as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(&data)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    })
}
