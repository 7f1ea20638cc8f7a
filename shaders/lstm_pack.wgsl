// The input of a subgroup Conv-LSTM cell step (lstm_sg.wgsl) as a texture: the step's
// channels relu6(a), relu6(b) and h four to a texel of an rgba32float array texture,
// texel (x, y + H * g) of layer f holding group g (lstm_common.wgsl's tex_group: each
// part starts a group, the last group of a part is zero-padded) of pixel (y, x) of
// frame f. One invocation per texel.
//
// Why (lavapipe, Mesa 22.3, measured by `bench --roofline`): a storage-buffer load is a
// loop over the 8 SIMD lanes with an exec-mask and a bounds check per lane (0.25 G
// scalar loads/s on this project's 2-core machine), a texel fetch is one vectorised
// address computation and a gather (0.57 G rgba texels/s: 9x the floats per second).
// The cell reads each input value 3 x 3 x (hidden channels / 16) times, this kernel
// once; ReLU6 is applied here, once per value, not per read.
//
// Two entries: lstm_pack4 (where every source offset is a multiple of 4, the planner
// checks) reads each channel as vec4s of 4 pixels and writes 4 texels an invocation:
// a storage load is a loop over the lanes whatever its width, so a vec4 brings 4
// values for about 1.8 scalars' time (`bench --roofline`); lstm_pack, one texel an
// invocation from scalar loads, takes any offsets.

//! include precision.wgsl
//! f32 only
//! include lstm_common.wgsl
//! include math.wgsl

@group(0) @binding(15) var xt_out: texture_storage_2d_array<rgba32float, write>;

// The group's 4 values of pixel `pix` of frame f (channels past the part's last: 0,
// loaded from its last channel, so no lane branches on the channel).
fn group_values(t: TexGroup, f: u32, pix: u32) -> vec4<f32> {
    let hw = p.h * p.w;
    let last = t.c + t.n - 1u;
    let c = vec4<u32>(t.c, min(t.c + 1u, last), min(t.c + 2u, last), min(t.c + 3u, last));
    let keep = vec4<f32>(1.0, f32(t.n > 1u), f32(t.n > 2u), f32(t.n > 3u));
    var v: vec4<f32>;
    if (t.part == 0u) {
        let o = p.a_off + f * p.a_fs + pix;
        v = vec4<f32>(f32(src_a[o + c.x * hw]), f32(src_a[o + c.y * hw]),
                      f32(src_a[o + c.z * hw]), f32(src_a[o + c.w * hw]));
    } else if (t.part == 1u) {
        let o = p.b_off + f * p.b_fs + pix;
        v = vec4<f32>(f32(src_b[o + c.x * hw]), f32(src_b[o + c.y * hw]),
                      f32(src_b[o + c.z * hw]), f32(src_b[o + c.w * hw]));
    } else {
        let o = p.h_off + f * p.h_fs + pix;
        return vec4<f32>(f32(src_h[o + c.x * hw]), f32(src_h[o + c.y * hw]),
                         f32(src_h[o + c.z * hw]), f32(src_h[o + c.w * hw])) * keep;
    }
    return clamp(v, vec4<f32>(0.0), vec4<f32>(6.0)) * keep;
}

// Invocation (x, y, g): texel x of row y of channel group g, for every frame (a grid
// without integer divisions, which are 8 scalar divisions per SIMD vector on a CPU).
@compute @workgroup_size(64)
fn lstm_pack(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    if (x >= p.w) {
        return;
    }
    let y = gid.y;
    let g = gid.z;
    let t = tex_group(g);
    let pix = y * p.w + x;
    for (var f = 0u; f < p.frames; f++) {
        textureStore(xt_out, vec2<u32>(x, y + p.h * g), f, group_values(t, f, pix));
    }
}

// src_a, src_b and src_h again as vec4s (lstm_pack4).
@group(0) @binding(16) var<storage, read_write> src_a4: array<vec4<f32>>;
@group(0) @binding(17) var<storage, read_write> src_b4: array<vec4<f32>>;
@group(0) @binding(18) var<storage, read_write> src_h4: array<vec4<f32>>;

// Channel c of part `part` at pixels pix .. pix+3 of frame f (ReLU6 on a and b).
fn quad(part: u32, f: u32, c: u32, pix: u32) -> vec4<f32> {
    let hw = p.h * p.w;
    if (part == 0u) {
        let v = src_a4[(p.a_off + f * p.a_fs + c * hw + pix) / 4u];
        return clamp(v, vec4<f32>(0.0), vec4<f32>(6.0));
    } else if (part == 1u) {
        let v = src_b4[(p.b_off + f * p.b_fs + c * hw + pix) / 4u];
        return clamp(v, vec4<f32>(0.0), vec4<f32>(6.0));
    }
    return src_h4[(p.h_off + f * p.h_fs + c * hw + pix) / 4u];
}

// Invocation (i, g): texels 4i .. 4i+3 of the image (a row holds w / 4 of them; w % 4
// == 0) of channel group g, for every frame. Channels past the part's last are 0
// (loaded from its last channel, as group_values does).
@compute @workgroup_size(64)
fn lstm_pack4(@builtin(global_invocation_id) gid: vec3<u32>) {
    let hw = p.h * p.w;
    let pix = gid.x * 4u;
    if (pix >= hw) {
        return;
    }
    let y = pix / p.w;
    let x = pix % p.w;
    let g = gid.z;
    let t = tex_group(g);
    let last = t.c + t.n - 1u;
    let keep = vec3<f32>(f32(t.n > 1u), f32(t.n > 2u), f32(t.n > 3u));
    let row = y + p.h * g;
    for (var f = 0u; f < p.frames; f++) {
        let c0 = quad(t.part, f, t.c, pix);
        let c1 = quad(t.part, f, min(t.c + 1u, last), pix) * keep.x;
        let c2 = quad(t.part, f, min(t.c + 2u, last), pix) * keep.y;
        let c3 = quad(t.part, f, min(t.c + 3u, last), pix) * keep.z;
        textureStore(xt_out, vec2<u32>(x, row), f, vec4<f32>(c0.x, c1.x, c2.x, c3.x));
        textureStore(xt_out, vec2<u32>(x + 1u, row), f, vec4<f32>(c0.y, c1.y, c2.y, c3.y));
        textureStore(xt_out, vec2<u32>(x + 2u, row), f, vec4<f32>(c0.z, c1.z, c2.z, c3.z));
        textureStore(xt_out, vec2<u32>(x + 3u, row), f, vec4<f32>(c0.w, c1.w, c2.w, c3.w));
    }
}
