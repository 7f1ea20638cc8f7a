// Conv-LSTM cell step, the fast path: weights come from a 64 KiB uniform window holding
// one block of HB hidden channels, laid out [cin][tap][HB] x vec4(i, f, g, o), then HB
// bias vec4s. Same semantics as lstm.wgsl (see there).
//
// Why: on CPU adapters (lavapipe/llvmpipe) lanes are pixels; a storage read, even of
// one address for every lane, is a per-lane loop, while a uniform-buffer read is an
// 8-lane gather without the loop (llvmpipe broadcasts it only when the index is built
// from constants, not from a loop counter as here; row_sg.wgsl goes further). Each
// input value read then feeds 4*HB FMAs. On GPUs uniform reads are broadcast.

override HB: u32 = 4u;
// Small images: one dispatch for all blocks of a cell (workgroup row y = block), the
// blocks read from the storage copy of the same packed weights. Lavapipe pays a fixed
// cost per dispatch that dominates when a cell has few pixels and many blocks.
override STORAGE: bool = false;

//! include precision.wgsl
//! f32 only
//! include lstm_common.wgsl
//! include math.wgsl

@group(0) @binding(6) var<uniform> wb: array<vec4<f32>, 4096>;
@group(0) @binding(8) var<storage, read> wbs: array<vec4<f32>>;

var<private> wbase: u32;

fn w4(i: u32) -> vec4<f32> {
    if (STORAGE) {
        return wbs[wbase + i];
    }
    return wb[i];
}

@compute @workgroup_size(64)
fn lstm_tiled(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    tiled_step(wid, lid);
}

// The small-image form (the planner specialises it with STORAGE = true): its own entry
// so profiles (`atppnet bench --kernels`) tell it from the per-block one.
@compute @workgroup_size(64)
fn lstm_tiled_small(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    tiled_step(wid, lid);
}

fn tiled_step(wid: vec3<u32>, lid: u32) {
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
    cell_out(pix, f, ch_first, HB, a0 + w4(bias0), a1 + w4(bias0 + 1u), a2 + w4(bias0 + 2u),
             a3 + w4(bias0 + 3u));
}


// Four pixels per invocation (uniform mode, chosen for CPU adapters by
// plan::graph::Tuning): every weight vec4 read from the uniform window feeds 4 pixels
// instead of 1. On lavapipe each uniform read is an 8-lane gather of one address, and
// those were half the inner loop (making the 4 reads one halved the time);
// at the KITTI level sizes this kernel runs the cells 2.0x (32x512, C=32), 2.1x (16x128,
// C=64) and 1.25x (8x32, C=128, one hidden channel per block) faster. Accumulator k (a
// mat4x4) holds hidden channel ch_first + k: column q is pixel q's (i, f, g, o).
var<private> q_oy: vec4<i32>;
var<private> q_ox: vec4<i32>;

// The four pixels' flat offsets of tap (ky, kx) and the 0/1 masks of in-image taps
// (out-of-image taps read a clamped pixel and are zeroed, branch-free).
fn taps4(ky: i32, kx: i32, sp: ptr<function, vec4<u32>>) -> vec4<f32> {
    let iy = q_oy + vec4<i32>(ky - 1);
    let ix = q_ox + vec4<i32>(kx - 1);
    let hmax = vec4<i32>(i32(p.h) - 1);
    let wmax = vec4<i32>(i32(p.w) - 1);
    let ok = iy >= vec4<i32>(0) & iy <= hmax & ix >= vec4<i32>(0) & ix <= wmax;
    *sp = vec4<u32>(clamp(iy, vec4<i32>(0), hmax)) * p.w + vec4<u32>(clamp(ix, vec4<i32>(0), wmax));
    return select(vec4<f32>(0.0), vec4<f32>(1.0), ok);
}

// Invocations per workgroup. Lavapipe spreads a dispatch over its threads by workgroup,
// so small images (level 2 at KITTI size: 8x32 = 64 invocations) get 16 to keep every
// core busy.
override WG: u32 = 64u;

