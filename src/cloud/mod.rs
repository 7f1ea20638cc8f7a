//! Writing point clouds: binary little-endian PLY (opens in Open3D, CloudCompare,
//! MeshLab) and KITTI velodyne `.bin`. Both are written atomically (temp file + rename),
//! so an interrupted run never leaves half a file behind.

use std::path::Path;

use crate::data::atomic_write_with;
use crate::error::Result;

/// Writes `points` as a binary little-endian PLY with float `x, y, z` and, when
/// `scalar` is given (one value per point), a float property named `scalar_name`
/// (CloudCompare shows it as a scalar field, Open3D ignores it).
pub fn write_ply(path: &Path, points: &[[f32; 3]], scalar: Option<(&str, &[f32])>) -> Result<()> {
    if let Some((name, values)) = scalar {
        if values.len() != points.len() {
            return Err(crate::Error::Shape(format!(
                "{}: {} scalar values `{name}` for {} points",
                path.display(),
                values.len(),
                points.len()
            )));
        }
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(crate::Error::Input(format!(
                "PLY property name `{name}` must be non-empty ASCII letters, digits or _"
            )));
        }
    }
    atomic_write_with(path, |w| {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment written by atppnet\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
            points.len()
        )?;
        if let Some((name, _)) = scalar {
            writeln!(w, "property float {name}")?;
        }
        w.write_all(b"end_header\n")?;
        for (i, p) in points.iter().enumerate() {
            for c in p {
                w.write_all(&c.to_le_bytes())?;
            }
            if let Some((_, values)) = scalar {
                w.write_all(&values[i].to_le_bytes())?;
            }
        }
        Ok(())
    })
}

/// Writes `points` as a KITTI velodyne `.bin` (`x, y, z, intensity` f32 per point);
/// `intensity` defaults to 0 for every point when `None`.
pub fn write_kitti_bin(path: &Path, points: &[[f32; 3]], intensity: Option<&[f32]>) -> Result<()> {
    if let Some(v) = intensity {
        if v.len() != points.len() {
            return Err(crate::Error::Shape(format!(
                "{}: {} intensities for {} points",
                path.display(),
                v.len(),
                points.len()
            )));
        }
    }
    atomic_write_with(path, |w| {
        for (i, p) in points.iter().enumerate() {
            for c in p {
                w.write_all(&c.to_le_bytes())?;
            }
            let it = intensity.map_or(0.0, |v| v[i]);
            w.write_all(&it.to_le_bytes())?;
        }
        Ok(())
    })
}
