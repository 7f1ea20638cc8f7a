// Direct convolution, the fast path: like conv.wgsl (same slices, circular W padding,
// two channel-concatenated sources, fused bias + activation), but the weights of a
// block of NB x 4 output channels come from a 64 KiB uniform window laid out
// [cin][tap][NB] x vec4 (4 output channels), then NB bias vec4s. A uniform read with a
// lane-invariant index is a broadcast on CPU adapters, where a storage read is a gather;
// each input value read then feeds 4*NB FMAs. Taps are branch-free (clamped address,
// zero weight factor) so every lane runs the same instruction stream.

override NB: u32 = 4u;

struct ConvT {
    frames: u32, cout: u32, tin: u32, hin: u32,
    win: u32, tout: u32, hout: u32, wout: u32,
    kt: u32, kh: u32, kw: u32, st: u32,
    sh: u32, sw: u32, pt: u32, ph: u32,
    pw: u32, dh: u32, dw: u32, circular: u32,
    act: u32, a_ch: u32, a_off: u32, a_fs: u32,
    relu6_a: u32, b_ch: u32, b_off: u32, b_fs: u32,
    relu6_b: u32, o_off: u32, o_fs: u32, co0: u32,
    _p0: u32, _p1: u32, _p2: u32, _p3: u32,
}

@group(0) @binding(0) var<storage, read_write> src_a: array<f32>;
@group(0) @binding(1) var<storage, read_write> src_b: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;
@group(0) @binding(3) var<uniform> wb: array<vec4<f32>, 4096>;
@group(0) @binding(4) var<uniform> p: ConvT;

fn activate(v: f32, act: u32) -> f32 {
    if (act == 1u) {
        return select(0.01 * v, v, v >= 0.0);
    }
    if (act == 2u) {
        return max(v, 0.0);
    }
    return v;
}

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
    let bias0 = (p.a_ch + p.b_ch) * taps * NB;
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
