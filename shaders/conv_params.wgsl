// The direct conv's parameters (plan::ops::conv's ConvP), shared by conv_tiled.wgsl and
// row_sg.wgsl's conv_sg4 / conv1_sg*.

struct ConvT {
    frames: u32, cout: u32, tin: u32, hin: u32,
    win: u32, tout: u32, hout: u32, wout: u32,
    kt: u32, kh: u32, kw: u32, st: u32,
    sh: u32, sw: u32, pt: u32, ph: u32,
    pw: u32, dh: u32, dw: u32, circular: u32,
    act: u32, a_ch: u32, a_off: u32, a_fs: u32,
    relu6_a: u32, b_ch: u32, b_off: u32, b_fs: u32,
    relu6_b: u32, o_off: u32, o_fs: u32, co0: u32,
    _p0: u32, _p1: u32, _p2: u32, _p3: u32,
}
