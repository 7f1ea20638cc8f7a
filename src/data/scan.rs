//! A raw LiDAR scan in memory. Files of scans are read by `crate::formats` (one reader
//! for every format).

/// A raw scan: `(x, y, z, intensity)` per point, in file order.
///
/// Points are kept exactly as stored, non-finite ones included: [`super::project`]
/// drops points whose coordinates are not finite (as the reference's depth filter
/// does, since `NaN > 0` is false), and [`Scan::non_finite`] counts them for reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scan {
    /// `(x, y, z, intensity)` per point.
    pub points: Vec<[f32; 4]>,
}

impl Scan {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the scan has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Number of points with a NaN or infinite coordinate.
    pub fn non_finite(&self) -> usize {
        self.points
            .iter()
            .filter(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()))
            .count()
    }
}
