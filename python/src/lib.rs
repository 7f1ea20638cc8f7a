//! `atppnet_wgpu._native`: the engine's library API for Python, numpy in and out.
//! This crate only converts arguments and results and maps errors; every computation
//! is the engine's (`atppnet`), so Python and the CLI give the same numbers.

mod context;
mod convert;
mod geometry;
mod logs;
mod model;
mod odometry;
mod stream;

use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Every adapter wgpu finds (name, backend, device_type, driver, ...), before the
/// engine filters them: `adapters(backend=None)`, backend as `Context`'s.
#[pyfunction]
#[pyo3(signature = (backend=None))]
fn adapters<'py>(py: Python<'py>, backend: Option<&str>) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let b = context::backends(backend)?;
    let list = py
        .detach(|| atppnet::gpu::list_adapters(b))
        .map_err(convert::err)?;
    list.iter().map(|i| context::adapter_dict(py, i)).collect()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<context::PyContext>()?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<model::PySession>()?;
    m.add_class::<stream::PyStream>()?;
    m.add_class::<logs::PyRobotLog>()?;
    m.add_class::<odometry::PyOdometry>()?;
    m.add_function(wrap_pyfunction!(adapters, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::project, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::reproject, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::chamfer_distance, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::chamfer_distance_batch, m)?)?;
    m.add_function(wrap_pyfunction!(logs::predict_log, m)?)?;
    m.add_function(wrap_pyfunction!(logs::simulate, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
