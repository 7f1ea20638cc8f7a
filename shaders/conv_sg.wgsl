// Direct convolutions for CPU adapters with subgroups: 3x3 stride-1 2D convs with
// padding = dilation (conv_sg4, conv_sg8: 4 or 8 pixels of a row), the down blocks'
// strided conv (conv_down_sg4) and 1x1 stride-1 convs (conv1_sg4, conv1_sg8: one or
// two blocks of channels), 4 pixels per invocation but for conv_sg8, weights from
// conv_tiled.wgsl's 64 KiB uniform windows ([cin][tap][HB] x vec4 = 4 output
// channels, then HB bias vec4s). The row helpers and
// why they look as they do: row_common.wgsl.

//! include precision.wgsl
//! f32 only

override HB: u32 = 4u;
override WG: u32 = 64u;

//! include conv_params.wgsl
//! include math.wgsl
//! include row_common.wgsl

// conv_down_sg4's sources read as vec4s (the planner checks every offset, frame stride
// and row a multiple of 4): a storage load on lavapipe is a loop over the lanes
// whatever its width, so one vec4 costs about what one float does.
@group(0) @binding(16) var<storage, read_write> src_a4: array<vec4<f32>>;
@group(0) @binding(17) var<storage, read_write> src_b4: array<vec4<f32>>;

// The block's window, and the next block's (conv1_sg8; conv1_body names it, so both
// 1x1 entries' layouts have it).
@group(0) @binding(3) var<uniform> wb: array<vec4<f32>, 4096>;
@group(0) @binding(5) var<uniform> wb1: array<vec4<f32>, 4096>;

// Bias, activation and stores of one pixel's 4 x HB output channels (z_j: channels
// co0 + 4j .. +3).
fn conv_store(f: u32, pix: u32, npix: u32, co0: u32, z0: vec4<f32>, z1: vec4<f32>, z2: vec4<f32>, z3: vec4<f32>) {
    let obase = p.o_off + f * p.o_fs + pix;
    for (var j = 0u; j < HB; j++) {
        var z = z0;
        if (j == 1u) { z = z1; }
        if (j == 2u) { z = z2; }
        if (j == 3u) { z = z3; }
        for (var q = 0u; q < 4u; q++) {
            let co = co0 + j * 4u + q;
            if (co < p.cout) {
                dst[obase + co * npix] = activate(z[q], p.act);
            }
        }
    }
}

// Output rows per conv_sg4 invocation (1, 2 or 4, not 3; accumulators 4r .. 4r+HB-1 hold row
// r): each input row loaded feeds up to 3 output rows, so ROWS = 4 loads 6 rows for 4
// where ROWS = 1 loads 3 for 1. On lavapipe a storage load costs about 19 cycles per
// invocation (`bench --roofline`), which bounds this kernel.
override ROWS: u32 = 1u;

// The 3 tap rows' weights of one input channel (row ky: the lane loads a_ky and b_ky,
// apply_window's l0 and l1).
struct RowW {
    a0: vec4<f32>,
    b0: vec4<f32>,
    a1: vec4<f32>,
    b1: vec4<f32>,
    a2: vec4<f32>,
    b2: vec4<f32>,
}

fn row_w(wi: u32) -> RowW {
    let s = 3u * HB;
    let i = wi + lane;
    return RowW(wb[min(i, 4095u)], wb[min(i + 8u, 4095u)], wb[min(i + s, 4095u)],
                wb[min(i + s + 8u, 4095u)], wb[min(i + 2u * s, 4095u)], wb[min(i + 2u * s + 8u, 4095u)]);
}

// Where an invocation's rows start: its first output row, its first pixel's column and
// the neighbours' (wrapped or clamped), whether the neighbours are read (circular, or
// inside). Its 4 pixels are x0 + d q and its rows oy + d r for the dilation d = p.dw
// (= p.dh), so each loaded value still serves up to 3 taps.
struct ConvAt {
    oy: i32,
    x0: u32,
    xl: u32,
    xr: u32,
    use_l: bool,
    use_r: bool,
}

// Input row k of an invocation's ROWS + 2 (k = 0: the row above its first output row):
// its values around pixels 0-3 (`a`) and, `wide` (conv_sg8: pixels x0 + d q, q < 8),
// around pixels 4-7 (`b`; else `a` again, unused).
struct ConvRow {
    a: Row6,
    b: Row6,
}

