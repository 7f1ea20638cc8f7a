//! [`Context`]: one wgpu device and queue plus the engine's shader and pipeline caches.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use super::shaders::{self, Precision};
use crate::error::{Error, Result};

/// How [`Context::with_options`] picks an adapter.
#[derive(Clone, Debug, Default)]
pub struct ContextOptions {
    /// Case-insensitive substring the adapter name must contain. `None` reads
    /// `WGPU_ADAPTER_NAME` from the environment.
    pub adapter_name: Option<String>,
    /// Backends to consider. `None` reads `WGPU_BACKEND` (e.g. `vulkan`, `gl`), else all.
    pub backends: Option<wgpu::Backends>,
    /// Which limits the device is requested with (default: everything the adapter offers).
    pub limits: LimitsChoice,
}

/// The limits [`Context::with_options`] requests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LimitsChoice {
    /// Everything the adapter offers (bigger storage bindings and workgroup memory
    /// decide which tilings and chunks fit).
    #[default]
    Adapter,
    /// Exactly `wgpu::Limits::default()` (16 KiB workgroup memory, 8 storage buffers per
    /// stage, 256 invocations per workgroup, 128 MiB per binding), lowered only where the
    /// adapter has less: what runs under it runs on any GPU wgpu supports.
    Default,
}

impl LimitsChoice {
    /// `"adapter"` or `"default"` (for reports).
    pub fn name(self) -> &'static str {
        match self {
            LimitsChoice::Adapter => "adapter",
            LimitsChoice::Default => "default",
        }
    }

    /// The choice named `name` (`adapter` or `default`, as [`LimitsChoice::name`] writes it).
    pub fn parse(name: &str) -> Result<Self> {
        [LimitsChoice::Adapter, LimitsChoice::Default]
            .into_iter()
            .find(|c| c.name() == name)
            .ok_or_else(|| {
                Error::Input(format!(
                    "unknown limits `{name}` (expected adapter or default)"
                ))
            })
    }

    /// The limits to request from an adapter offering `adapter`.
    pub fn resolve(self, adapter: &wgpu::Limits) -> wgpu::Limits {
        match self {
            LimitsChoice::Adapter => adapter.clone(),
            LimitsChoice::Default => wgpu::Limits::default().or_worse_values_from(adapter),
        }
    }
}

struct Inner {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    modules: Mutex<HashMap<(&'static str, Precision), Arc<wgpu::ShaderModule>>>,
    pipelines: Mutex<HashMap<PipelineKey, Arc<wgpu::ComputePipeline>>>,
    /// First uncaptured wgpu error on a device this context created (see `take_error`).
    uncaptured: Arc<Mutex<Option<String>>>,
    /// What the adapter offers beyond the enabled features (`None` on a caller's device).
    offered: Option<Offered>,
}

/// What an adapter offers, read when the context opened it (for reports: the planner
/// only uses what the device has enabled).
#[derive(Clone, Debug)]
pub struct Offered {
    /// The adapter's features (a superset of what the engine enables).
    pub features: wgpu::Features,
    /// Its cooperative-matrix configurations (`M x N x K`, A/B and C types; wgpu 30's
    /// Vulkan backend lists the subgroup-scope ones of size 8 or 16). Reported only:
    /// the engine has no cooperative-matrix form yet (none could be run here).
    pub cooperative_matrices: Vec<wgpu::wgt::CooperativeMatrixProperties>,
}

/// Identifies a compiled pipeline: shader file, entry point, override constants,
/// activation precision.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct PipelineKey {
    file: &'static str,
    entry: &'static str,
    constants: Vec<(&'static str, u64)>,
    precision: Precision,
}

/// A GPU device and queue with the engine's caches. Cheap to clone (an `Arc`); share
/// one per process: building a pipeline is expensive on software adapters (lavapipe
/// JIT-compiles each one), and the cache makes every later use free.
#[derive(Clone)]
pub struct Context {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Context {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Context")
            .field("adapter", &self.inner.info.name)
            .field("backend", &self.inner.info.backend)
            .finish()
    }
}

/// `WGPU_BACKEND` parsed as wgpu does (a comma list), but an unknown name is an error
/// naming it and the valid ones. `None` when unset or empty.
pub fn backends_from_env() -> Result<Option<wgpu::Backends>> {
    match std::env::var("WGPU_BACKEND") {
        Ok(list) if !list.trim().is_empty() => parse_backends(&list)
            .map(Some)
            .map_err(|e| Error::NoAdapter(format!("WGPU_BACKEND=`{list}`: {e}"))),
        _ => Ok(None),
    }
}

/// A comma list of backend names (`vulkan`, `gl`, `metal`, `dx12` and wgpu's aliases)
/// as a set; an unknown name is an error naming it and the valid ones.
pub fn parse_backends(list: &str) -> std::result::Result<wgpu::Backends, String> {
    let mut backends = wgpu::Backends::empty();
    for name in list.split(',').map(|s| s.trim().to_lowercase()) {
        backends |= match name.as_str() {
            "vulkan" | "vk" => wgpu::Backends::VULKAN,
            "dx12" | "d3d12" => wgpu::Backends::DX12,
            "metal" | "mtl" => wgpu::Backends::METAL,
            "opengl" | "gles" | "gl" => wgpu::Backends::GL,
            _ => {
                return Err(format!(
                    "unknown backend `{name}` (valid: vulkan, gl, metal, dx12, or a comma list of them)"
                ))
            }
        };
    }
    Ok(backends)
}

/// Every adapter wgpu finds on `backends` (default: `WGPU_BACKEND`, else all), as
/// [`Context::with_options`] sees them before it filters and ranks them.
pub fn list_adapters(backends: Option<wgpu::Backends>) -> Result<Vec<wgpu::AdapterInfo>> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if let Some(b) = backends_from_env()? {
        desc.backends = b;
    }
    if let Some(b) = backends {
        desc.backends = b;
    }
    let instance = wgpu::Instance::new(desc);
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    Ok(adapters.iter().map(|a| a.get_info()).collect())
}

