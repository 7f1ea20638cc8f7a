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

@compute @workgroup_size(64)
fn heads(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let pix = (wid.x + wid.y * 65535u) * 64u + lid;
    let f = wid.z;
    if (pix >= p.hw) {
        return;
    }
    var y0 = wts[p.b_off];
    var y1 = wts[p.b_off + 1u];
    let base = p.s_off + f * p.c * p.hw + pix;
    for (var ci = 0u; ci < p.c; ci++) {
        let v = f32(src[base + ci * p.hw]);
        y0 += v * wts[p.w_off + ci];
        y1 += v * wts[p.w_off + p.c + ci];
    }
    let o = p.o_off + f * p.hw + pix;
    rv[o] = p.min_range + (p.max_range - p.min_range) / (1.0 + exp(-y0));
    mask[o] = y1;
}