fn conv_row(a: bool, g: ConvAt, o: u32, relu6: bool, k: i32, wide: bool) -> ConvRow {
    let d = p.dw;
    let iy = g.oy + (k - 1) * i32(p.dh);
    let vy = iy >= 0 && iy < i32(p.hout);
    let row = o + u32(clamp(iy, 0, i32(p.hout) - 1)) * p.wout;
    let mrow = select(0.0, 1.0, vy);
    let m = vec4<f32>(select(0.0, mrow, g.use_l), mrow, mrow, mrow);
    let mr = select(0.0, mrow, g.use_r);
    if (!wide) {
        let r = row6(a, row, g.x0, d, g.xl, g.xr, relu6, m, mr);
        return ConvRow(r, r);
    }
    // Pixels 0-3 and their right neighbour pixel 4 (inside: the width is a multiple of
    // 8 d), then pixels 3-7 and the row's right neighbour (xr): 3 and 4 from `lo`, the
    // other four loaded, 10 loads for the 10 values.
    let x4 = g.x0 + 4u * d;
    let lo = row6(a, row, g.x0, d, g.xl, x4, relu6, m, mrow);
    let t = row_tail(a, row, x4 + d, d, g.xr, relu6) * vec4<f32>(mrow, mrow, mrow, mr);
    return ConvRow(lo, Row6(vec4<f32>(lo.e4, lo.e5, t.x, t.y), t.z, t.w));
}

// Values x, x + d, x + 2d and xr of the row at `o` of src_a (`a`) or src_b,
// optionally clamped to [0, 6] (conv_sg8's pixels 5-7 and right neighbour).
fn row_tail(a: bool, o: u32, x: u32, d: u32, xr: u32, relu6: bool) -> vec4<f32> {
    var v: vec4<f32>;
    if (a) {
        v = vec4<f32>(src_a[o + x], src_a[o + x + d], src_a[o + x + 2u * d], src_a[o + xr]);
    } else {
        v = vec4<f32>(src_b[o + x], src_b[o + x + d], src_b[o + x + 2u * d], src_b[o + xr]);
    }
    if (relu6) {
        v = clamp(v, vec4<f32>(0.0), vec4<f32>(6.0));
    }
    return v;
}

// Output row r (accumulators 4r .., and 4r + 8 .. for `wide`'s pixels 4-7) += its 3
// input rows t0..t2 against the tap rows' weights (r a constant at every call site:
// written out, as a loop over r would index the accumulators at run time).
fn conv_out_row(s0: u32, w: RowW, t0: ConvRow, t1: ConvRow, t2: ConvRow, wide: bool) {
    apply_window(s0, w.a0, w.b0, t0.a, t0.b, wide);
    apply_window(s0, w.a1, w.b1, t1.a, t1.b, wide);
    apply_window(s0, w.a2, w.b2, t2.a, t2.b, wide);
}

// One input channel (plane at `o` of src_a when `a`, a constant at each call site, else
// src_b): its ROWS + 2 rows into the accumulators, weights from vec4 wi.
fn conv_chan(a: bool, g: ConvAt, o: u32, relu6: bool, wi: u32, wide: bool) {
    let w = row_w(wi);
    let r0 = conv_row(a, g, o, relu6, 0, wide);
    let r1 = conv_row(a, g, o, relu6, 1, wide);
    let r2 = conv_row(a, g, o, relu6, 2, wide);
    conv_out_row(0u, w, r0, r1, r2, wide);
    if (ROWS > 1u) {
        let r3 = conv_row(a, g, o, relu6, 3, wide);
        conv_out_row(4u, w, r1, r2, r3, wide);
        if (ROWS > 2u && !wide) {
            let r4 = conv_row(a, g, o, relu6, 4, wide);
            let r5 = conv_row(a, g, o, relu6, 5, wide);
            conv_out_row(8u, w, r2, r3, r4, wide);
            conv_out_row(12u, w, r3, r4, r5, wide);
        }
    }
}

