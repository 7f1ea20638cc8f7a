// The input of a subgroup Conv-LSTM cell step (lstm_sg.wgsl) as a texture: the step's
// channels concat(relu6(a), relu6(b), h) four to a texel of an rgba32float array
// texture, texel (x, y + H * g) of layer f holding channels 4g .. 4g+3 of pixel (y, x)
// of frame f (channels past the last are zero). One invocation per texel.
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

// Channel c of pixel `pix` of frame f in the concatenation (0 past its end).
fn chan_value(c: u32, f: u32, pix: u32) -> f32 {
    let hw = p.h * p.w;
    if (c < p.a_ch) {
        return clamp(f32(src_a[p.a_off + f * p.a_fs + c * hw + pix]), 0.0, 6.0);
    }
    let cb = c - p.a_ch;
    if (cb < p.b_ch) {
        return clamp(f32(src_b[p.b_off + f * p.b_fs + cb * hw + pix]), 0.0, 6.0);
    }
    let ch = cb - p.b_ch;
    if (p.has_h != 0u && ch < p.hid) {
        return f32(src_h[p.h_off + f * p.h_fs + ch * hw + pix]);
    }
    return 0.0;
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
    let pix = y * p.w + x;
    let c = g * 4u;
    for (var f = 0u; f < p.frames; f++) {
        let v = vec4<f32>(chan_value(c, f, pix), chan_value(c + 1u, f, pix),
                          chan_value(c + 2u, f, pix), chan_value(c + 3u, f, pix));
        textureStore(xt_out, vec2<u32>(x, y + p.h * g), f, v);
    }
}
