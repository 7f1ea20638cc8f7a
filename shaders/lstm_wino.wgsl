// The Conv-LSTM cell by Winograd's minimal filtering F(2x2,3x3) (Lavin & Gray 2016), the
// CPU adapters' subgroup form (lstm_wino2): 16 multiplications per 2x2 output tile and
// input-output channel pair instead of 36. One invocation: two tiles side by side (2
// output rows x 4 columns) of HB hidden channels (all 4 gates) of one block; input
// channels are transformed on the fly (V = B^T d B from a 4 x 6 patch, zero padded like
// the reference's conv), the products summed in the transform domain and transformed back
// (Y = A^T M A) once, before the cell update of lstm_common.wgsl.
//
// Weights: one 64 KiB uniform window per block, model::pack::pack_lstm_wino's
// U = G g G^T laid out [cin][r][HB][s] x vec4 (gates i, f, g, o; r, s the 4 x 4 transform
// domain), then HB bias vec4s. As in lstm_sg.wgsl each lane loads different weights and
// subgroupBroadcast hands them to all (row_common.wgsl says why).
//
// The accumulators are row_common.wgsl's acc0..acc15: accumulator (j * 2 + t) * 4 + r
// holds channel j, tile t, transform row r, its columns the 4 s.

override HB: u32 = 2u;
override WG: u32 = 64u;

//! include precision.wgsl
//! f32 only
//! include lstm_common.wgsl
//! include math.wgsl
//! include row_common.wgsl

@group(0) @binding(6) var<uniform> wb: array<vec4<f32>, 4096>;

// acc_k's columns s += u_s * v[s] (k a constant at every call site).
fn had(k: u32, u0: vec4<f32>, u1: vec4<f32>, u2: vec4<f32>, u3: vec4<f32>, v: vec4<f32>) {
    let m = mat4x4<f32>(u0, u1, u2, u3);
    switch k {
        case 0u: { acc0 = had1(acc0, m, v); }
        case 1u: { acc1 = had1(acc1, m, v); }
        case 2u: { acc2 = had1(acc2, m, v); }
        case 3u: { acc3 = had1(acc3, m, v); }
        case 4u: { acc4 = had1(acc4, m, v); }
        case 5u: { acc5 = had1(acc5, m, v); }
        case 6u: { acc6 = had1(acc6, m, v); }
        case 7u: { acc7 = had1(acc7, m, v); }
        case 8u: { acc8 = had1(acc8, m, v); }
        case 9u: { acc9 = had1(acc9, m, v); }
        case 10u: { acc10 = had1(acc10, m, v); }
        case 11u: { acc11 = had1(acc11, m, v); }
        case 12u: { acc12 = had1(acc12, m, v); }
        case 13u: { acc13 = had1(acc13, m, v); }
        case 14u: { acc14 = had1(acc14, m, v); }
        default: { acc15 = had1(acc15, m, v); }
    }
}

fn had1(a: mat4x4<f32>, u: mat4x4<f32>, v: vec4<f32>) -> mat4x4<f32> {
    return mat4x4<f32>(fma(u[0], vec4<f32>(v.x), a[0]), fma(u[1], vec4<f32>(v.y), a[1]),
                       fma(u[2], vec4<f32>(v.z), a[2]), fma(u[3], vec4<f32>(v.w), a[3]));
}

// One patch row: the input at columns x0 - 1 .. x0 + 4 (zero outside the image or when
// the row is outside, `vy`), ReLU6 applied for src_a / src_b (which 0 / 1), not for
// src_h (2).
fn patch_row(which: u32, o: u32, x0: u32, vy: bool) -> Row6 {
    var v: array<f32, 6>;
    for (var k = 0u; k < 6u; k++) {
        let x = i32(x0) - 1 + i32(k);
        let ok = vy && x >= 0 && x < i32(p.w);
        let i = o + u32(clamp(x, 0, i32(p.w) - 1));
        var e = 0.0;
        if (which == 0u) {
            e = clamp(f32(src_a[i]), 0.0, 6.0);
        } else if (which == 1u) {
            e = clamp(f32(src_b[i]), 0.0, 6.0);
        } else {
            e = f32(src_h[i]);
        }
        v[k] = select(0.0, e, ok);
    }
    return Row6(vec4<f32>(v[0], v[1], v[2], v[3]), v[4], v[5]);
}

