// The Conv-LSTM cell for CPU adapters with subgroups (lstm_sg_w1/2/4/8, lstm_sg8_w1/2/4/8):
// 4 or 8 pixels of one row per invocation, W blocks' 64 KiB uniform windows per dispatch, each laid out
// [cin][tap][HB] x vec4 (the gates i, f, g, o of one hidden channel) then HB bias
// vec4s. The input comes four channels to a texel from the texture lstm_pack.wgsl
// writes before each step (why: there). The row helpers and why they look as they
// do: row_common.wgsl.

override HB: u32 = 4u;
override WG: u32 = 64u;

//! include precision.wgsl
//! f32 only
//! include lstm_common.wgsl
//! include math.wgsl
//! include row_common.wgsl

// The step's input channels, relu6(a), relu6(b) and h four to a texel in groups
// (lstm_common.wgsl's tex_group; lstm_pack.wgsl writes it, and says why a texture).
@group(0) @binding(15) var xt: texture_2d_array<f32>;

// Window 0 (the first block of the dispatch) and windows 1-7 (entries reading fewer
// windows get window 0 again there: win_load names all eight, so every entry's layout
// has them).
@group(0) @binding(6) var<uniform> wb: array<vec4<f32>, 4096>;
@group(0) @binding(8) var<uniform> wb1: array<vec4<f32>, 4096>;
@group(0) @binding(9) var<uniform> wb2: array<vec4<f32>, 4096>;
@group(0) @binding(10) var<uniform> wb3: array<vec4<f32>, 4096>;
@group(0) @binding(11) var<uniform> wb4: array<vec4<f32>, 4096>;
@group(0) @binding(12) var<uniform> wb5: array<vec4<f32>, 4096>;
@group(0) @binding(13) var<uniform> wb6: array<vec4<f32>, 4096>;
@group(0) @binding(14) var<uniform> wb7: array<vec4<f32>, 4096>;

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
// w*HB .. (the second vec4 of each lane is needed only when 3*HB > 8); with `wide`,
// the same broadcasts also into w*HB + 8 .. for the second 4 pixels (row half b).
fn apply_w(w: u32, wide: bool, i0: u32, i1: u32, a: Row6, b: Row6) {
    var l1 = vec4<f32>(0.0);
    if (HB > 2u) {
        l1 = win_load(w, i1);
    }
    apply_window(w * HB, win_load(w, i0), l1, a, b, wide);
}

// One input channel's row against W windows (W a constant per entry: 1, 2, 4 or 8;
// W * HB <= 8 channels; written out, so every accumulator index is a constant).
fn chan(W: u32, wide: bool, wi: u32, a: Row6, b: Row6) {
    let i0 = min(wi + lane, 4095u);
    let i1 = min(wi + 8u + lane, 4095u);
    apply_w(0u, wide, i0, i1, a, b);
    if (W > 1u) {
        apply_w(1u, wide, i0, i1, a, b);
    }
    if (W > 2u) {
        apply_w(2u, wide, i0, i1, a, b);
        apply_w(3u, wide, i0, i1, a, b);
    }
    if (W > 4u) {
        apply_w(4u, wide, i0, i1, a, b);
        apply_w(5u, wide, i0, i1, a, b);
        apply_w(6u, wide, i0, i1, a, b);
        apply_w(7u, wide, i0, i1, a, b);
    }
}

