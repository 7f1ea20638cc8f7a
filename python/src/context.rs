//! The process's one GPU context, opened on first use or by `Context(...)` first.

use std::sync::Mutex;

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use atppnet::gpu::{parse_backends, ContextOptions};
use atppnet::{Context, LimitsChoice};

use crate::convert::{err, value_error};

/// The open context and the limits it was requested with.
static OPEN: Mutex<Option<(Context, LimitsChoice)>> = Mutex::new(None);

/// What a caller asks for; `None` fields take whatever is (or would be) open.
#[derive(Clone, Debug, Default)]
pub struct Request {
    pub adapter: Option<String>,
    pub backends: Option<wgpu::Backends>,
    pub limits: Option<LimitsChoice>,
}

impl Request {
    pub fn adapter(adapter: Option<String>) -> Self {
        Self {
            adapter,
            ..Self::default()
        }
    }

    /// Why the open context does not satisfy this request, if it does not.
    fn mismatch(&self, ctx: &Context, limits: LimitsChoice) -> Option<String> {
        let info = ctx.info();
        if let Some(a) = &self.adapter {
            if !info.name.to_lowercase().contains(&a.to_lowercase()) {
                return Some(format!("adapter `{a}`"));
            }
        }
        if let Some(b) = self.backends {
            if !b.contains(wgpu::Backends::from(info.backend)) {
                return Some(format!("backend {b:?}"));
            }
        }
        match self.limits {
            Some(l) if l != limits => Some(format!("limits `{}`", l.name())),
            _ => None,
        }
    }
}

/// The process's context: the open one (which must satisfy `req`), else a new one
/// opened with `req` (the GIL released while wgpu starts the device).
pub fn get(py: Python<'_>, req: &Request) -> PyResult<Context> {
    py.detach(|| {
        let mut open = OPEN.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((ctx, limits)) = open.as_ref() {
            return match req.mismatch(ctx, *limits) {
                None => Ok(ctx.clone()),
                Some(what) => Err(PyRuntimeError::new_err(format!(
                    "this process's GPU context is already open on `{}` ({:?}, limits `{}`), which does not match {what}; \
                     call atppnet_wgpu.Context(...) before anything else uses the GPU",
                    ctx.info().name,
                    ctx.info().backend,
                    limits.name()
                ))),
            };
        }
        let limits = req.limits.unwrap_or_default();
        let ctx = Context::with_options(&ContextOptions {
            adapter_name: req.adapter.clone(),
            backends: req.backends,
            limits,
        })
        .map_err(err)?;
        *open = Some((ctx.clone(), limits));
        Ok(ctx)
    })
}

/// Parses the CLI's limit names (`adapter`, `default`).
pub fn limits(name: Option<&str>) -> PyResult<Option<LimitsChoice>> {
    name.map(|n| LimitsChoice::parse(n).map_err(err))
        .transpose()
}

/// Parses a backend list (`vulkan`, `gl`, `metal`, `dx12`, comma-separated).
pub fn backends(name: Option<&str>) -> PyResult<Option<wgpu::Backends>> {
    name.map(|n| parse_backends(n).map_err(|e| value_error(format!("backend: {e}"))))
        .transpose()
}

/// The GPU context of this process (one per process, shared by every session).
///
/// `Context(adapter=None, backend=None, limits="adapter")` opens it with these choices
/// if nothing has used the GPU yet; later, it returns the open one when it matches
/// them, and raises RuntimeError when it does not. Without a call, the first session,
/// stream or Chamfer distance opens it with the defaults (`WGPU_BACKEND` and
/// `WGPU_ADAPTER_NAME` apply, as for the CLI).
///
/// - adapter: substring of the adapter name (case-insensitive), e.g. "llvmpipe";
/// - backend: "vulkan", "gl", "metal", "dx12" or a comma list;
/// - limits: "adapter" (all the adapter offers) or "default" (wgpu's defaults, which
///   every GPU has), as the CLI's --limits.
#[pyclass(module = "atppnet_wgpu", name = "Context", frozen)]
pub struct PyContext {
    ctx: Context,
    limits: LimitsChoice,
}

#[pymethods]
impl PyContext {
    #[new]
    #[pyo3(signature = (adapter=None, backend=None, limits=None))]
    fn new(
        py: Python<'_>,
        adapter: Option<String>,
        backend: Option<&str>,
        limits: Option<&str>,
    ) -> PyResult<Self> {
        let req = Request {
            adapter,
            backends: backends(backend)?,
            limits: self::limits(limits)?,
        };
        let ctx = get(py, &req)?;
        let limits = OPEN
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .map_or(LimitsChoice::Adapter, |(_, l)| *l);
        Ok(Self { ctx, limits })
    }

    /// The adapter's name (e.g. "llvmpipe (LLVM 15.0.6, 256 bits)").
    #[getter]
    fn name(&self) -> String {
        self.ctx.info().name.clone()
    }

    /// The backend ("Vulkan", "Gl", ...).
    #[getter]
    fn backend(&self) -> String {
        format!("{:?}", self.ctx.info().backend)
    }

    /// The device type ("DiscreteGpu", "IntegratedGpu", "Cpu", ...).
    #[getter]
    fn device_type(&self) -> String {
        format!("{:?}", self.ctx.info().device_type)
    }

    /// The limits it was opened with ("adapter" or "default").
    #[getter]
    fn limits(&self) -> &'static str {
        self.limits.name()
    }

    /// Whether it runs precision="f16" (the device has SHADER_F16).
    #[getter]
    fn has_f16(&self) -> bool {
        self.ctx.has_f16()
    }

    fn __repr__(&self) -> String {
        format!(
            "Context(name={:?}, backend={}, device_type={}, limits={:?})",
            self.name(),
            self.backend(),
            self.device_type(),
            self.limits.name()
        )
    }
}

/// An adapter as a dict (name, backend, device_type, driver, driver_info, vendor, device).
pub fn adapter_dict<'py>(py: Python<'py>, i: &wgpu::AdapterInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", &i.name)?;
    d.set_item("backend", format!("{:?}", i.backend))?;
    d.set_item("device_type", format!("{:?}", i.device_type))?;
    d.set_item("driver", &i.driver)?;
    d.set_item("driver_info", &i.driver_info)?;
    d.set_item("vendor", i.vendor)?;
    d.set_item("device", i.device)?;
    Ok(d)
}
