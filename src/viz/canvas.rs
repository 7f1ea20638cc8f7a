//! An RGB raster with the few primitives the pictures need (rectangles, lines, markers,
//! text) and its atomic PNG write. Drawing outside the raster is clipped, never an error.

use std::path::Path;

use super::font;
use crate::data::atomic_write_with;
use crate::error::{Error, Result};

/// Colours shared by every picture.
pub const WHITE: [u8; 3] = [255, 255, 255];
/// Text and axes.
pub const INK: [u8; 3] = [20, 20, 20];
/// Grid lines and frames.
pub const GREY: [u8; 3] = [190, 190, 190];

/// An RGB image, row-major, `(0, 0)` the top-left pixel.
#[derive(Clone, Debug)]
pub struct Canvas {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Pixels, `height * width`.
    pub px: Vec<[u8; 3]>,
    /// When set, only pixels in `[x0, x1) x [y0, y1)` are drawn.
    pub clip: Option<[i64; 4]>,
}

impl Canvas {
    /// A `width` x `height` canvas filled with `bg`.
    pub fn new(width: usize, height: usize, bg: [u8; 3]) -> Self {
        Self {
            width,
            height,
            px: vec![bg; width * height],
            clip: None,
        }
    }

    /// Sets one pixel (clipped).
    pub fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if let Some([x0, y0, x1, y1]) = self.clip {
            if x < x0 || y < y0 || x >= x1 || y >= y1 {
                return;
            }
        }
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            self.px[y as usize * self.width + x as usize] = c;
        }
    }

    /// The pixel at `(x, y)`.
    #[cfg(test)]
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        self.px[y * self.width + x]
    }

    /// Fills `w` x `h` pixels from `(x, y)`.
    pub fn fill_rect(&mut self, x: i64, y: i64, w: usize, h: usize, c: [u8; 3]) {
        for yy in y..y + h as i64 {
            for xx in x..x + w as i64 {
                self.set(xx, yy, c);
            }
        }
    }

    /// A one-pixel rectangle outline.
    pub fn frame_rect(&mut self, x: i64, y: i64, w: usize, h: usize, c: [u8; 3]) {
        let (w, h) = (w as i64, h as i64);
        self.line((x, y), (x + w - 1, y), 1, c);
        self.line((x, y + h - 1), (x + w - 1, y + h - 1), 1, c);
        self.line((x, y), (x, y + h - 1), 1, c);
        self.line((x + w - 1, y), (x + w - 1, y + h - 1), 1, c);
    }

    /// A straight line `thick` pixels wide (Bresenham, square pen).
    pub fn line(&mut self, a: (i64, i64), b: (i64, i64), thick: usize, c: [u8; 3]) {
        let (mut x, mut y) = a;
        let (dx, dy) = ((b.0 - x).abs(), -(b.1 - y).abs());
        let (sx, sy) = (if x < b.0 { 1 } else { -1 }, if y < b.1 { 1 } else { -1 });
        let mut err = dx + dy;
        let half = (thick.max(1) as i64 - 1) / 2;
        // A line across a huge canvas (a far-away vertex) is bounded by its length.
        for _ in 0..=(dx - dy).min(1 << 16) {
            self.fill_rect(x - half, y - half, thick.max(1), thick.max(1), c);
            if (x, y) == b {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// `text` with its top-left corner at `(x, y)`.
    pub fn text(&mut self, text: &str, x: i64, y: i64, scale: usize, c: [u8; 3]) {
        font::rasterize(text, x, y, scale, |px, py| self.set(px, py, c));
    }

    /// Writes the canvas as an 8-bit RGB PNG, atomically.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        if self.width == 0 || self.height == 0 || self.width > u32::MAX as usize {
            return Err(Error::Shape(format!(
                "{}: cannot write a {} x {} picture",
                path.display(),
                self.width,
                self.height
            )));
        }
        let data: Vec<u8> = self.px.iter().flatten().copied().collect();
        atomic_write_with(path, |w| {
            let mut enc = png::Encoder::new(w, self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut writer = enc.write_header().map_err(std::io::Error::other)?;
            writer
                .write_image_data(&data)
                .map_err(std::io::Error::other)?;
            writer.finish().map_err(std::io::Error::other)
        })
    }
}

/// A round step (1, 2 or 5 times a power of ten) near `span / target` ticks.
pub fn nice_step(span: f64, target: usize) -> f64 {
    let raw = (span / target.max(1) as f64).max(1e-9);
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let m = if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    };
    m * mag
}

/// A tick label: no decimals for whole steps, else as many as the step needs.
pub fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0".into()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps_and_labels() {
        assert_eq!(nice_step(60.0, 6), 10.0);
        assert_eq!(nice_step(7.0, 5), 1.0);
        assert!((nice_step(0.9, 4) - 0.2).abs() < 1e-12);
        assert_eq!(tick_label(20.0, 10.0), "20");
        assert_eq!(tick_label(-0.0, 10.0), "0");
        assert_eq!(tick_label(0.4, 0.2), "0.4");
    }

    #[test]
    fn lines_clip_and_reach_both_ends() {
        let mut c = Canvas::new(10, 10, WHITE);
        c.line((-5, 2), (20, 2), 1, INK);
        c.line((3, 3), (3, 8), 1, INK);
        assert_eq!(c.get(0, 2), INK);
        assert_eq!(c.get(9, 2), INK);
        assert_eq!(c.get(3, 3), INK);
        assert_eq!(c.get(3, 8), INK);
        assert_eq!(c.get(3, 9), WHITE);
    }
}
