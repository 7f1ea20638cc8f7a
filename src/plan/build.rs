//! The steps of [`super::Plan::new`]: size checks against the adapter's limits, the
//! arena, weight and uniform buffers, one bind group per dispatch, stages, timestamps.

use std::sync::Arc;

use wgpu::util::DeviceExt;

use super::graph::{Graph, Layout, OpDesc, Res};
use super::{Dispatch, Stage};
use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::model::pack::UNIFORM_WINDOW_FLOATS;

/// Checks every bound tensor and the packed weights against
/// `max_storage_buffer_binding_size` before anything is allocated; returns the weight
/// buffer's size in bytes.
pub(super) fn check_sizes(
    graph: &Graph,
    layout: &Layout,
    weight_floats: usize,
    limits: &wgpu::Limits,
) -> Result<u64> {
    let max_binding = limits.max_storage_buffer_binding_size;
    for (t, info) in graph.tensors.iter().enumerate() {
        let bytes = info.bytes() as u64;
        if layout.buffer[t] != usize::MAX && bytes > max_binding {
            return Err(Error::Limit {
                limit: "max_storage_buffer_binding_size",
                have: max_binding,
                need: bytes,
                what: format!("tensor `{}`", info.name),
            });
        }
    }
    for t in &graph.textures {
        let dim = limits.max_texture_dimension_2d as u64;
        let checks = [
            (
                "max_texture_dimension_2d",
                dim,
                t.width.max(t.height) as u64,
            ),
            (
                "max_texture_array_layers",
                limits.max_texture_array_layers as u64,
                t.layers as u64,
            ),
        ];
        for (limit, have, need) in checks {
            if need > have {
                return Err(Error::Limit {
                    limit,
                    have,
                    need,
                    what: format!("a {}x{}x{} texture", t.width, t.height, t.layers),
                });
            }
        }
    }
    let wbytes = padded_weight_floats(weight_floats) as u64 * 4;
    if wbytes > max_binding {
        return Err(Error::Limit {
            limit: "max_storage_buffer_binding_size",
            have: max_binding,
            need: wbytes,
            what: "the packed weights".into(),
        });
    }
    Ok(wbytes)
}

/// Zero padding at the end of the weights: a uniform window (64 KiB) may start at the
/// last block, and 4-channel kernels read (and discard) weights up to 3 channels past a
/// tensor's end. Rounded to whole vec4s: kernels may bind it as `array<vec4<f32>>`.
fn padded_weight_floats(n: usize) -> usize {
    n.div_ceil(4) * 4 + UNIFORM_WINDOW_FLOATS
}

/// One storage buffer per arena slot (`sizes` in bytes).
pub(super) fn arena_buffers(
    device: &wgpu::Device,
    sizes: &[usize],
    max_buffer: u64,
) -> Vec<wgpu::Buffer> {
    sizes
        .iter()
        .enumerate()
        .map(|(i, &n)| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(&format!("arena{i}")),
                // Whole 4-byte words: f16 kernels may address a tensor as u32 pairs.
                size: (n as u64)
                    .div_ceil(4)
                    .saturating_mul(4)
                    .clamp(16, max_buffer),
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })
        .collect()
}

/// The graph's textures (rgba32float 2D arrays, sampled and written as storage), each
/// with the one view both kinds of binding use.
pub(super) fn textures(
    device: &wgpu::Device,
    graph: &Graph,
) -> (Vec<wgpu::Texture>, Vec<wgpu::TextureView>) {
    let textures: Vec<wgpu::Texture> = graph
        .textures
        .iter()
        .enumerate()
        .map(|(i, t)| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(&format!("texture{i}")),
                size: wgpu::Extent3d {
                    width: t.width,
                    height: t.height,
                    depth_or_array_layers: t.layers,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::STORAGE_BINDING,
                view_formats: &[],
            })
        })
        .collect();
    let views = textures
        .iter()
        .map(|t| {
            t.create_view(&wgpu::TextureViewDescriptor {
                // An array view even with one layer: the kernels declare arrays.
                dimension: Some(wgpu::TextureViewDimension::D2Array),
                ..Default::default()
            })
        })
        .collect();
    (textures, views)
}

/// The packed weights, zero-padded (see [`padded_weight_floats`]), bound both as
/// storage and as uniform windows.
pub(super) fn weights_buffer(device: &wgpu::Device, weights: &[f32]) -> wgpu::Buffer {
    let mut padded = Vec::with_capacity(padded_weight_floats(weights.len()));
    padded.extend_from_slice(weights);
    padded.resize(padded_weight_floats(weights.len()), 0.0);
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("weights"),
        contents: bytemuck::cast_slice(&padded),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::UNIFORM,
    })
}

