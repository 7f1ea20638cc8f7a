// One Conv-LSTM cell step with the gate math fused into the 3x3 convolution.
//
// z = conv3x3(concat(relu6(x_a), relu6(x_b), h)) + bias, split i, f, g, o (C each);
// c' = sigmoid(f) c + sigmoid(i) relu6(g); h' = sigmoid(o) relu6(c').
// The inputs are read in place from up to three slices (x_a, x_b, h), so neither the
// decoder's concat(ctx, g) nor the cell's concat(x, h) is ever copied. ReLU6 on the
// layer input is the stack's, applied before every cell call. `c` is updated in place
// (it is only read at the invocation's own element); h' goes to a different slice than
// h because neighbours still read h. An optional second output writes h' again (the
// decoder's last layer feeds both the up path and the attention window).

//! include precision.wgsl
//! f32 only
//! include lstm_common.wgsl
//! include math.wgsl

@group(0) @binding(6) var<storage, read> wts: array<f32>;

@compute @workgroup_size(64)
fn lstm_cell(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let hw = p.h * p.w;
    let pix = wid.x * 64u + lid;
    if (pix >= hw) {
        return;
    }
    let ch = wid.y;
    let f = wid.z;
    let oy = i32(pix / p.w);
    let ox = i32(pix % p.w);
    let cin_all = p.a_ch + p.b_ch + p.hid;
    let ws = cin_all * 9u;
    let gs = p.hid * ws; // stride between the i, f, g, o blocks of output channels
    let wb = p.w_off + ch * ws;
    var acc = vec4<f32>(0.0);
    for (var ky = 0; ky < 3; ky++) {
        let iy = oy + ky - 1;
        if (iy < 0 || iy >= i32(p.h)) {
            continue;
        }
        for (var kx = 0; kx < 3; kx++) {
            let ix = ox + kx - 1;
            if (ix < 0 || ix >= i32(p.w)) {
                continue;
            }
            let sp = u32(iy) * p.w + u32(ix);
            let kidx = u32(ky * 3 + kx);
            let ab = p.a_off + f * p.a_fs + sp;
            for (var ci = 0u; ci < p.a_ch; ci++) {
                let v = clamp(src_a[ab + ci * hw], 0.0, 6.0);
                let wi = wb + ci * 9u + kidx;
                acc += v * vec4<f32>(wts[wi], wts[wi + gs], wts[wi + 2u * gs], wts[wi + 3u * gs]);
            }
            let bb = p.b_off + f * p.b_fs + sp;
            for (var ci = 0u; ci < p.b_ch; ci++) {
                let v = clamp(src_b[bb + ci * hw], 0.0, 6.0);
                let wi = wb + (p.a_ch + ci) * 9u + kidx;
                acc += v * vec4<f32>(wts[wi], wts[wi + gs], wts[wi + 2u * gs], wts[wi + 3u * gs]);
            }
            if (p.has_h != 0u) {
                let hb = p.h_off + f * p.h_fs + sp;
                let c0 = p.a_ch + p.b_ch;
                for (var ci = 0u; ci < p.hid; ci++) {
                    let v = src_h[hb + ci * hw];
                    let wi = wb + (c0 + ci) * 9u + kidx;
                    acc += v * vec4<f32>(wts[wi], wts[wi + gs], wts[wi + 2u * gs], wts[wi + 3u * gs]);
                }
            }
        }
    }
    let bo = p.bias_off + ch;
    let zi = acc.x + wts[bo];
    let zf = acc.y + wts[bo + p.hid];
    let zg = acc.z + wts[bo + 2u * p.hid];
    let zo = acc.w + wts[bo + 3u * p.hid];
    cell_out(pix, f, ch, 1u, vec4<f32>(zi, zf, zg, zo), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
}