@compute @workgroup_size(WG)
fn lstm_tiled4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let hw = p.h * p.w;
    let pix = (wid.x * WG + lid) * 4u;
    if (pix >= hw) {
        return;
    }
    let f = wid.z;
    wbase = 0u;
    // Pixels past the image's end compute a clamped copy that is not stored.
    let pq = min(vec4<u32>(pix) + vec4<u32>(0u, 1u, 2u, 3u), vec4<u32>(hw - 1u));
    q_oy = vec4<i32>(pq / p.w);
    q_ox = vec4<i32>(pq % p.w);
    var a0 = mat4x4<f32>();
    var a1 = mat4x4<f32>();
    var a2 = mat4x4<f32>();
    var a3 = mat4x4<f32>();
    let cb = p.a_ch;
    let chh = p.a_ch + p.b_ch;
    for (var ky = 0; ky < 3; ky++) {
        for (var kx = 0; kx < 3; kx++) {
            var sp: vec4<u32>;
            let m = taps4(ky, kx, &sp);
            let tap = u32(ky * 3 + kx);
            let ab = p.a_off + f * p.a_fs;
            for (var ci = 0u; ci < p.a_ch; ci++) {
                let o = ab + ci * hw;
                let v = clamp(vec4<f32>(src_a[o + sp.x], src_a[o + sp.y], src_a[o + sp.z], src_a[o + sp.w]), vec4<f32>(0.0), vec4<f32>(6.0)) * m;
                let wi = (ci * 9u + tap) * HB;
                a0 += outer4(wb[wi], v);
                if (HB > 1u) { a1 += outer4(wb[wi + 1u], v); }
                if (HB > 2u) { a2 += outer4(wb[wi + 2u], v); }
                if (HB > 3u) { a3 += outer4(wb[wi + 3u], v); }
            }
            let bb = p.b_off + f * p.b_fs;
            for (var ci = 0u; ci < p.b_ch; ci++) {
                let o = bb + ci * hw;
                let v = clamp(vec4<f32>(src_b[o + sp.x], src_b[o + sp.y], src_b[o + sp.z], src_b[o + sp.w]), vec4<f32>(0.0), vec4<f32>(6.0)) * m;
                let wi = ((cb + ci) * 9u + tap) * HB;
                a0 += outer4(wb[wi], v);
                if (HB > 1u) { a1 += outer4(wb[wi + 1u], v); }
                if (HB > 2u) { a2 += outer4(wb[wi + 2u], v); }
                if (HB > 3u) { a3 += outer4(wb[wi + 3u], v); }
            }
            if (p.has_h != 0u) {
                let hb = p.h_off + f * p.h_fs;
                for (var ci = 0u; ci < p.hid; ci++) {
                    let o = hb + ci * hw;
                    let v = vec4<f32>(src_h[o + sp.x], src_h[o + sp.y], src_h[o + sp.z], src_h[o + sp.w]) * m;
                    let wi = ((chh + ci) * 9u + tap) * HB;
                    a0 += outer4(wb[wi], v);
                    if (HB > 1u) { a1 += outer4(wb[wi + 1u], v); }
                    if (HB > 2u) { a2 += outer4(wb[wi + 2u], v); }
                    if (HB > 3u) { a3 += outer4(wb[wi + 3u], v); }
                }
            }
        }
    }
    let bias0 = (chh + p.hid) * 9u * HB;
    let ch_first = p.ch0;
    // Constant column indices: a loop index here would force the accumulators into memory.
    // Through w4 like the 1-pixel entry, so both share one bind group layout
    // (binding 8 included).
    let b0 = w4(bias0);
    let b1 = w4(bias0 + 1u);
    let b2 = w4(bias0 + 2u);
    let b3 = w4(bias0 + 3u);
    cell_out(pix, f, ch_first, HB, a0[0] + b0, a1[0] + b1, a2[0] + b2, a3[0] + b3);
    if (pix + 1u < hw) { cell_out(pix + 1u, f, ch_first, HB, a0[1] + b0, a1[1] + b1, a2[1] + b2, a3[1] + b3); }
    if (pix + 2u < hw) { cell_out(pix + 2u, f, ch_first, HB, a0[2] + b0, a1[2] + b1, a2[2] + b2, a3[2] + b3); }
    if (pix + 3u < hw) { cell_out(pix + 3u, f, ch_first, HB, a0[3] + b0, a1[3] + b1, a2[3] + b2, a3[3] + b3); }
}