// Conv-LSTM cells: W blocks' windows per dispatch, W * HB hidden channels from ch0. The
// planner takes the most windows with W * HB <= 8 (and W <= blocks): with the input
// from a texture, more channels per invocation no longer pays for its accumulators'
// spills (plan::kernels::sg_windows has the measurements). lstm_sg_w* take 4 pixels of
// a row per invocation, lstm_sg8_w* 8 (the planner's choice where the width is a
// multiple of 8 and the step large enough, plan::kernels::SG8_MIN_PIXELS): each
// weight vec4 a lane loads, and each broadcast of it, then feeds 8 pixels; a texel
// group of a row is 10 fetches for 8 pixels instead of 6 for 4.
@compute @workgroup_size(WG)
fn lstm_sg_w1(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
              @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(1u, false, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg_w2(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
              @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(2u, false, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg_w4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
              @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(4u, false, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg_w8(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
              @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(8u, false, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg8_w1(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
               @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(1u, true, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg8_w2(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
               @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(2u, true, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg8_w4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
               @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(4u, true, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn lstm_sg8_w8(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
               @builtin(subgroup_invocation_id) sid: u32) {
    cell_step(8u, true, wid, lid, sid);
}

// Texel x of row y of layer f (the step's input texture).
fn texel(x: i32, y: i32, f: u32) -> vec4<f32> {
    return textureLoad(xt, vec2<i32>(x, y), f, 0);
}

// `W` (windows per dispatch) and `wide` (8 pixels, not 4) are constants at each call
// site, so each entry compiles to one form. Accumulator s holds channel s of pixels
// 0-3, s + 8 (wide) the same channel of pixels 4-7.
fn cell_step(W: u32, wide: bool, wid: vec3<u32>, lid: u32, sid: u32) {
    lane = sid & 7u;
    let px = select(4u, 8u, wide);
    let hw = p.h * p.w;
    // Requires w % px == 0 (the planner checks): the pixels share a row. Invocations
    // past the image compute the last group again and store nothing; none returns
    // early, as every lane of a subgroup takes part in the broadcasts.
    let pix_raw = (wid.x * WG + lid) * px;
    let pix = min(pix_raw, hw - px);
    let f = wid.z;
    let oy = i32(pix / p.w);
    let x0 = pix % p.w;
    let left = x0 > 0u;
    let right = x0 + px < p.w;
    let xl = i32(select(0u, x0 - 1u, left));
    let xr = i32(select(p.w - 1u, x0 + px, right));
    let xi = i32(x0);
    clear_acc(16u);
    let groups = tex_groups();
    for (var ky = 0; ky < 3; ky++) {
        let iy = oy + ky - 1;
        let vy = iy >= 0 && iy < i32(p.h);
        let row = clamp(iy, 0, i32(p.h) - 1);
        let mrow = select(0.0, 1.0, vy);
        let ml = select(0.0, mrow, left);
        let mr = select(0.0, mrow, right);
        let tap0 = u32(ky * 3);
        for (var g = 0u; g < groups; g++) {
            // The row's values at x0-1 .. x0+px of channels 4g .. 4g+3: 6 texels, or 10.
            let y = row + i32(p.h * g);
            let t0 = texel(xl, y, f) * ml;
            let t1 = texel(xi, y, f) * mrow;
            let t2 = texel(xi + 1, y, f) * mrow;
            let t3 = texel(xi + 2, y, f) * mrow;
            let t4 = texel(xi + 3, y, f) * mrow;
            var t5: vec4<f32>;
            var t6 = vec4<f32>(0.0);
            var t7 = vec4<f32>(0.0);
            var t8 = vec4<f32>(0.0);
            var t9 = vec4<f32>(0.0);
            if (wide) {
                t5 = texel(xi + 4, y, f) * mrow;
                t6 = texel(xi + 5, y, f) * mrow;
                t7 = texel(xi + 6, y, f) * mrow;
                t8 = texel(xi + 7, y, f) * mrow;
                t9 = texel(xr, y, f) * mr;
            } else {
                t5 = texel(xr, y, f) * mr;
            }
            // Channel by channel in a loop (not unrolled: four copies of chan() make
            // the loop body outgrow the instruction cache, level 0 1.2x slower).
            let tg = tex_group(g);
            for (var k = 0u; k < tg.n; k++) {
                let a = Row6(vec4<f32>(t0[k], t1[k], t2[k], t3[k]), t4[k], t5[k]);
                let b = Row6(vec4<f32>(t4[k], t5[k], t6[k], t7[k]), t8[k], t9[k]);
                chan(W, wide, ((tg.cat + k) * 9u + tap0) * HB, a, b);
            }
        }
    }
    if (pix_raw >= hw) {
        return;
    }
    let bias0 = (p.a_ch + p.b_ch + p.hid) * 9u * HB;
    let n = W * HB;
    let c0 = p.ch0;
    let b0 = slot_bias(0u, bias0);
    let b1 = slot_bias(1u, bias0);
    let b2 = slot_bias(2u, bias0);
    let b3 = slot_bias(3u, bias0);
    cell_out4(pix, f, c0, min(n, 4u), b0, b1, b2, b3, acc0, acc1, acc2, acc3);
    if (wide) {
        cell_out4(pix + 4u, f, c0, min(n, 4u), b0, b1, b2, b3, acc8, acc9, acc10, acc11);
    }
    if (n > 4u) {
        let b4 = slot_bias(4u, bias0);
        let b5 = slot_bias(5u, bias0);
        let b6 = slot_bias(6u, bias0);
        let b7 = slot_bias(7u, bias0);
        cell_out4(pix, f, c0 + 4u, n - 4u, b4, b5, b6, b7, acc4, acc5, acc6, acc7);
        if (wide) {
            cell_out4(pix + 4u, f, c0 + 4u, n - 4u, b4, b5, b6, b7, acc12, acc13, acc14, acc15);
        }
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
