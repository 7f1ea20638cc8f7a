// output_layer (1x1 conv C -> 2 with bias) fused with the range and mask heads:
// rv = MIN_RANGE + sigmoid(y0) * (MAX_RANGE - MIN_RANGE), mask_logits = y1.
// Frames are contiguous from s_off (features) and o_off (rv and mask, same offset).
// The features are `st` (precision.wgsl); rv and mask are f32 at every precision (an
// f16 range would be quantised to 1/32 m beyond 32 m).

//! include precision.wgsl

struct Heads {
    frames: u32, c: u32, hw: u32, w_off: u32,
    b_off: u32, min_range: f32, max_range: f32, s_off: u32,
    o_off: u32, _p0: u32, _p1: u32, _p2: u32,
}

@group(0) @binding(0) var<storage, read_write> src: array<st>;
@group(0) @binding(1) var<storage, read_write> rv: array<f32>;
@group(0) @binding(2) var<storage, read_write> mask: array<f32>;
@group(0) @binding(3) var<storage, read> wts: array<f32>;
@group(0) @binding(4) var<uniform> p: Heads;

// An invocation takes 8 consecutive pixels: each weight read then serves 8 pixels
// (lavapipe loads storage lane by lane even at an address all lanes share, so the two
// weight loads per channel cost as much as the pixel's own load; 8 pixels: 1.25 loads
// a pixel and channel instead of 3).
fn heads_load(o: u32, q: vec4<u32>) -> vec4<f32> {
    return vec4<f32>(f32(src[o + q.x]), f32(src[o + q.y]), f32(src[o + q.z]), f32(src[o + q.w]));
}

fn heads_store(o: u32, n: u32, y0: vec4<f32>, y1: vec4<f32>) {
    let r = vec4<f32>(p.min_range) + (p.max_range - p.min_range) / (vec4<f32>(1.0) + exp(-y0));
    for (var k = 0u; k < min(n, 4u); k++) {
        rv[o + k] = r[k];
        mask[o + k] = y1[k];
    }
}

@compute @workgroup_size(64)
fn heads(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let p0 = ((wid.x + wid.y * 65535u) * 64u + lid) * 8u;
    let f = wid.z;
    if (p0 >= p.hw) {
        return;
    }
    // Pixels past the end read a clamped copy that is not stored.
    let last = vec4<u32>(p.hw - 1u);
    let qa = min(vec4<u32>(p0) + vec4<u32>(0u, 1u, 2u, 3u), last);
    let qb = min(vec4<u32>(p0) + vec4<u32>(4u, 5u, 6u, 7u), last);
    var a0 = vec4<f32>(wts[p.b_off]);
    var a1 = vec4<f32>(wts[p.b_off + 1u]);
    var b0 = a0;
    var b1 = a1;
    let base = p.s_off + f * p.c * p.hw;
    for (var ci = 0u; ci < p.c; ci++) {
        let o = base + ci * p.hw;
        let va = heads_load(o, qa);
        let vb = heads_load(o, qb);
        let w0 = wts[p.w_off + ci];
        let w1 = wts[p.w_off + p.c + ci];
        a0 += va * w0;
        a1 += va * w1;
        b0 += vb * w0;
        b1 += vb * w1;
    }
    let o = p.o_off + f * p.hw + p0;
    heads_store(o, p.hw - p0, a0, a1);
    if (p0 + 4u < p.hw) {
        heads_store(o + 4u, p.hw - p0 - 4u, b0, b1);
    }
}
