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
// Storage buffers: src_a, src_b, src_h, cell, out_h, out_h2, wts and pre, the 8 that
// wgpu::Limits::default() allows.
//
// Hoisting (lstm_gemm_pre): an encoder layer's input half, conv3x3(relu6(x)) + bias,
// does not depend on h, so it runs for all B x M frames as one GEMM before the
// recurrence, into pre-gates [B M][4 hid][h][w]; each step then runs only the h part
// of K and adds its frame's pre-gates (`has_pre`) where the bias would go.

//! include precision.wgsl
//! include lstm_common.wgsl
//! include math.wgsl

override WM: u32 = 16u;
override WN: u32 = 16u;
const BK: u32 = 16u;

@group(0) @binding(6) var<storage, read> wts: array<f32>;
// Pre-gates of the hoisted input half (lstm_gemm_pre writes them, lstm_gemm reads them
// where `has_pre`): the 8th storage buffer.
@group(0) @binding(8) var<storage, read_write> pre: array<st>;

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

// The 4 pixels x 4 gates of one invocation's register tile.
struct Tile {
    a0: vec4<f32>, a1: vec4<f32>, a2: vec4<f32>, a3: vec4<f32>,
}

fn pick(t: Tile, i: u32) -> vec4<f32> {
    var z = t.a0;
    if (i == 1u) { z = t.a1; }
    if (i == 2u) { z = t.a2; }
    if (i == 3u) { z = t.a3; }
    return z;
}

// The GEMM main loop over K values [k_begin, k_end) for the tile of pixels m0 .. m0 +
// 4 WM - 1 (of m_all) and hidden channels ch0 .. ch0 + WN - 1: returns this
// invocation's accumulators (pixels m0 + 4 lid3.x + i, channel ch0 + lid3.y).
fn main_loop(m0: u32, ch0: u32, lid3: vec3<u32>, lid: u32, k_begin: u32, k_end: u32,
             m_all: u32) -> Tile {
    let hw = p.h * p.w;
    let bm = 4u * WM;
    let wg = WM * WN;
    let cin_all = p.a_ch + p.b_ch + p.hid;
    // This invocation's A loads: always pixel `ml` of the tile, rows kl, kl + WN / 4, ..
    let ml = lid % bm;
    let kstep = wg / bm;
    let m = m0 + ml;
    let live = m < m_all;
    let f = m / hw;
    let pix = m % hw;
    let oy = i32(pix / p.w);
    let ox = i32(pix % p.w);

    var t = Tile(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
    let ta0 = 4u * lid3.x;
    for (var k0 = k_begin; k0 < k_end; k0 += BK) {
        for (var kl = lid / bm; kl < BK; kl += kstep) {
            let k = k0 + kl;
            var v = st(0.0);
            if (live && k < k_end) {
                v = a_val(f, oy, ox, k);
            }
            ta[kl * bm + ml] = v;
        }
        for (var e = lid; e < BK * WN; e += wg) {
            let k = k0 + e / WN;
            let ch = ch0 + e % WN;
            var wv = vec4<f32>(0.0);
            if (k < k_end && ch < p.hid) {
                wv = gates(w_at(k, ch, cin_all));
            }
            tb[e] = vec4<st>(wv);
        }
        workgroupBarrier();
        for (var kk = 0u; kk < BK; kk++) {
            let b = tb[kk * WN + lid3.y];
            let a = kk * bm + ta0;
            t.a0 += vec4<f32>(b * ta[a]);
            t.a1 += vec4<f32>(b * ta[a + 1u]);
            t.a2 += vec4<f32>(b * ta[a + 2u]);
            t.a3 += vec4<f32>(b * ta[a + 3u]);
        }
        workgroupBarrier();
    }
    return t;
}

// Pre-gates (i, f, g, o) of channel ch at pixel pix of frame f: [frames][4 hid][h][w].
fn pre_at(f: u32, ch: u32, pix: u32) -> u32 {
    return p.pre_off + f * p.pre_fs + ch * p.h * p.w + pix;
}

// One cell step for every hidden channel. With `has_pre` the x part of K was hoisted
// (lstm_gemm_pre): only the h part runs here, and the pre-gates (bias included) take
// the bias's place.
@compute @workgroup_size(WM, WN)
fn lstm_gemm(@builtin(workgroup_id) wid: vec3<u32>,
             @builtin(local_invocation_id) lid3: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let hw = p.h * p.w;
    let m_all = p.frames * hw;
    let m0 = wid.x * 4u * WM;
    let ch0 = wid.y * WN;
    let k_x = (p.a_ch + p.b_ch) * 9u;
    let k_begin = select(0u, k_x, p.has_pre != 0u);
    let k_end = k_x + select(0u, p.hid * 9u, p.has_h != 0u);
    let t = main_loop(m0, ch0, lid3, lid, k_begin, k_end, m_all);

    let ch = ch0 + lid3.y;
    if (ch >= p.hid) {
        return;
    }
    let bias = bias_of(ch, p.a_ch + p.b_ch + p.hid);
    let zero = vec4<f32>(0.0);
    let gs = p.hid * hw;
    for (var i = 0u; i < 4u; i++) {
        let mi = m0 + 4u * lid3.x + i;
        if (mi >= m_all) {
            break;
        }
        let f = mi / hw;
        let pix = mi % hw;
        var z = pick(t, i);
        if (p.has_pre != 0u) {
            let q = pre_at(f, ch, pix);
            z += vec4<f32>(f32(pre[q]), f32(pre[q + gs]), f32(pre[q + 2u * gs]), f32(pre[q + 3u * gs]));
        } else {
            z += bias;
        }
        cell_out(pix, f, ch, 1u, z, zero, zero, zero);
    }
}

// The hoisted input half of an encoder layer: z_x = conv3x3(relu6(x)) + bias for all
// `frames` (B x M) frames at once, written as pre-gates [frames][4 hid][h][w] at
// pre_off / pre_fs (K = (a_ch + b_ch) x 9; no cell update).
@compute @workgroup_size(WM, WN)
fn lstm_gemm_pre(@builtin(workgroup_id) wid: vec3<u32>,
                 @builtin(local_invocation_id) lid3: vec3<u32>,
                 @builtin(local_invocation_index) lid: u32) {
    let hw = p.h * p.w;
    let m_all = p.frames * hw;
    let m0 = wid.x * 4u * WM;
    let ch0 = wid.y * WN;
    let t = main_loop(m0, ch0, lid3, lid, 0u, (p.a_ch + p.b_ch) * 9u, m_all);

    let ch = ch0 + lid3.y;
    if (ch >= p.hid) {
        return;
    }
    let bias = bias_of(ch, p.a_ch + p.b_ch + p.hid);
    let gs = p.hid * hw;
    for (var i = 0u; i < 4u; i++) {
        let mi = m0 + 4u * lid3.x + i;
        if (mi >= m_all) {
            break;
        }
        let z = pick(t, i) + bias;
        let q = pre_at(mi / hw, ch, mi % hw);
        pre[q] = st(z.x);
        pre[q + gs] = st(z.y);
        pre[q + 2u * gs] = st(z.z);
        pre[q + 3u * gs] = st(z.w);
    }
}