/// All uniform blocks in one buffer, each at an aligned offset: the bytes and each
/// op's offset.
pub(super) fn uniform_bytes(graph: &Graph, limits: &wgpu::Limits) -> (Vec<u8>, Vec<u64>) {
    let align = limits.min_uniform_buffer_offset_alignment.max(16) as usize;
    let mut ubytes: Vec<u8> = Vec::new();
    let mut uoffs = Vec::with_capacity(graph.ops.len());
    for op in &graph.ops {
        let off = ubytes.len().div_ceil(align) * align;
        ubytes.resize(off, 0);
        uoffs.push(off as u64);
        ubytes.extend_from_slice(&op.params);
    }
    ubytes.resize(ubytes.len().max(16).div_ceil(16) * 16, 0);
    (ubytes, uoffs)
}

/// The buffers a dispatch's bindings refer to.
pub(super) struct Bound<'a> {
    /// Arena buffers.
    pub arena: &'a [wgpu::Buffer],
    /// Where each tensor lives.
    pub layout: &'a Layout,
    /// Each tensor's size in bytes (its binding's size).
    pub bytes: &'a [u64],
    /// The packed weights.
    pub weights: &'a wgpu::Buffer,
    /// All uniform blocks.
    pub uniforms: &'a wgpu::Buffer,
    /// The graph's textures' views.
    pub textures: &'a [wgpu::TextureView],
}

fn resource<'a>(b: &Bound<'a>, r: &Res) -> wgpu::BindingResource<'a> {
    match r {
        // A tensor binds as its own range (whole 4-byte words: f16 kernels may touch
        // a tensor's last element as half of a word).
        Res::T(t) => wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: &b.arena[b.layout.buffer[*t]],
            offset: b.layout.offset[*t],
            size: wgpu::BufferSize::new(b.bytes[*t].div_ceil(4) * 4),
        }),
        Res::Weights => b.weights.as_entire_binding(),
        Res::WeightsUniform(off) => wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: b.weights,
            offset: *off as u64 * 4,
            size: wgpu::BufferSize::new(UNIFORM_WINDOW_FLOATS as u64 * 4),
        }),
        Res::Tex(i) => wgpu::BindingResource::TextureView(&b.textures[*i]),
    }
}

/// Dispatch `i`: its pipeline (from the context's cache), its bind group (the op's
/// bindings plus its uniform block at `uoff`), its grid checked against the limits.
pub(super) fn dispatch(
    ctx: &Context,
    i: usize,
    op: &OpDesc,
    b: &Bound<'_>,
    uoff: u64,
    limits: &wgpu::Limits,
    precision: crate::gpu::Precision,
) -> Result<Dispatch> {
    let pipeline: Arc<wgpu::ComputePipeline> =
        ctx.pipeline_with(op.file, op.entry, &op.constants, precision)?;
    let layout = pipeline.get_bind_group_layout(0);
    let mut entries: Vec<wgpu::BindGroupEntry<'_>> = op
        .bindings
        .iter()
        .map(|(n, r)| wgpu::BindGroupEntry {
            binding: *n,
            resource: resource(b, r),
        })
        .collect();
    entries.push(wgpu::BindGroupEntry {
        binding: op.uniform_binding,
        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: b.uniforms,
            offset: uoff,
            size: wgpu::BufferSize::new(op.params.len() as u64),
        }),
    });
    let bind_group = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(op.entry),
        layout: &layout,
        entries: &entries,
    });
    for (axis, &n) in op.groups.iter().enumerate() {
        if n > limits.max_compute_workgroups_per_dimension {
            return Err(Error::Limit {
                limit: "max_compute_workgroups_per_dimension",
                have: limits.max_compute_workgroups_per_dimension as u64,
                need: n as u64,
                what: format!("dispatch {i} ({}) axis {axis}", op.entry),
            });
        }
    }
    Ok(Dispatch {
        pipeline,
        bind_group,
        groups: op.groups,
        kernel: format!("{}:{}", op.file, op.entry),
        flops: op.flops,
    })
}

/// Consecutive dispatches of one stage name, one compute pass each.
pub(super) fn stages(graph: &Graph) -> Vec<Stage> {
    let mut stages: Vec<Stage> = Vec::new();
    for (i, op) in graph.ops.iter().enumerate() {
        match stages.last_mut() {
            Some(s) if s.name == op.stage => s.range.end = i + 1,
            _ => stages.push(Stage {
                name: op.stage.clone(),
                range: i..i + 1,
            }),
        }
    }
    stages
}

/// A timestamp query set of `count` queries and its resolve and read-back buffers.
pub(super) fn timestamp_buffers(
    device: &wgpu::Device,
    count: u32,
) -> (wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer) {
    let qs = device.create_query_set(&wgpu::QuerySetDescriptor {
        label: Some("stage timestamps"),
        ty: wgpu::QueryType::Timestamp,
        count,
    });
    let buffer = |label, usage| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: count as u64 * 8,
            usage,
            mapped_at_creation: false,
        })
    };
    let resolve = buffer(
        "timestamp resolve",
        wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
    );
    let read = buffer(
        "timestamp read",
        wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
    );
    (qs, resolve, read)
}
