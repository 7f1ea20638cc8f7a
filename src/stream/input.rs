//! What a streaming predictor takes per scan, and turning it into one network frame.

use crate::config::SensorConfig;
use crate::data::{project_with, Precision, RangeImage};
use crate::error::{Error, Result};

/// One scan handed to [`super::StreamPredictor::push`].
#[derive(Clone, Copy, Debug)]
pub enum ScanInput<'a> {
    /// KITTI velodyne points, `[n, 4]` flattened: `x, y, z, intensity` per point.
    /// Projected like the reference's KITTI preprocessing (float32).
    Kitti(&'a [f32]),
    /// nuScenes points, `[n, 5]` flattened: `x, y, z, intensity, ring`, axes as stored
    /// in the `.pcd.bin`. Projected like the reference's nuScenes preprocessing (its x/y
    /// swap, float64 arithmetic); the ring index is not used.
    NuScenes(&'a [f32]),
    /// A range image the caller projected itself; the network reads its first C
    /// channels of `range, x, y, z` (C = [`super::StreamPredictor::channels`]).
    Image(&'a RangeImage),
    /// A ready network frame `[C, H, W]`, row-major.
    Frame(&'a [f32]),
}

/// Points of a flattened `[n, k]` array as `(x, y, z, intensity)`, optionally with x and
/// y swapped; a length that is not a multiple of `k` is a shape error.
fn points(data: &[f32], k: usize, swap_xy: bool, what: &str) -> Result<Vec<[f32; 4]>> {
    if data.len() % k != 0 {
        return Err(Error::Shape(format!(
            "{what} scan has {} floats, not a whole number of {k}-float points",
            data.len()
        )));
    }
    Ok(data
        .chunks_exact(k)
        .map(|p| {
            if swap_xy {
                [p[1], p[0], p[2], p[3]]
            } else {
                [p[0], p[1], p[2], p[3]]
            }
        })
        .collect())
}

/// The first `channels` planes of `img`'s `[4, H, W]` loader frame.
fn image_frame(img: &RangeImage, channels: usize, sensor: &SensorConfig) -> Result<Vec<f32>> {
    if (img.height, img.width) != (sensor.height, sensor.width) {
        return Err(Error::Shape(format!(
            "range image is {}x{}, the stream runs at {}x{}",
            img.height, img.width, sensor.height, sensor.width
        )));
    }
    if channels > 4 {
        return Err(Error::Input(format!(
            "a range image gives 4 channels (range, x, y, z); the stream takes {channels}"
        )));
    }
    let mut v = img.channels();
    v.truncate(channels * img.height * img.width);
    Ok(v)
}

impl ScanInput<'_> {
    /// The range image of a raw scan (`Kitti` / `NuScenes`), projected as the
    /// reference's preprocessing of that dataset does (what [`super::StreamPredictor::push`]
    /// feeds the network); a ready image is returned as it is, and a frame is an error.
    pub fn project(&self, sensor: &SensorConfig) -> Result<RangeImage> {
        match *self {
            ScanInput::Kitti(d) => Ok(project_with(
                &points(d, 4, false, "KITTI")?,
                sensor,
                Precision::F32,
            )),
            ScanInput::NuScenes(d) => Ok(project_with(
                &points(d, 5, true, "nuScenes")?,
                sensor,
                Precision::F64,
            )),
            ScanInput::Image(img) => Ok(img.clone()),
            ScanInput::Frame(_) => Err(Error::Input(
                "a network frame is already projected; give raw points".into(),
            )),
        }
    }
}

/// Projects (if raw) and checks one scan, giving the `[C, H, W]` frame the encoder reads.
pub(super) fn to_frame(
    input: ScanInput<'_>,
    channels: usize,
    sensor: &SensorConfig,
) -> Result<Vec<f32>> {
    let frame = match input {
        ScanInput::Kitti(_) | ScanInput::NuScenes(_) => {
            image_frame(&input.project(sensor)?, channels, sensor)?
        }
        ScanInput::Image(img) => image_frame(img, channels, sensor)?,
        ScanInput::Frame(f) => {
            let want = channels * sensor.height * sensor.width;
            if f.len() != want {
                return Err(Error::Shape(format!(
                    "frame has {} values, expected [{channels}, {}, {}] = {want}",
                    f.len(),
                    sensor.height,
                    sensor.width
                )));
            }
            f.to_vec()
        }
    };
    // The network's input must be finite (as `Session` checks); projection only
    // produces finite values, so this names a caller's bad frame or image.
    if let Some(i) = frame.iter().position(|v| !v.is_finite()) {
        return Err(Error::Input(format!(
            "scan frame holds {} at flat index {i}",
            frame[i]
        )));
    }
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{nuscenes_to_reference_axes, Scan};

    #[test]
    fn raw_scans_project_like_the_reference_loaders() {
        let mut cfg = SensorConfig::nuscenes();
        (cfg.height, cfg.width) = (8, 32);
        // A few points around the sensor, one NaN, one beyond the range.
        let pts: Vec<[f32; 4]> = (0..40)
            .map(|i| {
                let a = i as f32 * 0.7;
                [
                    10.0 * a.cos(),
                    7.0 * a.sin(),
                    -1.0 + 0.05 * i as f32,
                    i as f32,
                ]
            })
            .chain([[f32::NAN, 0.0, 0.0, 1.0], [500.0, 0.0, 0.0, 1.0]])
            .collect();
        let five: Vec<f32> = pts
            .iter()
            .flat_map(|p| [p[0], p[1], p[2], p[3], 9.0])
            .collect();
        let mut scan = Scan {
            points: pts.clone(),
        };
        nuscenes_to_reference_axes(&mut scan);
        let want = project_with(&scan.points, &cfg, Precision::F64).channels();
        assert_eq!(to_frame(ScanInput::NuScenes(&five), 4, &cfg).unwrap(), want);
        let four: Vec<f32> = pts.iter().flatten().copied().collect();
        let want = project_with(&pts, &cfg, Precision::F32).channels();
        assert_eq!(
            to_frame(ScanInput::Kitti(&four), 1, &cfg).unwrap(),
            want[..8 * 32]
        );
        let img = project_with(&pts, &cfg, Precision::F32);
        assert_eq!(
            to_frame(ScanInput::Image(&img), 2, &cfg).unwrap(),
            want[..2 * 8 * 32]
        );
        assert!(to_frame(ScanInput::Image(&img), 5, &cfg).is_err());
        let small = RangeImage::empty(4, 32);
        let e = to_frame(ScanInput::Image(&small), 1, &cfg).unwrap_err();
        assert!(e.to_string().contains("4x32"), "{e}");
    }
}
