// Direct and transposed convolutions as implicit GEMM: the GPU forms (plan::Tuning::gemm),
// one dispatch per op covering every output pixel of every frame and every output
// channel, weights read from storage in the checkpoint's own layout.
//
// conv_gemm: rows M = frames x output pixels (frame f's pixels at a_off + f * a_fs, so
// the frames of a batch are one GEMM), columns N = cout, K = cin x taps in the
// checkpoint's order [cin][kt][kh][kw] (source a's channels, then b's), so output
// channel co's weights are wts[w_off + co * K + k]. The A tile (BK x BM input values)
// is gathered in place with its halo (zeros in T and H, circular or zeros in W) and the
// per-source ReLU6; nothing is copied or padded in memory.
//
// convt_gemm (kernel (kt, 2, 4) = stride (1, 2, 4)): rows M = frames x output times x
// input pixels, columns N = cout x 8 spatial taps (n = co * 8 + dy * 4 + dx, PyTorch's
// [cin][cout][kt][2][4] weights for kt = 1 are then contiguous in n), K = cin x kt (the
// overlapping time taps: out(t) sums in(t - kz)). Each input value is reused by all
// 8 * cout columns.
//
// Tiles (override constants, chosen per op shape by plan::ops::conv::GemmTile):
// WM x WN invocations; each holds a 4 x TN register tile of f32 accumulators (4
// consecutive GEMM rows, TN columns strided by WN), so a workgroup computes BM = 4 WM
// rows by BN = WN TN columns, staging BK values of K per pair of barriers: the A tile
// as [k][BM / 4] vec4s (each invocation reads one vec4 per k: conflict-free, no
// repeated address), the B tile as [k][BN + 1] (the padding spreads the loader's
// k-fastest writes over the banks). Loader invocations take consecutive rows, so the
// A gathers are coalesced along the pixels of an image row; B loads are consecutive in
// K (conv) or N (convt). At most 2048 A values (`st`) + 1040 B values (f32) + 32 table
// entries: 12.6 KiB of workgroup memory at f32, 8.6 KiB at f16, within the 16 KiB of
// wgpu::Limits::default().
//
// Precision: activations are `st` (precision.wgsl) in memory and in the A tile; the
// weights stay f32 at every precision, also when staged: rounding them to f16 is a
// systematic error per output channel that does not average out over pixels (emulated
// on golden_net kitti_16x128, f16 weights in the conv forms alone moved rv by 0.090 m
// mean abs against 0.067 m for f16 conv outputs alone), and the products are formed
// in f32 anyway. Sums are f32; the epilogue adds the f32 bias, applies `act` and
// stores `st`.

//! include precision.wgsl
//! include conv_params.wgsl
//! include math.wgsl
//! include gemm_common.wgsl

override WM: u32 = 32u;
override WN: u32 = 8u;
override TN: u32 = 8u;
override BK: u32 = 16u;

@group(0) @binding(3) var<storage, read> wts: array<f32>;

// plan::ops::convt's ConvTransposeP, field for field (the same struct as convt.wgsl's;
// tests/uniform_layout.rs checks both against the Rust mirror).
struct ConvTranspose {
    frames: u32, cin: u32, cout: u32, tin: u32,
    hin: u32, win: u32, tout: u32, kt: u32,
    in_off: u32, in_fs: u32, o_off: u32, o_fs: u32,
    w_off: u32, bias_off: u32, act: u32, co0: u32,
}

@group(0) @binding(5) var<uniform> q: ConvTranspose;

var<workgroup> a_s: array<vec4<st>, 512>;
var<workgroup> b_s: array<f32, 1040>;
// conv_gemm's K decode for the chunk being loaded (double-buffered so one barrier
// orders it before the loads and the previous chunk's reads before its rewrite).
var<workgroup> ktab: array<vec4<i32>, 32>;
// The register tile: acc[j] holds column j's 4 rows. Indexed only by constants.
var<private> acc: array<vec4<f32>, 8>;

// An impossible time offset: a K row past the end (or a row past M) reads zeros.
const FAR: i32 = -268435456;

