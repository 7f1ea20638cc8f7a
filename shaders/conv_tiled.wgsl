// Direct convolution, the fast path: like conv.wgsl (same slices, circular W padding,
// two channel-concatenated sources, fused bias + activation), but the weights of a
// block of NB x 4 output channels come from a 64 KiB uniform window laid out
// [cin][tap][NB] x vec4 (4 output channels), then NB bias vec4s. On CPU adapters a
// uniform read is an 8-lane gather (a broadcast on GPUs), cheaper than a storage read's
// per-lane loop; each input value read then feeds 4*NB FMAs. Taps are branch-free (clamped address,
// zero weight factor) so every lane runs the same instruction stream.

//! include precision.wgsl
//! f32 only

override NB: u32 = 4u;

//! include conv_params.wgsl
//! include math.wgsl

@group(0) @binding(3) var<uniform> wb: array<vec4<f32>, 4096>;

@compute @workgroup_size(64)
fn conv_tiled(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let hw_out = p.hout * p.wout;
    let npix = p.tout * hw_out;
    let pix = wid.x * 64u + lid;
    if (pix >= npix) {
        return;
    }
    let f = wid.z;
    let ot = pix / hw_out;
    let rem = pix % hw_out;
    let oy = rem / p.wout;
    let ox = rem % p.wout;
    let taps = p.kt * p.kh * p.kw;
    let hw_in = p.hin * p.win;
    let cs_in = p.tin * hw_in;
    let t0 = i32(ot * p.st) - i32(p.pt);
    let y0 = i32(oy * p.sh) - i32(p.ph);
    let x0 = i32(ox * p.sw) - i32(p.pw);
    var a0 = vec4<f32>(0.0);
    var a1 = vec4<f32>(0.0);
    var a2 = vec4<f32>(0.0);
    var a3 = vec4<f32>(0.0);
    for (var kz = 0u; kz < p.kt; kz++) {
        let it = t0 + i32(kz);
        let vt = it >= 0 && it < i32(p.tin);
        let ct = u32(clamp(it, 0, i32(p.tin) - 1));
        for (var ky = 0u; ky < p.kh; ky++) {
            let iy = y0 + i32(ky * p.dh);
            let vy = vt && iy >= 0 && iy < i32(p.hin);
            let cy = u32(clamp(iy, 0, i32(p.hin) - 1));
            for (var kx = 0u; kx < p.kw; kx++) {
                var ix = x0 + i32(kx * p.dw);
                var valid = vy;
                if (p.circular != 0u) {
                    ix = ((ix % i32(p.win)) + i32(p.win)) % i32(p.win);
                } else {
                    valid = valid && ix >= 0 && ix < i32(p.win);
                }
                let m = select(0.0, 1.0, valid);
                let sp = ct * hw_in + cy * p.win + u32(clamp(ix, 0, i32(p.win) - 1));
                let tap = (kz * p.kh + ky) * p.kw + kx;
                let ab = p.a_off + f * p.a_fs + sp;
                for (var ci = 0u; ci < p.a_ch; ci++) {
                    var v = src_a[ab + ci * cs_in];
                    if (p.relu6_a != 0u) {
                        v = clamp(v, 0.0, 6.0);
                    }
                    v *= m;
                    let wi = (ci * taps + tap) * NB;
                    a0 += v * wb[wi];
                    if (NB > 1u) { a1 += v * wb[wi + 1u]; }
                    if (NB > 2u) { a2 += v * wb[wi + 2u]; }
                    if (NB > 3u) { a3 += v * wb[wi + 3u]; }
                }
                let bb = p.b_off + f * p.b_fs + sp;
                for (var ci = 0u; ci < p.b_ch; ci++) {
                    var v = src_b[bb + ci * cs_in];
                    if (p.relu6_b != 0u) {
                        v = clamp(v, 0.0, 6.0);
                    }
                    v *= m;
                    let wi = ((p.a_ch + ci) * taps + tap) * NB;
                    a0 += v * wb[wi];
                    if (NB > 1u) { a1 += v * wb[wi + 1u]; }
                    if (NB > 2u) { a2 += v * wb[wi + 2u]; }
                    if (NB > 3u) { a3 += v * wb[wi + 3u]; }
                }
            }
        }
    }
    store_px(f, pix, npix, a0, a1, a2, a3);
}

