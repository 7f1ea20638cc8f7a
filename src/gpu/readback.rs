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

/// Async form of [`map_and_copy`]: resolves once the mapping is done, polling the device
/// without blocking each time the executor polls it (so it works on any executor; on a
/// busy executor it yields rather than parks).
pub(crate) async fn map_and_copy_async(ctx: &Context, staging: &wgpu::Buffer) -> Result<Vec<u8>> {
    use std::sync::{Arc, Mutex};
    let slot: Arc<Mutex<Option<Result<(), String>>>> = Arc::new(Mutex::new(None));
    let s2 = slot.clone();
    staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        *s2.lock().unwrap_or_else(|p| p.into_inner()) = Some(r.map_err(|e| e.to_string()));
    });
    MapWait { ctx, slot }.await?;
    let out = {
        let view = staging
            .get_mapped_range(..)
            .map_err(|e| Error::Gpu(format!("mapped range: {e}")))?;
        view.to_vec()
    };
    staging.unmap();
    Ok(out)
}

type MapSlot = std::sync::Arc<std::sync::Mutex<Option<Result<(), String>>>>;

struct MapWait<'a> {
    ctx: &'a Context,
    slot: MapSlot,
}

impl std::future::Future for MapWait<'_> {
    type Output = Result<()>;
    fn poll(
        self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Result<()>> {
        if let Err(e) = self.ctx.device().poll(wgpu::PollType::Poll) {
            return std::task::Poll::Ready(Err(Error::Gpu(format!("poll: {e}"))));
        }
        let done = self.slot.lock().unwrap_or_else(|p| p.into_inner()).take();
        match done {
            Some(Ok(())) => std::task::Poll::Ready(self.ctx.take_error()),
            Some(Err(e)) => {
                std::task::Poll::Ready(Err(Error::Gpu(format!("buffer map failed: {e}"))))
            }
            None => {
                cx.waker().wake_by_ref();
                std::task::Poll::Pending
            }
        }
    }
}
