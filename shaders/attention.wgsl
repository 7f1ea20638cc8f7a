// The attention block's own kernels (its 1x1 convs W_l, W_g and the gate convs run through
// the conv kernels, its instance norms through norm.wgsl).
//
// Frames are window slots x batch: frame f = slot * B + b, slot-major, so the window
// [M * B, C, h, w] is one contiguous tensor and the context sum is order-free over
// slots (the window is a ring; which slot is oldest does not matter for a sum).
// Activations and the scratch are `st` (precision.wgsl), sums f32.

//! include precision.wgsl
//! include math.wgsl

struct Att {
    frames: u32, batch: u32, c: u32, hw: u32,
    l_off: u32, o_off: u32, wc_off: u32, bc_off: u32,
    s_off: u32, mc_off: u32, _p0: u32, _p1: u32,
}

@group(0) @binding(0) var<storage, read_write> win: array<st>;
@group(0) @binding(1) var<storage, read_write> dst: array<st>;
@group(0) @binding(2) var<storage, read> wts: array<f32>;
@group(0) @binding(3) var<uniform> p: Att;

var<workgroup> red: array<f32, 256>;
var<workgroup> gate: array<f32, 1024>;

// Channel gate Mc for one frame per workgroup: mean of j over hw (the 2C averages are
// read from `dst` at s_off, produced by norm.wgsl's channel_mean), Conv1d 2C -> C,
// then normalisation across the C channels (InstanceNorm2d applied to a [B, C, 1]
// tensor, i.e. one unbatched image), then ReLU. C <= 1024.
@compute @workgroup_size(256)
fn att_chan_gate(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let f = wid.x;
    let c = p.c;
    let mean_base = p.s_off + f * 2u * c;
    for (var o = lid; o < c; o += 256u) {
        var acc = wts[p.bc_off + o];
        for (var i = 0u; i < 2u * c; i++) {
            acc += wts[p.wc_off + o * 2u * c + i] * f32(dst[mean_base + i]);
        }
        gate[o] = acc;
    }
    workgroupBarrier();
    var s = 0.0;
    for (var o = lid; o < c; o += 256u) {
        s += gate[o];
    }
    red[lid] = s;
    workgroupBarrier();
    for (var k = 128u; k > 0u; k >>= 1u) {
        if (lid < k) {
            red[lid] += red[lid + k];
        }
        workgroupBarrier();
    }
    let mu = red[0] / f32(c);
    workgroupBarrier();
    var q = 0.0;
    for (var o = lid; o < c; o += 256u) {
        let d = gate[o] - mu;
        q += d * d;
    }
    red[lid] = q;
    workgroupBarrier();
    for (var k = 128u; k > 0u; k >>= 1u) {
        if (lid < k) {
            red[lid] += red[lid + k];
        }
        workgroupBarrier();
    }
    let inv = inverseSqrt(red[0] / f32(c) + 1e-5);
    for (var o = lid; o < c; o += 256u) {
        dst[p.mc_off + f * c + o] = st(max((gate[o] - mu) * inv, 0.0));
    }
}

// context[b, c, p] = sum over slots of l * sigmoid(Mc[c] * Ms[p]); dispatch (hw/64, C, B).
// Ms (one channel per frame) is read from `dst` at s_off, Mc at mc_off; the context is
// written at o_off.
@compute @workgroup_size(64)
fn att_combine(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let pix = wid.x * 64u + lid;
    if (pix >= p.hw) {
        return;
    }
    let ch = wid.y;
    let b = wid.z;
    let slots = p.frames / p.batch;
    var acc = 0.0;
    for (var s = 0u; s < slots; s++) {
        let f = s * p.batch + b;
        let l = f32(win[p.l_off + (f * p.c + ch) * p.hw + pix]);
        let mc = f32(dst[p.mc_off + f * p.c + ch]);
        let ms = f32(dst[p.s_off + f * p.hw + pix]);
        acc += l * sigmoid(mc * ms);
    }
    dst[p.o_off + (b * p.c + ch) * p.hw + pix] = st(acc);
}
