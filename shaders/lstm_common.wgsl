// Shared by the Conv-LSTM kernels (lstm.wgsl, lstm_tiled.wgsl, lstm_sg.wgsl,
// lstm_gemm.wgsl): the cell's parameters (plan::ops::lstm's LstmP, field for field), the
// bindings all of them have (each adds its weights at 6, and more windows or the storage
// copy), and the gate math and stores. `w_off` / `bias_off` are read by the plain kernel
// (storage layout), `ch0` (first hidden channel), `blk_off` / `blk_stride` / `nblk` (vec4
// units; the one-dispatch small-image form) by the tiled ones, `w_hb` (hidden channels
// per block, 0 for the storage layout) and `has_pre` / `pre_off` / `pre_fs` (the
// hoisted pre-gates) by lstm_gemm.wgsl. Activations are `st`
// (precision.wgsl, which every includer includes first); the gate math is f32. Only
// lstm_gemm.wgsl has an f16 form: the CPU adapters' kernels compute in f32 types and
// are marked `//! f32 only`.
// The gates follow the reference's ConvLSTM cell: i, f, g, o from one conv over
// concat(x, h); c' = sig(f) c + sig(i) relu6(g); h' = sig(o) relu6(c').

struct Lstm {
    frames: u32, hid: u32, h: u32, w: u32,
    a_ch: u32, a_off: u32, a_fs: u32, b_ch: u32,
    b_off: u32, b_fs: u32, h_off: u32, h_fs: u32,
    has_h: u32, c_off: u32, c_fs: u32, has_c: u32,
    o_off: u32, o_fs: u32, o2_off: u32, o2_fs: u32,
    has_o2: u32, w_off: u32, bias_off: u32, ch0: u32,
    blk_off: u32, blk_stride: u32, nblk: u32, w_hb: u32,
    has_pre: u32, pre_off: u32, pre_fs: u32, _pad: u32,
}

@group(0) @binding(0) var<storage, read_write> src_a: array<st>;
@group(0) @binding(1) var<storage, read_write> src_b: array<st>;
@group(0) @binding(2) var<storage, read_write> src_h: array<st>;
@group(0) @binding(3) var<storage, read_write> cell: array<f32>;
@group(0) @binding(4) var<storage, read_write> out_h: array<st>;
@group(0) @binding(5) var<storage, read_write> out_h2: array<st>;
@group(0) @binding(7) var<uniform> p: Lstm;

// Gate math and stores for one pixel's hidden channels ch_first .. ch_first+nch-1
// (a_j = the biased (i, f, g, o) pre-activations of channel ch_first + j; channels
// past the cell's last are not stored).
fn cell_out(pix: u32, f: u32, ch_first: u32, nch: u32,
            a0: vec4<f32>, a1: vec4<f32>, a2: vec4<f32>, a3: vec4<f32>) {
    let hw = p.h * p.w;
    for (var j = 0u; j < nch; j++) {
        let ch = ch_first + j;
        if (ch >= p.hid) {
            break;
        }
        var z = a0;
        if (j == 1u) { z = a1; }
        if (j == 2u) { z = a2; }
        if (j == 3u) { z = a3; }
        let ci_idx = p.c_off + f * p.c_fs + ch * hw + pix;
        var c_old = 0.0;
        if (p.has_c != 0u) {
            c_old = cell[ci_idx];
        }
        let c_new = sigmoid(z.y) * c_old + sigmoid(z.x) * clamp(z.z, 0.0, 6.0);
        let h_new = sigmoid(z.w) * clamp(c_new, 0.0, 6.0);
        cell[ci_idx] = c_new;
        out_h[p.o_off + f * p.o_fs + ch * hw + pix] = st(h_new);
        if (p.has_o2 != 0u) {
            out_h2[p.o2_off + f * p.o2_fs + ch * hw + pix] = st(h_new);
        }
    }
}

// Group g of 4 channels of the subgroup cells' input texture (lstm_pack.wgsl writes
// it, lstm_sg.wgsl reads it): the parts a, b and h (when has_h) each start a group, so
// a group has one source. `part` 0 / 1 / 2, its first channel `c` within the part and
// `cat` in concat(a, b, h) (the weights' channel), `n` channels (1 to 4).
struct TexGroup {
    part: u32,
    c: u32,
    cat: u32,
    n: u32,
}

fn tex_group(g: u32) -> TexGroup {
    let ga = (p.a_ch + 3u) / 4u;
    let gb = (p.b_ch + 3u) / 4u;
    if (g < ga) {
        return TexGroup(0u, g * 4u, g * 4u, min(4u, p.a_ch - g * 4u));
    }
    if (g < ga + gb) {
        let c = (g - ga) * 4u;
        return TexGroup(1u, c, p.a_ch + c, min(4u, p.b_ch - c));
    }
    let c = (g - ga - gb) * 4u;
    return TexGroup(2u, c, p.a_ch + p.b_ch + c, min(4u, p.hid - c));
}

// Groups of the texture (as plan::kernels::lstm_texture counts them).
fn tex_groups() -> u32 {
    var n = (p.a_ch + 3u) / 4u + (p.b_ch + 3u) / 4u;
    if (p.has_h != 0u) {
        n += (p.hid + 3u) / 4u;
    }
    return n;
}
