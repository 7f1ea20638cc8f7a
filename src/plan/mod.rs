//! Planning and replaying a forward pass on the GPU.
//!
//! A [`Plan`] is made once per (model, batch, H, W): tensors are assigned to pooled
//! buffers by lifetime, every dispatch gets its bind group and its slot in one uniform
//! buffer, and pipelines come from the context's cache. Running it uploads the input,
//! records every dispatch (one compute pass per stage, for per-stage timing) and the
//! output copies into one command buffer, submits once and reads back only `rv` and
//! `mask_logits`.

mod build;
pub mod choose;
pub mod graph;
pub mod kernels;
pub mod network;
pub mod ops;
pub mod tuning;

use std::sync::Arc;

use wgpu::util::DeviceExt;

use crate::error::{Error, Result};
use crate::gpu::Context;
use graph::Graph;

struct Dispatch {
    pipeline: Arc<wgpu::ComputePipeline>,
    bind_group: wgpu::BindGroup,
    groups: [u32; 3],
    /// `file:entry`, for [`Plan::profile_kernels`].
    kernel: String,
    flops: u64,
}

/// Host-timed totals of one kernel in one stage ([`Plan::profile_kernels`]).
#[derive(Clone, Debug)]
pub struct KernelTime {
    /// Stage name.
    pub stage: String,
    /// `shader file:entry point`.
    pub kernel: String,
    /// Dispatches per run.
    pub count: usize,
    /// Summed milliseconds (each dispatch submitted and waited for on its own).
    pub ms: f64,
    /// Summed floating-point operations.
    pub flops: u64,
}

/// A stage of the pass: consecutive dispatches recorded into one compute pass.
struct Stage {
    name: String,
    range: std::ops::Range<usize>,
}

/// Per-stage GPU time of one run, in milliseconds.
#[derive(Clone, Debug, Default)]
pub struct StageTimes {
    /// `(stage, ms)` in execution order.
    pub stages: Vec<(String, f64)>,
    /// Whether the times come from GPU timestamp queries (else host-side timing of the
    /// whole submission is all that is known and `stages` is empty).
    pub gpu_timestamps: bool,
}

/// Adds `add`'s per-stage times to `acc` stage by stage (`acc` empty: takes `add`).
pub fn add_stage_times(acc: &mut Vec<(String, f64)>, add: &[(String, f64)]) {
    if acc.is_empty() {
        acc.extend_from_slice(add);
    } else {
        for (a, (_, ms)) in acc.iter_mut().zip(add) {
            a.1 += ms;
        }
    }
}

/// Adds `k` into the entry of `acc` with the same stage and kernel (first-use order).
pub fn add_kernel_time(acc: &mut Vec<KernelTime>, k: KernelTime) {
    match acc
        .iter_mut()
        .find(|t| t.stage == k.stage && t.kernel == k.kernel)
    {
        Some(t) => {
            t.count += k.count;
            t.ms += k.ms;
            t.flops += k.flops;
        }
        None => acc.push(k),
    }
}

/// A planned forward pass bound to GPU buffers.
pub struct Plan {
    ctx: Context,
    dispatches: Vec<Dispatch>,
    stages: Vec<Stage>,
    buffers: Vec<wgpu::Buffer>,
    _weights: wgpu::Buffer,
    _uniforms: wgpu::Buffer,
    _textures: Vec<wgpu::Texture>,
    staging: wgpu::Buffer,
    /// `(buffer, bytes, element bytes)` of each output, in plan order.
    outputs: Vec<(usize, u64, usize)>,
    /// `(buffer, elements, element bytes)` of each input, in plan order.
    inputs: Vec<(usize, usize, usize)>,
    gpu_bytes: u64,
    flops: u64,
    mults: u64,
    timestamps: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer)>,
    /// `(tensor, buffer)` of every pinned tensor, for [`Plan::pinned_buffer`].
    pinned: Vec<(usize, usize)>,
}

