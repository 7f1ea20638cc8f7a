// Direct convolution, 2D or 3D, with the folded BatchNorm bias and activation fused.
//
// Layout: NC(T)HW, each source a slice of a bigger buffer addressed by an element
// offset and a per-frame stride, so time slices of a sequence, window slots and the
// 3D branch's memory reinterpretation are all read in place. Two sources are read as
// one channel-concatenated input (source A's channels first), so concat(x, skip)
// never materialises. Width padding is circular (wrap-around) when `circular` is set,
// height and time padding are zeros, as in the reference's CustomConv2d/3d.
//
// Each invocation computes 4 output channels of one output element: every input
// value is loaded once and used 4 times.

//! include precision.wgsl
//! f32 only

//! include conv_params.wgsl
//! include math.wgsl

@group(0) @binding(3) var<storage, read> wts: array<f32>;

const WG: u32 = 64u;

fn wrap(x: i32, n: i32) -> i32 {
    return ((x % n) + n) % n;
}

@compute @workgroup_size(64)
fn conv(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let npix = p.tout * p.hout * p.wout;
    let pix = wid.x * WG + lid;
    if (pix >= npix) {
        return;
    }
    let co0 = wid.y * 4u;
    let f = wid.z;
    let ot = pix / (p.hout * p.wout);
    let rem = pix % (p.hout * p.wout);
    let oy = rem / p.wout;
    let ox = rem % p.wout;
    let cin = p.a_ch + p.b_ch;
    let kk = p.kt * p.kh * p.kw;
    let ws = cin * kk;
    let hw_in = p.hin * p.win;
    let cs_in = p.tin * hw_in;
    let t0 = i32(ot * p.st) - i32(p.pt);
    let y0 = i32(oy * p.sh) - i32(p.ph);
    let x0 = i32(ox * p.sw) - i32(p.pw);
    let wbase0 = p.w_off + co0 * ws;
    var acc = vec4<f32>(0.0);
    for (var kz = 0u; kz < p.kt; kz++) {
        let it = t0 + i32(kz);
        if (it < 0 || it >= i32(p.tin)) {
            continue;
        }
        for (var ky = 0u; ky < p.kh; ky++) {
            let iy = y0 + i32(ky * p.dh);
            if (iy < 0 || iy >= i32(p.hin)) {
                continue;
            }
            for (var kx = 0u; kx < p.kw; kx++) {
                var ix = x0 + i32(kx * p.dw);
                if (p.circular != 0u) {
                    ix = wrap(ix, i32(p.win));
                } else if (ix < 0 || ix >= i32(p.win)) {
                    continue;
                }
                let sp = u32(it) * hw_in + u32(iy) * p.win + u32(ix);
                let kidx = (kz * p.kh + ky) * p.kw + kx;
                let abase = p.a_off + f * p.a_fs + sp;
                for (var ci = 0u; ci < p.a_ch; ci++) {
                    var v = src_a[abase + ci * cs_in];
                    if (p.relu6_a != 0u) {
                        v = clamp(v, 0.0, 6.0);
                    }
                    let wi = wbase0 + ci * kk + kidx;
                    acc += v * vec4<f32>(wts[wi], wts[wi + ws], wts[wi + 2u * ws], wts[wi + 3u * ws]);
                }
                let bbase = p.b_off + f * p.b_fs + sp;
                for (var ci = 0u; ci < p.b_ch; ci++) {
                    var v = src_b[bbase + ci * cs_in];
                    if (p.relu6_b != 0u) {
                        v = clamp(v, 0.0, 6.0);
                    }
                    let wi = wbase0 + (p.a_ch + ci) * kk + kidx;
                    acc += v * vec4<f32>(wts[wi], wts[wi + ws], wts[wi + 2u * ws], wts[wi + 3u * ws]);
                }
            }
        }
    }
    let cs_out = npix;
    let obase = p.o_off + f * p.o_fs + pix;
    for (var j = 0u; j < 4u; j++) {
        let co = co0 + j;
        if (co < p.cout) {
            var v = acc[j];
            if (p.has_bias != 0u) {
                v += wts[p.bias_off + co];
            }
            dst[obase + co * cs_out] = activate(v, p.act);
        }
    }
}
