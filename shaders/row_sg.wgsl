// Row kernels for CPU adapters with subgroups: 3x3 stride-1 convolutions computed 4
// pixels of one row per invocation, weights from a 64 KiB uniform window laid out
// [cin][tap][HB] x vec4 then HB bias vec4s: the Conv-LSTM cell (lstm_sg_w1/2/4/8;
// vec4 = the gates i, f, g, o of one hidden channel) and the direct conv (conv_sg4;
// vec4 = 4 output channels).
//
// Why (lavapipe, read off its JIT output): a uniform-buffer read whose index depends on
// a loop counter is not "always uniform" to llvmpipe and becomes an 8-lane gather
// (8 scalar loads), the same for every lane; a storage read is a per-lane loop with a
// bounds check (about 20 instructions a lane). So here each lane loads a *different*
// weight vec4 and subgroupBroadcast hands it to all lanes (an extract and a splat), and
// the 3 taps of a row share 6 input loads instead of 12.

override HB: u32 = 4u;
override WG: u32 = 64u;

//! include lstm_common.wgsl
//! include conv_params.wgsl

// conv_sg4's parameters (plan::ops::conv's ConvP, as conv_tiled.wgsl reads them); it
// reads src_a / src_b, writes out_h and takes its weights from wb.
@group(0) @binding(12) var<uniform> cp: ConvT;

// The LSTM entries' windows 2-4 (entries reading fewer windows get window 0 again
// here).
@group(0) @binding(9) var<uniform> wb1: array<vec4<f32>, 4096>;
@group(0) @binding(10) var<uniform> wb2: array<vec4<f32>, 4096>;
@group(0) @binding(11) var<uniform> wb3: array<vec4<f32>, 4096>;
// Windows 5-8 (lstm_sg_w8).
@group(0) @binding(13) var<uniform> wb4: array<vec4<f32>, 4096>;
@group(0) @binding(14) var<uniform> wb5: array<vec4<f32>, 4096>;
@group(0) @binding(15) var<uniform> wb6: array<vec4<f32>, 4096>;
@group(0) @binding(16) var<uniform> wb7: array<vec4<f32>, 4096>;

// acc (columns = the 4 pixels) += the 3 taps of one row: w_t times pixel q + t of
// e0..e5 (the row's values at x0-1 .. x0+4). One blend per column per row in the
// SIMD code, not one per tap.
fn row3(a: mat4x4<f32>, w0: vec4<f32>, w1: vec4<f32>, w2: vec4<f32>, lo: vec4<f32>, e4: f32, e5: f32) -> mat4x4<f32> {
    return mat4x4<f32>(
        fma(w2, vec4<f32>(lo.z), fma(w1, vec4<f32>(lo.y), fma(w0, vec4<f32>(lo.x), a[0]))),
        fma(w2, vec4<f32>(lo.w), fma(w1, vec4<f32>(lo.z), fma(w0, vec4<f32>(lo.y), a[1]))),
        fma(w2, vec4<f32>(e4), fma(w1, vec4<f32>(lo.w), fma(w0, vec4<f32>(lo.z), a[2]))),
        fma(w2, vec4<f32>(e5), fma(w1, vec4<f32>(e4), fma(w0, vec4<f32>(lo.w), a[3]))));
}

// Accumulator s: channel ch0 + s (LSTM: window s / HB, its channel s % HB; conv: the 4
// output channels co0 + 4s ..).
var<private> acc0: mat4x4<f32>;
var<private> acc1: mat4x4<f32>;
var<private> acc2: mat4x4<f32>;
var<private> acc3: mat4x4<f32>;
var<private> acc4: mat4x4<f32>;
var<private> acc5: mat4x4<f32>;
var<private> acc6: mat4x4<f32>;
var<private> acc7: mat4x4<f32>;
var<private> acc8: mat4x4<f32>;
var<private> acc9: mat4x4<f32>;
var<private> acc10: mat4x4<f32>;
var<private> acc11: mat4x4<f32>;
var<private> acc12: mat4x4<f32>;
var<private> acc13: mat4x4<f32>;
var<private> acc14: mat4x4<f32>;
var<private> acc15: mat4x4<f32>;
var<private> lane: u32;

