// Filling the attention window from the encoder's last-layer outputs (activations `st`,
// precision.wgsl).

//! include precision.wgsl

struct Win {
    batch: u32, m: u32, chw: u32, src_off: u32,
    dst_off: u32, norm_off: u32, _p0: u32, _p1: u32,
}

@group(0) @binding(0) var<storage, read_write> seq: array<st>;
@group(0) @binding(1) var<storage, read_write> window: array<st>;
@group(0) @binding(2) var<storage, read> wts: array<f32>;
@group(0) @binding(3) var<uniform> q: Win;

// The shared `norm` (BatchNorm3d with the time axis as features): window slot t, batch b
// = seq[b, t] * scale[t] + shift[t]; seq is b-major [B, M, CHW], window slot-major
// [M, B, CHW]. Dispatch (chw/256 folded into x,y, M*B).
@compute @workgroup_size(256)
fn window_init(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * 65535u) * 256u + lid;
    if (i >= q.chw) {
        return;
    }
    let slot = wid.z / q.batch;
    let b = wid.z % q.batch;
    let v = f32(seq[q.src_off + (b * q.m + slot) * q.chw + i]);
    window[q.dst_off + (slot * q.batch + b) * q.chw + i] = st(v * wts[q.norm_off + slot] + wts[q.norm_off + q.m + slot]);
}
