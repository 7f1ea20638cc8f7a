//! What a streaming predictor takes per scan, and turning it into one network frame.

use crate::config::SensorConfig;
use crate::data::RangeImage;
use crate::error::{Error, Result};
use crate::formats::{Projection, ScanFormat};

/// One scan handed to [`super::StreamPredictor::push`].
///
/// Raw points are projected as their format's reference preprocessing does
/// ([`ScanFormat::project`]: the format owns its axes and precision).
#[derive(Clone, Copy, Debug)]
pub enum ScanInput<'a> {
    /// KITTI velodyne points, `[n, 4]` flattened: `x, y, z, intensity` per point
    /// ([`ScanFormat::Kitti`]: float32 projection).
    Kitti(&'a [f32]),
    /// nuScenes points, `[n, 5]` flattened: `x, y, z, intensity, ring`, axes as stored
    /// in the `.pcd.bin` ([`ScanFormat::NuScenes`]: the reference's x/y swap, float64
    /// projection); the ring index is not used.
    NuScenes(&'a [f32]),
    /// Decoded points `(x, y, z, intensity)` as their source stores them, with the
    /// projection of their format ([`crate::formats::ScanSource::projection`]).
    Points(&'a [[f32; 4]], Projection),
    /// A range image the caller projected itself; the network reads its first C
    /// channels of `range, x, y, z` (C = [`super::StreamPredictor::channels`]).
    Image(&'a RangeImage),
    /// A ready network frame `[C, H, W]`, row-major.
    Frame(&'a [f32]),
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
    /// The range image of a raw scan (`Kitti`, `NuScenes`, `Points`), projected as the
    /// reference's preprocessing of its format does (what [`super::StreamPredictor::push`]
    /// feeds the network); a ready image is returned as it is, and a frame is an error.
    pub fn project(&self, sensor: &SensorConfig) -> Result<RangeImage> {
        let raw = |format: ScanFormat, d: &[f32]| -> Result<RangeImage> {
            Ok(format.project(&format.decode_floats(d)?, sensor))
        };
        match *self {
            ScanInput::Kitti(d) => raw(ScanFormat::Kitti, d),
            ScanInput::NuScenes(d) => raw(ScanFormat::NuScenes, d),
            ScanInput::Points(p, projection) => Ok(projection.project(p, sensor)),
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
        ScanInput::Kitti(_) | ScanInput::NuScenes(_) | ScanInput::Points(..) => {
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
    use crate::data::{project_with, Precision};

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
        // The reference's nuScenes rule written out: x and y swapped, float64.
        let swapped: Vec<[f32; 4]> = pts.iter().map(|p| [p[1], p[0], p[2], p[3]]).collect();
        let want = project_with(&swapped, &cfg, Precision::F64).channels();
        assert_eq!(to_frame(ScanInput::NuScenes(&five), 4, &cfg).unwrap(), want);
        let nus = ScanFormat::NuScenes.projection();
        assert_eq!(
            to_frame(ScanInput::Points(&pts, nus), 4, &cfg).unwrap(),
            want
        );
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
