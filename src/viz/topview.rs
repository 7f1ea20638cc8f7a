//! Top views in metres: a bird's-eye picture of point clouds with trajectories on it
//! (x forward drawn up, y left drawn left, a scale bar) and a trajectory plot (x right,
//! y up, axes with tick labels). Both keep one scale on both axes and end in a legend.

use std::path::Path;

use super::canvas::{nice_step, tick_label, Canvas, GREY, INK, WHITE};
use super::font;
use crate::error::Result;

/// Points drawn in one colour, named in the legend.
#[derive(Clone, Copy, Debug)]
pub struct Layer<'a> {
    /// Points `[x, y, z]` in metres (z is ignored: a top view).
    pub points: &'a [[f32; 3]],
    /// RGB colour.
    pub color: [u8; 3],
    /// Legend text.
    pub label: &'a str,
}

/// A path drawn as a polyline with markers, named in the legend.
#[derive(Clone, Copy, Debug)]
pub struct Track<'a> {
    /// Positions `[x, y]` in metres, in order.
    pub xy: &'a [[f64; 2]],
    /// RGB colour.
    pub color: [u8; 3],
    /// Legend text.
    pub label: &'a str,
}

/// Font scale of the top views.
const FONT: usize = 2;
/// Side of the square drawing area in pixels.
const AREA: usize = 720;
/// Most markers drawn per track (every k-th pose beyond that).
const MAX_MARKERS: usize = 40;

/// World-to-pixel map of a square area: `u` is the world coordinate drawn rightwards,
/// `v` the one drawn upwards; one scale (metres per pixel) on both.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct View {
    /// Top-left pixel of the area.
    pub x0: f64,
    /// Top-left pixel of the area.
    pub y0: f64,
    /// Side of the area in pixels.
    pub side: f64,
    /// World `(u, v)` at the area's centre.
    pub centre: [f64; 2],
    /// Metres per pixel.
    pub m_per_px: f64,
}

impl View {
    /// The view that fits `uv` (non-finite skipped) with a 5% margin; 10 m across when
    /// there is nothing (or one point) to fit.
    pub(crate) fn fit(
        uv: impl Iterator<Item = [f64; 2]>,
        x0: usize,
        y0: usize,
        side: usize,
    ) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in uv.filter(|p| p[0].is_finite() && p[1].is_finite()) {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let (centre, span) = if lo[0].is_finite() {
            let span = (hi[0] - lo[0]).max(hi[1] - lo[1]) * 1.1;
            (
                [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0],
                span.max(10.0),
            )
        } else {
            ([0.0, 0.0], 10.0)
        };
        Self {
            x0: x0 as f64,
            y0: y0 as f64,
            side: side as f64,
            centre,
            m_per_px: span / side as f64,
        }
    }

    /// Pixel (column, row) of world `(u, v)`.
    pub(crate) fn px(&self, u: f64, v: f64) -> (i64, i64) {
        let h = self.side / 2.0;
        (
            (self.x0 + h + (u - self.centre[0]) / self.m_per_px).floor() as i64,
            (self.y0 + h - (v - self.centre[1]) / self.m_per_px).floor() as i64,
        )
    }

    /// Whether pixel `p` is inside the area.
    fn inside(&self, p: (i64, i64)) -> bool {
        let (x, y) = (p.0 as f64, p.1 as f64);
        x >= self.x0 && y >= self.y0 && x < self.x0 + self.side && y < self.y0 + self.side
    }
}

/// Bird's-eye (u, v) of a LiDAR-frame point: x forward is up, y left is left.
fn bev(x: f64, y: f64) -> [f64; 2] {
    [-y, x]
}

fn marker(c: &mut Canvas, p: (i64, i64), size: usize, col: [u8; 3]) {
    let h = (size / 2) as i64;
    c.fill_rect(p.0 - h, p.1 - h, size, size, col);
}

