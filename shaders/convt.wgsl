// Transposed convolution with kernel (kt, 2, 4) and stride (1, 2, 4), 2D (kt = 1,
// T = 1) or 3D, with the folded BatchNorm bias and LeakyReLU fused.
//
// Spatially the kernel equals the stride, so each output pixel receives exactly one
// tap: out(y, x) reads in(y / 2, x / 4) with weight tap (y % 2, x % 4). In time the
// stride is 1 and taps overlap: out(t) sums in(t - kz) over the kt taps.
// Weight layout is PyTorch's ConvTranspose: [cin, cout, kt, 2, 4].

//! include math.wgsl

//! include convt_params.wgsl

@group(0) @binding(2) var<storage, read> wts: array<f32>;

@compute @workgroup_size(64)
fn convt(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let hout = p.hin * 2u;
    let wout = p.win * 4u;
    let npix = p.tout * hout * wout;
    let pix = wid.x * 64u + lid;
    if (pix >= npix) {
        return;
    }
    let co0 = wid.y * 4u;
    let f = wid.z;
    let ot = pix / (hout * wout);
    let rem = pix % (hout * wout);
    let oy = rem / wout;
    let ox = rem % wout;
    let tap = (oy % 2u) * 4u + (ox % 4u);
    let hw_in = p.hin * p.win;
    let sp = (oy / 2u) * p.win + (ox / 4u);
    let kk = p.kt * 8u;
    var acc = vec4<f32>(0.0);
    for (var kz = 0u; kz < p.kt; kz++) {
        let it = i32(ot) - i32(kz);
        if (it < 0 || it >= i32(p.tin)) {
            continue;
        }
        let ibase = p.in_off + f * p.in_fs + u32(it) * hw_in + sp;
        for (var ci = 0u; ci < p.cin; ci++) {
            let v = src[ibase + ci * p.tin * hw_in];
            let wi = p.w_off + (ci * p.cout + co0) * kk + kz * 8u + tap;
            acc += v * vec4<f32>(wts[wi], wts[wi + kk], wts[wi + 2u * kk], wts[wi + 3u * kk]);
        }
    }
    let obase = p.o_off + f * p.o_fs + pix;
    for (var j = 0u; j < 4u; j++) {
        let co = co0 + j;
        if (co < p.cout) {
            dst[obase + co * npix] = activate(acc[j] + wts[p.bias_off + co], p.act);
        }
    }
}

// The fast path for CPU adapters (plan::graph::Tuning::conv_pixels = 4): weights of a
// block of 4 x NB output channels in a 64 KiB uniform window, laid out like
// conv_tiled.wgsl's ([cin][kz * 8 + tap][NB] x vec4, then NB bias vec4s). Workgroup
// row y is the spatial tap (dy, dx) = (y / 4, y % 4), the same for every lane, so each
// weight read is one address for all lanes (a broadcast on GPUs; on lavapipe an 8-lane
// gather of it); each invocation takes 4 consecutive (output time, input
// pixel) pairs and writes their output pixel (2 iy + dy, 4 ix + dx).
override NB: u32 = 4u;

@group(0) @binding(4) var<uniform> wb: array<vec4<f32>, 4096>;

// Bias, activation and stores of the 4 x NB channels of (output time, input pixel) i.
fn store_t(f: u32, tap: u32, i: u32, a0: vec4<f32>, a1: vec4<f32>, a2: vec4<f32>, a3: vec4<f32>) {
    let hw_in = p.hin * p.win;
    let hout = p.hin * 2u;
    let wout = p.win * 4u;
    let npix = p.tout * hout * wout;
    let ot = i / hw_in;
    let sp = i % hw_in;
    let oy = (sp / p.win) * 2u + tap / 4u;
    let ox = (sp % p.win) * 4u + tap % 4u;
    let obase = p.o_off + f * p.o_fs + ot * hout * wout + oy * wout + ox;
    let bias0 = p.cin * p.kt * 8u * NB;
    for (var j = 0u; j < NB; j++) {
        var acc = a0;
        if (j == 1u) { acc = a1; }
        if (j == 2u) { acc = a2; }
        if (j == 3u) { acc = a3; }
        acc += wb[bias0 + j];
        for (var q = 0u; q < 4u; q++) {
            let co = p.co0 + j * 4u + q;
            if (co < p.cout) {
                dst[obase + co * npix] = activate(acc[q], p.act);
            }
        }
    }
}

@compute @workgroup_size(64)
fn convt_tiled4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let hw_in = p.hin * p.win;
    let n = p.tout * hw_in;
    let i0 = (wid.x * 64u + lid) * 4u;
    if (i0 >= n) {
        return;
    }
    let f = wid.z;
    let tap = wid.y;
    // Pairs past the end compute a clamped copy that is not stored.
    let iq = min(vec4<u32>(i0) + vec4<u32>(0u, 1u, 2u, 3u), vec4<u32>(n - 1u));
    let ot = vec4<i32>(iq / hw_in);
    let sp = iq % hw_in;
    let taps = p.kt * 8u;
    let cs = p.tin * hw_in;
    let base = p.in_off + f * p.in_fs;
    var a0 = mat4x4<f32>();
    var a1 = mat4x4<f32>();
    var a2 = mat4x4<f32>();
    var a3 = mat4x4<f32>();
    for (var kz = 0u; kz < p.kt; kz++) {
        let tt = time_tap(ot, kz, sp);
        for (var ci = 0u; ci < p.cin; ci++) {
            let v = tap_values(base + ci * cs, tt);
            let wi = (ci * taps + kz * 8u + tap) * NB;
            a0 += outer4(wb[wi], v);
            if (NB > 1u) { a1 += outer4(wb[wi + 1u], v); }
            if (NB > 2u) { a2 += outer4(wb[wi + 2u], v); }
            if (NB > 3u) { a3 += outer4(wb[wi + 3u], v); }
        }
    }
    // Constant column indices: a loop index would force the accumulators into memory.
    store_t(f, tap, i0, a0[0], a1[0], a2[0], a3[0]);
    if (i0 + 1u < n) { store_t(f, tap, i0 + 1u, a0[1], a1[1], a2[1], a3[1]); }
    if (i0 + 2u < n) { store_t(f, tap, i0 + 2u, a0[2], a1[2], a2[2], a3[2]); }
    if (i0 + 3u < n) { store_t(f, tap, i0 + 3u, a0[3], a1[3], a2[3], a3[3]); }
}
