//! `Odometry`: the engine's LiDAR odometry (KISS-ICP's method) one scan at a time.

use std::sync::Mutex;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

use atppnet::odometry::{Odometry, OdometryConfig, Pose};

use crate::convert::{err, value_error, Floats};

/// A pose as a float64 `[4, 4]` homogeneous matrix.
pub fn pose_array<'py>(py: Python<'py>, p: &Pose) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let mut m = p.to_row_major().to_vec();
    m.extend([0.0, 0.0, 0.0, 1.0]);
    let a = ArrayD::from_shape_vec(IxDyn(&[4, 4]), m)
        .map_err(|e| PyRuntimeError::new_err(format!("pose: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// LiDAR odometry over a stream of scans, as `atppnet odometry` runs it (KISS-ICP's
/// pipeline: voxel-hash map, constant-velocity guess, adaptive threshold, point-to-point
/// ICP with a robust kernel; poses in float64; deterministic).
///
/// `Odometry(max_range=85.0, *, voxel=None, min_range=0.0, threads=0, strict=True)`:
/// voxel defaults to max_range / 100 (KISS-ICP's rule). `register(points)` takes one
/// scan in the sensor frame (float `[n, 3]`, or `[n, 4]` / `[n, 5]` whose first three
/// columns are x, y, z) and returns its pose relative to the first scan, a float64
/// `[4, 4]` matrix; a scan that cannot be registered (no point in range, a flat floor,
/// no convergence with strict=True) raises RuntimeError and leaves the state unchanged.
/// `pose` is the last pose, `frames` the scans registered, `copy()` a branch (the state
/// is cloned, as `eval --odometry` branches a window's past into two futures).
#[pyclass(module = "atppnet_wgpu", name = "Odometry", frozen)]
pub struct PyOdometry {
    inner: Mutex<Odometry>,
}

impl PyOdometry {
    /// The state (a panic inside a registration cannot leave it half-updated: a
    /// registration changes the state only once it succeeded).
    fn lock(&self) -> std::sync::MutexGuard<'_, Odometry> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl PyOdometry {
    #[new]
    #[pyo3(signature = (max_range=85.0, *, voxel=None, min_range=0.0, threads=0, strict=true))]
    fn new(
        max_range: f64,
        voxel: Option<f64>,
        min_range: f64,
        threads: usize,
        strict: bool,
    ) -> PyResult<Self> {
        let mut cfg = OdometryConfig::for_max_range(max_range);
        if let Some(v) = voxel {
            cfg.voxel_size = v;
        }
        cfg.min_range = min_range;
        cfg.threads = threads;
        cfg.strict = strict;
        Ok(Self {
            inner: Mutex::new(Odometry::new(cfg).map_err(err)?),
        })
    }

    /// Registers one scan; returns its pose (float64 `[4, 4]`). The GIL is released
    /// while it registers.
    fn register<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let f = Floats::extract(points, "points")?;
        let cols = match f.shape.as_slice() {
            [_, c @ 3..=5] => *c,
            s => {
                return Err(value_error(format!(
                    "points: shape {s:?}, expected [n, 3] (x, y, z) or [n, 4] / [n, 5] with x, y, z first"
                )))
            }
        };
        let xyz: Vec<[f32; 3]> = f
            .data
            .chunks_exact(cols)
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        let pose = py.detach(|| self.lock().register(&xyz)).map_err(err)?;
        pose_array(py, &pose)
    }

    /// The pose of the last scan registered (identity before the first).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let p = self.lock().pose();
        pose_array(py, &p)
    }

    /// Scans registered so far.
    #[getter]
    fn frames(&self) -> usize {
        self.lock().frames()
    }

    /// The voxel edge in metres.
    #[getter]
    fn voxel(&self) -> f64 {
        self.lock().config().voxel_size
    }

    /// A copy of the state (map, threshold, velocity): a branch.
    fn copy(&self) -> Self {
        Self {
            inner: Mutex::new(self.lock().clone()),
        }
    }

    fn __repr__(&self) -> String {
        let o = self.lock();
        format!(
            "Odometry(max_range={}, voxel={}, frames={})",
            o.config().max_range,
            o.config().voxel_size,
            o.frames()
        )
    }
}
