// Row helpers of the subgroup kernels (lstm_sg.wgsl, conv_sg.wgsl): 3x3 convolutions
// computed 4 pixels of one row per invocation, weights spread over the lanes of a
// subgroup and broadcast back. The including file declares src_a / src_b (bindings 0
// and 1 in both families) and the override HB.
//
// Why (lavapipe, read off its JIT output): a uniform-buffer read whose index depends on
// a loop counter is not "always uniform" to llvmpipe and becomes an 8-lane gather
// (8 scalar loads), the same for every lane; a storage read is a per-lane loop with a
// bounds check (about 20 instructions a lane). So here each lane loads a *different*
// weight vec4 and subgroupBroadcast hands it to all lanes (an extract and a splat), and
// the 3 taps of a row share 6 input loads instead of 12.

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

// Zeroes accumulators 0 .. n-1 (n a constant at every call site: 4, 8 or 16).
fn clear_acc(n: u32) {
    acc0 = mat4x4<f32>();
    acc1 = mat4x4<f32>();
    acc2 = mat4x4<f32>();
    acc3 = mat4x4<f32>();
    if (n > 4u) {
        acc4 = mat4x4<f32>();
        acc5 = mat4x4<f32>();
        acc6 = mat4x4<f32>();
        acc7 = mat4x4<f32>();
    }
    if (n > 8u) {
        acc8 = mat4x4<f32>();
        acc9 = mat4x4<f32>();
        acc10 = mat4x4<f32>();
        acc11 = mat4x4<f32>();
        acc12 = mat4x4<f32>();
        acc13 = mat4x4<f32>();
        acc14 = mat4x4<f32>();
        acc15 = mat4x4<f32>();
    }
}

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

// acc_s += the row's 3 taps with weights w0..w2 for row values a (pixels 0-3) and,
// with `wide` (lstm_sg8_*: 8 pixels of a row), acc_{s+8} += the same for b (pixels
// 4-7); `wide` is a constant at every call site.
fn add_rows(s: u32, w0: vec4<f32>, w1: vec4<f32>, w2: vec4<f32>, a: Row6, b: Row6, wide: bool) {
    add_ch(s, w0, w1, w2, a.lo, a.e4, a.e5);
    if (wide) {
        add_ch(s + 8u, w0, w1, w2, b.lo, b.e4, b.e5);
    }
}

// One input channel's row against one window holding HB channels: the weights of its
// 3 taps x HB channels (3*HB vec4s, lane l holding vec4 l and 8 + l of them: lanes
// past 3*HB hold a neighbour that is never broadcast), broadcast back from the lanes
// and applied to accumulators s0 .. s0+HB-1 (and, `wide`, s0+8 .. for the second 4
// pixels: each broadcast then feeds 8 pixels). Weight of tap t, channel j = vec4
// t*HB + j.
fn apply_window(s0: u32, l0: vec4<f32>, l1: vec4<f32>, a: Row6, b: Row6, wide: bool) {
    if (HB == 4u) {
        add_rows(s0, subgroupBroadcast(l0, 0u), subgroupBroadcast(l0, 4u), subgroupBroadcast(l1, 0u), a, b, wide);
        add_rows(s0 + 1u, subgroupBroadcast(l0, 1u), subgroupBroadcast(l0, 5u), subgroupBroadcast(l1, 1u), a, b, wide);
        add_rows(s0 + 2u, subgroupBroadcast(l0, 2u), subgroupBroadcast(l0, 6u), subgroupBroadcast(l1, 2u), a, b, wide);
        add_rows(s0 + 3u, subgroupBroadcast(l0, 3u), subgroupBroadcast(l0, 7u), subgroupBroadcast(l1, 3u), a, b, wide);
    } else if (HB == 3u) {
        add_rows(s0, subgroupBroadcast(l0, 0u), subgroupBroadcast(l0, 3u), subgroupBroadcast(l0, 6u), a, b, wide);
        add_rows(s0 + 1u, subgroupBroadcast(l0, 1u), subgroupBroadcast(l0, 4u), subgroupBroadcast(l0, 7u), a, b, wide);
        add_rows(s0 + 2u, subgroupBroadcast(l0, 2u), subgroupBroadcast(l0, 5u), subgroupBroadcast(l1, 0u), a, b, wide);
    } else if (HB == 2u) {
        add_rows(s0, subgroupBroadcast(l0, 0u), subgroupBroadcast(l0, 2u), subgroupBroadcast(l0, 4u), a, b, wide);
        add_rows(s0 + 1u, subgroupBroadcast(l0, 1u), subgroupBroadcast(l0, 3u), subgroupBroadcast(l0, 5u), a, b, wide);
    } else {
        add_rows(s0, subgroupBroadcast(l0, 0u), subgroupBroadcast(l0, 1u), subgroupBroadcast(l0, 2u), a, b, wide);
    }
}

// The 6 values of one row of src_a (`a`) or src_b around x0, x0+d, x0+2d, x0+3d (d the
// dilation; x0-d and x0+4d masked or wrapped by the caller's xl / xr and masks m =
// (left, row, row, row), mr), optionally clamped to [0, 6] (ReLU6 input); conv_sg4's.
struct Row6 {
    lo: vec4<f32>,
    e4: f32,
    e5: f32,
}

fn row6(a: bool, o: u32, x0: u32, d: u32, xl: u32, xr: u32, relu6: bool, m: vec4<f32>, mr: f32) -> Row6 {
    var lo: vec4<f32>;
    var e4: f32;
    var e5: f32;
    let x = o + x0;
    if (a) {
        lo = vec4<f32>(src_a[o + xl], src_a[x], src_a[x + d], src_a[x + 2u * d]);
        e4 = src_a[x + 3u * d];
        e5 = src_a[o + xr];
    } else {
        lo = vec4<f32>(src_b[o + xl], src_b[x], src_b[x + d], src_b[x + 2u * d]);
        e4 = src_b[x + 3u * d];
        e5 = src_b[o + xr];
    }
    if (relu6) {
        lo = clamp(lo, vec4<f32>(0.0), vec4<f32>(6.0));
        e4 = clamp(e4, 0.0, 6.0);
        e5 = clamp(e5, 0.0, 6.0);
    }
    return Row6(lo * m, e4 * m.y, e5 * mr);
}