// acc_s += the row's 3 taps with weights w0..w2 (s a constant at every call site, so
// the switch folds away).
fn add_ch(s: u32, w0: vec4<f32>, w1: vec4<f32>, w2: vec4<f32>, lo: vec4<f32>, e4: f32, e5: f32) {
    switch s {
        case 0u: { acc0 = row3(acc0, w0, w1, w2, lo, e4, e5); }
        case 1u: { acc1 = row3(acc1, w0, w1, w2, lo, e4, e5); }
        case 2u: { acc2 = row3(acc2, w0, w1, w2, lo, e4, e5); }
        case 3u: { acc3 = row3(acc3, w0, w1, w2, lo, e4, e5); }
        case 4u: { acc4 = row3(acc4, w0, w1, w2, lo, e4, e5); }
        case 5u: { acc5 = row3(acc5, w0, w1, w2, lo, e4, e5); }
        case 6u: { acc6 = row3(acc6, w0, w1, w2, lo, e4, e5); }
        case 7u: { acc7 = row3(acc7, w0, w1, w2, lo, e4, e5); }
        case 8u: { acc8 = row3(acc8, w0, w1, w2, lo, e4, e5); }
        case 9u: { acc9 = row3(acc9, w0, w1, w2, lo, e4, e5); }
        case 10u: { acc10 = row3(acc10, w0, w1, w2, lo, e4, e5); }
        case 11u: { acc11 = row3(acc11, w0, w1, w2, lo, e4, e5); }
        case 12u: { acc12 = row3(acc12, w0, w1, w2, lo, e4, e5); }
        case 13u: { acc13 = row3(acc13, w0, w1, w2, lo, e4, e5); }
        case 14u: { acc14 = row3(acc14, w0, w1, w2, lo, e4, e5); }
        default: { acc15 = row3(acc15, w0, w1, w2, lo, e4, e5); }
    }
}

// One input channel's row against one window holding HB channels: the weights of its
// 3 taps x HB channels (3*HB vec4s, lane l holding vec4 l and 8 + l of them: lanes
// past 3*HB hold a neighbour that is never broadcast), broadcast back from the lanes
// and applied to accumulators s0 .. s0+HB-1. Weight of tap t, channel j = vec4 t*HB + j.
fn apply_window(s0: u32, l0: vec4<f32>, l1: vec4<f32>, lo: vec4<f32>, e4: f32, e5: f32) {
    if (HB == 4u) {
        add_ch(s0, subgroupBroadcast(l0, 0u), subgroupBroadcast(l0, 4u), subgroupBroadcast(l1, 0u), lo, e4, e5);
        add_ch(s0 + 1u, subgroupBroadcast(l0, 1u), subgroupBroadcast(l0, 5u), subgroupBroadcast(l1, 1u), lo, e4, e5);
        add_ch(s0 + 2u, subgroupBroadcast(l0, 2u), subgroupBroadcast(l0, 6u), subgroupBroadcast(l1, 2u), lo, e4, e5);
        add_ch(s0 + 3u, subgroupBroadcast(l0, 3u), subgroupBroadcast(l0, 7u), subgroupBroadcast(l1, 3u), lo, e4, e5);
    } else if (HB == 3u) {
        add_ch(s0, subgroupBroadcast(l0, 0u), subgroupBroadcast(l0, 3u), subgroupBroadcast(l0, 6u), lo, e4, e5);
        add_ch(s0 + 1u, subgroupBroadcast(l0, 1u), subgroupBroadcast(l0, 4u), subgroupBroadcast(l0, 7u), lo, e4, e5);
        add_ch(s0 + 2u, subgroupBroadcast(l0, 2u), subgroupBroadcast(l0, 5u), subgroupBroadcast(l1, 0u), lo, e4, e5);
    } else if (HB == 2u) {
        add_ch(s0, subgroupBroadcast(l0, 0u), subgroupBroadcast(l0, 2u), subgroupBroadcast(l0, 4u), lo, e4, e5);
        add_ch(s0 + 1u, subgroupBroadcast(l0, 1u), subgroupBroadcast(l0, 3u), subgroupBroadcast(l0, 5u), lo, e4, e5);
    } else {
        add_ch(s0, subgroupBroadcast(l0, 0u), subgroupBroadcast(l0, 1u), subgroupBroadcast(l0, 2u), lo, e4, e5);
    }
}

