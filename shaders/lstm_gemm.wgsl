// The GPU form of the Conv-LSTM cell step: one implicit GEMM per step for every hidden
// channel (plan::ops::lstm's LstmGemm; semantics of lstm.wgsl).
//
//   M = frames x pixels of the step (frames folded into M, so small images still fill
//       a tile), N = 4 gates x hid, K = (a_ch + b_ch + hid) x 9 taps.
// The A operand is the im2col of concat(relu6(x_a), relu6(x_b), h), gathered in place
// (3x3, zero padding) into workgroup memory chunk by chunk of BK = 16 values of K,
// coalesced along pixels; the B operand, the weights of the chunk for the tile's WN
// hidden channels, four gates each, is staged beside it from the storage buffer. Each
// invocation keeps a register tile of 4 consecutive pixels x 1 hidden channel x 4 gates
// (16 f32 accumulators), so the epilogue holds all four gates of its channel and applies
// the cell update (lstm_common.wgsl's cell_out) in f32 without another pass.
//
// Workgroup: WM x WN invocations (<= 256), tile BM = 4 WM pixels x WN channels; the
// planner picks WM, WN from the step's size (WN a multiple of 4: each invocation's A
// loads keep one pixel for the whole kernel). Workgroup memory: BK x BM activations
// (st) + BK x WN weight vec4s (st), at most 2048 + 256 x 4 values: 12 KiB at f32,
// 6 KiB at f16. Weights stay f32 in storage and are rounded to st where staged (f16 x
// f16 products, f32 sums).
//
// Weights are read in either packing of model::pack (the uniform `w_hb`): the blocks of
// `w_hb` hidden channels ([cin][tap][hb] x vec4(i, f, g, o), then hb bias vec4s; first
// block at `blk_off`, blocks `blk_stride` apart, both in vec4s), or, when `w_hb` is 0,
// the checkpoint layout [4 hid][cin][3][3] at `w_off` with the bias at `bias_off`.
// Storage buffers: src_a, src_b, src_h, cell, out_h, out_h2, wts = 7 of the 8 that
// wgpu::Limits::default() allows.

//! include precision.wgsl
//! include lstm_common.wgsl
//! include math.wgsl

override WM: u32 = 16u;
override WN: u32 = 16u;
const BK: u32 = 16u;

@group(0) @binding(6) var<storage, read> wts: array<f32>;

// [BK][BM] im2col values of the chunk (BM <= 128) and [BK][WN] weight vec4s (WN <= 16).
var<workgroup> ta: array<st, 2048>;
var<workgroup> tb: array<vec4<st>, 256>;

// Input channel `ci` (of concat(x_a, x_b, h)) of frame `f` at (iy, ix), inside the image.
fn a_in(f: u32, ci: u32, sp: u32) -> st {
    let hw = p.h * p.w;
    if (ci < p.a_ch) {
        return clamp(src_a[p.a_off + f * p.a_fs + ci * hw + sp], st(0.0), st(6.0));
    }
    let cb = ci - p.a_ch;
    if (cb < p.b_ch) {
        return clamp(src_b[p.b_off + f * p.b_fs + cb * hw + sp], st(0.0), st(6.0));
    }
    return src_h[p.h_off + f * p.h_fs + (cb - p.b_ch) * hw + sp];
}

// Element k = ci * 9 + tap of the im2col row of pixel (oy, ox) of frame f (0 in the
// zero padding).
fn a_val(f: u32, oy: i32, ox: i32, k: u32) -> st {
    let ci = k / 9u;
    let tap = k % 9u;
    let iy = oy + i32(tap / 3u) - 1;
    let ix = ox + i32(tap % 3u) - 1;
    if (iy < 0 || iy >= i32(p.h) || ix < 0 || ix >= i32(p.w)) {
        return st(0.0);
    }
    return a_in(f, ci, u32(iy) * p.w + u32(ix));
}

