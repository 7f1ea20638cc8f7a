// The transposed conv (kernel (kt, 2, 4) = stride (1, 2, 4), convt.wgsl has the
// geometry) for CPU adapters with subgroups: each invocation takes 4 consecutive
// (output time, input pixel) pairs and all 8 spatial taps of one vec4 of output
// channels (j = workgroup row y of the block's NB), so each input value loaded serves
// 8 taps x 4 channels. Weights from convt_tiled4's 64 KiB uniform window ([cin][kz * 8
// + tap][NB] x vec4, then NB bias vec4s): lane l loads tap l's vec4 and
// subgroupBroadcast hands it to every lane (row_common.wgsl says why: on lavapipe a
// uniform read indexed by a loop counter is an 8-lane gather of one address, so
// convt_tiled4, which reads one tap per workgroup row, gathers each weight vec4 where
// this kernel loads 8 different ones at once).

//! include precision.wgsl
//! f32 only
//! include math.wgsl
//! include convt_params.wgsl

override NB: u32 = 4u;
override WG: u32 = 64u;

@group(0) @binding(4) var<uniform> wb: array<vec4<f32>, 4096>;

// Accumulator t: spatial tap t (dy, dx) = (t / 4, t % 4), columns = the 4 pairs.
var<private> t0: mat4x4<f32>;
var<private> t1: mat4x4<f32>;
var<private> t2: mat4x4<f32>;
var<private> t3: mat4x4<f32>;
var<private> t4: mat4x4<f32>;
var<private> t5: mat4x4<f32>;
var<private> t6: mat4x4<f32>;
var<private> t7: mat4x4<f32>;

// Activation and stores of one output pixel's 4 channels c0 .. c0+3 (z biased).
fn store4(o: u32, npix: u32, c0: u32, z: vec4<f32>) {
    for (var c = 0u; c < 4u; c++) {
        if (c0 + c < p.cout) {
            dst[o + (c0 + c) * npix] = activate(z[c], p.act);
        }
    }
}

// Pair i's 8 output pixels (2 rows of 4 at (2 iy, 4 ix)), z_t = tap t's channels.
fn store_pair(f: u32, i: u32, c0: u32, b: vec4<f32>, z0: vec4<f32>, z1: vec4<f32>, z2: vec4<f32>,
              z3: vec4<f32>, z4: vec4<f32>, z5: vec4<f32>, z6: vec4<f32>, z7: vec4<f32>) {
    let hw_in = p.hin * p.win;
    let wout = p.win * 4u;
    let plane = p.hin * 2u * wout;
    let npix = p.tout * plane;
    let ot = i / hw_in;
    let sp = i % hw_in;
    let o = p.o_off + f * p.o_fs + ot * plane + (sp / p.win) * 2u * wout + (sp % p.win) * 4u;
    store4(o, npix, c0, z0 + b);
    store4(o + 1u, npix, c0, z1 + b);
    store4(o + 2u, npix, c0, z2 + b);
    store4(o + 3u, npix, c0, z3 + b);
    store4(o + wout, npix, c0, z4 + b);
    store4(o + wout + 1u, npix, c0, z5 + b);
    store4(o + wout + 2u, npix, c0, z6 + b);
    store4(o + wout + 3u, npix, c0, z7 + b);
}

@compute @workgroup_size(WG)
fn convt_sg4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
             @builtin(subgroup_invocation_id) sid: u32) {
    let lane = sid & 7u;
    let hw_in = p.hin * p.win;
    let n = p.tout * hw_in;
    // Pairs past the end compute a clamped copy that is not stored; no invocation
    // returns early, as every lane of a subgroup takes part in the broadcasts.
    let i0 = (wid.x * WG + lid) * 4u;
    let iq = min(vec4<u32>(i0) + vec4<u32>(0u, 1u, 2u, 3u), vec4<u32>(n - 1u));
    let f = wid.z;
    let j = wid.y;
    let ot = vec4<i32>(iq / hw_in);
    let sp = iq % hw_in;
    let taps = p.kt * 8u;
    let cs = p.tin * hw_in;
    let base = p.in_off + f * p.in_fs;
    t0 = mat4x4<f32>();
    t1 = mat4x4<f32>();
    t2 = mat4x4<f32>();
    t3 = mat4x4<f32>();
    t4 = mat4x4<f32>();
    t5 = mat4x4<f32>();
    t6 = mat4x4<f32>();
    t7 = mat4x4<f32>();
    for (var kz = 0u; kz < p.kt; kz++) {
        let tt = time_tap(ot, kz, sp);
        for (var ci = 0u; ci < p.cin; ci++) {
            let v = tap_values(base + ci * cs, tt);
            let l = wb[min((ci * taps + kz * 8u + lane) * NB + j, 4095u)];
            t0 = outer_fma(t0, subgroupBroadcast(l, 0u), v);
            t1 = outer_fma(t1, subgroupBroadcast(l, 1u), v);
            t2 = outer_fma(t2, subgroupBroadcast(l, 2u), v);
            t3 = outer_fma(t3, subgroupBroadcast(l, 3u), v);
            t4 = outer_fma(t4, subgroupBroadcast(l, 4u), v);
            t5 = outer_fma(t5, subgroupBroadcast(l, 5u), v);
            t6 = outer_fma(t6, subgroupBroadcast(l, 6u), v);
            t7 = outer_fma(t7, subgroupBroadcast(l, 7u), v);
        }
    }
    if (i0 >= n) {
        return;
    }
    let b = wb[p.cin * taps * NB + j];
    let c0 = p.co0 + 4u * j;
    // Constant column indices: a loop index would force the accumulators into memory.
    store_pair(f, i0, c0, b, t0[0], t1[0], t2[0], t3[0], t4[0], t5[0], t6[0], t7[0]);
    if (i0 + 1u < n) { store_pair(f, i0 + 1u, c0, b, t0[1], t1[1], t2[1], t3[1], t4[1], t5[1], t6[1], t7[1]); }
    if (i0 + 2u < n) { store_pair(f, i0 + 2u, c0, b, t0[2], t1[2], t2[2], t3[2], t4[2], t5[2], t6[2], t7[2]); }
    if (i0 + 3u < n) { store_pair(f, i0 + 3u, c0, b, t0[3], t1[3], t2[3], t3[3], t4[3], t5[3], t6[3], t7[3]); }
}