// Window w's vec4 i (w a constant at every call site).
fn win_load(w: u32, i: u32) -> vec4<f32> {
    switch w {
        case 0u: { return wb[i]; }
        case 1u: { return wb1[i]; }
        case 2u: { return wb2[i]; }
        case 3u: { return wb3[i]; }
        case 4u: { return wb4[i]; }
        case 5u: { return wb5[i]; }
        case 6u: { return wb6[i]; }
        default: { return wb7[i]; }
    }
}

// Window w's part of one input channel's row: its HB channels into accumulators
// w*HB .. (the second vec4 of each lane is needed only when 3*HB > 8).
fn apply_w(w: u32, i0: u32, i1: u32, lo: vec4<f32>, e4: f32, e5: f32) {
    var l1 = vec4<f32>(0.0);
    if (HB > 2u) {
        l1 = win_load(w, i1);
    }
    apply_window(w * HB, win_load(w, i0), l1, lo, e4, e5);
}

// One input channel's row against W windows (W a constant per entry: 1, 2, 4 or 8;
// W * HB <= 16 channels).
fn chan(W: u32, wi: u32, lo: vec4<f32>, e4: f32, e5: f32) {
    let i0 = min(wi + lane, 4095u);
    let i1 = min(wi + 8u + lane, 4095u);
    apply_w(0u, i0, i1, lo, e4, e5);
    if (W > 1u) {
        apply_w(1u, i0, i1, lo, e4, e5);
    }
    if (W > 2u) {
        apply_w(2u, i0, i1, lo, e4, e5);
        apply_w(3u, i0, i1, lo, e4, e5);
    }
    if (W > 4u) {
        apply_w(4u, i0, i1, lo, e4, e5);
        apply_w(5u, i0, i1, lo, e4, e5);
        apply_w(6u, i0, i1, lo, e4, e5);
        apply_w(7u, i0, i1, lo, e4, e5);
    }
}

// conv_sg4: window 0 only, read directly (through win_load every window would count
// as used and belong in conv_sg4's bind group layout).
fn chan_row(wi: u32, lo: vec4<f32>, e4: f32, e5: f32) {
    apply_window(0u, wb[min(wi + lane, 4095u)], wb[min(wi + 8u + lane, 4095u)], lo, e4, e5);
}

