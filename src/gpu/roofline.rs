//! The adapter's roofline: the multiply-add rate and storage bandwidth it can actually
//! reach, measured with `shaders/roofline.wgsl`, so a kernel's GFLOP/s can be read as a
//! share of what the device does rather than of a datasheet (`atppnet bench --roofline`,
//! and `bench --kernels` prints every kernel's share).
//!
//! Rates are host-timed: one submission of `reps` dispatches, waited for, calibrated
//! until a submission takes at least [`MIN_SUBMIT_S`], median of [`RUNS`]. The timing
//! includes one submission's overhead, which at that length is well under 1%.
//!
//! Each multiply-add invocation runs [`ITERS`] iterations, not more: software adapters
//! (lavapipe, llvmpipe) run an invocation as a loop on one CPU thread, so a long loop
//! only makes one dispatch long; the count of dispatches per submission scales instead.

use std::time::Instant;

use super::{dispatch_once, storage_buffer, uniform_buffer, Context, Precision};
use crate::error::Result;

/// Multiply-add iterations per invocation (64 floating-point operations each).
pub const ITERS: u32 = 1024;
/// Workgroups per multiply-add dispatch (64 invocations each): 4.3 GFLOP per dispatch.
const MAD_GROUPS: u32 = 1024;
/// Workgroups per load dispatch (64 invocations, [`ITERS`] loads each).
const LOAD_GROUPS: u32 = 256;
/// vec4s of `src` the load kernels read from (1 MiB: cache resident; `load_addr` masks
/// with it).
const LOAD_WINDOW: u32 = 65536;
/// Timed submissions; the median is reported.
pub const RUNS: usize = 5;
/// A timed submission is lengthened (more dispatches) until it takes this long.
pub const MIN_SUBMIT_S: f64 = 0.1;
/// Most dispatches in one submission (bounds the calibration on a very fast device).
const MAX_REPS: u32 = 1 << 14;

/// What [`measure`] found. GFLOP/s count 2 operations per multiply-add.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Roofline {
    /// The adapter's name.
    pub adapter: String,
    /// f32 `fma()`, GFLOP/s.
    pub fma_f32_gflops: f64,
    /// f32 `a * b + c` written as two operations, GFLOP/s.
    pub mul_add_f32_gflops: f64,
    /// f16 `fma()`, GFLOP/s (`None` without `SHADER_F16`).
    pub fma_f16_gflops: Option<f64>,
    /// f16 `a * b + c`, GFLOP/s (`None` without `SHADER_F16`).
    pub mul_add_f16_gflops: Option<f64>,
    /// f32 `fma()` with one multiply-add per write of each loop-carried accumulator
    /// (the others chain four), GFLOP/s: what a kernel loop that updates its
    /// accumulators once per multiply-add is bounded by (lavapipe: 2.6x below the rest).
    pub fma_single_f32_gflops: f64,
    /// Scalar f32 storage loads at an address that differs per invocation, 1e9
    /// invocation-loads per second.
    pub load_scalar_gps: f64,
    /// vec4 storage loads at an address that differs per invocation, 1e9 per second.
    pub load_vec4_gps: f64,
    /// vec4 storage loads at an address the workgroup shares (uniform), 1e9 per second.
    pub load_uniform_gps: f64,
    /// rgba32float texel fetches (`textureLoad`, 4 floats each) at an address that
    /// differs per invocation, 1e9 per second.
    pub load_texel_gps: f64,
    /// Storage-buffer copy bandwidth, GB/s (bytes read plus bytes written, 1e9 per GB).
    pub copy_gbps: f64,
    /// Bytes the copy moved per dispatch.
    pub copy_bytes: u64,
}