// Bias, activation and stores of one output pixel's 4 x NB channels.
fn store_px(f: u32, pix: u32, npix: u32, a0: vec4<f32>, a1: vec4<f32>, a2: vec4<f32>, a3: vec4<f32>) {
    let bias0 = (p.a_ch + p.b_ch) * p.kt * p.kh * p.kw * NB;
    let obase = p.o_off + f * p.o_fs + pix;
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

// Four output pixels per invocation (CPU adapters, see plan::graph::Tuning): each
// uniform weight read (an 8-lane gather of one address on lavapipe) feeds 4 pixels.
// Accumulator j (a mat4x4) holds output channels co0 + 4j .. +3: column q is pixel q.
@compute @workgroup_size(64)
fn conv_tiled4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let hw_out = p.hout * p.wout;
    let npix = p.tout * hw_out;
    let pix = (wid.x * 64u + lid) * 4u;
    if (pix >= npix) {
        return;
    }
    let f = wid.z;
    // Pixels past the end compute a clamped copy that is not stored.
    let pq = min(vec4<u32>(pix) + vec4<u32>(0u, 1u, 2u, 3u), vec4<u32>(npix - 1u));
    let ot = pq / hw_out;
    let rem = pq % hw_out;
    let oy = rem / p.wout;
    let ox = rem % p.wout;
    let taps = p.kt * p.kh * p.kw;
    let hw_in = p.hin * p.win;
    let cs_in = p.tin * hw_in;
    let t0 = vec4<i32>(ot * p.st) - vec4<i32>(i32(p.pt));
    let y0 = vec4<i32>(oy * p.sh) - vec4<i32>(i32(p.ph));
    let x0 = vec4<i32>(ox * p.sw) - vec4<i32>(i32(p.pw));
    let zero = vec4<i32>(0);
    let win = vec4<i32>(i32(p.win));
    var a0 = mat4x4<f32>();
    var a1 = mat4x4<f32>();
    var a2 = mat4x4<f32>();
    var a3 = mat4x4<f32>();
    for (var kz = 0u; kz < p.kt; kz++) {
        let it = t0 + vec4<i32>(i32(kz));
        let vt = it >= zero & it < vec4<i32>(i32(p.tin));
        let ct = vec4<u32>(clamp(it, zero, vec4<i32>(i32(p.tin) - 1)));
        for (var ky = 0u; ky < p.kh; ky++) {
            let iy = y0 + vec4<i32>(i32(ky * p.dh));
            let vy = vt & iy >= zero & iy < vec4<i32>(i32(p.hin));
            let cy = vec4<u32>(clamp(iy, zero, vec4<i32>(i32(p.hin) - 1)));
            for (var kx = 0u; kx < p.kw; kx++) {
                var ix = x0 + vec4<i32>(i32(kx * p.dw));
                var valid = vy;
                if (p.circular != 0u) {
                    ix = ((ix % win) + win) % win;
                } else {
                    valid = valid & ix >= zero & ix < win;
                }
                let m = select(vec4<f32>(0.0), vec4<f32>(1.0), valid);
                let sp = ct * hw_in + cy * p.win + vec4<u32>(clamp(ix, zero, win - vec4<i32>(1)));
                let tap = (kz * p.kh + ky) * p.kw + kx;
                let ab = p.a_off + f * p.a_fs;
                for (var ci = 0u; ci < p.a_ch; ci++) {
                    let o = ab + ci * cs_in;
                    var v = vec4<f32>(src_a[o + sp.x], src_a[o + sp.y], src_a[o + sp.z], src_a[o + sp.w]);
                    if (p.relu6_a != 0u) {
                        v = clamp(v, vec4<f32>(0.0), vec4<f32>(6.0));
                    }
                    v *= m;
                    let wi = (ci * taps + tap) * NB;
                    a0 += outer4(wb[wi], v);
                    if (NB > 1u) { a1 += outer4(wb[wi + 1u], v); }
                    if (NB > 2u) { a2 += outer4(wb[wi + 2u], v); }
                    if (NB > 3u) { a3 += outer4(wb[wi + 3u], v); }
                }
                let bb = p.b_off + f * p.b_fs;
                for (var ci = 0u; ci < p.b_ch; ci++) {
                    let o = bb + ci * cs_in;
                    var v = vec4<f32>(src_b[o + sp.x], src_b[o + sp.y], src_b[o + sp.z], src_b[o + sp.w]);
                    if (p.relu6_b != 0u) {
                        v = clamp(v, vec4<f32>(0.0), vec4<f32>(6.0));
                    }
                    v *= m;
                    let wi = ((p.a_ch + ci) * taps + tap) * NB;
                    a0 += outer4(wb[wi], v);
                    if (NB > 1u) { a1 += outer4(wb[wi + 1u], v); }
                    if (NB > 2u) { a2 += outer4(wb[wi + 2u], v); }
                    if (NB > 3u) { a3 += outer4(wb[wi + 3u], v); }
                }
            }
        }
    }
    // Constant column indices: a loop index would force the accumulators into memory.
    store_px(f, pix, npix, a0[0], a1[0], a2[0], a3[0]);
    if (pix + 1u < npix) { store_px(f, pix + 1u, npix, a0[1], a1[1], a2[1], a3[1]); }
    if (pix + 2u < npix) { store_px(f, pix + 2u, npix, a0[2], a1[2], a2[2], a3[2]); }
    if (pix + 3u < npix) { store_px(f, pix + 3u, npix, a0[3], a1[3], a2[3], a3[3]); }
}
