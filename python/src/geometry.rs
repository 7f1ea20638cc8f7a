//! Projection, re-projection and the exact Chamfer distance.

use numpy::PyArrayDyn;
use pyo3::prelude::*;

use atppnet::data::{predicted_points, reproject as reproject_range};
use atppnet::metrics::{chamfer, chamfer_per_point};
use atppnet::SensorConfig;

use crate::context::{self, Request};
use crate::convert::{array, err, points_array, sensor, value_error, Floats};
use crate::stream::scan_input;

/// Projects a raw scan into the reference's preprocessed channels.
///
/// `project(points, sensor="kitti") -> [5, H, W]` float32: range (metres, -1 where
/// empty), x, y, z (-1 where empty) and intensity (-1 where empty). points is float
/// `[n, 4]` (KITTI x, y, z, intensity: the reference's KITTI preprocessing, float32) or
/// `[n, 5]` (nuScenes x, y, z, intensity, ring: its nuScenes preprocessing, float64 with
/// the x/y swap); sensor is a preset name or a dict of DATA_CONFIG keys.
#[pyfunction]
#[pyo3(signature = (points, sensor=None))]
pub fn project<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    sensor: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let cfg = self::sensor(sensor, &SensorConfig::kitti())?;
    let f = Floats::extract(points, "points")?;
    let input = scan_input(&f, "points")?;
    let img = py.detach(|| input.project(&cfg)).map_err(err)?;
    let mut data = img.channels();
    data.extend_from_slice(&img.intensity);
    array(py, &[5, img.height, img.width], data)
}

/// Re-projects a predicted range image into points, as the reference's loss does.
///
/// `reproject(rv, mask_logits=None, sensor="kitti") -> [k, 3]` float32: rv is float
/// `[H, W]` (metres); with mask_logits (`[H, W]`) only pixels whose sigmoid passes the
/// sensor's MASK_THRESHOLD count; pixels with range <= 0 never do. The sensor's field of
/// view places the rows; H and W come from the array.
#[pyfunction]
#[pyo3(signature = (rv, mask_logits=None, sensor=None))]
pub fn reproject<'py>(
    py: Python<'py>,
    rv: &Bound<'py, PyAny>,
    mask_logits: Option<&Bound<'py, PyAny>>,
    sensor: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let cfg = self::sensor(sensor, &SensorConfig::kitti())?;
    let r = Floats::with_rank(rv, "rv", 2, "[H, W]")?;
    let (h, w) = (r.shape[0], r.shape[1]);
    let pts = match mask_logits.filter(|m| !m.is_none()) {
        None => reproject_range(&r.data, h, w, &cfg),
        Some(m) => {
            let m = Floats::extract(m, "mask_logits")?;
            if m.shape != r.shape {
                return Err(value_error(format!(
                    "mask_logits: shape {:?}, rv is {:?}",
                    m.shape, r.shape
                )));
            }
            if let Some(i) = m.data.iter().position(|v| v.is_nan()) {
                return Err(value_error(format!("mask_logits: NaN at flat index {i}")));
            }
            predicted_points(&r.data, &m.data, h, w, &cfg)
        }
    };
    points_array(py, &pts)
}

/// Two `[n, 3]` clouds.
type Clouds = (Vec<[f32; 3]>, Vec<[f32; 3]>);

fn cloud_pair(a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<Clouds> {
    let (a, b) = (Floats::points(a, "a")?, Floats::points(b, "b")?);
    for (name, c) in [("a", &a), ("b", &b)] {
        if c.is_empty() {
            return Err(value_error(format!(
                "chamfer_distance: cloud {name} is empty (no nearest neighbour exists)"
            )));
        }
    }
    Ok((a, b))
}

/// The exact Chamfer distance between two clouds on the GPU.
///
/// `chamfer_distance(a, b, per_point=False)`: a is float `[N, 3]`, b `[K, 3]`, neither
/// empty. Returns the reference's CD, `mean_i min_j |a_i - b_j|^2 + mean_j min_i
/// |b_j - a_i|^2` (squared metres, f64 sums), as a float; with `per_point=True` the two
/// float32 arrays of squared nearest distances (`[N]` a->b, `[K]` b->a), the reference's
/// `dist1, dist2`. Squared distances are computed in float32, as the reference's kernel.
#[pyfunction]
#[pyo3(signature = (a, b, per_point=false))]
pub fn chamfer_distance<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    per_point: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (a, b) = cloud_pair(a, b)?;
    let ctx = context::get(py, &Request::default())?;
    if per_point {
        let (da, db) = py.detach(|| chamfer_per_point(&ctx, &a, &b)).map_err(err)?;
        let (na, nb) = (da.len(), db.len());
        let t = (array(py, &[na], da)?, array(py, &[nb], db)?);
        return Ok(t.into_pyobject(py)?.into_any());
    }
    let r = py.detach(|| chamfer(&ctx, &a, &b)).map_err(err)?;
    Ok(r.total.into_pyobject(py)?.into_any())
}

/// `chamfer_distance_batch(list_a, list_b) -> list[float]`: chamfer_distance of each
/// pair (the lists have the same length), the GIL released for the whole batch.
#[pyfunction]
pub fn chamfer_distance_batch(
    py: Python<'_>,
    list_a: Vec<Bound<'_, PyAny>>,
    list_b: Vec<Bound<'_, PyAny>>,
) -> PyResult<Vec<f64>> {
    if list_a.len() != list_b.len() {
        return Err(value_error(format!(
            "chamfer_distance_batch: {} clouds in list_a, {} in list_b",
            list_a.len(),
            list_b.len()
        )));
    }
    let pairs = list_a
        .iter()
        .zip(&list_b)
        .map(|(a, b)| cloud_pair(a, b))
        .collect::<PyResult<Vec<_>>>()?;
    let ctx = context::get(py, &Request::default())?;
    py.detach(|| {
        pairs
            .iter()
            .map(|(a, b)| chamfer(&ctx, a, b).map(|r| r.total))
            .collect::<atppnet::Result<Vec<f64>>>()
    })
    .map_err(err)
}