impl Roofline {
    /// The best multiply-add rate at `precision` (either form), GFLOP/s: what a
    /// kernel's rate is a share of.
    pub fn peak_gflops(&self, precision: Precision) -> f64 {
        match precision {
            Precision::F32 => self.fma_f32_gflops.max(self.mul_add_f32_gflops),
            Precision::F16 => self
                .fma_f16_gflops
                .unwrap_or(0.0)
                .max(self.mul_add_f16_gflops.unwrap_or(0.0)),
        }
    }
}

/// Measures `ctx`'s adapter (a few seconds on lavapipe). f16 only where the device has
/// `SHADER_F16`.
pub fn measure(ctx: &Context) -> Result<Roofline> {
    let f16 = ctx.has_f16();
    let mad = |entry: &'static str, p: Precision| -> Result<Option<f64>> {
        if p == Precision::F16 && !f16 {
            return Ok(None);
        }
        let flops = MAD_GROUPS as f64 * 64.0 * ITERS as f64 * 64.0;
        let s = time_kernel(ctx, entry, p, MAD_GROUPS, 0)?;
        Ok(Some(flops / s / 1e9))
    };
    let fma_f32 = mad("mad_fma", Precision::F32)?.unwrap_or(0.0);
    let mul_add_f32 = mad("mad_mul_add", Precision::F32)?.unwrap_or(0.0);
    let fma_f16 = mad("mad_fma", Precision::F16)?;
    let mul_add_f16 = mad("mad_mul_add", Precision::F16)?;
    let single = mad("mad_single", Precision::F32)?.unwrap_or(0.0);
    let loads = |entry: &'static str| -> Result<f64> {
        let s = time_kernel(ctx, entry, Precision::F32, LOAD_GROUPS, LOAD_WINDOW)?;
        Ok(LOAD_GROUPS as f64 * 64.0 * ITERS as f64 / s / 1e9)
    };
    // 64 MiB each way, or half the binding limit where that is lower.
    let max = ctx.limits().max_storage_buffer_binding_size;
    let bytes = (64u64 << 20).min(max / 2) & !15;
    let n = (bytes / 16) as u32;
    let s = time_kernel(ctx, "stream_copy", Precision::F32, 1024, n)?;
    Ok(Roofline {
        adapter: ctx.info().name.clone(),
        fma_f32_gflops: fma_f32,
        mul_add_f32_gflops: mul_add_f32,
        fma_f16_gflops: fma_f16,
        mul_add_f16_gflops: mul_add_f16,
        fma_single_f32_gflops: single,
        load_scalar_gps: loads("load_scalar")?,
        load_vec4_gps: loads("load_vec4")?,
        load_uniform_gps: loads("load_uniform")?,
        load_texel_gps: loads("load_texel")?,
        copy_gbps: 2.0 * bytes as f64 / s / 1e9,
        copy_bytes: 2 * bytes,
    })
}

/// Median seconds of one dispatch of `entry` over `groups` workgroups (`n` vec4s for the
/// copy), from submissions of calibrated length.
fn time_kernel(
    ctx: &Context,
    entry: &'static str,
    p: Precision,
    groups: u32,
    n: u32,
) -> Result<f64> {
    let k = Kernel::new(ctx, entry, p, groups, n)?;
    // First submission compiles and warms up; then lengthen until it is long enough.
    k.submit(1)?;
    let mut reps = 1u32;
    let mut s = k.submit(reps)?;
    while s < MIN_SUBMIT_S && reps < MAX_REPS {
        let grow = (MIN_SUBMIT_S / s.max(1e-6) * 1.2).ceil().clamp(2.0, 64.0) as u32;
        reps = (reps * grow).min(MAX_REPS);
        s = k.submit(reps)?;
    }
    let mut times = Vec::with_capacity(RUNS);
    for _ in 0..RUNS {
        times.push(k.submit(reps)? / reps as f64);
    }
    times.sort_by(f64::total_cmp);
    Ok(times[RUNS / 2])
}

