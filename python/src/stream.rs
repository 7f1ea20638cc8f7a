//! `StreamPredictor`: one scan in, N predicted clouds out.

use std::sync::Mutex;

use numpy::PyArrayDyn;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

use atppnet::{ScanInput, StreamOptions};

use crate::context::{self, Request};
use crate::convert::{err, points_array, value_error, Floats};
use crate::model::{kernel_options, PyModel};

/// A raw scan argument as the engine's input: `[n, 4]` KITTI (x, y, z, intensity) or
/// `[n, 5]` nuScenes (x, y, z, intensity, ring; its axes as stored in the .pcd.bin).
pub fn scan_input<'a>(f: &'a Floats, name: &str) -> PyResult<ScanInput<'a>> {
    match f.shape.as_slice() {
        [_, 4] => Ok(ScanInput::Kitti(&f.data)),
        [_, 5] => Ok(ScanInput::NuScenes(&f.data)),
        s => Err(value_error(format!(
            "{name}: shape {s:?}, expected [n, 4] KITTI points (x, y, z, intensity) or [n, 5] nuScenes points (x, y, z, intensity, ring)"
        ))),
    }
}

/// A model planned for a stream of single scans.
///
/// `StreamPredictor(model, sensor=None, *, tuning="auto", precision="f32", adapter=None)`:
/// sensor is a preset name ("kitti", "nuscenes") or a dict of the reference's
/// DATA_CONFIG keys (default: the model's own). Each scan's 2D-encoder features are
/// computed once, on arrival; once M scans are in, every push runs only the recurrent
/// part on the window.
///
/// `push(scan, stamp=None)`: scan is float `[n, 4]` (KITTI x, y, z, intensity) or
/// `[n, 5]` (nuScenes x, y, z, intensity, ring), projected as the reference preprocesses
/// that dataset. Returns None until M scans are in, then a list of N float32 `[k, 3]`
/// clouds (1 step ahead first): the pixels whose mask passes the threshold,
/// re-projected. stamp (an int, default: a counter) is the caller's index or time.
/// `reset()` forgets the window (a gap, a new drive). The GIL is released while the
/// GPU works.
#[pyclass(module = "atppnet_wgpu", name = "StreamPredictor", frozen)]
pub struct PyStream {
    inner: Mutex<Option<(atppnet::StreamPredictor, u64)>>,
}

impl PyStream {
    /// The predictor and the next default stamp (`None` once closed).
    pub(crate) fn lock(
        &self,
    ) -> std::sync::MutexGuard<'_, Option<(atppnet::StreamPredictor, u64)>> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl PyStream {
    #[new]
    #[pyo3(signature = (model, sensor=None, *, tuning="auto", precision="f32", adapter=None, winograd="auto"))]
    fn new(
        py: Python<'_>,
        model: &PyModel,
        sensor: Option<&Bound<'_, PyAny>>,
        tuning: &str,
        precision: &str,
        adapter: Option<String>,
        winograd: &str,
    ) -> PyResult<Self> {
        let cfg = crate::convert::sensor(sensor, model.model.sensor())?;
        let ctx = context::get(py, &Request::adapter(adapter))?;
        let (tuning, precision) = kernel_options(&ctx, tuning, winograd, precision)?;
        let opts = StreamOptions {
            tuning: Some(tuning),
            precision,
            ..StreamOptions::default()
        };
        let m = model.model.clone();
        let s = py
            .detach(|| atppnet::StreamPredictor::with_options(&ctx, &m, &cfg, &opts))
            .map_err(err)?;
        Ok(Self {
            inner: Mutex::new(Some((s, 0))),
        })
    }

    #[pyo3(signature = (scan, stamp=None))]
    fn push<'py>(
        &self,
        py: Python<'py>,
        scan: &Bound<'py, PyAny>,
        stamp: Option<u64>,
    ) -> PyResult<Option<Vec<Bound<'py, PyArrayDyn<f32>>>>> {
        let f = Floats::extract(scan, "scan")?;
        let input = scan_input(&f, "scan")?;
        let out = py.detach(|| {
            let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            let (s, next) = g
                .as_mut()
                .ok_or_else(|| PyRuntimeError::new_err("stream is closed"))?;
            let stamp = stamp.unwrap_or(*next);
            *next = stamp.wrapping_add(1);
            s.push(input, stamp).map_err(err)
        })?;
        out.map(|p| {
            p.steps
                .iter()
                .map(|s| points_array(py, &s.points))
                .collect()
        })
        .transpose()
    }

    /// Forgets every scan: the next M pushes refill the window.
    fn reset(&self) {
        if let Some((s, _)) = self
            .inner
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_mut()
        {
            s.reset();
        }
    }

    /// Frees the GPU memory; push raises RuntimeError afterwards.
    fn close(&self) {
        let s = self.inner.lock().unwrap_or_else(|p| p.into_inner()).take();
        drop(s);
    }

    /// Scans in the window (M once it is full).
    fn __len__(&self) -> usize {
        self.inner
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .map_or(0, |(s, _)| s.len())
    }

    /// The sensor configuration scans are projected with.
    #[getter]
    fn sensor<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        let (s, _) = g
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("stream is closed"))?;
        crate::convert::sensor_dict(py, s.sensor())
    }
}
