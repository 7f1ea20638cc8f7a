// Conv-LSTM cell step, the fast path: weights come from a 64 KiB uniform window holding
// one block of HB hidden channels, laid out [cin][tap][HB] x vec4(i, f, g, o), then HB
// bias vec4s. Same semantics as lstm.wgsl (see there).
//
// Why: on CPU adapters (lavapipe/llvmpipe) lanes are pixels; a storage read that is the
// same for every lane still becomes a gather, while a uniform-buffer read with a
// lane-invariant index is one scalar load broadcast to all lanes. Each input value read
// (a gather) then feeds 4*HB FMAs. On GPUs uniform reads are broadcast too.

override HB: u32 = 4u;
// Small images: one dispatch for all blocks of a cell (workgroup row y = block), the
// blocks read from the storage copy of the same packed weights. Lavapipe pays a fixed
// cost per dispatch that dominates when a cell has few pixels and many blocks.
override STORAGE: bool = false;

struct LstmT {
    frames: u32, hid: u32, h: u32, w: u32,
    a_ch: u32, a_off: u32, a_fs: u32, b_ch: u32,
    b_off: u32, b_fs: u32, h_off: u32, h_fs: u32,
    has_h: u32, c_off: u32, c_fs: u32, has_c: u32,
    o_off: u32, o_fs: u32, o2_off: u32, o2_fs: u32,
    has_o2: u32, ch0: u32, blk_off: u32, blk_stride: u32,
    nblk: u32, _q0: u32, _q1: u32, _q2: u32,
}

@group(0) @binding(0) var<storage, read_write> src_a: array<f32>;
@group(0) @binding(1) var<storage, read_write> src_b: array<f32>;
@group(0) @binding(2) var<storage, read_write> src_h: array<f32>;
@group(0) @binding(3) var<storage, read_write> cell: array<f32>;
@group(0) @binding(4) var<storage, read_write> out_h: array<f32>;
@group(0) @binding(5) var<storage, read_write> out_h2: array<f32>;
@group(0) @binding(6) var<uniform> wb: array<vec4<f32>, 4096>;
@group(0) @binding(7) var<uniform> p: LstmT;
@group(0) @binding(8) var<storage, read> wbs: array<vec4<f32>>;

var<private> wbase: u32;

fn w4(i: u32) -> vec4<f32> {
    if (STORAGE) {
        return wbs[wbase + i];
    }
    return wb[i];
}

fn sigmoid(x: f32) -> f32 {
    return 1.0 / (1.0 + exp(-x));
}

@compute @workgroup_size(64)
fn lstm_tiled(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let hw = p.h * p.w;
    // Uniform mode: lanes are pixels of one block. Storage mode (few pixels): lanes are
    // (block, pixel) pairs, so a 4-pixel image still fills the SIMD lanes.
    let gidx = wid.x * 64u + lid;
    var pix = gidx;
    var blk = 0u;
    if (STORAGE) {
        pix = gidx % hw;
        blk = gidx / hw;
        if (blk >= p.nblk) {
            return;
        }
    } else if (pix >= hw) {
        return;
    }
    let f = wid.z;
    // blk_off / blk_stride are in vec4 units.
    wbase = p.blk_off + blk * p.blk_stride;
    let ch_first = p.ch0 + blk * HB;
    let oy = i32(pix / p.w);
    let ox = i32(pix % p.w);
    var a0 = vec4<f32>(0.0);
    var a1 = vec4<f32>(0.0);
    var a2 = vec4<f32>(0.0);
    var a3 = vec4<f32>(0.0);
    let cb = p.a_ch;
    let chh = p.a_ch + p.b_ch;
    // Branch-free taps: out-of-image neighbours read a clamped (valid) address and are
    // zeroed by `m`, so all lanes run the same instruction stream (a divergent `continue`
    // makes the SIMD code run every load masked).
    for (var ky = 0; ky < 3; ky++) {
        let iy = oy + ky - 1;
        let vy = iy >= 0 && iy < i32(p.h);
        let cy = u32(clamp(iy, 0, i32(p.h) - 1));
        for (var kx = 0; kx < 3; kx++) {
            let ix = ox + kx - 1;
            let valid = vy && ix >= 0 && ix < i32(p.w);
            let m = select(0.0, 1.0, valid);
            let sp = cy * p.w + u32(clamp(ix, 0, i32(p.w) - 1));
            let tap = u32(ky * 3 + kx);
            let ab = p.a_off + f * p.a_fs + sp;
            for (var ci = 0u; ci < p.a_ch; ci++) {
                let v = clamp(src_a[ab + ci * hw], 0.0, 6.0) * m;
                let wi = (ci * 9u + tap) * HB;
                a0 += v * w4(wi);
                if (HB > 1u) { a1 += v * w4(wi + 1u); }
                if (HB > 2u) { a2 += v * w4(wi + 2u); }
                if (HB > 3u) { a3 += v * w4(wi + 3u); }
            }
            let bb = p.b_off + f * p.b_fs + sp;
            for (var ci = 0u; ci < p.b_ch; ci++) {
                let v = clamp(src_b[bb + ci * hw], 0.0, 6.0) * m;
                let wi = ((cb + ci) * 9u + tap) * HB;
                a0 += v * w4(wi);
                if (HB > 1u) { a1 += v * w4(wi + 1u); }
                if (HB > 2u) { a2 += v * w4(wi + 2u); }
                if (HB > 3u) { a3 += v * w4(wi + 3u); }
            }
            if (p.has_h != 0u) {
                let hb = p.h_off + f * p.h_fs + sp;
                for (var ci = 0u; ci < p.hid; ci++) {
                    let v = src_h[hb + ci * hw] * m;
                    let wi = ((chh + ci) * 9u + tap) * HB;
                    a0 += v * w4(wi);
                    if (HB > 1u) { a1 += v * w4(wi + 1u); }
                    if (HB > 2u) { a2 += v * w4(wi + 2u); }
                    if (HB > 3u) { a3 += v * w4(wi + 3u); }
                }
            }
        }
    }
    let bias0 = (chh + p.hid) * 9u * HB;
    for (var j = 0u; j < HB; j++) {
        let ch = ch_first + j;
        if (ch >= p.hid) {
            break;
        }
        var z = a0;
        if (j == 1u) { z = a1; }
        if (j == 2u) { z = a2; }
        if (j == 3u) { z = a3; }
        z += w4(bias0 + j);
        let ci_idx = p.c_off + f * p.c_fs + ch * hw + pix;
        var c_old = 0.0;
        if (p.has_c != 0u) {
            c_old = cell[ci_idx];
        }
        let c_new = sigmoid(z.y) * c_old + sigmoid(z.x) * clamp(z.z, 0.0, 6.0);
        let h_new = sigmoid(z.w) * clamp(c_new, 0.0, 6.0);
        cell[ci_idx] = c_new;
        out_h[p.o_off + f * p.o_fs + ch * hw + pix] = h_new;
        if (p.has_o2 != 0u) {
            out_h2[p.o2_off + f * p.o2_fs + ch * hw + pix] = h_new;
        }
    }
}
