//! Small helpers for one-off kernels (the Chamfer searches): buffers checked against the
//! adapter's binding limit, and a dispatch with its own bind group and pass.

use wgpu::util::DeviceExt;

use super::Context;
use crate::error::{Error, Result};

/// A storage buffer (also copy source and destination) of `size` bytes; larger than the
/// adapter's storage binding limit is an [`Error::Limit`] naming `label`.
pub fn storage_buffer(ctx: &Context, size: u64, label: &str) -> Result<wgpu::Buffer> {
    let max = ctx.limits().max_storage_buffer_binding_size;
    if size > max {
        return Err(Error::Limit {
            limit: "max_storage_buffer_binding_size",
            have: max,
            need: size,
            what: label.to_string(),
        });
    }
    Ok(ctx.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    }))
}

/// A uniform buffer holding `bytes`.
pub fn uniform_buffer(ctx: &Context, bytes: &[u8], label: &str) -> wgpu::Buffer {
    ctx.device()
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        })
}

/// Records one dispatch of `pipeline` over `groups` (x, y) in its own compute pass, with a
/// bind group made from `entries` against the pipeline's derived layout.
pub fn dispatch_once(
    ctx: &Context,
    enc: &mut wgpu::CommandEncoder,
    pipeline: &wgpu::ComputePipeline,
    entries: &[wgpu::BindGroupEntry<'_>],
    groups: (u32, u32),
) {
    let bg = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries,
    });
    let mut pass = enc.begin_compute_pass(&Default::default());
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, &bg, &[]);
    pass.dispatch_workgroups(groups.0, groups.1, 1);
}