// One chunk of BK from the staged tiles into the register tile of invocation (tm, tn):
// its 4 rows are consecutive (one vec4 of the A tile).
fn mma(tm: u32, tn: u32) {
    for (var kk = 0u; kk < BK; kk++) {
        mma_cols(vec4<f32>(a_s[kk * WM + tm]), kk * (WN * TN + 1u) + tn);
    }
}

// The same with rows tm + i WM (convt_gemm, see there): 4 scalar reads of the A tile
// ([k][BM] values as vec4s), consecutive across the invocations that share a k.
fn mma_strided(tm: u32, tn: u32) {
    let c = tm % 4u;
    let q = WM / 4u;
    for (var kk = 0u; kk < BK; kk++) {
        let r = kk * WM + tm / 4u;
        let a = vec4<f32>(f32(a_s[r][c]), f32(a_s[r + q][c]), f32(a_s[r + 2u * q][c]), f32(a_s[r + 3u * q][c]));
        mma_cols(a, kk * (WN * TN + 1u) + tn);
    }
}

// ---- conv_gemm ----

// K row k of the conv: (channel offset in its source, >= 0 for a and -1 - offset for b;
// time tap; y and x offsets with dilation).
fn conv_krow(k: u32, kall: u32, taps: u32) -> vec4<i32> {
    if (k >= kall) {
        return vec4<i32>(0, FAR, 0, 0);
    }
    let ci = k / taps;
    let tap = k - ci * taps;
    let khw = p.kh * p.kw;
    let kz = tap / khw;
    let r = tap - kz * khw;
    let ky = r / p.kw;
    let kx = r - ky * p.kw;
    let cs_in = p.tin * p.hin * p.win;
    var c = i32(ci * cs_in);
    if (ci >= p.a_ch) {
        c = -1 - i32((ci - p.a_ch) * cs_in);
    }
    return vec4<i32>(c, i32(kz), i32(ky * p.dh), i32(kx * p.dw));
}

// The input value of K row `e` for the output pixel whose window starts at (t0, y0, x0)
// in frame bases fa / fb: the halo is zeros in T and H, circular or zeros in W.
fn conv_a(fa: u32, fb: u32, t0: i32, y0: i32, x0: i32, e: vec4<i32>) -> st {
    let it = t0 + e.y;
    let iy = y0 + e.z;
    var ix = x0 + e.w;
    let wi = i32(p.win);
    if (it < 0 || it >= i32(p.tin) || iy < 0 || iy >= i32(p.hin)) {
        return st(0.0);
    }
    if (ix < 0 || ix >= wi) {
        if (p.circular == 0u) {
            return st(0.0);
        }
        ix = ((ix % wi) + wi) % wi;
    }
    let sp = (u32(it) * p.hin + u32(iy)) * p.win + u32(ix);
    if (e.x >= 0) {
        let v = src_a[fa + u32(e.x) + sp];
        return select(v, clamp(v, st(0.0), st(6.0)), p.relu6_a != 0u);
    }
    let v = src_b[fb + u32(-1 - e.x) + sp];
    return select(v, clamp(v, st(0.0), st(6.0)), p.relu6_b != 0u);
}

// Column j of the register tile: output channel co, rows m .. m + 3 (those below
// m_total), bias, activation, store.
fn conv_store(v: vec4<f32>, m: u32, co: u32, m_total: u32, npix: u32) {
    if (co >= p.cout) {
        return;
    }
    var b = 0.0;
    if (p.has_bias != 0u) {
        b = wts[p.bias_off + co];
    }
    conv_store1(v.x + b, m, co, m_total, npix);
    conv_store1(v.y + b, m + 1u, co, m_total, npix);
    conv_store1(v.z + b, m + 2u, co, m_total, npix);
    conv_store1(v.w + b, m + 3u, co, m_total, npix);
}

fn conv_store1(v: f32, m: u32, co: u32, m_total: u32, npix: u32) {
    if (m < m_total) {
        let f = m / npix;
        dst[p.o_off + f * p.o_fs + co * npix + (m - f * npix)] = st(activate(v, p.act));
    }
}

