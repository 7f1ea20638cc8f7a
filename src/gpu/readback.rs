//! Copying GPU buffers back to the host (the only place the engine blocks on the GPU).

use super::Context;
use crate::error::{Error, Result};

/// Reads `len` f32 values starting at byte `offset` of `src` (which needs `COPY_SRC`).
pub fn read_f32(ctx: &Context, src: &wgpu::Buffer, offset: u64, len: usize) -> Result<Vec<f32>> {
    let bytes = read_bytes(ctx, src, offset, (len * 4) as u64)?;
    Ok(bytemuck::cast_slice(&bytes).to_vec())
}

/// Reads `len` u32 values starting at byte `offset` of `src` (which needs `COPY_SRC`).
pub fn read_u32(ctx: &Context, src: &wgpu::Buffer, offset: u64, len: usize) -> Result<Vec<u32>> {
    let bytes = read_bytes(ctx, src, offset, (len * 4) as u64)?;
    Ok(bytemuck::cast_slice(&bytes).to_vec())
}

fn read_bytes(ctx: &Context, src: &wgpu::Buffer, offset: u64, size: u64) -> Result<Vec<u8>> {
    if size == 0 {
        return Ok(Vec::new());
    }
    let device = ctx.device();
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
    enc.copy_buffer_to_buffer(src, offset, &staging, 0, size);
    ctx.queue().submit(Some(enc.finish()));
    map_and_copy(ctx, &staging)
}

/// Maps a `MAP_READ` buffer, waits, and copies its contents out.
pub(crate) fn map_and_copy(ctx: &Context, staging: &wgpu::Buffer) -> Result<Vec<u8>> {
    let (tx, rx) = std::sync::mpsc::channel();
    staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.wait()?;
    rx.recv()
        .map_err(|_| Error::Gpu("buffer map callback never ran".into()))?
        .map_err(|e| Error::Gpu(format!("buffer map failed: {e}")))?;
    let out = {
        let view = staging
            .get_mapped_range(..)
            .map_err(|e| Error::Gpu(format!("mapped range: {e}")))?;
        view.to_vec()
    };
    staging.unmap();
    Ok(out)
}