/// A track's polyline with markers (a larger open square at its start), clipped to the
/// view's area.
fn draw_track(c: &mut Canvas, v: &View, t: &Track<'_>, to_uv: fn(f64, f64) -> [f64; 2]) {
    let pts: Vec<(i64, i64)> =
        t.xy.iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
            .map(|p| {
                let [u, w] = to_uv(p[0], p[1]);
                v.px(u, w)
            })
            .collect();
    let (x0, y0, side) = (v.x0 as i64, v.y0 as i64, v.side as i64);
    c.clip = Some([x0, y0, x0 + side, y0 + side]);
    for w in pts.windows(2) {
        c.line(w[0], w[1], 2, t.color);
    }
    let every = pts.len().div_ceil(MAX_MARKERS).max(1);
    for (i, &p) in pts.iter().enumerate() {
        if i % every == 0 || i + 1 == pts.len() {
            marker(c, p, 5, t.color);
        }
    }
    if let Some(&p0) = pts.first() {
        c.frame_rect(p0.0 - 5, p0.1 - 5, 11, 11, t.color);
    }
    c.clip = None;
}

/// Legend entries below `y`, one per line: a swatch (layers) or a line with a marker
/// (tracks), then the label. Returns the y below the legend.
fn legend(c: &mut Canvas, x: i64, mut y: i64, layers: &[Layer<'_>], tracks: &[Track<'_>]) -> i64 {
    let th = font::text_height(FONT) as i64;
    for l in layers {
        c.fill_rect(x, y, th as usize, th as usize, l.color);
        c.text(
            &format!("{} ({} points)", l.label, l.points.len()),
            x + th + 8,
            y,
            FONT,
            INK,
        );
        y += th + 6;
    }
    for t in tracks {
        c.line((x, y + th / 2), (x + 2 * th, y + th / 2), 2, t.color);
        marker(c, (x + th, y + th / 2), 5, t.color);
        let text = format!("{} ({} poses; open square: start)", t.label, t.xy.len());
        c.text(&text, x + 2 * th + 8, y, FONT, INK);
        y += th + 6;
    }
    y
}

fn legend_height(entries: usize) -> usize {
    entries * (font::text_height(FONT) + 6)
}

