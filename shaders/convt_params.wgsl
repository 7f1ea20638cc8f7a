// The transposed convolutions' parameters (plan::ops::convt's ConvTransposeP, field for
// field) and the bindings convt.wgsl and convt_sg.wgsl share; each adds its weights
// (convt.wgsl: the storage copy at 2 and a uniform window at 4, convt_sg.wgsl: the
// window at 4). `w_off` / `bias_off` are read by the plain kernel (PyTorch layout),
// `co0` (the block's first output channel) by the windowed ones.

struct ConvTranspose {
    frames: u32, cin: u32, cout: u32, tin: u32,
    hin: u32, win: u32, tout: u32, kt: u32,
    in_off: u32, in_fs: u32, o_off: u32, o_fs: u32,
    w_off: u32, bias_off: u32, act: u32, co0: u32,
}

@group(0) @binding(0) var<storage, read_write> src: array<f32>;
@group(0) @binding(1) var<storage, read_write> dst: array<f32>;
@group(0) @binding(3) var<uniform> p: ConvTranspose;
