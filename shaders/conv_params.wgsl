// The direct convolutions' parameters (plan::ops::conv's ConvP, field for field) and
// the bindings the direct-conv files share (conv.wgsl, conv_tiled.wgsl, conv_gemm.wgsl,
// conv_sg.wgsl); each adds its weights at binding 3 (and conv_sg.wgsl a second window
// at 5). `w_off` / `bias_off` / `has_bias` are read by the plain kernel and conv_gemm
// (weights in the storage layout), `co0` by the tiled ones (the block's first output
// channel). Activations are `st` (precision.wgsl, which every includer includes first):
// f32 for the CPU forms, which are marked `//! f32 only`; f16 or f32 for conv_gemm.

struct Conv {
    frames: u32, cout: u32, tin: u32, hin: u32,
    win: u32, tout: u32, hout: u32, wout: u32,
    kt: u32, kh: u32, kw: u32, st: u32,
    sh: u32, sw: u32, pt: u32, ph: u32,
    pw: u32, dh: u32, dw: u32, circular: u32,
    act: u32, a_ch: u32, a_off: u32, a_fs: u32,
    relu6_a: u32, b_ch: u32, b_off: u32, b_fs: u32,
    relu6_b: u32, o_off: u32, o_fs: u32, w_off: u32,
    bias_off: u32, has_bias: u32, co0: u32, _pad: u32,
}

@group(0) @binding(0) var<storage, read_write> src_a: array<st>;
@group(0) @binding(1) var<storage, read_write> src_b: array<st>;
@group(0) @binding(2) var<storage, read_write> dst: array<st>;
@group(0) @binding(4) var<uniform> p: Conv;