fn rsub(a: Row6, b: Row6) -> Row6 {
    return Row6(a.lo - b.lo, a.e4 - b.e4, a.e5 - b.e5);
}

fn radd(a: Row6, b: Row6) -> Row6 {
    return Row6(a.lo + b.lo, a.e4 + b.e4, a.e5 + b.e5);
}

// B^T's column pass on one row-combined patch row, tile 0 (columns 0..3) and tile 1
// (columns 2..5): (a0 - a2, a1 + a2, a2 - a1, a1 - a3).
fn bt0(r: Row6) -> vec4<f32> {
    let a = r.lo;
    return vec4<f32>(a.x - a.z, a.y + a.z, a.z - a.y, a.y - a.w);
}

fn bt1(r: Row6) -> vec4<f32> {
    let a = r.lo;
    return vec4<f32>(a.z - r.e4, a.w + r.e4, r.e4 - a.w, a.w - r.e5);
}

// One input channel (its 4 patch rows d0..d3, weights from vec4 wi of the window):
// transform, then the products into every accumulator.
fn channel(d0: Row6, d1: Row6, d2: Row6, d3: Row6, wi: u32) {
    // B^T d: rows d0 - d2, d1 + d2, d2 - d1, d1 - d3.
    let t0 = rsub(d0, d2);
    let t1 = radd(d1, d2);
    let t2 = rsub(d2, d1);
    let t3 = rsub(d1, d3);
    let v00 = bt0(t0);
    let v01 = bt0(t1);
    let v02 = bt0(t2);
    let v03 = bt0(t3);
    let v10 = bt1(t0);
    let v11 = bt1(t1);
    let v12 = bt1(t2);
    let v13 = bt1(t3);
    // Lane l holds vec4 l, 8 + l, ... of the channel's 16 HB: vec4 r * 4 HB + j * 4 + s.
    let l0 = wb[min(wi + lane, 4095u)];
    let l1 = wb[min(wi + 8u + lane, 4095u)];
    if (HB == 2u) {
        let l2 = wb[min(wi + 16u + lane, 4095u)];
        let l3 = wb[min(wi + 24u + lane, 4095u)];
        row_pair(true, 0u, l0, v00, v10);
        row_pair(true, 1u, l1, v01, v11);
        row_pair(true, 2u, l2, v02, v12);
        row_pair(true, 3u, l3, v03, v13);
        row_pair(false, 0u, l0, v00, v10);
        row_pair(false, 1u, l1, v01, v11);
        row_pair(false, 2u, l2, v02, v12);
        row_pair(false, 3u, l3, v03, v13);
    } else {
        row_pair(true, 0u, l0, v00, v10);
        row_pair(false, 1u, l0, v01, v11);
        row_pair(true, 2u, l1, v02, v12);
        row_pair(false, 3u, l1, v03, v13);
    }
}

// Transform row r of one channel: its 4 weight vec4s from lanes 0..3 (`lo`) or 4..7 of
// `l` (subgroupBroadcast takes constant lanes; channel j = 1 for lanes 4..7 when
// HB == 2), applied to both tiles.
fn row_pair(lo: bool, r: u32, l: vec4<f32>, va: vec4<f32>, vb: vec4<f32>) {
    var u0: vec4<f32>;
    var u1: vec4<f32>;
    var u2: vec4<f32>;
    var u3: vec4<f32>;
    var j = 0u;
    if (lo) {
        u0 = subgroupBroadcast(l, 0u);
        u1 = subgroupBroadcast(l, 1u);
        u2 = subgroupBroadcast(l, 2u);
        u3 = subgroupBroadcast(l, 3u);
    } else {
        u0 = subgroupBroadcast(l, 4u);
        u1 = subgroupBroadcast(l, 5u);
        u2 = subgroupBroadcast(l, 6u);
        u3 = subgroupBroadcast(l, 7u);
        if (HB == 2u) {
            j = 1u;
        }
    }
    had((j * 2u) * 4u + r, u0, u1, u2, u3, va);
    had((j * 2u + 1u) * 4u + r, u0, u1, u2, u3, vb);
}

