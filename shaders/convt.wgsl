// Transposed convolution with kernel (kt, 2, 4) and stride (1, 2, 4), 2D (kt = 1,
// T = 1) or 3D, with the folded BatchNorm bias and LeakyReLU fused.
//
// Spatially the kernel equals the stride, so each output pixel receives exactly one
// tap: out(y, x) reads in(y / 2, x / 4) with weight tap (y % 2, x % 4). In time the
// stride is 1 and taps overlap: out(t) sums in(t - kz) over the kt taps.
// Weight layout is PyTorch's ConvTranspose: [cin, cout, kt, 2, 4].

struct ConvT {
    frames: u32, cin: u32, cout: u32, tin: u32,
    hin: u32, win: u32, tout: u32, kt: u32,
    in_off: u32, in_fs: u32, o_off: u32, o_fs: u32,
    w_off: u32, bias_off: u32, act: u32, _pad: u32,
}

@group(0) @binding(0) var<storage, read_write> src: array<f32>;
@group(0) @binding(1) var<storage, read_write> dst: array<f32>;
@group(0) @binding(2) var<storage, read> wts: array<f32>;
@group(0) @binding(3) var<uniform> p: ConvT;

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
            var v = acc[j] + wts[p.bias_off + co];
            if (p.act == 1u) {
                v = select(0.01 * v, v, v >= 0.0);
            }
            dst[obase + co * npix] = v;
        }
    }
}
