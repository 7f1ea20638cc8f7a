//! The GPU side of a push: recording the encoder, the ring copies, the recurrent part and
//! the readback, and submitting them.
//!
//! Two ways to submit a prediction:
//! - **fused** (the device has timestamp queries): encoder, ring copies, recurrent part,
//!   output copies and the timestamps' resolve in one submission and one wait. Empty
//!   compute passes write a timestamp between the stages, so encoder and recurrent
//!   times are GPU times; readback is the rest of the host-timed submission (copies,
//!   mapping, waking up). Why: on a loaded 2-core machine each extra submit-and-wait
//!   cost tens of milliseconds of wake-up latency.
//! - **staged** (no timestamps): encoder, recurrent part and readback as three
//!   submissions, each awaited (through a 4-byte fence copy), and host-timed.
//!
//! The first M-1 scans only run the encoder (one submission).

use std::time::Instant;

use super::{buffer, ms, ScanCost, StreamPredictor};
use crate::error::{Error, Result};
use crate::gpu::Context;
use crate::plan::Plan;

/// Bytes the timestamps take at the end of the staging buffer (3 x u64).
pub(super) const TIMER_BYTES: u64 = 24;

/// A query set of 3 timestamps (before the encoder, after it, after the recurrent
/// part) and the buffer they resolve into.
pub(super) struct Timer {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    period_ns: f64,
}

impl Timer {
    /// A timer where the device can write timestamps in compute passes.
    pub(super) fn new(ctx: &Context) -> Option<Self> {
        if !ctx.has_timestamps() {
            return None;
        }
        let queries = ctx.device().create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("stream timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 3,
        });
        let usage = wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC;
        Some(Self {
            queries,
            resolve: buffer(ctx, "stream timestamp resolve", TIMER_BYTES, usage),
            period_ns: ctx.queue().get_timestamp_period() as f64,
        })
    }

    /// An empty compute pass writing timestamp `i` as it begins.
    fn mark(&self, enc: &mut wgpu::CommandEncoder, i: u32) {
        let _ = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("stream mark"),
            timestamp_writes: Some(wgpu::ComputePassTimestampWrites {
                query_set: &self.queries,
                beginning_of_pass_write_index: Some(i),
                end_of_pass_write_index: None,
            }),
        });
    }
}