@compute @workgroup_size(WG)
fn lstm_wino2(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
              @builtin(subgroup_invocation_id) sid: u32) {
    lane = sid & 7u;
    let hw = p.h * p.w;
    let tiles_x = (p.w + 3u) / 4u;
    let tiles = ((p.h + 1u) / 2u) * tiles_x;
    // Invocations past the last tile compute it again and store nothing; none returns
    // early, as every lane of a subgroup takes part in the broadcasts.
    let t_raw = wid.x * WG + lid;
    let t = min(t_raw, tiles - 1u);
    let f = wid.z;
    let oy = i32(t / tiles_x) * 2;
    let x0 = (t % tiles_x) * 4u;
    clear_acc(16u);
    var rows: array<u32, 4>;
    var vys: array<bool, 4>;
    for (var k = 0; k < 4; k++) {
        let iy = oy - 1 + k;
        vys[k] = iy >= 0 && iy < i32(p.h);
        rows[k] = u32(clamp(iy, 0, i32(p.h) - 1)) * p.w;
    }
    let per = 16u * HB;
    let ab = p.a_off + f * p.a_fs;
    for (var ci = 0u; ci < p.a_ch; ci++) {
        let o = ab + ci * hw;
        channel(patch_row(0u, o + rows[0], x0, vys[0]), patch_row(0u, o + rows[1], x0, vys[1]),
                patch_row(0u, o + rows[2], x0, vys[2]), patch_row(0u, o + rows[3], x0, vys[3]),
                ci * per);
    }
    let bb = p.b_off + f * p.b_fs;
    for (var ci = 0u; ci < p.b_ch; ci++) {
        let o = bb + ci * hw;
        channel(patch_row(1u, o + rows[0], x0, vys[0]), patch_row(1u, o + rows[1], x0, vys[1]),
                patch_row(1u, o + rows[2], x0, vys[2]), patch_row(1u, o + rows[3], x0, vys[3]),
                (p.a_ch + ci) * per);
    }
    let chh = p.a_ch + p.b_ch;
    if (p.has_h != 0u) {
        let hb = p.h_off + f * p.h_fs;
        for (var ci = 0u; ci < p.hid; ci++) {
            let o = hb + ci * hw;
            channel(patch_row(2u, o + rows[0], x0, vys[0]), patch_row(2u, o + rows[1], x0, vys[1]),
                    patch_row(2u, o + rows[2], x0, vys[2]), patch_row(2u, o + rows[3], x0, vys[3]),
                    (chh + ci) * per);
        }
    }
    if (t_raw >= tiles) {
        return;
    }
    let bias0 = (chh + p.hid) * per;
    let y = u32(oy);
    tile_out(y, x0, f, p.ch0, wb[bias0], acc0, acc1, acc2, acc3);
    tile_out(y, x0 + 2u, f, p.ch0, wb[bias0], acc4, acc5, acc6, acc7);
    if (HB == 2u) {
        tile_out(y, x0, f, p.ch0 + 1u, wb[bias0 + 1u], acc8, acc9, acc10, acc11);
        tile_out(y, x0 + 2u, f, p.ch0 + 1u, wb[bias0 + 1u], acc12, acc13, acc14, acc15);
    }
}

// Y = A^T M A for one tile of one channel (m0..m3 its transform rows, columns s; A^T =
// [1 1 1 0; 0 1 -1 -1]), biased, through the cell update for the pixels inside the image.
fn tile_out(y: u32, x: u32, f: u32, ch: u32, bias: vec4<f32>, m0: mat4x4<f32>,
            m1: mat4x4<f32>, m2: mat4x4<f32>, m3: mat4x4<f32>) {
    let r0 = m0 + m1 + m2;
    let r1 = m1 - m2 - m3;
    let z00 = r0[0] + r0[1] + r0[2] + bias;
    let z01 = r0[1] - r0[2] - r0[3] + bias;
    let z10 = r1[0] + r1[1] + r1[2] + bias;
    let z11 = r1[1] - r1[2] - r1[3] + bias;
    if (x >= p.w) {
        return;
    }
    let zero = vec4<f32>(0.0);
    let pix = y * p.w + x;
    let right = x + 1u < p.w;
    cell_out(pix, f, ch, 1u, z00, zero, zero, zero);
    if (right) {
        cell_out(pix + 1u, f, ch, 1u, z01, zero, zero, zero);
    }
    if (y + 1u < p.h) {
        cell_out(pix + p.w, f, ch, 1u, z10, zero, zero, zero);
        if (right) {
            cell_out(pix + p.w + 1u, f, ch, 1u, z11, zero, zero, zero);
        }
    }
}
