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

/// The adapter's measured roofline (`atppnet bench --roofline`): a dict with
/// `fma_f32_gflops`, `mul_add_f32_gflops`, `fma_f16_gflops`, `mul_add_f16_gflops`
/// (None without SHADER_F16), `fma_single_f32_gflops`, `load_scalar_gps`,
/// `load_vec4_gps`, `load_uniform_gps`, `load_texel_gps`, `copy_gbps`, `copy_bytes`, `adapter` (the keys of
/// `bench --roofline --json`). A few seconds on a software adapter; the GIL is released
/// meanwhile.
#[pyfunction]
fn roofline<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
    let ctx = context::get(py, &context::Request::default())?;
    let r = py
        .detach(|| atppnet::gpu::roofline::measure(&ctx))
        .map_err(convert::err)?;
    convert::json_to_py(py, &r, "roofline")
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
    m.add_function(wrap_pyfunction!(roofline, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::project, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::reproject, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::chamfer_distance, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::chamfer_distance_batch, m)?)?;
    m.add_function(wrap_pyfunction!(logs::predict_log, m)?)?;
    m.add_function(wrap_pyfunction!(logs::simulate, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
