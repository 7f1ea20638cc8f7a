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
    s_off: u32, mc_off: u32, mg_off: u32, _p1: u32,
}

@group(0) @binding(0) var<storage, read_write> win: array<st>;
@group(0) @binding(1) var<storage, read_write> dst: array<st>;
@group(0) @binding(2) var<storage, read> wts: array<f32>;
@group(0) @binding(3) var<uniform> p: Att;

var<workgroup> red: array<f32, 256>;
var<workgroup> gate: array<f32, 1024>;

// Channel gate Mc for one frame per workgroup: mean of j over hw, Conv1d 2C -> C,
// then normalisation across the C channels (InstanceNorm2d applied to a [B, C, 1]
// tensor, i.e. one unbatched image), then ReLU. C <= 1024. The 2C means are read from
// `dst` (norm.wgsl's plane_mean): the W_l half at s_off, C per window frame f, the W_g
// half at mg_off, C per batch element (the query's half is the same for every slot).
@compute @workgroup_size(256)
fn att_chan_gate(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let f = wid.x;
    let c = p.c;
    let ml = p.s_off + f * c;
    let mg = p.mg_off + (f % p.batch) * c;
    for (var o = lid; o < c; o += 256u) {
        let wo = p.wc_off + o * 2u * c;
        var acc = wts[p.bc_off + o];
        for (var i = 0u; i < c; i++) {
            acc += wts[wo + i] * f32(dst[ml + i]);
        }
        for (var i = 0u; i < c; i++) {
            acc += wts[wo + c + i] * f32(dst[mg + i]);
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

// context[b, c, p] = sum over slots of l * sigmoid(Mc[c] * Ms[p]); dispatch
// (hw / 256, C / 4, B). Ms (one channel per frame) is read from `dst` at s_off, Mc at
// mc_off; the context is written at o_off. An invocation takes 4 pixels x 4 channels:
// each slot's 4 Ms values then serve 4 channels and each Mc value 4 pixels (lavapipe
// loads storage lane by lane, so 1.5 loads an output and slot instead of 3).
fn att_term(o: u32, px: vec4<u32>, mc: f32, ms: vec4<f32>) -> vec4<f32> {
    let l = vec4<f32>(f32(win[o + px.x]), f32(win[o + px.y]), f32(win[o + px.z]), f32(win[o + px.w]));
    return l / (vec4<f32>(1.0) + exp(-mc * ms));
}

fn att_store(o: u32, p0: u32, a: vec4<f32>) {
    dst[o + p0] = st(a.x);
    if (p0 + 1u < p.hw) { dst[o + p0 + 1u] = st(a.y); }
    if (p0 + 2u < p.hw) { dst[o + p0 + 2u] = st(a.z); }
    if (p0 + 3u < p.hw) { dst[o + p0 + 3u] = st(a.w); }
}

@compute @workgroup_size(64)
fn att_combine(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let p0 = (wid.x * 64u + lid) * 4u;
    if (p0 >= p.hw) {
        return;
    }
    let c0 = wid.y * 4u;
    let nc = min(4u, p.c - c0);
    let b = wid.z;
    let slots = p.frames / p.batch;
    // Pixels past the end read a clamped copy that is not stored.
    let px = min(vec4<u32>(p0) + vec4<u32>(0u, 1u, 2u, 3u), vec4<u32>(p.hw - 1u));
    var a0 = vec4<f32>(0.0);
    var a1 = vec4<f32>(0.0);
    var a2 = vec4<f32>(0.0);
    var a3 = vec4<f32>(0.0);
    for (var s = 0u; s < slots; s++) {
        let f = s * p.batch + b;
        let mo = p.s_off + f * p.hw;
        let ms = vec4<f32>(f32(dst[mo + px.x]), f32(dst[mo + px.y]), f32(dst[mo + px.z]), f32(dst[mo + px.w]));
        let lo = p.l_off + (f * p.c + c0) * p.hw;
        let mc = p.mc_off + f * p.c + c0;
        a0 += att_term(lo, px, f32(dst[mc]), ms);
        if (nc > 1u) { a1 += att_term(lo + p.hw, px, f32(dst[mc + 1u]), ms); }
        if (nc > 2u) { a2 += att_term(lo + 2u * p.hw, px, f32(dst[mc + 2u]), ms); }
        if (nc > 3u) { a3 += att_term(lo + 3u * p.hw, px, f32(dst[mc + 3u]), ms); }
    }
    let o = p.o_off + (b * p.c + c0) * p.hw;
    att_store(o, p0, a0);
    if (nc > 1u) { att_store(o + p.hw, p0, a1); }
    if (nc > 2u) { att_store(o + 2u * p.hw, p0, a2); }
    if (nc > 3u) { att_store(o + 3u * p.hw, p0, a3); }
}