// 3x3 stride-1 conv, padding = dilation d (circular or zero in W, zero in H), 2D
// (tin = 1): ROWS rows x 4 pixels (conv_sg4; output width a multiple of 4 d) or 8
// (conv_sg8, ROWS <= 2: a multiple of 8 d; each weight broadcast then feeds 8 pixels)
// x 4*HB channels an invocation. Tile (tx, ty) has its pixels at x0 = (tx / d) px d +
// tx % d + d q and its rows at oy = (ty / d) ROWS d + ty % d + d r, so d = 1 is px
// adjacent pixels of ROWS adjacent rows; a row past the image is computed from clamped
// rows and not stored.
@compute @workgroup_size(WG)
fn conv_sg4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
            @builtin(subgroup_invocation_id) sid: u32) {
    conv3x3(false, wid, lid, sid);
}

@compute @workgroup_size(WG)
fn conv_sg8(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
            @builtin(subgroup_invocation_id) sid: u32) {
    conv3x3(true, wid, lid, sid);
}

// `wide` is a constant at both call sites.
fn conv3x3(wide: bool, wid: vec3<u32>, lid: u32, sid: u32) {
    lane = sid & 7u;
    let px = select(4u, 8u, wide);
    let w = p.wout;
    let d = p.dw;
    let npix = p.hout * w;
    let tiles_x = w / px;
    let tiles = ((p.hout + ROWS * d - 1u) / (ROWS * d)) * d * tiles_x;
    // Invocations past the last tile compute it again and store nothing; none returns
    // early, as every lane of a subgroup takes part in the broadcasts.
    let t_raw = wid.x * WG + lid;
    let t = min(t_raw, tiles - 1u);
    let f = wid.z;
    let ty = t / tiles_x;
    let tx = t % tiles_x;
    let oy = i32((ty / d) * ROWS * d + ty % d);
    let x0 = (tx / d) * px * d + tx % d;
    let circ = p.circular != 0u;
    let left = x0 >= d;
    let right = x0 + px * d < w;
    var xl = select(0u, x0 - d, left);
    var xr = select(w - 1u, x0 + px * d, right);
    if (circ) {
        xl = select(x0 + w - d, x0 - d, left);
        xr = select(x0 + px * d - w, x0 + px * d, right);
    }
    clear_acc(select(4u * ROWS, 16u, wide));
    let hw = npix;
    let ab = p.a_off + f * p.a_fs;
    let bb = p.b_off + f * p.b_fs;
    let g = ConvAt(oy, x0, xl, xr, left || circ, right || circ);
    for (var ci = 0u; ci < p.a_ch; ci++) {
        conv_chan(true, g, ab + ci * hw, p.relu6_a != 0u, ci * 9u * HB, wide);
    }
    for (var ci = 0u; ci < p.b_ch; ci++) {
        conv_chan(false, g, bb + ci * hw, p.relu6_b != 0u, (p.a_ch + ci) * 9u * HB, wide);
    }
    if (t_raw >= tiles) {
        return;
    }
    let bias0 = (p.a_ch + p.b_ch) * 9u * HB;
    let b = array<vec4<f32>, 4>(wb[bias0], wb[bias0 + 1u], wb[bias0 + 2u], wb[bias0 + 3u]);
    let pix = u32(oy) * w + x0;
    let pix4 = pix + 4u * d;
    if (u32(oy) < p.hout) {
        conv_out4(f, pix, d, npix, p.co0, b[0], b[1], b[2], b[3], acc0, acc1, acc2, acc3);
        if (wide) {
            conv_out4(f, pix4, d, npix, p.co0, b[0], b[1], b[2], b[3], acc8, acc9, acc10, acc11);
        }
    }
    if (ROWS > 1u && u32(oy) + d < p.hout) {
        conv_out4(f, pix + d * w, d, npix, p.co0, b[0], b[1], b[2], b[3], acc4, acc5, acc6, acc7);
        if (wide) {
            conv_out4(f, pix4 + d * w, d, npix, p.co0, b[0], b[1], b[2], b[3], acc12, acc13, acc14, acc15);
        }
    }
    if (!wide && ROWS > 2u && u32(oy) + 2u * d < p.hout) {
        conv_out4(f, pix + 2u * d * w, d, npix, p.co0, b[0], b[1], b[2], b[3], acc8, acc9, acc10, acc11);
    }
    if (!wide && ROWS > 3u && u32(oy) + 3u * d < p.hout) {
        conv_out4(f, pix + 3u * d * w, d, npix, p.co0, b[0], b[1], b[2], b[3], acc12, acc13, acc14, acc15);
    }
}

