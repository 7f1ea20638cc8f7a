//! PNG pictures, each labelled so a reader can tell what it shows: range images (truth,
//! prediction and absolute error stacked per future step, with perceptual colormaps,
//! `turbo` for range and `inferno` for error, invalid pixels black, and colour bars in
//! metres), bird's-eye views of clouds with trajectories, and trajectory plots with axes
//! in metres. Text comes from a built-in 5x7 bitmap font ([`font`]).

mod canvas;
pub mod font;
mod topview;

use std::path::Path;

use crate::error::{Error, Result};
use canvas::{Canvas, GREY, INK, WHITE};
pub use topview::{write_birds_eye_png, write_trajectory_png, Layer, Track};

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

fn color(map: colorous::Gradient, t: f32) -> [u8; 3] {
    let c = map.eval_continuous(t.clamp(0.0, 1.0) as f64);
    [c.r, c.g, c.b]
}

/// Row labels of a step's three panels, top to bottom.
const PANEL_LABELS: [&str; 3] = ["truth", "prediction", "|error|"];
/// Captions of the range and the error colour bars.
const BAR_CAPTIONS: [&str; 2] = ["range (m)", "|error| (m)"];

/// Where [`write_range_comparison_png`] puts things (pixels), one rule for the writer
/// and its tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RangeLayout {
    /// Font scale.
    pub font: usize,
    /// Left edge of the range images (the label column is left of it).
    pub image_x: usize,
    /// Height of one panel (image rows times the row repeat).
    pub panel_h: usize,
    /// Height of a step's header line ("t+k").
    pub header_h: usize,
    /// Top of the first step's header.
    pub top: usize,
    /// Vertical distance from one step's header to the next.
    pub block_h: usize,
    /// Top of the range colour bar (the error bar follows `bar_pitch` lower).
    pub bar_y: usize,
    /// Height of a colour bar.
    pub bar_h: usize,
    /// From one colour bar's top to the next's.
    pub bar_pitch: usize,
    /// Canvas size.
    pub width: usize,
    /// Canvas size.
    pub height: usize,
}

impl RangeLayout {
    pub(crate) fn new(steps: usize, height: usize, width: usize, rep: usize) -> Self {
        let font = (width / 256).clamp(1, 4);
        let th = font::text_height(font);
        let pad = 2 * font;
        // The widest label of the column: "|error| (m)" (11 characters).
        let image_x = font::text_width(BAR_CAPTIONS[1], font) + 2 * pad;
        let panel_h = height * rep;
        let header_h = th + 2 * pad;
        let top = th + 2 * pad;
        let block_h = header_h + 3 * panel_h + 2;
        let bar_h = 3 * font + 4;
        let bar_pitch = bar_h + th + 3 * pad;
        let bar_y = top + steps * block_h + 2 * pad;
        Self {
            font,
            image_x,
            panel_h,
            header_h,
            top,
            block_h,
            bar_y,
            bar_h,
            bar_pitch,
            width: image_x + width + 2 * pad,
            height: bar_y + 2 * bar_pitch + th + pad,
        }
    }

    /// Top of panel `p` (0 truth, 1 prediction, 2 error) of step `s`.
    pub(crate) fn panel_y(&self, s: usize, p: usize) -> usize {
        self.top + s * self.block_h + self.header_h + p * (self.panel_h + 1)
    }
}

/// Draws a horizontal colour bar of `map` over `lo..hi`, `w` wide at height `y`, with
/// ticks in metres below it and `caption` in the label column.
#[allow(clippy::too_many_arguments)]
fn colour_bar(
    c: &mut Canvas,
    l: &RangeLayout,
    y: usize,
    w: usize,
    caption: &str,
    lo: f32,
    hi: f32,
    map: colorous::Gradient,
) {
    let (x, f) = (l.image_x as i64, l.font);
    let span = (hi - lo).max(1e-6);
    for i in 0..w {
        let t = i as f32 / (w.max(2) - 1) as f32;
        c.fill_rect(x + i as i64, y as i64, 1, l.bar_h, color(map, t));
    }
    c.frame_rect(x - 1, y as i64 - 1, w + 2, l.bar_h + 2, INK);
    let ty = (y + l.bar_h / 2) as i64 - (font::text_height(f) / 2) as i64;
    c.text(caption, 2 * f as i64, ty, f, INK);
    let step = canvas::nice_step(span as f64, 6);
    let mut v = (lo as f64 / step).ceil() * step;
    while v <= hi as f64 + 1e-9 {
        let px = x + ((v - lo as f64) / span as f64 * (w.max(2) - 1) as f64).round() as i64;
        let tick_y = (y + l.bar_h) as i64;
        c.fill_rect(px, tick_y, 1, f + 2, INK);
        let label = canvas::tick_label(v, step);
        let lw = font::text_width(&label, f) as i64;
        let lx = (px - lw / 2).clamp(x, x + w as i64 - lw);
        c.text(&label, lx, tick_y + f as i64 + 3, f, INK);
        v += step;
    }
}

/// Draws `values` (`rows` x `w`, each row repeated `rep` times) from `(x, y)`.
fn blit(
    c: &mut Canvas,
    x: usize,
    y: usize,
    values: &[f32],
    w: usize,
    rep: usize,
    pix: impl Fn(f32) -> [u8; 3],
) {
    for (r, row) in values.chunks(w).enumerate() {
        for (i, &v) in row.iter().enumerate() {
            c.fill_rect((x + i) as i64, (y + r * rep) as i64, 1, rep, pix(v));
        }
    }
}

/// Writes one PNG with, for each step, three labelled panels (true range, predicted
/// range and `|pred - true|` on pixels valid in both, black elsewhere) under a `t+k`
/// header, and colour bars in metres for range and error below. `truth` and
/// `prediction` are `[steps, H, W]`, `-1` (or any value `<= 0`) marking an empty
/// pixel. Written atomically.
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
    let rep = scale.row_repeat.max(1);
    let l = RangeLayout::new(steps, height, width, rep);
    let f = l.font;
    let th = font::text_height(f);
    let mut c = Canvas::new(l.width, l.height, WHITE);
    c.text(
        &format!("range image {height}x{width}, per future step"),
        2 * f as i64,
        2 * f as i64,
        f,
        INK,
    );
    let hw = height * width;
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
        let hy = l.top + s * l.block_h;
        c.fill_rect(0, hy as i64, l.width, 1, GREY);
        c.text(
            &format!("t+{}", s + 1),
            2 * f as i64,
            (hy + 2 * f) as i64,
            f,
            INK,
        );
        for (k, img) in [t, p, &err[..]].into_iter().enumerate() {
            let y = l.panel_y(s, k);
            if k == 2 {
                blit(&mut c, l.image_x, y, img, width, rep, err_px);
            } else {
                blit(&mut c, l.image_x, y, img, width, rep, range_px);
            }
            let ly = (y + l.panel_h / 2) as i64 - (th / 2) as i64;
            c.text(PANEL_LABELS[k], 2 * f as i64, ly.max(y as i64), f, INK);
        }
    }
    colour_bar(
        &mut c,
        &l,
        l.bar_y,
        width,
        "range (m)",
        scale.min_range,
        scale.max_range,
        colorous::TURBO,
    );
    colour_bar(
        &mut c,
        &l,
        l.bar_y + l.bar_pitch,
        width,
        "|error| (m)",
        0.0,
        scale.max_error,
        colorous::INFERNO,
    );
    c.text(
        "black: no return (error: not valid in both)",
        l.image_x as i64,
        (l.height - th - f) as i64,
        f,
        INK,
    );
    c.write_png(path)
}

#[cfg(test)]
mod tests;