/// Writes a bird's-eye PNG: `layers`' points as pixels (later layers on top), `tracks`
/// as polylines with markers, a scale bar in metres, `title` and a legend. The view is
/// from above in the LiDAR frame, x forward drawn up and y left drawn left; it fits all
/// points and poses. Empty layers and tracks are fine (the picture says so). Written
/// atomically.
pub fn write_birds_eye_png(
    path: &Path,
    title: &str,
    layers: &[Layer<'_>],
    tracks: &[Track<'_>],
) -> Result<()> {
    let th = font::text_height(FONT);
    let pad = 12;
    let top = 2 * th + 3 * pad;
    let entries = layers.len() + tracks.len();
    let (w, h) = (
        AREA + 2 * pad,
        top + AREA + pad + legend_height(entries) + th + 2 * pad,
    );
    let mut c = Canvas::new(w, h, WHITE);
    c.text(title, pad as i64, pad as i64, FONT, INK);
    c.text(
        "top view: x forward drawn up, y left drawn left",
        pad as i64,
        (2 * pad + th) as i64,
        FONT,
        GREY,
    );
    let uv = layers
        .iter()
        .flat_map(|l| l.points.iter().map(|p| bev(p[0] as f64, p[1] as f64)))
        .chain(
            tracks
                .iter()
                .flat_map(|t| t.xy.iter().map(|p| bev(p[0], p[1]))),
        );
    let v = View::fit(uv, pad, top, AREA);
    c.frame_rect(pad as i64 - 1, top as i64 - 1, AREA + 2, AREA + 2, GREY);
    for l in layers {
        for p in l
            .points
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
        {
            let [u, w] = bev(p[0] as f64, p[1] as f64);
            let q = v.px(u, w);
            if v.inside(q) {
                c.set(q.0, q.1, l.color);
            }
        }
    }
    for t in tracks {
        draw_track(&mut c, &v, t, bev);
    }
    if layers.iter().all(|l| l.points.is_empty()) && tracks.iter().all(|t| t.xy.is_empty()) {
        let msg = "no points, no poses";
        let x = pad + (AREA - font::text_width(msg, FONT)) / 2;
        c.text(msg, x as i64, (top + AREA / 2) as i64, FONT, INK);
    }
    scale_bar(
        &mut c,
        &v,
        pad as i64 + 10,
        (top + AREA) as i64 - 2 * th as i64,
    );
    legend(
        &mut c,
        pad as i64,
        (top + AREA + pad) as i64,
        layers,
        tracks,
    );
    c.write_png(path)
}

/// A black bar of a round length (about a fifth of the area) with its length in metres
/// above it, its left end at `(x, y)`.
fn scale_bar(c: &mut Canvas, v: &View, x: i64, y: i64) {
    let metres = nice_step(v.side * v.m_per_px, 5);
    let len = (metres / v.m_per_px).round() as usize;
    let th = font::text_height(FONT) as i64;
    c.fill_rect(x, y, len, 4, INK);
    c.fill_rect(x, y - 4, 2, 12, INK);
    c.fill_rect(x + len as i64 - 2, y - 4, 2, 12, INK);
    c.text(
        &format!("{} m", tick_label(metres, metres)),
        x,
        y - th - 8,
        FONT,
        INK,
    );
}

/// Writes a trajectory PNG: `tracks` from above (x right, y up, one scale on both axes)
/// with grid, axes and tick labels in metres, `title` and a legend. Empty tracks are
/// fine (the picture says so). Written atomically.
pub fn write_trajectory_png(path: &Path, title: &str, tracks: &[Track<'_>]) -> Result<()> {
    let th = font::text_height(FONT);
    let pad = 12;
    let left = font::text_width("-00000", FONT) + 2 * pad;
    let top = th + 3 * pad;
    let below = AREA + top;
    let (w, h) = (
        left + AREA + 2 * pad,
        below + 2 * th + 4 * pad + legend_height(tracks.len()) + pad,
    );
    let mut c = Canvas::new(w, h, WHITE);
    c.text(title, pad as i64, pad as i64, FONT, INK);
    let v = View::fit(
        tracks.iter().flat_map(|t| t.xy.iter().copied()),
        left,
        top,
        AREA,
    );
    let span = v.side * v.m_per_px;
    let step = nice_step(span, 6);
    let (x_lo, y_lo) = (v.centre[0] - span / 2.0, v.centre[1] - span / 2.0);
    let first = |lo: f64| (lo / step).ceil() * step;
    let mut t = first(x_lo);
    while t <= x_lo + span {
        let (px, _) = v.px(t, v.centre[1]);
        c.fill_rect(px, top as i64, 1, AREA, GREY);
        c.fill_rect(px, below as i64, 1, 6, INK);
        let label = tick_label(t, step);
        let lw = font::text_width(&label, FONT) as i64;
        c.text(&label, px - lw / 2, (below + 10) as i64, FONT, INK);
        t += step;
    }
    let mut t = first(y_lo);
    while t <= y_lo + span {
        let (_, py) = v.px(v.centre[0], t);
        c.fill_rect(left as i64, py, AREA, 1, GREY);
        c.fill_rect(left as i64 - 6, py, 6, 1, INK);
        let label = tick_label(t, step);
        let lw = font::text_width(&label, FONT) as i64;
        c.text(
            &label,
            left as i64 - 10 - lw,
            py - (th / 2) as i64,
            FONT,
            INK,
        );
        t += step;
    }
    c.frame_rect(left as i64 - 1, top as i64 - 1, AREA + 2, AREA + 2, INK);
    let caption = "x (m)";
    let cx = left + (AREA - font::text_width(caption, FONT)) / 2;
    c.text(caption, cx as i64, (below + th + 2 * pad) as i64, FONT, INK);
    c.text("y (m)", pad as i64, (top - th - 6) as i64, FONT, INK);
    for t in tracks {
        draw_track(&mut c, &v, t, |x, y| [x, y]);
    }
    if tracks.iter().all(|t| t.xy.is_empty()) {
        let msg = "no poses";
        let x = left + (AREA - font::text_width(msg, FONT)) / 2;
        c.text(msg, x as i64, (top + AREA / 2) as i64, FONT, INK);
    }
    legend(
        &mut c,
        left as i64,
        (below + 2 * th + 4 * pad) as i64,
        &[],
        tracks,
    );
    c.write_png(path)
}