// Bias, activation and stores of the 4 pixels x channels co0 .. co0 + 4*HB - 1
// (accumulator j: channels co0 + 4j .. +3, column q: pixel pix + q s; s is conv_sg4's
// dilation, 1 for the 1x1 entries, whose pixels are adjacent whatever the dilation).
fn conv_out4(f: u32, pix: u32, s: u32, npix: u32, co0: u32, b0: vec4<f32>, b1: vec4<f32>, b2: vec4<f32>,
             b3: vec4<f32>, a0: mat4x4<f32>, a1: mat4x4<f32>, a2: mat4x4<f32>, a3: mat4x4<f32>) {
    let z0 = mat4x4<f32>(b0, b0, b0, b0) + a0;
    let z1 = mat4x4<f32>(b1, b1, b1, b1) + a1;
    let z2 = mat4x4<f32>(b2, b2, b2, b2) + a2;
    let z3 = mat4x4<f32>(b3, b3, b3, b3) + a3;
    conv_store(f, pix, npix, co0, z0[0], z1[0], z2[0], z3[0]);
    conv_store(f, pix + s, npix, co0, z0[1], z1[1], z2[1], z3[1]);
    conv_store(f, pix + 2u * s, npix, co0, z0[2], z1[2], z2[2], z3[2]);
    conv_store(f, pix + 3u * s, npix, co0, z0[3], z1[3], z2[3], z3[3]);
}

// The down blocks' strided conv, kernel = stride = (2, 4), no padding, 2D
// (conv_down_sg4; output width a multiple of 4, sources aligned to vec4s, the planner
// checks): 4 pixels of an output row x 4*HB channels an invocation. Each output pixel reads its own 2 x 4 patch, so a channel is
// 2 rows of 16 consecutive values for the 4 pixels, and its 8 taps x HB weight vec4s
// (at most 32) are spread over the lanes, 4 each, and broadcast back (conv_tiled4,
// which these convs ran before, read each with an 8-lane gather of one address:
// row_common.wgsl says why).
@compute @workgroup_size(WG)
fn conv_down_sg4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
                 @builtin(subgroup_invocation_id) sid: u32) {
    lane = sid & 7u;
    let wq = p.wout / 4u;
    let npix = p.hout * p.wout;
    let tiles = p.hout * wq;
    // Invocations past the last tile compute it again and store nothing; none returns
    // early, as every lane of a subgroup takes part in the broadcasts.
    let t_raw = wid.x * WG + lid;
    let t = min(t_raw, tiles - 1u);
    let f = wid.z;
    let oy = t / wq;
    let x0 = (t % wq) * 4u;
    clear_acc(4u);
    let hw_in = p.hin * p.win;
    let base = oy * 2u * p.win + x0 * 4u;
    let ab = p.a_off + f * p.a_fs + base;
    for (var ci = 0u; ci < p.a_ch; ci++) {
        down_chan(true, ab + ci * hw_in, p.relu6_a != 0u, ci * 8u * HB);
    }
    let bb = p.b_off + f * p.b_fs + base;
    for (var ci = 0u; ci < p.b_ch; ci++) {
        down_chan(false, bb + ci * hw_in, p.relu6_b != 0u, (p.a_ch + ci) * 8u * HB);
    }
    if (t_raw >= tiles) {
        return;
    }
    let bias0 = (p.a_ch + p.b_ch) * 8u * HB;
    conv_out4(f, oy * p.wout + x0, 1u, npix, p.co0, wb[bias0], wb[bias0 + 1u], wb[bias0 + 2u],
              wb[bias0 + 3u], acc0, acc1, acc2, acc3);
}

// One input channel of conv_down_sg4 (its patch rows from `o`, weights from vec4 wi:
// [tap][HB], tap = ky * 4 + kx): lane l holds vec4s l, l + 8, l + 16, l + 24.
fn down_chan(a: bool, o: u32, relu6: bool, wi: u32) {
    let i = wi + lane;
    let l = array<vec4<f32>, 4>(wb[min(i, 4095u)], wb[min(i + 8u, 4095u)],
                                wb[min(i + 16u, 4095u)], wb[min(i + 24u, 4095u)]);
    down_row(a, o, relu6, 0u, l);
    down_row(a, o + p.win, relu6, 1u, l);
}

