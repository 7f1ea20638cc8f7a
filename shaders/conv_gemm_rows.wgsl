// 3x3 stride-1 2D convs as implicit GEMM with a halo patch (the GPU form for them,
// plan::Tuning::gemm): conv_gemm's GEMM (rows = output pixels, columns = output
// channels, K = cin x 9 in the checkpoint's order, f32 register tiles of 4 pixels x TN
// channels, weights from storage), but the A operand is staged as the input patch a
// tile of output pixels reads rather than as im2col rows: a tile of TR output rows x 32
// columns of one frame needs (TR + 2) x 34 input values per channel, loaded once and
// read by all 9 taps, where im2col loads each input value 9 times. conv_gemm's A
// loader costs about as many instructions per value as the FMAs it feeds when the
// layer has 16-32 output channels (the full-resolution convs); here a loaded value
// feeds 9 x BN FMAs.
//
// Tile: WM x WN invocations; invocation (tm, tn) holds output row tm / 8 of the tile,
// columns 4 (tm % 8) .. + 3, channels tn + j WN (j < TN). The patch is [CB channels]
// [TR + 2 rows][35] (row stride 35 spreads the 4 rows x 8 column groups of a warp's
// reads over distinct banks); each K chunk is CB = 4 input channels (36 K values),
// staged between two barriers.
// Halo: zeros in H, circular or zeros in W, per source ReLU6 as conv_gemm.wgsl.
// Workgroup memory: 1400 patch values (`st`) + 2340 B values (f32, as conv_gemm.wgsl
// says why): 14.6 KiB at f32, 11.9 KiB at f16.

//! include precision.wgsl
//! include conv_params.wgsl
//! include math.wgsl
//! include gemm_common.wgsl

override WM: u32 = 32u;
override WN: u32 = 8u;
override TN: u32 = 8u;

@group(0) @binding(3) var<storage, read> wts: array<f32>;

const CB: u32 = 4u;
const PS: u32 = 35u;

var<workgroup> pa_s: array<st, 1400>;
var<workgroup> b_s: array<f32, 2340>;
var<private> acc: array<vec4<f32>, 8>;

// Input value of channel ci at (iy, ix) of frame bases fa / fb, with the halo.
fn rows_in(fa: u32, fb: u32, ci: u32, iy: i32, ix0: i32) -> st {
    let cin = p.a_ch + p.b_ch;
    if (ci >= cin || iy < 0 || iy >= i32(p.hin)) {
        return st(0.0);
    }
    var ix = ix0;
    let wi = i32(p.win);
    if (ix < 0 || ix >= wi) {
        if (p.circular == 0u) {
            return st(0.0);
        }
        ix = ((ix % wi) + wi) % wi;
    }
    let sp = u32(iy) * p.win + u32(ix);
    let hw = p.hin * p.win;
    if (ci < p.a_ch) {
        let v = src_a[fa + ci * hw + sp];
        return select(v, clamp(v, st(0.0), st(6.0)), p.relu6_a != 0u);
    }
    let v = src_b[fb + (ci - p.a_ch) * hw + sp];
    return select(v, clamp(v, st(0.0), st(6.0)), p.relu6_b != 0u);
}

// Taps (ky, 0..2) of one channel: 6 patch values slide under 3 taps.
fn rows_taps(pb: u32, kk: u32, tn: u32) {
    let v0 = f32(pa_s[pb]);
    let v1 = f32(pa_s[pb + 1u]);
    let v2 = f32(pa_s[pb + 2u]);
    let v3 = f32(pa_s[pb + 3u]);
    let v4 = f32(pa_s[pb + 4u]);
    let v5 = f32(pa_s[pb + 5u]);
    rows_tap(vec4<f32>(v0, v1, v2, v3), kk, tn);
    rows_tap(vec4<f32>(v1, v2, v3, v4), kk + 1u, tn);
    rows_tap(vec4<f32>(v2, v3, v4, v5), kk + 2u, tn);
}

// One K value (tap kk of the chunk) for the 4 pixels `a`.
fn rows_tap(a: vec4<f32>, kk: u32, tn: u32) {
    mma_cols(a, kk * (WN * TN + 1u) + tn);
}