/// What one f32 multiply-add dispatch of `entry` (`mad_fma`, `mad_mul_add`, `mad_single`) over
/// `groups` workgroups stored: one value per invocation, the sum of its 32 lanes after
/// [`ITERS`] iterations (tests compare it with the same recurrence on the CPU, which
/// shows the loop ran and was not optimised away).
pub fn mad_values(ctx: &Context, entry: &'static str, groups: u32) -> Result<Vec<f32>> {
    let k = Kernel::new(ctx, entry, Precision::F32, groups, 0)?;
    k.submit(1)?;
    super::read_f32(ctx, &k.sink, 0, (k.gx * k.gy * 64) as usize)
}

/// One roofline kernel's pipeline, buffers and grid.
struct Kernel<'a> {
    ctx: &'a Context,
    entry: &'static str,
    pipeline: std::sync::Arc<wgpu::ComputePipeline>,
    params: wgpu::Buffer,
    sink: wgpu::Buffer,
    src: wgpu::Buffer,
    dst: wgpu::Buffer,
    /// The texel fetches' 256 x 256 texture (zeros).
    tex: wgpu::TextureView,
    gx: u32,
    gy: u32,
}

impl<'a> Kernel<'a> {
    fn new(
        ctx: &'a Context,
        entry: &'static str,
        p: Precision,
        groups: u32,
        n: u32,
    ) -> Result<Self> {
        let pipeline = ctx.pipeline_with("roofline.wgsl", entry, &[], p)?;
        let max_x = ctx.limits().max_compute_workgroups_per_dimension.max(1);
        let (gx, gy) = (groups.min(max_x), groups.div_ceil(max_x));
        let params = uniform_buffer(
            ctx,
            bytemuck::cast_slice(&[n, ITERS, gx, 0u32]),
            "roofline params",
        );
        let len = (n as u64 * 16).max(16);
        Ok(Self {
            ctx,
            entry,
            pipeline,
            params,
            sink: storage_buffer(ctx, gx as u64 * gy as u64 * 64 * 4, "roofline sink")?,
            src: storage_buffer(ctx, len, "roofline src")?,
            dst: storage_buffer(ctx, len, "roofline dst")?,
            tex: texel_texture(ctx),
            gx,
            gy,
        })
    }

    /// Seconds for one submission of `reps` dispatches, waited for.
    fn submit(&self, reps: u32) -> Result<f64> {
        let ctx = self.ctx;
        let mut enc = ctx.device().create_command_encoder(&Default::default());
        let entries = [
            bind(0, &self.params),
            bind(1, &self.sink),
            bind(2, &self.src),
            bind(3, &self.dst),
            wgpu::BindGroupEntry {
                binding: 4,
                resource: wgpu::BindingResource::TextureView(&self.tex),
            },
        ];
        // Only the bindings the entry point uses are in its derived layout.
        let used: Vec<_> = entries
            .into_iter()
            .filter(|e| match self.entry {
                "stream_copy" => matches!(e.binding, 0 | 2 | 3),
                "load_texel" => matches!(e.binding, 0 | 1 | 4),
                x if x.starts_with("load_") => e.binding <= 2,
                _ => e.binding <= 1,
            })
            .collect();
        for _ in 0..reps {
            dispatch_once(ctx, &mut enc, &self.pipeline, &used, (self.gx, self.gy));
        }
        let t = Instant::now();
        ctx.queue().submit([enc.finish()]);
        ctx.wait()?;
        Ok(t.elapsed().as_secs_f64())
    }
}

/// The 256 x 256 rgba32float texture `load_texel` reads (1 MiB, like the load window).
fn texel_texture(ctx: &Context) -> wgpu::TextureView {
    let t = ctx.device().create_texture(&wgpu::TextureDescriptor {
        label: Some("roofline texels"),
        size: wgpu::Extent3d {
            width: 256,
            height: 256,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba32Float,
        usage: wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    t.create_view(&Default::default())
}

fn bind(binding: u32, b: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: b.as_entire_binding(),
    }
}
