// Normalisations: per-(frame, channel) statistics over the pixels.

struct Stat {
    planes: u32, hw: u32, src_off: u32, dst_off: u32,
    relu: u32, scale_off: u32, frames_per_t: u32, t_count: u32,
    chw: u32, _p0: u32, _p1: u32, _p2: u32,
}

@group(0) @binding(0) var<storage, read_write> buf: array<f32>;
@group(0) @binding(1) var<storage, read_write> dst: array<f32>;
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
        s += buf[base + i];
    }
    let mu = reduce_sum(lid, s) / f32(p.hw);
    var q = 0.0;
    for (var i = lid; i < p.hw; i += 256u) {
        let d = buf[base + i] - mu;
        q += d * d;
    }
    let inv = inverseSqrt(reduce_sum(lid, q) / f32(p.hw) + 1e-5);
    for (var i = lid; i < p.hw; i += 256u) {
        var v = (buf[base + i] - mu) * inv;
        if (p.relu != 0u) {
            v = max(v, 0.0);
        }
        buf[base + i] = v;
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
        s += buf[base + i];
    }
    let total = reduce_sum(lid, s);
    if (lid == 0u) {
        dst[p.dst_off + plane] = total / f32(p.hw);
    }
}