// Channel co of output pixels (oy, ox .. ox + 3) of frame f, those inside the image.
fn rows_store(v: vec4<f32>, f: u32, oy: u32, ox: u32, co: u32) {
    if (co >= p.cout || oy >= p.hout) {
        return;
    }
    var b = 0.0;
    if (p.has_bias != 0u) {
        b = wts[p.bias_off + co];
    }
    let o = p.o_off + f * p.o_fs + (co * p.hout + oy) * p.wout + ox;
    if (ox < p.wout) {
        dst[o] = st(activate(v.x + b, p.act));
    }
    if (ox + 1u < p.wout) {
        dst[o + 1u] = st(activate(v.y + b, p.act));
    }
    if (ox + 2u < p.wout) {
        dst[o + 2u] = st(activate(v.z + b, p.act));
    }
    if (ox + 3u < p.wout) {
        dst[o + 3u] = st(activate(v.w + b, p.act));
    }
}

@compute @workgroup_size(WM * WN)
fn conv_gemm_rows(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let tr = WM / 8u;
    let pr = tr + 2u;
    let bn = WN * TN;
    let nt = WM * WN;
    // Tile (frame, tile row, tile column).
    let tx = (p.wout + 31u) / 32u;
    let ty = (p.hout + tr - 1u) / tr;
    let tile = wid.x + wid.y * 65535u;
    if (tile >= p.frames * ty * tx) {
        return;
    }
    let f = tile / (ty * tx);
    let oy0 = ((tile / tx) % ty) * tr;
    let ox0 = (tile % tx) * 32u;
    let n0 = wid.z * bn;
    let fa = p.a_off + f * p.a_fs;
    let fb = p.b_off + f * p.b_fs;
    let cin = p.a_ch + p.b_ch;
    let kall = cin * 9u;
    let iy0 = i32(oy0) - i32(p.ph);
    let ix0 = i32(ox0) - i32(p.pw);
    let tm = lid % WM;
    let tn = lid / WM;
    let r = tm / 8u;
    let cg = tm % 8u;
    acc = array<vec4<f32>, 8>();
    for (var c0 = 0u; c0 < cin; c0 += CB) {
        for (var e = lid; e < CB * pr * 34u; e += nt) {
            let ch = e / (pr * 34u);
            let rem = e - ch * pr * 34u;
            let row = rem / 34u;
            let col = rem - row * 34u;
            pa_s[(ch * pr + row) * PS + col] =
                rows_in(fa, fb, c0 + ch, iy0 + i32(row), ix0 + i32(col));
        }
        for (var e = lid; e < 36u * bn; e += nt) {
            let kk = e % 36u;
            let co = n0 + e / 36u;
            let k = c0 * 9u + kk;
            var w = 0.0;
            if (k < kall && co < p.cout) {
                w = wts[p.w_off + co * kall + k];
            }
            b_s[kk * (bn + 1u) + e / 36u] = w;
        }
        workgroupBarrier();
        for (var ch = 0u; ch < CB; ch++) {
            let pb = (ch * pr + r) * PS + cg * 4u;
            rows_taps(pb, ch * 9u, tn);
            rows_taps(pb + PS, ch * 9u + 3u, tn);
            rows_taps(pb + 2u * PS, ch * 9u + 6u, tn);
        }
        workgroupBarrier();
    }
    let oy = oy0 + r;
    let ox = ox0 + cg * 4u;
    let c = n0 + tn;
    rows_store(acc[0], f, oy, ox, c);
    if (TN > 1u) {
        rows_store(acc[1], f, oy, ox, c + WN);
    }
    if (TN > 2u) {
        rows_store(acc[2], f, oy, ox, c + 2u * WN);
        rows_store(acc[3], f, oy, ox, c + 3u * WN);
    }
    if (TN > 4u) {
        rows_store(acc[4], f, oy, ox, c + 4u * WN);
        rows_store(acc[5], f, oy, ox, c + 5u * WN);
        rows_store(acc[6], f, oy, ox, c + 6u * WN);
        rows_store(acc[7], f, oy, ox, c + 7u * WN);
    }
}