// Conv-LSTM cells: W blocks' windows per dispatch, W * HB hidden channels from ch0.
// More channels per loaded input row is the win while the accumulators last (level-0
// cell, 4 pixels x 16 channels: the second 8 channels cost 0.8 of the first), so the
// planner takes the most windows with W * HB <= 16 (and W <= blocks).
@compute @workgroup_size(WG)
fn lstm_sg_w1(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
              @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(1u, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg_w2(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
              @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(2u, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg_w4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
              @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(4u, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg_w8(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
              @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(8u, wid, lid, sid);
}

// `W` (windows per dispatch) is a constant at each call site, so each entry compiles
// to one form.
fn cell_step(W: u32, wid: vec3<u32>, lid: u32, sid: u32) {
    lane = sid & 7u;
    let hw = p.h * p.w;
    // Requires w % 4 == 0 (the planner checks): the 4 pixels share a row. Invocations
    // past the image compute the last group again and store nothing; none returns
    // early, as every lane of a subgroup takes part in the broadcasts.
    let pix_raw = (wid.x * WG + lid) * 4u;
    let pix = min(pix_raw, hw - 4u);
    let f = wid.z;
    let oy = i32(pix / p.w);
    let x0 = pix % p.w;
    let left = x0 > 0u;
    let right = x0 + 4u < p.w;
    let xl = select(0u, x0 - 1u, left);
    let xr = select(p.w - 1u, x0 + 4u, right);
    acc0 = mat4x4<f32>();
    acc1 = mat4x4<f32>();
    acc2 = mat4x4<f32>();
    acc3 = mat4x4<f32>();
    acc4 = mat4x4<f32>();
    acc5 = mat4x4<f32>();
    acc6 = mat4x4<f32>();
    acc7 = mat4x4<f32>();
    acc8 = mat4x4<f32>();
    acc9 = mat4x4<f32>();
    acc10 = mat4x4<f32>();
    acc11 = mat4x4<f32>();
    acc12 = mat4x4<f32>();
    acc13 = mat4x4<f32>();
    acc14 = mat4x4<f32>();
    acc15 = mat4x4<f32>();
    let cb = p.a_ch;
    let chh = p.a_ch + p.b_ch;
    for (var ky = 0; ky < 3; ky++) {
        let iy = oy + ky - 1;
        let vy = iy >= 0 && iy < i32(p.h);
        let row = u32(clamp(iy, 0, i32(p.h) - 1)) * p.w;
        let mrow = select(0.0, 1.0, vy);
        let ml = select(0.0, mrow, left);
        let mr = select(0.0, mrow, right);
        let m = vec4<f32>(ml, mrow, mrow, mrow);
        let tap0 = u32(ky * 3);
        let ab = p.a_off + f * p.a_fs + row;
        for (var ci = 0u; ci < p.a_ch; ci++) {
            let r = row6(true, ab + ci * hw, x0, xl, xr, true, m, mr);
            chan(W, (ci * 9u + tap0) * HB, r.lo, r.e4, r.e5);
        }
        let bb = p.b_off + f * p.b_fs + row;
        for (var ci = 0u; ci < p.b_ch; ci++) {
            let r = row6(false, bb + ci * hw, x0, xl, xr, true, m, mr);
            chan(W, ((cb + ci) * 9u + tap0) * HB, r.lo, r.e4, r.e5);
        }
        if (p.has_h != 0u) {
            let hb = p.h_off + f * p.h_fs + row;
            for (var ci = 0u; ci < p.hid; ci++) {
                let o = hb + ci * hw;
                // (h is not clamped; read here, not through row6, which would put
                // src_h into conv_sg4's bind group layout.)
                let lo = vec4<f32>(src_h[o + xl], src_h[o + x0], src_h[o + x0 + 1u], src_h[o + x0 + 2u]) * m;
                let e4 = src_h[o + x0 + 3u] * mrow;
                let e5 = src_h[o + xr] * mr;
                chan(W, ((chh + ci) * 9u + tap0) * HB, lo, e4, e5);
            }
        }
    }
    if (pix_raw >= hw) {
        return;
    }
    let bias0 = (chh + p.hid) * 9u * HB;
    let n = W * HB;
    let c0 = p.ch0;
    cell_out4(pix, f, c0, min(n, 4u), slot_bias(0u, bias0), slot_bias(1u, bias0),
              slot_bias(2u, bias0), slot_bias(3u, bias0), acc0, acc1, acc2, acc3);
    if (n > 4u) {
        cell_out4(pix, f, c0 + 4u, min(n - 4u, 4u), slot_bias(4u, bias0), slot_bias(5u, bias0),
                  slot_bias(6u, bias0), slot_bias(7u, bias0), acc4, acc5, acc6, acc7);
    }
    if (n > 8u) {
        cell_out4(pix, f, c0 + 8u, min(n - 8u, 4u), slot_bias(8u, bias0), slot_bias(9u, bias0),
                  slot_bias(10u, bias0), slot_bias(11u, bias0), acc8, acc9, acc10, acc11);
    }
    if (n > 12u) {
        cell_out4(pix, f, c0 + 12u, n - 12u, slot_bias(12u, bias0), slot_bias(13u, bias0),
                  slot_bias(14u, bias0), slot_bias(15u, bias0), acc12, acc13, acc14, acc15);
    }
}

// The gate biases of accumulator s (window s / HB, its channel s % HB; slots past
// W * HB read something harmless and are not stored).
fn slot_bias(s: u32, bias0: u32) -> vec4<f32> {
    return win_load(s / HB, bias0 + s % HB);
}

// Bias, gates and stores of the 4 pixels' channels ch_first .. +nch-1 (accumulator j:
// channel ch_first + j, column q: pixel pix + q).
fn cell_out4(pix: u32, f: u32, ch_first: u32, nch: u32, b0: vec4<f32>, b1: vec4<f32>,
             b2: vec4<f32>, b3: vec4<f32>, a0: mat4x4<f32>, a1: mat4x4<f32>,
             a2: mat4x4<f32>, a3: mat4x4<f32>) {
    let z0 = mat4x4<f32>(b0, b0, b0, b0) + a0;
    let z1 = mat4x4<f32>(b1, b1, b1, b1) + a1;
    let z2 = mat4x4<f32>(b2, b2, b2, b2) + a2;
    let z3 = mat4x4<f32>(b3, b3, b3, b3) + a3;
    cell_out(pix, f, ch_first, nch, z0[0], z1[0], z2[0], z3[0]);
    cell_out(pix + 1u, f, ch_first, nch, z0[1], z1[1], z2[1], z3[1]);
    cell_out(pix + 2u, f, ch_first, nch, z0[2], z1[2], z2[2], z3[2]);
    cell_out(pix + 3u, f, ch_first, nch, z0[3], z1[3], z2[3], z3[3]);
}

// The 6 values of one row of src_a (`a`) or src_b around x0 .. x0+3 (x0-1 and x0+4
// masked or wrapped by the caller's xl / xr and masks m = (left, row, row, row), mr),
// optionally clamped to [0, 6] (ReLU6 input). Shared by the LSTM and conv_sg4.
struct Row6 {
    lo: vec4<f32>,
    e4: f32,
    e5: f32,
}

fn row6(a: bool, o: u32, x0: u32, xl: u32, xr: u32, relu6: bool, m: vec4<f32>, mr: f32) -> Row6 {
    var lo: vec4<f32>;
    var e4: f32;
    var e5: f32;
    if (a) {
        lo = vec4<f32>(src_a[o + xl], src_a[o + x0], src_a[o + x0 + 1u], src_a[o + x0 + 2u]);
        e4 = src_a[o + x0 + 3u];
        e5 = src_a[o + xr];
    } else {
        lo = vec4<f32>(src_b[o + xl], src_b[o + x0], src_b[o + x0 + 1u], src_b[o + x0 + 2u]);
        e4 = src_b[o + x0 + 3u];
        e5 = src_b[o + xr];
    }
    if (relu6) {
        lo = clamp(lo, vec4<f32>(0.0), vec4<f32>(6.0));
        e4 = clamp(e4, 0.0, 6.0);
        e5 = clamp(e5, 0.0, 6.0);
    }
    return Row6(lo * m, e4 * m.y, e5 * mr);
}

fn conv_act(v: f32) -> f32 {
    if (cp.act == 1u) {
        return select(0.01 * v, v, v >= 0.0); // LeakyReLU(0.01)
    }
    if (cp.act == 2u) {
        return max(v, 0.0);
    }
    return v;
}

// Bias, activation and stores of one pixel's 4 x HB output channels (z_j: channels
// co0 + 4j .. +3).
fn conv_store(f: u32, pix: u32, npix: u32, co0: u32, z0: vec4<f32>, z1: vec4<f32>, z2: vec4<f32>, z3: vec4<f32>) {
    let obase = cp.o_off + f * cp.o_fs + pix;
    for (var j = 0u; j < HB; j++) {
        var z = z0;
        if (j == 1u) { z = z1; }
        if (j == 2u) { z = z2; }
        if (j == 3u) { z = z3; }
        for (var q = 0u; q < 4u; q++) {
            let co = co0 + j * 4u + q;
            if (co < cp.cout) {
                out_h[obase + co * npix] = conv_act(z[q]);
            }
        }
    }
}

// 3x3 stride-1 pad-1 conv (circular or zero in W, zero in H), 2D (tin = 1), output
// width a multiple of 4 (the planner checks): 4 pixels of one row x 4*HB channels.
@compute @workgroup_size(WG)
fn conv_sg4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
            @builtin(subgroup_invocation_id) sid: u32) {
    lane = sid & 7u;
    let w = cp.wout;
    let npix = cp.hout * w;
    let pix_raw = (wid.x * WG + lid) * 4u;
    let pix = min(pix_raw, npix - 4u);
    let f = wid.z;
    let oy = i32(pix / w);
    let x0 = pix % w;
    let circ = cp.circular != 0u;
    let left = x0 > 0u;
    let right = x0 + 4u < w;
    var xl = select(0u, x0 - 1u, left);
    var xr = select(w - 1u, x0 + 4u, right);
    if (circ) {
        xl = select(w - 1u, x0 - 1u, left);
        xr = select(0u, x0 + 4u, right);
    }
    acc0 = mat4x4<f32>();
    acc1 = mat4x4<f32>();
    acc2 = mat4x4<f32>();
    acc3 = mat4x4<f32>();
    let hw = npix;
    for (var ky = 0; ky < 3; ky++) {
        let iy = oy + ky - 1;
        let vy = iy >= 0 && iy < i32(cp.hout);
        let row = u32(clamp(iy, 0, i32(cp.hout) - 1)) * w;
        let mrow = select(0.0, 1.0, vy);
        let ml = select(0.0, mrow, left || circ);
        let mr = select(0.0, mrow, right || circ);
        let m = vec4<f32>(ml, mrow, mrow, mrow);
        let tap0 = u32(ky * 3);
        let ab = cp.a_off + f * cp.a_fs + row;
        for (var ci = 0u; ci < cp.a_ch; ci++) {
            let r = row6(true, ab + ci * hw, x0, xl, xr, cp.relu6_a != 0u, m, mr);
            chan_row((ci * 9u + tap0) * HB, r.lo, r.e4, r.e5);
        }
        let bb = cp.b_off + f * cp.b_fs + row;
        for (var ci = 0u; ci < cp.b_ch; ci++) {
            let r = row6(false, bb + ci * hw, x0, xl, xr, cp.relu6_b != 0u, m, mr);
            chan_row(((cp.a_ch + ci) * 9u + tap0) * HB, r.lo, r.e4, r.e5);
        }
    }
    if (pix_raw >= npix) {
        return;
    }
    let bias0 = (cp.a_ch + cp.b_ch) * 9u * HB;
    conv_out4(f, pix, npix, cp.co0, wb[bias0], wb[bias0 + 1u], wb[bias0 + 2u], wb[bias0 + 3u],
              acc0, acc1, acc2, acc3);
}

// Bias, activation and stores of the 4 pixels x channels co0 .. co0 + 4*HB - 1
// (accumulator j: channels co0 + 4j .. +3, column q: pixel pix + q).
fn conv_out4(f: u32, pix: u32, npix: u32, co0: u32, b0: vec4<f32>, b1: vec4<f32>, b2: vec4<f32>,
             b3: vec4<f32>, a0: mat4x4<f32>, a1: mat4x4<f32>, a2: mat4x4<f32>, a3: mat4x4<f32>) {
    let z0 = mat4x4<f32>(b0, b0, b0, b0) + a0;
    let z1 = mat4x4<f32>(b1, b1, b1, b1) + a1;
    let z2 = mat4x4<f32>(b2, b2, b2, b2) + a2;
    let z3 = mat4x4<f32>(b3, b3, b3, b3) + a3;
    conv_store(f, pix, npix, co0, z0[0], z1[0], z2[0], z3[0]);
    conv_store(f, pix + 1u, npix, co0, z0[1], z1[1], z2[1], z3[1]);
    conv_store(f, pix + 2u, npix, co0, z0[2], z1[2], z2[2], z3[2]);
    conv_store(f, pix + 3u, npix, co0, z0[3], z1[3], z2[3], z3[3]);
}

// acc_s += outer(w, v): 4 output channels x the 4 pixels of v (s constant per call).
fn add_ch1(s: u32, w: vec4<f32>, v: vec4<f32>) {
    switch s {
        case 0u: { acc0 = outer_fma(acc0, w, v); }
        case 1u: { acc1 = outer_fma(acc1, w, v); }
        case 2u: { acc2 = outer_fma(acc2, w, v); }
        case 3u: { acc3 = outer_fma(acc3, w, v); }
        case 4u: { acc4 = outer_fma(acc4, w, v); }
        case 5u: { acc5 = outer_fma(acc5, w, v); }
        case 6u: { acc6 = outer_fma(acc6, w, v); }
        default: { acc7 = outer_fma(acc7, w, v); }
    }
}

fn outer_fma(a: mat4x4<f32>, w: vec4<f32>, v: vec4<f32>) -> mat4x4<f32> {
    return mat4x4<f32>(fma(w, vec4<f32>(v.x), a[0]), fma(w, vec4<f32>(v.y), a[1]),
                       fma(w, vec4<f32>(v.z), a[2]), fma(w, vec4<f32>(v.w), a[3]));
}

// One input channel of a 1x1 conv against one window of HB vec4s (lane l < HB holds
// vec4 wi + l), into accumulators s0 .. s0+HB-1.
fn apply1(s0: u32, l: vec4<f32>, v: vec4<f32>) {
    add_ch1(s0, subgroupBroadcast(l, 0u), v);
    if (HB > 1u) { add_ch1(s0 + 1u, subgroupBroadcast(l, 1u), v); }
    if (HB > 2u) { add_ch1(s0 + 2u, subgroupBroadcast(l, 2u), v); }
    if (HB > 3u) { add_ch1(s0 + 3u, subgroupBroadcast(l, 3u), v); }
}

fn load4(a: bool, o: u32, relu6: bool) -> vec4<f32> {
    var v: vec4<f32>;
    if (a) {
        v = vec4<f32>(src_a[o], src_a[o + 1u], src_a[o + 2u], src_a[o + 3u]);
    } else {
        v = vec4<f32>(src_b[o], src_b[o + 1u], src_b[o + 2u], src_b[o + 3u]);
    }
    if (relu6) {
        v = clamp(v, vec4<f32>(0.0), vec4<f32>(6.0));
    }
    return v;
}

// 1x1 stride-1 conv (2D or 3D), output pixels a multiple of 4 (the planner checks): 4
// consecutive pixels x 4*HB output channels from `wb`, and with `pair` 4*HB more from
// `wb1` (the next block).
fn conv1_body(pair: bool, wid: vec3<u32>, lid: u32, sid: u32) {
    lane = sid & 7u;
    let npix = cp.tout * cp.hout * cp.wout;
    let pix_raw = (wid.x * WG + lid) * 4u;
    let pix = min(pix_raw, npix - 4u);
    let f = wid.z;
    acc0 = mat4x4<f32>();
    acc1 = mat4x4<f32>();
    acc2 = mat4x4<f32>();
    acc3 = mat4x4<f32>();
    acc4 = mat4x4<f32>();
    acc5 = mat4x4<f32>();
    acc6 = mat4x4<f32>();
    acc7 = mat4x4<f32>();
    let wl = min(lane, HB - 1u);
    let ab = cp.a_off + f * cp.a_fs + pix;
    for (var ci = 0u; ci < cp.a_ch; ci++) {
        let v = load4(true, ab + ci * npix, cp.relu6_a != 0u);
        let wi = ci * HB + wl;
        apply1(0u, wb[wi], v);
        if (pair) { apply1(4u, wb1[wi], v); }
    }
    let bb = cp.b_off + f * cp.b_fs + pix;
    for (var ci = 0u; ci < cp.b_ch; ci++) {
        let v = load4(false, bb + ci * npix, cp.relu6_b != 0u);
        let wi = (cp.a_ch + ci) * HB + wl;
        apply1(0u, wb[wi], v);
        if (pair) { apply1(4u, wb1[wi], v); }
    }
    if (pix_raw >= npix) {
        return;
    }
    let bias0 = cp.a_ch + cp.b_ch;
    conv_out4(f, pix, npix, cp.co0, wb[bias0 * HB], wb[bias0 * HB + 1u], wb[bias0 * HB + 2u],
              wb[bias0 * HB + 3u], acc0, acc1, acc2, acc3);
    if (pair) {
        conv_out4(f, pix, npix, cp.co0 + 4u * HB, wb1[bias0 * HB], wb1[bias0 * HB + 1u],
                  wb1[bias0 * HB + 2u], wb1[bias0 * HB + 3u], acc4, acc5, acc6, acc7);
    }
}

@compute @workgroup_size(WG)
fn conv1_sg4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
             @builtin(subgroup_invocation_id) sid: u32) {
    conv1_body(false, wid, lid, sid);
}

// Two blocks (8*HB output channels) per invocation.
@compute @workgroup_size(WG)
fn conv1_sg8(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
             @builtin(subgroup_invocation_id) sid: u32) {
    conv1_body(true, wid, lid, sid);
}