@compute @workgroup_size(WM * WN)
fn conv_gemm(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let bm = 4u * WM;
    let bn = WN * TN;
    let nt = WM * WN;
    let hw_out = p.hout * p.wout;
    let npix = p.tout * hw_out;
    let m_total = p.frames * npix;
    let m0 = (wid.x + wid.y * 65535u) * bm;
    if (m0 >= m_total) {
        return;
    }
    let n0 = wid.z * bn;
    let taps = p.kt * p.kh * p.kw;
    let kall = (p.a_ch + p.b_ch) * taps;
    // The loader's row is fixed (nt is a multiple of bm): decode it once.
    let ml = lid % bm;
    let m = m0 + ml;
    var t0 = FAR;
    var y0 = 0;
    var x0 = 0;
    var fa = 0u;
    var fb = 0u;
    if (m < m_total) {
        let f = m / npix;
        let pix = m - f * npix;
        let ot = pix / hw_out;
        let r = pix - ot * hw_out;
        let oy = r / p.wout;
        let ox = r - oy * p.wout;
        t0 = i32(ot * p.st) - i32(p.pt);
        y0 = i32(oy * p.sh) - i32(p.ph);
        x0 = i32(ox * p.sw) - i32(p.pw);
        fa = p.a_off + f * p.a_fs;
        fb = p.b_off + f * p.b_fs;
    }
    let kstep = nt / bm;
    let tm = lid % WM;
    let tn = lid / WM;
    acc = array<vec4<f32>, 8>();
    var buf = 0u;
    for (var k0 = 0u; k0 < kall; k0 += BK) {
        if (lid < BK) {
            ktab[buf + lid] = conv_krow(k0 + lid, kall, taps);
        }
        workgroupBarrier();
        for (var kl = lid / bm; kl < BK; kl += kstep) {
            a_s[kl * WM + ml / 4u][ml % 4u] = conv_a(fa, fb, t0, y0, x0, ktab[buf + kl]);
        }
        for (var e = lid; e < BK * bn; e += nt) {
            let kk = e % BK;
            let co = n0 + e / BK;
            var w = 0.0;
            if (k0 + kk < kall && co < p.cout) {
                w = wts[p.w_off + co * kall + k0 + kk];
            }
            b_s[kk * (bn + 1u) + e / BK] = w;
        }
        workgroupBarrier();
        mma(tm, tn);
        buf = BK - buf;
    }
    let mr = m0 + tm * 4u;
    let c = n0 + tn;
    conv_store(acc[0], mr, c, m_total, npix);
    if (TN > 1u) {
        conv_store(acc[1], mr, c + WN, m_total, npix);
    }
    if (TN > 2u) {
        conv_store(acc[2], mr, c + 2u * WN, m_total, npix);
        conv_store(acc[3], mr, c + 3u * WN, m_total, npix);
    }
    if (TN > 4u) {
        conv_store(acc[4], mr, c + 4u * WN, m_total, npix);
        conv_store(acc[5], mr, c + 5u * WN, m_total, npix);
        conv_store(acc[6], mr, c + 6u * WN, m_total, npix);
        conv_store(acc[7], mr, c + 7u * WN, m_total, npix);
    }
}

// ---- convt_gemm ----
//
// Invocation layout (WN = 8, the spatial taps): lanes run over the 4 x taps first,
// then over WM input pixels, then over the 2 y taps; each invocation's 4 rows are
// strided by WM and its TN columns are output channels (n = co * 8 + tap, tap fixed
// per invocation). A store instruction of a warp then writes output x = 4 (ix + lane
// / 4) + lane % 4: 32 consecutive floats of one output row, where consecutive rows per
// invocation would scatter them 16 floats apart.