impl Plan {
    /// Materialises `graph`: `input` is the pinned tensor written before each run,
    /// `outputs` the pinned tensors read back after it.
    pub fn new(
        ctx: &Context,
        graph: &Graph,
        weights: &[f32],
        inputs: &[usize],
        outputs: &[usize],
    ) -> Result<Self> {
        let device = ctx.device();
        let limits = ctx.limits();
        let layout = graph::assign_buffers(graph);
        let (assign, sizes) = (&layout.buffer, &layout.sizes);
        let tensor_bytes: Vec<u64> = graph.tensors.iter().map(|t| t.bytes() as u64).collect();
        let wbytes = build::check_sizes(graph, &layout, weights.len(), &limits)?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let buffers = build::arena_buffers(device, sizes, limits.max_buffer_size);
        let weights_buf = build::weights_buffer(device, weights);
        let (textures, views) = build::textures(device, graph);
        let (ubytes, uoffs) = build::uniform_bytes(graph, &limits);
        let uniforms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("uniforms"),
            contents: &ubytes,
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bufs = build::Bound {
            arena: &buffers,
            layout: &layout,
            bytes: &tensor_bytes,
            weights: &weights_buf,
            uniforms: &uniforms,
            textures: &views,
        };
        let dispatches = graph
            .ops
            .iter()
            .enumerate()
            .map(|(i, op)| build::dispatch(ctx, i, op, &bufs, uoffs[i], &limits, graph.precision))
            .collect::<Result<Vec<_>>>()?;
        let stages = build::stages(graph);
        let outputs: Vec<(usize, u64, usize)> = outputs
            .iter()
            .map(|&t| {
                let info = &graph.tensors[t];
                (assign[t], info.bytes() as u64, info.elem_bytes)
            })
            .collect();
        let out_total: u64 = outputs.iter().map(|o| o.1.div_ceil(4) * 4).sum();
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("staging"),
            size: out_total.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let timestamps = (ctx.has_timestamps() && !stages.is_empty())
            .then(|| build::timestamp_buffers(device, 2 * stages.len() as u32));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("allocating the plan's buffers: {e}")));
        }
        let tex_bytes: u64 = graph.textures.iter().map(|t| t.bytes()).sum();
        let gpu_bytes = sizes.iter().map(|&n| n as u64).sum::<u64>()
            + wbytes
            + ubytes.len() as u64
            + out_total
            + tex_bytes;
        Ok(Self {
            ctx: ctx.clone(),
            dispatches,
            stages,
            buffers,
            _weights: weights_buf,
            _uniforms: uniforms,
            _textures: textures,
            staging,
            outputs,
            inputs: inputs
                .iter()
                .map(|&t| (assign[t], graph.tensors[t].len, graph.tensors[t].elem_bytes))
                .collect(),
            gpu_bytes,
            flops: graph.flops(),
            mults: graph.mults(),
            timestamps,
            pinned: (0..graph.tensors.len())
                .filter(|&t| graph.tensors[t].pinned)
                .map(|t| (t, assign[t]))
                .collect(),
        })
    }

    /// GPU memory held by the plan (arena buffers, weights, uniforms, staging, textures),
    /// bytes.
    pub fn gpu_bytes(&self) -> u64 {
        self.gpu_bytes
    }

    /// Floating-point operations of one run.
    pub fn flops(&self) -> u64 {
        self.flops
    }

    /// Multiplications of one run, of the forms chosen ([`graph::Graph::mults`]).
    pub fn mults(&self) -> u64 {
        self.mults
    }

    /// Number of dispatches per run.
    pub fn dispatch_count(&self) -> usize {
        self.dispatches.len()
    }

    /// `(stage, dispatches)` in execution order.
    pub fn stage_dispatches(&self) -> Vec<(String, usize)> {
        self.stages
            .iter()
            .map(|s| (s.name.clone(), s.range.len()))
            .collect()
    }

    /// The buffer holding pinned tensor `t` (from offset 0; `None` if `t` is not pinned),
    /// so a caller can chain plans with GPU-side copies (see `crate::stream`).
    pub fn pinned_buffer(&self, t: usize) -> Option<&wgpu::Buffer> {
        self.pinned
            .iter()
            .find(|p| p.0 == t)
            .map(|p| &self.buffers[p.1])
    }

    /// Records every dispatch into `enc` (one compute pass per stage, no timestamps, no
    /// upload or readback): for callers that write the pinned inputs and copy the
    /// outputs themselves around it.
    pub fn record(&self, enc: &mut wgpu::CommandEncoder) {
        for stage in &self.stages {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(&stage.name),
                timestamp_writes: None,
            });
            for d in &self.dispatches[stage.range.clone()] {
                pass.set_pipeline(&d.pipeline);
                pass.set_bind_group(0, &d.bind_group, &[]);
                pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
            }
        }
    }

    /// Host-side per-stage timing for adapters without timestamp queries: each stage is
    /// submitted on its own and waited for, so the numbers include submission overhead
    /// and are for profiling, not for latency (use [`Plan::run`] for that).
    pub fn profile_stages(&self, inputs: &[&[f32]]) -> Result<Vec<(String, f64)>> {
        self.upload_for_profile(inputs)?;
        let mut out = Vec::new();
        for stage in &self.stages {
            let t = std::time::Instant::now();
            self.submit_and_wait(&stage.name, &self.dispatches[stage.range.clone()])?;
            out.push((stage.name.clone(), t.elapsed().as_secs_f64() * 1e3));
        }
        Ok(out)
    }

    /// Host-side time per kernel and stage: every dispatch is submitted and waited for
    /// on its own (so each includes one submission's overhead), summed by
    /// `(stage, file:entry)` in first-use order. For finding where the time goes, not
    /// for latency.
    pub fn profile_kernels(&self, inputs: &[&[f32]]) -> Result<Vec<KernelTime>> {
        self.upload_for_profile(inputs)?;
        let mut out: Vec<KernelTime> = Vec::new();
        for stage in &self.stages {
            for d in &self.dispatches[stage.range.clone()] {
                let t = std::time::Instant::now();
                self.submit_and_wait(&d.kernel, std::slice::from_ref(d))?;
                let k = KernelTime {
                    stage: stage.name.clone(),
                    kernel: d.kernel.clone(),
                    count: 1,
                    ms: t.elapsed().as_secs_f64() * 1e3,
                    flops: d.flops,
                };
                add_kernel_time(&mut out, k);
            }
        }
        Ok(out)
    }

    fn submit_and_wait(&self, label: &str, dispatches: &[Dispatch]) -> Result<()> {
        let ctx = &self.ctx;
        let mut enc = ctx
            .device()
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(label),
                timestamp_writes: None,
            });
            for d in dispatches {
                pass.set_pipeline(&d.pipeline);
                pass.set_bind_group(0, &d.bind_group, &[]);
                pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
            }
        }
        ctx.queue().submit(Some(enc.finish()));
        ctx.wait()
    }

    fn upload_for_profile(&self, inputs: &[&[f32]]) -> Result<()> {
        let ctx = &self.ctx;
        for (&(b, len, eb), data) in self.inputs.iter().zip(inputs) {
            if data.len() != len {
                return Err(Error::Shape(format!(
                    "input has {} values, the plan expects {len}",
                    data.len()
                )));
            }
            ctx.queue()
                .write_buffer(&self.buffers[b], 0, &element_bytes(data, eb));
        }
        ctx.wait()
    }

    /// Runs the pass on `inputs` (one slice per input tensor, in plan order) and returns
    /// each output tensor's values.
    pub fn run(&self, inputs: &[&[f32]]) -> Result<Vec<Vec<f32>>> {
        pollster::block_on(self.run_async(inputs)).map(|(o, _)| o)
    }

    /// Runs the pass and also returns per-stage GPU times where timestamps exist.
    pub fn run_timed(&self, inputs: &[&[f32]]) -> Result<(Vec<Vec<f32>>, StageTimes)> {
        pollster::block_on(self.run_async(inputs))
    }

    /// Async form of [`Plan::run_timed`]: awaits the buffer mapping instead of blocking
    /// (the caller's executor must poll the device, or another thread must).
    pub async fn run_async(&self, inputs: &[&[f32]]) -> Result<(Vec<Vec<f32>>, StageTimes)> {
        if inputs.len() != self.inputs.len() {
            return Err(Error::Shape(format!(
                "{} inputs given, the plan has {}",
                inputs.len(),
                self.inputs.len()
            )));
        }
        let ctx = &self.ctx;
        for (i, (&(b, len, eb), data)) in self.inputs.iter().zip(inputs).enumerate() {
            if data.len() != len {
                return Err(Error::Shape(format!(
                    "input {i} has {} values, the plan expects {len}",
                    data.len()
                )));
            }
            ctx.queue()
                .write_buffer(&self.buffers[b], 0, &element_bytes(data, eb));
        }
        let mut enc = ctx
            .device()
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("forward"),
            });
        for (si, stage) in self.stages.iter().enumerate() {
            let tw = self
                .timestamps
                .as_ref()
                .map(|(qs, _, _)| wgpu::ComputePassTimestampWrites {
                    query_set: qs,
                    beginning_of_pass_write_index: Some(2 * si as u32),
                    end_of_pass_write_index: Some(2 * si as u32 + 1),
                });
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(&stage.name),
                timestamp_writes: tw,
            });
            for d in &self.dispatches[stage.range.clone()] {
                pass.set_pipeline(&d.pipeline);
                pass.set_bind_group(0, &d.bind_group, &[]);
                pass.dispatch_workgroups(d.groups[0], d.groups[1], d.groups[2]);
            }
        }
        let mut off = 0;
        for &(b, len, _) in &self.outputs {
            // Copies are whole 4-byte words (an odd f16 count reads one pad element).
            let len = len.div_ceil(4) * 4;
            enc.copy_buffer_to_buffer(&self.buffers[b], 0, &self.staging, off, len);
            off += len;
        }
        if let Some((qs, resolve, read)) = &self.timestamps {
            let n = 2 * self.stages.len() as u32;
            enc.resolve_query_set(qs, 0..n, resolve, 0);
            enc.copy_buffer_to_buffer(resolve, 0, read, 0, n as u64 * 8);
        }
        ctx.queue().submit(Some(enc.finish()));
        let bytes = crate::gpu::map_and_copy_async(ctx, &self.staging).await?;
        let mut outs = Vec::new();
        let mut start = 0usize;
        for &(_, len, eb) in &self.outputs {
            outs.push(element_values(&bytes[start..start + len as usize], eb));
            start += (len as usize).div_ceil(4) * 4;
        }
        let mut times = StageTimes::default();
        if let Some((_, _, read)) = &self.timestamps {
            let raw = crate::gpu::map_and_copy_async(ctx, read).await?;
            let ticks: &[u64] = bytemuck::cast_slice(&raw);
            let period = ctx.queue().get_timestamp_period() as f64;
            times.gpu_timestamps = true;
            for (i, s) in self.stages.iter().enumerate() {
                let dt = ticks[2 * i + 1].saturating_sub(ticks[2 * i]) as f64 * period / 1e6;
                times.stages.push((s.name.clone(), dt));
            }
        }
        Ok((outs, times))
    }
}

/// `data` as the bytes of a tensor with `eb`-byte elements (f32, or f16 rounded to
/// nearest), in whole 4-byte words (`write_buffer` takes nothing else; an odd f16
/// count gets a zero pad element, inside the buffer, which is word-rounded too).
pub(crate) fn element_bytes(data: &[f32], eb: usize) -> std::borrow::Cow<'_, [u8]> {
    if eb == 2 {
        let mut h: Vec<half::f16> = data.iter().map(|&v| half::f16::from_f32(v)).collect();
        if h.len() % 2 == 1 {
            h.push(half::f16::ZERO);
        }
        std::borrow::Cow::Owned(bytemuck::cast_slice(&h).to_vec())
    } else {
        std::borrow::Cow::Borrowed(bytemuck::cast_slice(data))
    }
}

/// The values of a tensor's bytes with `eb`-byte elements, as f32.
fn element_values(bytes: &[u8], eb: usize) -> Vec<f32> {
    if eb == 2 {
        bytes
            .chunks_exact(2)
            .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
            .collect()
    } else {
        bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }
}