// Patch row ky of the 4 pixels: pixel q's taps kx are values 4q + kx (ky a constant at
// both call sites, the taps written out, so every broadcast lane is a constant).
fn down_row(a: bool, o: u32, relu6: bool, ky: u32, l: array<vec4<f32>, 4>) {
    let m = transpose(mat4x4<f32>(load_v4(a, o, relu6), load_v4(a, o + 4u, relu6),
                                  load_v4(a, o + 8u, relu6), load_v4(a, o + 12u, relu6)));
    down_tap(ky * 4u, l, m[0]);
    down_tap(ky * 4u + 1u, l, m[1]);
    down_tap(ky * 4u + 2u, l, m[2]);
    down_tap(ky * 4u + 3u, l, m[3]);
}

// Values o .. o + 3 (o a multiple of 4) of src_a4 (`a`) or src_b4, optionally ReLU6.
fn load_v4(a: bool, o: u32, relu6: bool) -> vec4<f32> {
    var v: vec4<f32>;
    if (a) {
        v = src_a4[o / 4u];
    } else {
        v = src_b4[o / 4u];
    }
    if (relu6) {
        v = clamp(v, vec4<f32>(0.0), vec4<f32>(6.0));
    }
    return v;
}

// One tap's HB weight vec4s against the 4 pixels' values v.
fn down_tap(tap: u32, l: array<vec4<f32>, 4>, v: vec4<f32>) {
    add_ch1(0u, bcast32(tap * HB, l), v);
    if (HB > 1u) { add_ch1(1u, bcast32(tap * HB + 1u, l), v); }
    if (HB > 2u) { add_ch1(2u, bcast32(tap * HB + 2u, l), v); }
    if (HB > 3u) { add_ch1(3u, bcast32(tap * HB + 3u, l), v); }
}

// Vec4 k of the 32 a subgroup holds 4 a lane (lane k % 8, its vec4 k / 8; k a constant
// once the loops above are unrolled, as subgroupBroadcast takes constant lanes).
fn bcast32(k: u32, l: array<vec4<f32>, 4>) -> vec4<f32> {
    let v = l[k / 8u];
    switch k % 8u {
        case 0u: { return subgroupBroadcast(v, 0u); }
        case 1u: { return subgroupBroadcast(v, 1u); }
        case 2u: { return subgroupBroadcast(v, 2u); }
        case 3u: { return subgroupBroadcast(v, 3u); }
        case 4u: { return subgroupBroadcast(v, 4u); }
        case 5u: { return subgroupBroadcast(v, 5u); }
        case 6u: { return subgroupBroadcast(v, 6u); }
        default: { return subgroupBroadcast(v, 7u); }
    }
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
    let npix = p.tout * p.hout * p.wout;
    let pix_raw = (wid.x * WG + lid) * 4u;
    let pix = min(pix_raw, npix - 4u);
    let f = wid.z;
    clear_acc(8u);
    let wl = min(lane, HB - 1u);
    let ab = p.a_off + f * p.a_fs + pix;
    for (var ci = 0u; ci < p.a_ch; ci++) {
        let v = load4(true, ab + ci * npix, p.relu6_a != 0u);
        let wi = ci * HB + wl;
        apply1(0u, wb[wi], v);
        if (pair) { apply1(4u, wb1[wi], v); }
    }
    let bb = p.b_off + f * p.b_fs + pix;
    for (var ci = 0u; ci < p.b_ch; ci++) {
        let v = load4(false, bb + ci * npix, p.relu6_b != 0u);
        let wi = (p.a_ch + ci) * HB + wl;
        apply1(0u, wb[wi], v);
        if (pair) { apply1(4u, wb1[wi], v); }
    }
    if (pix_raw >= npix) {
        return;
    }
    let bias0 = p.a_ch + p.b_ch;
    conv_out4(f, pix, 1u, npix, p.co0, wb[bias0 * HB], wb[bias0 * HB + 1u], wb[bias0 * HB + 2u],
              wb[bias0 * HB + 3u], acc0, acc1, acc2, acc3);
    if (pair) {
        conv_out4(f, pix, 1u, npix, p.co0 + 4u * HB, wb1[bias0 * HB], wb1[bias0 * HB + 1u],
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