// Output channel co, tap `tap`, rows m + i WM (GEMM rows: (frame, output time, input
// pixel)): output pixel (2 iy + tap / 4, 4 ix + tap % 4), bias, activation, store.
fn convt_store(v: vec4<f32>, m: u32, co: u32, tap: u32, m_total: u32) {
    if (co >= q.cout) {
        return;
    }
    let b = wts[q.bias_off + co];
    convt_store1(v.x + b, m, co, tap, m_total);
    convt_store1(v.y + b, m + WM, co, tap, m_total);
    convt_store1(v.z + b, m + 2u * WM, co, tap, m_total);
    convt_store1(v.w + b, m + 3u * WM, co, tap, m_total);
}

fn convt_store1(v: f32, m: u32, co: u32, tap: u32, m_total: u32) {
    if (m >= m_total) {
        return;
    }
    let hw_in = q.hin * q.win;
    let per = q.tout * hw_in;
    let f = m / per;
    let r = m - f * per;
    let ot = r / hw_in;
    let sp = r - ot * hw_in;
    let iy = sp / q.win;
    let ix = sp - iy * q.win;
    let wout = q.win * 4u;
    let plane = q.hin * 2u * wout;
    let o = q.o_off + f * q.o_fs + co * q.tout * plane + ot * plane
        + (iy * 2u + tap / 4u) * wout + ix * 4u + tap % 4u;
    dst[o] = st(activate(v, q.act));
}

@compute @workgroup_size(WM * WN)
fn convt_gemm(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let bm = 4u * WM;
    let bn = WN * TN;
    let nt = WM * WN;
    let hw_in = q.hin * q.win;
    let per = q.tout * hw_in;
    let m_total = q.frames * per;
    let m0 = (wid.x + wid.y * 65535u) * bm;
    if (m0 >= m_total) {
        return;
    }
    let n0 = wid.z * bn;
    let ncols = q.cout * 8u;
    let kall = q.cin * q.kt;
    let ml = lid % bm;
    let m = m0 + ml;
    var ot = FAR;
    var base = 0u;
    if (m < m_total) {
        let f = m / per;
        let r = m - f * per;
        ot = i32(r / hw_in);
        base = q.in_off + f * q.in_fs + r % hw_in;
    }
    let cs = q.tin * hw_in;
    let kstep = nt / bm;
    // Lane layout (see above): tap = x tap + 4 y tap.
    let tm = (lid / 4u) % WM;
    let tap = lid % 4u + 4u * (lid / (4u * WM));
    acc = array<vec4<f32>, 8>();
    for (var k0 = 0u; k0 < kall; k0 += BK) {
        for (var kl = lid / bm; kl < BK; kl += kstep) {
            let k = k0 + kl;
            let ci = k / q.kt;
            let it = ot - i32(k - ci * q.kt);
            var v = st(0.0);
            if (k < kall && it >= 0 && it < i32(q.tin)) {
                v = src_a[base + ci * cs + u32(it) * hw_in];
            }
            a_s[kl * WM + ml / 4u][ml % 4u] = v;
        }
        for (var e = lid; e < BK * bn; e += nt) {
            let kk = e / bn;
            let n = n0 + e % bn;
            let k = k0 + kk;
            var w = 0.0;
            if (k < kall && n < ncols) {
                let ci = k / q.kt;
                let kz = k - ci * q.kt;
                w = wts[q.w_off + ((ci * q.cout + n / 8u) * q.kt + kz) * 8u + n % 8u];
            }
            b_s[kk * (bn + 1u) + e % bn] = w;
        }
        workgroupBarrier();
        mma_strided(tm, tap);
        workgroupBarrier();
    }
    let mr = m0 + tm;
    let c = n0 / 8u;
    convt_store(acc[0], mr, c, tap, m_total);
    if (TN > 1u) {
        convt_store(acc[1], mr, c + 1u, tap, m_total);
    }
    if (TN > 2u) {
        convt_store(acc[2], mr, c + 2u, tap, m_total);
        convt_store(acc[3], mr, c + 3u, tap, m_total);
    }
    if (TN > 4u) {
        convt_store(acc[4], mr, c + 4u, tap, m_total);
        convt_store(acc[5], mr, c + 5u, tap, m_total);
        convt_store(acc[6], mr, c + 6u, tap, m_total);
        convt_store(acc[7], mr, c + 7u, tap, m_total);
    }
}