// Float index of gate i's weight (k, ch) and the stride to gates f, g, o.
fn w_at(k: u32, ch: u32, cin_all: u32) -> vec2<u32> {
    if (p.w_hb == 0u) {
        let kk = cin_all * 9u;
        return vec2<u32>(p.w_off + ch * kk + k, p.hid * kk);
    }
    let blk = 4u * (p.blk_off + (ch / p.w_hb) * p.blk_stride);
    return vec2<u32>(blk + 4u * (k * p.w_hb + ch % p.w_hb), 1u);
}

fn gates(i: vec2<u32>) -> vec4<f32> {
    return vec4<f32>(wts[i.x], wts[i.x + i.y], wts[i.x + 2u * i.y], wts[i.x + 3u * i.y]);
}

// The biases (i, f, g, o) of hidden channel ch.
fn bias_of(ch: u32, cin_all: u32) -> vec4<f32> {
    if (p.w_hb == 0u) {
        return gates(vec2<u32>(p.bias_off + ch, p.hid));
    }
    // The block's biases follow its cin * 9 * hb weight vec4s.
    let blk = 4u * (p.blk_off + (ch / p.w_hb) * p.blk_stride);
    return gates(vec2<u32>(blk + 4u * (cin_all * 9u * p.w_hb + ch % p.w_hb), 1u));
}

@compute @workgroup_size(WM, WN)
fn lstm_gemm(@builtin(workgroup_id) wid: vec3<u32>,
             @builtin(local_invocation_id) lid3: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let hw = p.h * p.w;
    let m_all = p.frames * hw;
    let bm = 4u * WM;
    let wg = WM * WN;
    let cin_all = p.a_ch + p.b_ch + p.hid;
    let k_all = (p.a_ch + p.b_ch + select(0u, p.hid, p.has_h != 0u)) * 9u;
    let m0 = wid.x * bm;
    let ch0 = wid.y * WN;

    // This invocation's A loads: always pixel `ml` of the tile, rows kl, kl + WN / 4, ..
    let ml = lid % bm;
    let kstep = wg / bm;
    let m = m0 + ml;
    let live = m < m_all;
    let f = m / hw;
    let pix = m % hw;
    let oy = i32(pix / p.w);
    let ox = i32(pix % p.w);

    var acc0 = vec4<f32>(0.0);
    var acc1 = vec4<f32>(0.0);
    var acc2 = vec4<f32>(0.0);
    var acc3 = vec4<f32>(0.0);
    let ta0 = 4u * lid3.x;
    for (var k0 = 0u; k0 < k_all; k0 += BK) {
        for (var kl = lid / bm; kl < BK; kl += kstep) {
            let k = k0 + kl;
            var v = st(0.0);
            if (live && k < k_all) {
                v = a_val(f, oy, ox, k);
            }
            ta[kl * bm + ml] = v;
        }
        for (var e = lid; e < BK * WN; e += wg) {
            let k = k0 + e / WN;
            let ch = ch0 + e % WN;
            var wv = vec4<f32>(0.0);
            if (k < k_all && ch < p.hid) {
                wv = gates(w_at(k, ch, cin_all));
            }
            tb[e] = vec4<st>(wv);
        }
        workgroupBarrier();
        for (var kk = 0u; kk < BK; kk++) {
            let b = tb[kk * WN + lid3.y];
            let a = kk * bm + ta0;
            acc0 += vec4<f32>(b * ta[a]);
            acc1 += vec4<f32>(b * ta[a + 1u]);
            acc2 += vec4<f32>(b * ta[a + 2u]);
            acc3 += vec4<f32>(b * ta[a + 3u]);
        }
        workgroupBarrier();
    }

    let ch = ch0 + lid3.y;
    if (ch >= p.hid) {
        return;
    }
    let bias = bias_of(ch, cin_all);
    let zero = vec4<f32>(0.0);
    for (var i = 0u; i < 4u; i++) {
        let mi = m0 + ta0 + i;
        if (mi >= m_all) {
            break;
        }
        var z = acc0;
        if (i == 1u) { z = acc1; }
        if (i == 2u) { z = acc2; }
        if (i == 3u) { z = acc3; }
        cell_out(mi % hw, mi / hw, ch, 1u, z + bias, zero, zero, zero);
    }
}