fn device_type_rank(t: wgpu::DeviceType) -> u8 {
    // Prefer real hardware; a software adapter is the fallback that always exists in CI.
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

impl Context {
    /// A headless context on the best adapter, honouring `WGPU_BACKEND` and
    /// `WGPU_ADAPTER_NAME`. Prefers discrete, then integrated GPUs, then software.
    pub fn new() -> Result<Self> {
        Self::with_options(&ContextOptions::default())
    }

    /// A headless context chosen by `opts` (unset fields fall back to the environment).
    pub fn with_options(opts: &ContextOptions) -> Result<Self> {
        pollster::block_on(Self::with_options_async(opts))
    }

    /// Async form of [`Context::with_options`].
    pub async fn with_options_async(opts: &ContextOptions) -> Result<Self> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        // wgpu skips unknown WGPU_BACKEND names with a log line and then finds no
        // adapter at all; name the bad value and the valid ones instead.
        if let Some(b) = backends_from_env()? {
            desc.backends = b;
        }
        if let Some(b) = opts.backends {
            desc.backends = b;
        }
        let instance = wgpu::Instance::new(desc);
        let name_filter = opts
            .adapter_name
            .clone()
            .or_else(|| std::env::var("WGPU_ADAPTER_NAME").ok())
            .filter(|s| !s.trim().is_empty());
        let mut adapters = instance.enumerate_adapters(wgpu::Backends::all()).await;
        let seen: Vec<String> = adapters
            .iter()
            .map(|a| {
                let i = a.get_info();
                format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
            })
            .collect();
        if let Some(filter) = &name_filter {
            let f = filter.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&f));
        }
        // Adapters that cannot run compute shaders (e.g. GL ES 2 contexts) are useless here.
        adapters.retain(|a| {
            a.get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
        });
        adapters.sort_by_key(|a| {
            let i = a.get_info();
            // Vulkan/Metal/DX12 before GL on the same device: GL compute is slower.
            let backend = u8::from(i.backend == wgpu::Backend::Gl);
            (device_type_rank(i.device_type), backend)
        });
        let Some(adapter) = adapters.into_iter().next() else {
            let what = match &name_filter {
                Some(f) => format!("none matches WGPU_ADAPTER_NAME / name filter `{f}`"),
                None => "none with compute shaders found".to_string(),
            };
            let list = if seen.is_empty() {
                "no adapters at all (install mesa-vulkan-drivers for lavapipe)".to_string()
            } else {
                format!("available: {}", seen.join("; "))
            };
            return Err(Error::NoAdapter(format!("{what}; {list}")));
        };
        let info = adapter.get_info();
        log::info!(
            "adapter {} ({:?}, {:?}) of {}",
            info.name,
            info.backend,
            info.device_type,
            seen.join("; ")
        );
        // Timestamps for per-stage times; subgroups for the CPU adapters' LSTM kernel
        // (the planner's `Tuning::subgroups`); f16 for `Precision::F16`; all only where
        // offered.
        let features = adapter.features()
            & (wgpu::Features::TIMESTAMP_QUERY
                | wgpu::Features::SUBGROUP
                | wgpu::Features::SHADER_F16);
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("atppnet"),
                required_features: features,
                required_limits: opts.limits.resolve(&adapter.limits()),
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|e| Error::RequestDevice {
                adapter: info.name.clone(),
                message: e.to_string(),
            })?;
        let mut ctx = Self::from_device(device, queue, info);
        if let Some(inner) = Arc::get_mut(&mut ctx.inner) {
            inner.offered = Some(Offered {
                features: adapter.features(),
                cooperative_matrices: adapter.cooperative_matrix_properties(),
            });
        }
        // On a device we own, route uncaptured errors into the context instead of
        // wgpu's default handler, which panics.
        let slot = ctx.inner.uncaptured.clone();
        ctx.inner
            .device
            .on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                let mut s = slot.lock().unwrap_or_else(|p| p.into_inner());
                if s.is_none() {
                    *s = Some(e.to_string());
                }
            }));
        Ok(ctx)
    }

    /// Wraps a device the caller created (e.g. the one their renderer uses). The engine
    /// only creates buffers, pipelines and command buffers on it; it does not install an
    /// error handler (the caller's stays in force).
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo) -> Self {
        Self {
            inner: Arc::new(Inner {
                device,
                queue,
                info,
                modules: Mutex::new(HashMap::new()),
                pipelines: Mutex::new(HashMap::new()),
                uncaptured: Arc::new(Mutex::new(None)),
                offered: None,
            }),
        }
    }

    /// The wgpu device.
    pub fn device(&self) -> &wgpu::Device {
        &self.inner.device
    }

    /// The wgpu queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.inner.queue
    }

    /// Adapter name, backend, device type, driver.
    pub fn info(&self) -> &wgpu::AdapterInfo {
        &self.inner.info
    }

    /// The device's limits.
    pub fn limits(&self) -> wgpu::Limits {
        self.inner.device.limits()
    }

    /// The device's enabled features (on a caller's device, what the caller asked for).
    pub fn features(&self) -> wgpu::Features {
        self.inner.device.features()
    }

    /// Whether the device can write GPU timestamps (for per-stage timing).
    pub fn has_timestamps(&self) -> bool {
        self.inner
            .device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY)
    }

    /// Blocks until all submitted work is done.
    pub fn wait(&self) -> Result<()> {
        self.inner
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Gpu(format!("poll: {e}")))?;
        self.take_error()
    }

    /// Returns (and clears) the first uncaptured wgpu error seen on this context's own device.
    pub fn take_error(&self) -> Result<()> {
        let mut s = self
            .inner
            .uncaptured
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        match s.take() {
            Some(msg) => Err(Error::Gpu(msg)),
            None => Ok(()),
        }
    }

    /// What the adapter offered when this context opened it (`None` for a caller's
    /// device, see [`Context::from_device`]).
    pub fn offered(&self) -> Option<&Offered> {
        self.inner.offered.as_ref()
    }

    /// Whether the device can run [`Precision::F16`] kernels (`SHADER_F16` enabled).
    pub fn has_f16(&self) -> bool {
        self.features().contains(wgpu::Features::SHADER_F16)
    }

    /// The shader module for `shaders/<file>` at f32, validated with naga and cached.
    pub fn module(&self, file: &'static str) -> Result<Arc<wgpu::ShaderModule>> {
        self.module_with(file, Precision::F32)
    }

    /// [`Context::module`] at `precision` (see [`shaders::source_with`]).
    pub fn module_with(
        &self,
        file: &'static str,
        precision: Precision,
    ) -> Result<Arc<wgpu::ShaderModule>> {
        let mut modules = self.inner.modules.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(m) = modules.get(&(file, precision)) {
            return Ok(m.clone());
        }
        if precision == Precision::F16 && !self.has_f16() {
            return Err(Error::Gpu(format!(
                "shaders/{file} at f16: the device `{}` lacks SHADER_F16",
                self.info().name
            )));
        }
        let src = shaders::source_with(file, precision)?;
        shaders::validate(file, &src)?;
        let module = self
            .inner
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(file),
                source: wgpu::ShaderSource::Wgsl(src),
            });
        let m = Arc::new(module);
        modules.insert((file, precision), m.clone());
        Ok(m)
    }

    /// The compute pipeline for `entry` in `shaders/<file>` with WGSL `override`
    /// constants set, compiled once and cached (layout derived from the shader).
    pub fn pipeline(
        &self,
        file: &'static str,
        entry: &'static str,
        constants: &[(&'static str, u64)],
    ) -> Result<Arc<wgpu::ComputePipeline>> {
        self.pipeline_with(file, entry, constants, Precision::F32)
    }

    /// [`Context::pipeline`] with activations at `precision`.
    pub fn pipeline_with(
        &self,
        file: &'static str,
        entry: &'static str,
        constants: &[(&'static str, u64)],
        precision: Precision,
    ) -> Result<Arc<wgpu::ComputePipeline>> {
        let key = PipelineKey {
            file,
            entry,
            constants: constants.to_vec(),
            precision,
        };
        if let Some(p) = self
            .inner
            .pipelines
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(&key)
        {
            return Ok(p.clone());
        }
        let module = self.module_with(file, precision)?;
        let consts: Vec<(&str, f64)> = constants.iter().map(|(k, v)| (*k, *v as f64)).collect();
        let scope = self
            .inner
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        let pipeline =
            self.inner
                .device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: None,
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &consts,
                        // Kernels initialise the workgroup memory they read.
                        zero_initialize_workgroup_memory: false,
                    },
                    cache: None,
                });
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(Error::Shader {
                file: format!("shaders/{file}"),
                line: 0,
                column: 0,
                message: format!("pipeline `{entry}`: {err}"),
            });
        }
        let p = Arc::new(pipeline);
        self.inner
            .pipelines
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(key, p.clone());
        Ok(p)
    }

    /// Number of pipelines compiled so far (for tests and diagnostics).
    pub fn pipeline_count(&self) -> usize {
        self.inner
            .pipelines
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .len()
    }
}
