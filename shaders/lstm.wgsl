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

struct Lstm {
    frames: u32, hid: u32, h: u32, w: u32,
    a_ch: u32, a_off: u32, a_fs: u32, b_ch: u32,
    b_off: u32, b_fs: u32, h_off: u32, h_fs: u32,
    has_h: u32, c_off: u32, c_fs: u32, has_c: u32,
    o_off: u32, o_fs: u32, o2_off: u32, o2_fs: u32,
    has_o2: u32, w_off: u32, bias_off: u32, _pad: u32,
}

@group(0) @binding(0) var<storage, read_write> src_a: array<f32>;
@group(0) @binding(1) var<storage, read_write> src_b: array<f32>;
@group(0) @binding(2) var<storage, read_write> src_h: array<f32>;
@group(0) @binding(3) var<storage, read_write> cell: array<f32>;
@group(0) @binding(4) var<storage, read_write> out_h: array<f32>;
@group(0) @binding(5) var<storage, read_write> out_h2: array<f32>;
@group(0) @binding(6) var<storage, read> wts: array<f32>;
@group(0) @binding(7) var<uniform> p: Lstm;

fn sigmoid(x: f32) -> f32 {
    return 1.0 / (1.0 + exp(-x));
}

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
    let ci_idx = p.c_off + f * p.c_fs + ch * hw + pix;
    var c_old = 0.0;
    if (p.has_c != 0u) {
        c_old = cell[ci_idx];
    }
    let c_new = sigmoid(zf) * c_old + sigmoid(zi) * clamp(zg, 0.0, 6.0);
    let h_new = sigmoid(zo) * clamp(c_new, 0.0, 6.0);
    cell[ci_idx] = c_new;
    out_h[p.o_off + f * p.o_fs + ch * hw + pix] = h_new;
    if (p.has_o2 != 0u) {
        out_h2[p.o2_off + f * p.o2_fs + ch * hw + pix] = h_new;
    }
}
