//! The one writer of evaluation artifacts, in the reference's layout (its
//! `save_point_clouds`, read by its `visualize.py`):
//!
//! ```text
//! DIR/point_clouds/<seq>/gt/<frame+s>.ply            true cloud of step s (s = 1..N)
//! DIR/point_clouds/<seq>/pred/<frame>/<frame+s>.ply  predicted cloud of step s
//! DIR/range/<seq>/<frame>.png                        truth | prediction | error per step
//! ```
//!
//! `frame` is the reference's `scan_idx`, the last past frame, zero-padded to 6 digits.

use std::path::{Path, PathBuf};

use crate::cloud::write_ply;
use crate::config::SensorConfig;
use crate::data::{masked_range, reproject, target_points};
use crate::error::{Error, Result};
#[cfg(feature = "images")]
use crate::viz::{write_range_comparison_png, RangeScale};

/// One sample's prediction and truth, as [`ArtifactWriter::write`] takes them.
#[derive(Clone, Copy, Debug)]
pub struct SampleImages<'a> {
    /// Predicted range `[N, H, W]`.
    pub rv: &'a [f32],
    /// Mask logits `[N, H, W]`.
    pub mask_logits: &'a [f32],
    /// Truth `[N, 4, H, W]` (range, x, y, z).
    pub future: &'a [f32],
    /// Future steps `N`.
    pub steps: usize,
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
}

/// Writes PLY clouds and range PNGs under one folder.
#[derive(Clone, Debug)]
pub struct ArtifactWriter {
    dir: PathBuf,
    /// Whether the range PNGs are written too (the clouds always are). PNGs need the
    /// `images` feature (png, colorous); without it this flag is ignored.
    pub png: bool,
}

impl ArtifactWriter {
    /// Artifacts under `dir` (created on first write).
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
            png: true,
        }
    }

    /// The folder the reference's `visualize.py --path` takes.
    pub fn point_cloud_dir(&self) -> PathBuf {
        self.dir.join("point_clouds")
    }

    /// Path of the true cloud of `frame` in sequence `seq`.
    pub fn gt_path(&self, seq: &str, frame: usize) -> PathBuf {
        self.point_cloud_dir()
            .join(seq)
            .join("gt")
            .join(format!("{frame:06}.ply"))
    }

    /// Path of the cloud predicted from `frame` for `frame + step`.
    pub fn pred_path(&self, seq: &str, frame: usize, step: usize) -> PathBuf {
        self.point_cloud_dir()
            .join(seq)
            .join("pred")
            .join(format!("{frame:06}"))
            .join(format!("{:06}.ply", frame + step))
    }

    /// Path of the range comparison picture of a sample.
    pub fn odometry_png_path(&self, seq: &str, frame: usize) -> PathBuf {
        self.dir
            .join("odometry")
            .join(seq)
            .join(format!("{frame:06}.png"))
    }

    /// `DIR/range/<seq>/<frame>.png`.
    pub fn png_path(&self, seq: &str, frame: usize) -> PathBuf {
        self.dir
            .join("range")
            .join(seq)
            .join(format!("{frame:06}.png"))
    }

    /// Writes the clouds (and picture) of the sample predicted from `frame` of `seq`.
    pub fn write(
        &self,
        seq: &str,
        frame: usize,
        s: &SampleImages<'_>,
        cfg: &SensorConfig,
    ) -> Result<()> {
        let (h, w) = (s.height, s.width);
        let hw = h * w;
        let masked = masked_range(s.rv, s.mask_logits, cfg.mask_threshold);
        for step in 1..=s.steps {
            let k = step - 1;
            let truth = &s.future[k * 4 * hw..][..4 * hw];
            let gt = self.gt_path(seq, frame + step);
            let pred = self.pred_path(seq, frame, step);
            for p in [&gt, &pred] {
                create_parent(p)?;
            }
            write_ply(&gt, &target_points(truth, h, w), None)?;
            write_ply(&pred, &reproject(&masked[k * hw..][..hw], h, w, cfg), None)?;
        }
        #[cfg(feature = "images")]
        if self.png {
            let truth: Vec<f32> = (0..s.steps)
                .flat_map(|k| s.future[k * 4 * hw..][..hw].iter().copied())
                .collect();
            let png = self.png_path(seq, frame);
            create_parent(&png)?;
            let scale = RangeScale::new(0.0, cfg.max_range.min(60.0), h, w);
            write_range_comparison_png(&png, &truth, &masked, s.steps, h, w, &scale)?;
        }
        Ok(())
    }
}

fn create_parent(p: &Path) -> Result<()> {
    match p.parent() {
        Some(d) => std::fs::create_dir_all(d).map_err(|e| Error::io(d, e)),
        None => Ok(()),
    }
}