impl StreamPredictor {
    pub(super) fn pinned<'a>(&self, plan: &'a Plan, t: usize) -> Result<&'a wgpu::Buffer> {
        plan.pinned_buffer(t)
            .ok_or_else(|| Error::Gpu(format!("stream plan: tensor {t} is not pinned")))
    }

    fn command_encoder(&self, label: &str) -> wgpu::CommandEncoder {
        self.ctx
            .device()
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
    }

    /// Submits `enc` after copying 4 bytes of `last` into the fence, and awaits it.
    async fn submit_fenced(
        &self,
        mut enc: wgpu::CommandEncoder,
        last: &wgpu::Buffer,
    ) -> Result<()> {
        enc.copy_buffer_to_buffer(last, 0, &self.fence, 0, 4);
        self.ctx.queue().submit(Some(enc.finish()));
        crate::gpu::map_and_copy_async(&self.ctx, &self.fence).await?;
        Ok(())
    }

    /// The encoder on the uploaded frame; its features go into ring slot `next_slot`.
    fn record_encoder(&self, enc: &mut wgpu::CommandEncoder) -> Result<()> {
        self.enc.record(enc);
        for (f, ring) in self.enc_io.features.iter().zip(&self.ring) {
            let bytes = (f.frame_len() * self.elem_bytes) as u64;
            let src = self.pinned(&self.enc, f.t)?;
            enc.copy_buffer_to_buffer(src, 0, ring, self.next_slot as u64 * bytes, bytes);
        }
        Ok(())
    }

    /// The ring copied into the recurrent plan's inputs in time order from slot
    /// `oldest`, then the recurrent part.
    fn record_recurrent(&self, enc: &mut wgpu::CommandEncoder, oldest: usize) -> Result<()> {
        let m = self.model.n_past();
        let levels = self.enc_io.features.iter().zip(&self.ring);
        for ((f, ring), dst) in levels.zip(&self.rec_io.features) {
            let bytes = (f.frame_len() * self.elem_bytes) as u64;
            let dst = self.pinned(&self.rec, dst.t)?;
            for t in 0..m {
                let slot = ((oldest + t) % m) as u64;
                enc.copy_buffer_to_buffer(ring, slot * bytes, dst, t as u64 * bytes, bytes);
            }
        }
        self.rec.record(enc);
        Ok(())
    }

    /// `rv` and `mask_logits` copied into the staging buffer.
    fn record_readback(&self, enc: &mut wgpu::CommandEncoder) -> Result<()> {
        let half = self.out_bytes / 2;
        let rv = self.pinned(&self.rec, self.rec_io.rv)?;
        let mask = self.pinned(&self.rec, self.rec_io.mask)?;
        enc.copy_buffer_to_buffer(rv, 0, &self.staging, 0, half);
        enc.copy_buffer_to_buffer(mask, 0, &self.staging, half, half);
        Ok(())
    }

    /// Maps the staging buffer: `rv`, `mask_logits` and the raw timestamps (if any).
    async fn map_outputs(&self) -> Result<(Vec<f32>, Vec<f32>, Vec<u64>)> {
        let bytes = crate::gpu::map_and_copy_async(&self.ctx, &self.staging).await?;
        let (out, tail) = bytes.split_at(self.out_bytes as usize);
        let word = |c: &[u8]| u64::from_le_bytes(c.try_into().unwrap_or([0; 8]));
        let ticks = tail.chunks_exact(8).map(word).collect();
        let mut floats: Vec<f32> = out
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let mask = floats.split_off(floats.len() / 2);
        Ok((floats, mask, ticks))
    }

    /// Staged: the encoder alone, awaited.
    pub(super) async fn encode(&self) -> Result<()> {
        let mut enc = self.command_encoder("stream encoder");
        self.record_encoder(&mut enc)?;
        self.submit_fenced(enc, &self.ring[0]).await
    }

    /// Staged: recurrent part and readback as two awaited submissions (the encoder has
    /// run); fills their costs.
    pub(super) async fn staged(
        &self,
        oldest: usize,
        cost: &mut ScanCost,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let t = Instant::now();
        let mut enc = self.command_encoder("stream recurrent");
        self.record_recurrent(&mut enc, oldest)?;
        let rv = self.pinned(&self.rec, self.rec_io.rv)?;
        self.submit_fenced(enc, rv).await?;
        cost.recurrent_ms = ms(t);
        let t = Instant::now();
        let mut enc = self.command_encoder("stream readback");
        self.record_readback(&mut enc)?;
        self.ctx.queue().submit(Some(enc.finish()));
        let (rv, mask, _) = self.map_outputs().await?;
        cost.readback_ms = ms(t);
        Ok((rv, mask))
    }

    /// Fused: encoder, recurrent part and readback in one submission, stage times from
    /// the GPU timestamps; fills encoder, recurrent and readback costs.
    pub(super) async fn fused(
        &self,
        oldest: usize,
        cost: &mut ScanCost,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let timer = self
            .timer
            .as_ref()
            .ok_or_else(|| Error::Gpu("stream: no timestamp queries".into()))?;
        let t = Instant::now();
        let mut enc = self.command_encoder("stream prediction");
        timer.mark(&mut enc, 0);
        self.record_encoder(&mut enc)?;
        timer.mark(&mut enc, 1);
        self.record_recurrent(&mut enc, oldest)?;
        timer.mark(&mut enc, 2);
        self.record_readback(&mut enc)?;
        enc.resolve_query_set(&timer.queries, 0..3, &timer.resolve, 0);
        enc.copy_buffer_to_buffer(
            &timer.resolve,
            0,
            &self.staging,
            self.out_bytes,
            TIMER_BYTES,
        );
        self.ctx.queue().submit(Some(enc.finish()));
        let (rv, mask, ticks) = self.map_outputs().await?;
        let total = ms(t);
        let span = |a: usize, b: usize| {
            let d = ticks
                .get(b)
                .zip(ticks.get(a))
                .map_or(0, |(b, a)| b.saturating_sub(*a));
            d as f64 * timer.period_ns / 1e6
        };
        cost.encoder_ms = span(0, 1);
        cost.recurrent_ms = span(1, 2);
        cost.readback_ms = (total - cost.encoder_ms - cost.recurrent_ms).max(0.0);
        Ok((rv, mask))
    }
}
