//! The pictures decoded back with the `png` crate: sizes, that the labels and colour bars
//! are there, and that a point at known metres lands on the expected pixel.

use super::canvas::INK;
use super::topview::View;

use super::*;

struct Decoded {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Decoded {
    fn px(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.width + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Count of `c` pixels in `[x0, x1) x [y0, y1)`.
    fn count(&self, x0: usize, x1: usize, y0: usize, y1: usize, c: [u8; 3]) -> usize {
        (y0..y1)
            .flat_map(|y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| self.px(x, y) == c)
            .count()
    }
}

fn decode(path: &Path) -> Decoded {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    Decoded {
        width: info.width as usize,
        height: info.height as usize,
        rgb: buf,
    }
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("atppnet-viz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn range_comparison_has_labels_headers_and_colour_bars() {
    let (steps, h, w) = (2, 4, 512);
    let truth: Vec<f32> = (0..steps * h * w)
        .map(|i| 1.0 + (i % w) as f32 / 10.0)
        .collect();
    let mut pred = truth.clone();
    pred[0] = -1.0;
    let scale = RangeScale::new(0.0, 60.0, h, w);
    let path = tmp("range.png");
    write_range_comparison_png(&path, &truth, &pred, steps, h, w, &scale).unwrap();
    let img = decode(&path);
    let l = RangeLayout::new(steps, h, w, scale.row_repeat);
    assert_eq!((img.width, img.height), (l.width, l.height));
    assert!(img.width >= w + font::text_width("prediction", l.font));
    let th = font::text_height(l.font);
    for s in 0..steps {
        // "t+k" in the header line, each panel's label in the label column.
        let hy = l.top + s * l.block_h;
        assert!(
            img.count(0, l.image_x, hy, hy + l.header_h, INK) > 10,
            "no t+{}",
            s + 1
        );
        for p in 0..3 {
            let y = l.panel_y(s, p);
            let ink = img.count(0, l.image_x, y, y + l.panel_h.max(th), INK);
            assert!(ink > 10, "step {s} panel {p}: no label");
        }
        // The truth panel's first pixel is range 1 m in turbo, the error panel's first
        // pixel black (the prediction has no return there).
        let y = l.panel_y(s, 0);
        assert_eq!(img.px(l.image_x + 1, y), color(colorous::TURBO, 1.1 / 60.0));
        assert_eq!(img.px(l.image_x, l.panel_y(0, 2)), [0, 0, 0]);
    }
    // Colour bars: the colormap's ends at the bar's ends, tick labels below.
    let mid = l.bar_y + l.bar_h / 2;
    assert_eq!(img.px(l.image_x, mid), color(colorous::TURBO, 0.0));
    assert_eq!(img.px(l.image_x + w - 1, mid), color(colorous::TURBO, 1.0));
    let emid = mid + l.bar_pitch;
    assert_eq!(
        img.px(l.image_x + w - 1, emid),
        color(colorous::INFERNO, 1.0)
    );
    let ticks = l.bar_y + l.bar_h;
    assert!(
        img.count(
            l.image_x,
            l.image_x + w,
            ticks,
            ticks + l.bar_pitch - l.bar_h,
            INK
        ) > 50
    );
    assert!(
        img.count(0, l.image_x, l.bar_y, l.bar_y + l.bar_h, INK) > 10,
        "no bar caption"
    );
}

#[test]
fn range_comparison_rejects_bad_shapes_naming_the_path() {
    let path = tmp("bad.png");
    let scale = RangeScale::new(0.0, 60.0, 2, 4);
    let e = write_range_comparison_png(&path, &[1.0; 7], &[1.0; 8], 1, 2, 4, &scale).unwrap_err();
    assert!(e.to_string().contains("bad.png"), "{e}");
    let e = write_range_comparison_png(&path, &[], &[], 0, 2, 4, &scale).unwrap_err();
    assert!(e.to_string().contains("bad.png"), "{e}");
    assert!(!path.exists());
}

/// Finds the pixel block of colour `c` and returns its centre.
fn centre_of(img: &Decoded, c: [u8; 3]) -> (f64, f64) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for y in 0..img.height {
        for x in 0..img.width {
            if img.px(x, y) == c {
                sx += x as f64;
                sy += y as f64;
                n += 1.0;
            }
        }
    }
    assert!(n > 0.0, "no pixel of {c:?}");
    (sx / n, sy / n)
}

#[test]
fn birds_eye_puts_points_where_their_metres_say() {
    let red = [230, 20, 20];
    let blue = [20, 20, 230];
    let green = [20, 160, 20];
    // Square extent: x (forward) -20..20, y (left) -20..20.
    let a = [[20.0f32, 0.0, 0.0], [-20.0, 0.0, 0.0]];
    let b = [[0.0f32, 20.0, 1.0], [0.0, -20.0, 1.0]];
    let xy = [[0.0, 0.0], [5.0, 0.0], [10.0, 2.0]];
    let layers = [
        Layer {
            points: &a,
            color: red,
            label: "truth",
        },
        Layer {
            points: &b,
            color: blue,
            label: "prediction",
        },
    ];
    let tracks = [Track {
        xy: &xy,
        color: green,
        label: "estimate",
    }];
    let path = tmp("bev.png");
    write_birds_eye_png(&path, "bird's-eye t+1", &layers, &tracks).unwrap();
    let img = decode(&path);
    // By hand: the points span 40 m both ways, drawn 10% wider (44 m) over the 720 px
    // area, 44 / 720 m per pixel; the area's top-left is (12, 64) (12 px margin, a
    // title and a subtitle line of 14 px with 12 px gaps), its centre (372, 424) is
    // (x, y) = (0, 0). x = +20 m is 20 / (44 / 720) = 327.27 px up, y = +20 m as far
    // left; pixels are the floor of the position.
    let (c, d) = (372.0f64, 424.0f64);
    let off = 20.0 / (44.0 / 720.0);
    let at = |x: f64, y: f64| img.px(x.floor() as usize, y.floor() as usize);
    assert_eq!(at(c, d - off), red, "x = +20 m");
    assert_eq!(at(c, d + off), red, "x = -20 m");
    assert_eq!(at(c - off, d), blue, "y = +20 m");
    assert_eq!(at(c + off, d), blue, "y = -20 m");
    // The track (green, starting at the origin), the title and the legend are drawn.
    assert_eq!(at(c + 1.0, d), green, "track start");
    assert!(img.count(0, img.width, 0, 64, INK) > 50, "no title");
    assert!(
        img.count(0, img.width, 64 + 720, img.height, INK) > 100,
        "no legend"
    );
    assert!(
        img.count(0, 30, 64 + 720 - 60, 64 + 720, INK) > 10,
        "no scale bar"
    );
    assert_eq!(View::fit([[0.0, 0.0]].into_iter(), 0, 0, 100).m_per_px, 0.1);
}

#[test]
fn top_views_handle_empty_input() {
    let path = tmp("empty_bev.png");
    write_birds_eye_png(&path, "empty", &[], &[]).unwrap();
    let img = decode(&path);
    assert!(img.width > 700 && img.height > 700);
    assert!(
        img.count(0, img.width, 300, 450, INK) > 50,
        "no 'no points' note"
    );
    let path = tmp("empty_traj.png");
    let no = [Track {
        xy: &[],
        color: [0, 0, 255],
        label: "estimate",
    }];
    write_trajectory_png(&path, "empty", &no).unwrap();
    assert!(decode(&path).width > 700);
    let bad = tmp("missing-dir").join("x").join("t.png");
    let e = write_trajectory_png(&bad, "t", &no).unwrap_err();
    assert!(e.to_string().contains("t.png"), "{e}");
}

#[test]
fn trajectory_plot_is_equal_aspect_with_ticks() {
    let red = [230, 20, 20];
    let blue = [20, 20, 230];
    let truth = [[0.0, 0.0], [100.0, 0.0], [100.0, 50.0]];
    // Apart from the truth, so that no blue is drawn over the red.
    let est = [[0.0, 20.0], [98.0, 21.0], [97.0, 68.0]];
    let tracks = [
        Track {
            xy: &truth,
            color: red,
            label: "truth",
        },
        Track {
            xy: &est,
            color: blue,
            label: "estimate",
        },
    ];
    let path = tmp("traj.png");
    write_trajectory_png(&path, "trajectory", &tracks).unwrap();
    let img = decode(&path);
    // The truth spans 100 m in x and 50 m in y: twice as wide as tall in pixels (one
    // scale), plus the markers (start square 11 px, centred; end marker 5 px: 5 + 2 px
    // beyond the polyline's extent on each axis).
    let reds: Vec<(usize, usize)> = (0..img.height)
        .flat_map(|y| (0..img.width).map(move |x| (x, y)))
        .filter(|&(x, y)| img.px(x, y) == red && y < 760)
        .collect();
    let xs = reds.iter().map(|p| p.0);
    let ys = reds.iter().map(|p| p.1);
    let (w, h) = (
        xs.clone().max().unwrap() - xs.min().unwrap(),
        ys.clone().max().unwrap() - ys.min().unwrap(),
    );
    assert!(
        (w as f64 / h as f64 - 2.0).abs() < 0.05,
        "{w} x {h} px is not 2:1"
    );
    let _ = centre_of(&img, blue);
    // Tick labels left of and below the plot area.
    assert!(img.count(0, 80, 60, 760, INK) > 100, "no y tick labels");
    assert!(
        img.count(100, img.width, 770, 800, INK) > 100,
        "no x tick labels"
    );
}
