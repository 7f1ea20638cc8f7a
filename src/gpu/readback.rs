//! Copying GPU buffers back to the host (the only place the engine blocks on the GPU).

use std::sync::{Arc, Mutex};
use std::task::Waker;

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

/// Async form of [`map_and_copy`]: resolves once the mapping is done, on any executor.
///
/// Why a waiter thread: on native wgpu a mapping completes only inside `Device::poll`.
/// Re-polling from the future (waking itself at once) busy-spins a core for the whole
/// forward; on a software adapter that core is one the driver's own threads need (on a
/// 2-core machine the spin took 38% of all CPU samples). Instead a short-lived thread
/// blocks in `poll(wait_indefinitely)` and the map callback wakes the task.
pub(crate) async fn map_and_copy_async(ctx: &Context, staging: &wgpu::Buffer) -> Result<Vec<u8>> {
    let state: MapSlot = Arc::new(Mutex::new(MapState::default()));
    let s2 = state.clone();
    staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let waker = {
            let mut st = lock(&s2);
            st.result = Some(r.map_err(|e| e.to_string()));
            st.waker.take()
        };
        if let Some(w) = waker {
            w.wake();
        }
    });
    let waited = MapWait {
        ctx,
        state: state.clone(),
    }
    .await;
    // The waiter thread must be gone before the caller can return (and perhaps exit the
    // process): a thread still inside the driver's poll while `exit` runs the driver's
    // teardown crashed one `predict` in ~150 with SIGSEGV after its output was written.
    // Its poll returns as soon as the queue is idle, which it is once the map is done.
    let waiter = lock(&state).thread.take();
    if let Some(t) = waiter {
        let _ = t.join();
    }
    waited?;
    let out = {
        let view = staging
            .get_mapped_range(..)
            .map_err(|e| Error::Gpu(format!("mapped range: {e}")))?;
        view.to_vec()
    };
    staging.unmap();
    Ok(out)
}

#[derive(Default)]
struct MapState {
    /// Set by the map callback.
    result: Option<std::result::Result<(), String>>,
    /// The task to wake when `result` arrives (the latest poll's waker).
    waker: Option<Waker>,
    /// A waiter thread is blocked in `Device::poll`.
    waiting: bool,
    /// The last waiter thread, joined before the readback returns.
    thread: Option<std::thread::JoinHandle<()>>,
}

type MapSlot = Arc<Mutex<MapState>>;

fn lock(s: &MapSlot) -> std::sync::MutexGuard<'_, MapState> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

struct MapWait<'a> {
    ctx: &'a Context,
    state: MapSlot,
}

impl std::future::Future for MapWait<'_> {
    type Output = Result<()>;
    fn poll(
        self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Result<()>> {
        // A non-blocking poll first: finished work completes without a thread. The state
        // lock is not held here, as the map callback takes it during `poll`.
        if let Err(e) = self.ctx.device().poll(wgpu::PollType::Poll) {
            return std::task::Poll::Ready(Err(Error::Gpu(format!("poll: {e}"))));
        }
        let mut st = lock(&self.state);
        match st.result.take() {
            Some(Ok(())) => std::task::Poll::Ready(self.ctx.take_error()),
            Some(Err(e)) => {
                std::task::Poll::Ready(Err(Error::Gpu(format!("buffer map failed: {e}"))))
            }
            None => {
                st.waker = Some(cx.waker().clone());
                if !st.waiting {
                    st.waiting = true;
                    let device = self.ctx.device().clone();
                    let state = self.state.clone();
                    // A finished earlier waiter (it woke us without a result) is reaped.
                    if let Some(t) = st.thread.take() {
                        let _ = t.join();
                    }
                    st.thread = Some(std::thread::spawn(move || {
                        // Errors surface through the map callback (device loss) or the
                        // next non-blocking poll above.
                        let _ = device.poll(wgpu::PollType::wait_indefinitely());
                        // Wake the task even if the callback did not run, so it re-checks
                        // (and starts another waiter) instead of hanging.
                        let waker = {
                            let mut st = lock(&state);
                            st.waiting = false;
                            st.waker.take()
                        };
                        if let Some(w) = waker {
                            w.wake();
                        }
                    }));
                }
                std::task::Poll::Pending
            }
        }
    }
}
