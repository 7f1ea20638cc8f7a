// Math shared by the kernel families (included, see gpu::shaders): the activations a
// conv can fuse, the sigmoid of the LSTM gates and the attention, and the outer product
// of the 4-pixel kernels' accumulators.

// The fused activation `act` (plan::ops::Act): 0 none, 1 LeakyReLU(0.01), 2 ReLU.
fn activate(v: f32, act: u32) -> f32 {
    if (act == 1u) {
        return select(0.01 * v, v, v >= 0.0);
    }
    if (act == 2u) {
        return max(v, 0.0);
    }
    return v;
}

fn sigmoid(x: f32) -> f32 {
    return 1.0 / (1.0 + exp(-x));
}

// w (4 output channels or gates) times each of 4 pixels v: column q is pixel q.
fn outer4(w: vec4<f32>, v: vec4<f32>) -> mat4x4<f32> {
    return mat4x4<f32>(w * v.x, w * v.y, w * v.z, w * v.w);
}

// a + outer4(w, v), each column one fma (the subgroup kernels' accumulator update).
fn outer_fma(a: mat4x4<f32>, w: vec4<f32>, v: vec4<f32>) -> mat4x4<f32> {
    return mat4x4<f32>(fma(w, vec4<f32>(v.x), a[0]), fma(w, vec4<f32>(v.y), a[1]),
                       fma(w, vec4<f32>(v.z), a[2]), fma(w, vec4<f32>(v.w), a[3]));
}
