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
