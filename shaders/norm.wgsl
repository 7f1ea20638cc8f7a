// Normalisations: per-(frame, channel) statistics over the pixels. Activations are
// `st` (f32 or f16, precision.wgsl); sums are f32 at both precisions.

//! include precision.wgsl

struct Stat {
    planes: u32, hw: u32, src_off: u32, dst_off: u32,
    relu: u32, _p0: u32, _p1: u32, _p2: u32,
}

@group(0) @binding(0) var<storage, read_write> buf: array<st>;
@group(0) @binding(1) var<storage, read_write> dst: array<st>;
@group(0) @binding(2) var<uniform> p: Stat;

var<workgroup> red: array<f32, 256>;

fn reduce_sum(lid: u32, v: f32) -> f32 {
    red[lid] = v;
    workgroupBarrier();
    for (var k = 128u; k > 0u; k >>= 1u) {
        if (lid < k) {
            red[lid] += red[lid + k];
        }
        workgroupBarrier();
    }
    let r = red[0];
    workgroupBarrier();
    return r;
}

// buf[i] = (buf[i] - mu) * inv, then ReLU where asked (both instance-norm entries).
fn normalize_at(i: u32, mu: f32, inv: f32) {
    var v = (f32(buf[i]) - mu) * inv;
    if (p.relu != 0u) {
        v = max(v, 0.0);
    }
    buf[i] = st(v);
}

// InstanceNorm (no affine, biased variance, eps 1e-5, batch statistics even in eval)
// then optional ReLU, in place on `buf`; one workgroup per (frame, channel) plane.
// Two passes over the plane (mean, then squared deviations) keep the variance exact
// when the mean is large.
@compute @workgroup_size(256)
fn instance_norm(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let plane = wid.x + wid.y * 65535u;
    if (plane >= p.planes) {
        return;
    }
    let base = p.src_off + plane * p.hw;
    var s = 0.0;
    for (var i = lid; i < p.hw; i += 256u) {
        s += f32(buf[base + i]);
    }
    let mu = reduce_sum(lid, s) / f32(p.hw);
    var q = 0.0;
    for (var i = lid; i < p.hw; i += 256u) {
        let d = f32(buf[base + i]) - mu;
        q += d * d;
    }
    let inv = inverseSqrt(reduce_sum(lid, q) / f32(p.hw) + 1e-5);
    for (var i = lid; i < p.hw; i += 256u) {
        normalize_at(base + i, mu, inv);
    }
}

// Mean of every (frame, channel) plane of `buf` into dst[dst_off + plane].
@compute @workgroup_size(256)
fn plane_mean(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let plane = wid.x + wid.y * 65535u;
    if (plane >= p.planes) {
        return;
    }
    let base = p.src_off + plane * p.hw;
    var s = 0.0;
    for (var i = lid; i < p.hw; i += 256u) {
        s += f32(buf[base + i]);
    }
    let total = reduce_sum(lid, s);
    if (lid == 0u) {
        dst[p.dst_off + plane] = st(total / f32(p.hw));
    }
}

// The same two statistics for small planes on CPU adapters (plan::ops picks these when
// hw <= SEQ_HW there): one invocation per plane, summed sequentially in 4 partial sums.
// A 256-wide tree reduction pays a workgroup barrier per level, and on lavapipe a
// barrier switches every invocation of the workgroup (KITTI level 2: 1280 planes of
// 256 pixels, 11 ms per plane_mean dispatch).
fn plane_sum(base: u32, n: u32, mu: f32, squares: bool) -> f32 {
    var s = vec4<f32>(0.0);
    var i = 0u;
    for (; i + 4u <= n; i += 4u) {
        var v = vec4<f32>(f32(buf[base + i]), f32(buf[base + i + 1u]), f32(buf[base + i + 2u]), f32(buf[base + i + 3u])) - vec4<f32>(mu);
        if (squares) {
            v *= v;
        }
        s += v;
    }
    for (; i < n; i++) {
        var v = f32(buf[base + i]) - mu;
        if (squares) {
            v *= v;
        }
        s.x += v;
    }
    return (s.x + s.y) + (s.z + s.w);
}

fn seq_plane(wid: vec3<u32>, lid: u32) -> u32 {
    return (wid.x + wid.y * 65535u) * 64u + lid;
}

@compute @workgroup_size(64)
fn instance_norm_seq(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let plane = seq_plane(wid, lid);
    if (plane >= p.planes) {
        return;
    }
    let base = p.src_off + plane * p.hw;
    let mu = plane_sum(base, p.hw, 0.0, false) / f32(p.hw);
    let inv = inverseSqrt(plane_sum(base, p.hw, mu, true) / f32(p.hw) + 1e-5);
    for (var i = 0u; i < p.hw; i++) {
        normalize_at(base + i, mu, inv);
    }
}

@compute @workgroup_size(64)
fn plane_mean_seq(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let plane = seq_plane(wid, lid);
    if (plane >= p.planes) {
        return;
    }
    dst[p.dst_off + plane] = st(plane_sum(p.src_off + plane * p.hw, p.hw, 0.0, false) / f32(p.hw));
}
