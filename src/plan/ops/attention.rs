//! The attention block's own kernels (shaders/attention.wgsl, shaders/window.wgsl); its
//! 1x1 convs and instance norms go through [`super::conv`] and [`super::norm`].

use super::split_groups;
use crate::model::pack::ConvW;
use crate::plan::graph::{Graph, Res, Slice, TensorId};
use crate::plan::kernels::{choose, uniform_struct, Op};

uniform_struct! {
    /// `struct Win` of shaders/window.wgsl.
    WinP = "Win" {
        batch: u32, m: u32, chw: u32, src_off: u32,
        dst_off: u32, norm_off: u32, _p0: u32, _p1: u32,
    }
}

uniform_struct! {
    /// `struct Att` of shaders/attention.wgsl.
    AttP = "Att" {
        frames: u32, batch: u32, c: u32, hw: u32,
        l_off: u32, o_off: u32, wc_off: u32, bc_off: u32,
        s_off: u32, mc_off: u32, mg_off: u32, _p1: u32,
    }
}

/// Fills the attention window (slot-major) from the encoder's last layer (b-major)
/// through the shared time-axis BatchNorm.
pub fn window_init(
    g: &mut Graph,
    seq: Slice,
    window: Slice,
    norm_off: u32,
    batch: usize,
    m: usize,
    chw: usize,
) {
    let p = WinP {
        batch: batch as u32,
        m: m as u32,
        chw: chw as u32,
        src_off: seq.off,
        dst_off: window.off,
        norm_off,
        ..WinP::default()
    };
    let bind = [
        ("seq", Res::T(seq.t)),
        ("window", Res::T(window.t)),
        ("wts", Res::Weights),
    ];
    let groups = split_groups(chw.div_ceil(256), m * batch);
    let flops = (2 * m * batch * chw) as u64;
    let form = choose(&Op::WindowInit, &g.tuning);
    g.push(form.dispatch(&p, &bind, groups, Vec::new(), flops));
}

/// Offsets and sizes the attention kernels share.
#[derive(Clone, Copy, Debug)]
pub struct AttDims {
    /// Window frames (M * B).
    pub frames: usize,
    /// Batch.
    pub batch: usize,
    /// Channels.
    pub c: usize,
    /// Pixels per plane.
    pub hw: usize,
}

fn att_params(d: AttDims) -> AttP {
    AttP {
        frames: d.frames as u32,
        batch: d.batch as u32,
        c: d.c as u32,
        hw: d.hw as u32,
        ..AttP::default()
    }
}

/// Channel gate `Mc` from the per-channel means of `j` in `scratch`: the W_l half at
/// `ml_off` (`[M*B, C]`), the W_g half at `mg_off` (`[B, C]`, shared by the slots).
pub fn att_chan_gate(
    g: &mut Graph,
    d: AttDims,
    scratch: TensorId,
    (ml_off, mg_off): (u32, u32),
    mc_off: u32,
    wc: &ConvW,
) {
    let p = AttP {
        s_off: ml_off,
        mg_off,
        mc_off,
        wc_off: wc.off,
        bc_off: wc.bias.unwrap_or(0),
        ..att_params(d)
    };
    let bind = [("dst", Res::T(scratch)), ("wts", Res::Weights)];
    let flops = (2 * d.frames * 2 * d.c * d.c) as u64;
    let form = choose(&Op::AttChanGate, &g.tuning);
    g.push(form.dispatch(&p, &bind, [d.frames as u32, 1, 1], Vec::new(), flops));
}

/// `ctx = sum over slots of l * sigmoid(Mc * Ms)` into `scratch` at `ctx_off`.
pub fn att_combine(
    g: &mut Graph,
    d: AttDims,
    window: Slice,
    scratch: TensorId,
    ms_off: u32,
    mc_off: u32,
    ctx_off: u32,
) {
    let p = AttP {
        l_off: window.off,
        s_off: ms_off,
        mc_off,
        o_off: ctx_off,
        ..att_params(d)
    };
    let bind = [("win", Res::T(window.t)), ("dst", Res::T(scratch))];
    // 4 pixels x 4 channels an invocation, 64 invocations a workgroup.
    let groups = [
        d.hw.div_ceil(256) as u32,
        d.c.div_ceil(4) as u32,
        d.batch as u32,
    ];
    let flops = (4 * d.frames * d.c * d.hw) as u64;
    let form = choose(&Op::AttCombine, &g.tuning);
    g.push(form.dispatch(&p, &bind, groups, Vec::new(), flops));
}
