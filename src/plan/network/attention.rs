//! The attention block of one level (spec: "Attention"): scratch layout and dispatches.

use super::{at, src, whole};
use crate::model::params::AttentionW;
use crate::plan::graph::{Graph, Slice, TensorId};
use crate::plan::ops::{self, Act, AttDims, ConvGeom};

/// Scratch tensors of one attention block: `j` (`[M*B, 2C, hw]`), the two spatial-gate
/// planes, and one tensor holding the channel means, Mc, Ms and the context, which the
/// kernels address by offset.
pub struct AttScratch {
    /// `relu(concat(W_l l, W_g g))`.
    pub j: TensorId,
    /// First spatial-gate plane set.
    pub s1: TensorId,
    /// Second spatial-gate plane set.
    pub s2: TensorId,
    /// Means, Mc, Ms, context.
    pub scratch: TensorId,
    /// Offset of the per-channel means of `j`.
    pub means_off: usize,
    /// Offset of Mc `[M*B, C]`.
    pub mc_off: usize,
    /// Offset of Ms `[M*B, hw]`.
    pub ms_off: usize,
    /// Offset of the context `[B, C, hw]`.
    pub ctx_off: usize,
    dims: AttDims,
}

impl AttScratch {
    /// Allocates the scratch for a window of `m` slots of `b` frames of `c x hw`.
    pub fn new(g: &mut Graph, m: usize, b: usize, c: usize, hw: usize, name: &str) -> Self {
        let mb = m * b;
        let r = 2 * c / 8;
        let align = |x: usize| x.div_ceil(4) * 4;
        let means_off = 0;
        let mc_off = align(means_off + mb * 2 * c);
        let ms_off = align(mc_off + mb * c);
        let ctx_off = align(ms_off + mb * hw);
        Self {
            j: g.tensor(mb * 2 * c * hw, format!("{name}.j")),
            s1: g.tensor(mb * r * hw, format!("{name}.s1")),
            s2: g.tensor(mb * r * hw, format!("{name}.s2")),
            scratch: g.tensor(ctx_off + b * c * hw, format!("{name}.scratch")),
            means_off,
            mc_off,
            ms_off,
            ctx_off,
            dims: AttDims {
                frames: mb,
                batch: b,
                c,
                hw,
            },
        }
    }
}

/// The attention block (spec "The attention block"): `context = sum over slots of
/// l * sigmoid(Mc * Ms)` for the window `[M*B, C, h, w]` and the query at `g_off`
/// (B frames) in the same tensor; the context lands in `scr.scratch` at `scr.ctx_off`.
pub fn attention(
    g: &mut Graph,
    att: &AttentionW,
    scr: &AttScratch,
    window: Slice,
    g_off: usize,
    h: usize,
    w: usize,
) {
    project(g, att, scr, window, g_off, h, w);
    channel_gate(g, att, scr);
    spatial_gate(g, att, scr, h, w);
    let d = scr.dims;
    ops::att_combine(
        g,
        d,
        window,
        scr.scratch,
        scr.ms_off as u32,
        scr.mc_off as u32,
        scr.ctx_off as u32,
    );
}

/// The attention's `j = relu(concat(W_l l, W_g g))` into `scr.j`, for every window slot
/// `l` and the query `g` at `g_off`.
fn project(
    g: &mut Graph,
    att: &AttentionW,
    scr: &AttScratch,
    window: Slice,
    g_off: usize,
    h: usize,
    w: usize,
) {
    let d = scr.dims;
    let (c, hw, mb) = (d.c, d.hw, d.frames);
    // j = relu(concat(W_l l, W_g g)) as 1x1 convs into the two channel halves, so they
    // run on the tiled conv kernels (the dedicated att_proj kernel read its weights
    // from storage: 1.9 GFLOP/s on lavapipe, 1.5 s of a KITTI forward). W_g g is the
    // same for every window slot: one conv per batch element b over the M slots
    // (frames s*B + b), reading g's frame b with frame stride 0.
    let j_fs = (2 * c * hw) as u32;
    ops::conv(
        g,
        src(window, c),
        None,
        Slice {
            t: scr.j,
            off: 0,
            fs: j_fs,
        },
        &att.w_l,
        ConvGeom::same2d(mb, h, w, 0, false),
        Act::Relu,
    );
    let nb = d.batch;
    for b in 0..nb {
        let gs = Slice {
            t: window.t,
            off: (g_off + b * c * hw) as u32,
            fs: 0,
        };
        ops::conv(
            g,
            src(gs, c),
            None,
            Slice {
                t: scr.j,
                off: ((b * 2 * c + c) * hw) as u32,
                fs: j_fs * nb as u32,
            },
            &att.w_g,
            ConvGeom::same2d(mb / nb, h, w, 0, false),
            Act::Relu,
        );
    }
}

/// The attention's channel gate `Mc` `[M*B, C]`: the plane means of `j`, then the
/// Conv1d, channel-axis normalisation and ReLU (one kernel), into `scr.mc_off`.
fn channel_gate(g: &mut Graph, att: &AttentionW, scr: &AttScratch) {
    let d = scr.dims;
    let (c, hw, mb) = (d.c, d.hw, d.frames);
    ops::plane_mean(
        g,
        whole(scr.j, 2 * c * hw),
        at(scr.scratch, scr.means_off, 0),
        mb * 2 * c,
        hw,
    );
    ops::att_chan_gate(
        g,
        d,
        scr.scratch,
        scr.means_off as u32,
        scr.mc_off as u32,
        &att.gate_c,
    );
}

/// The attention's spatial gate `Ms` `[M*B, hw]`: 1x1 reduce, InstanceNorm + ReLU,
/// the dilation-4 3x3 conv, InstanceNorm + ReLU, 1x1 to one plane at `scr.ms_off`.
fn spatial_gate(g: &mut Graph, att: &AttentionW, scr: &AttScratch, h: usize, w: usize) {
    let d = scr.dims;
    let (c, hw, mb) = (d.c, d.hw, d.frames);
    let r = 2 * c / 8;
    let one = |t: TensorId, ch: usize| src(whole(t, ch * hw), ch);
    ops::conv(
        g,
        one(scr.j, 2 * c),
        None,
        whole(scr.s1, r * hw),
        &att.s_reduce,
        ConvGeom::same2d(mb, h, w, 0, false),
        Act::None,
    );
    ops::instance_norm(g, whole(scr.s1, 0), mb * r, hw, true);
    let dil = ConvGeom {
        frames: mb,
        input: (1, h, w),
        stride: (1, 1, 1),
        pad: (0, 4, 4),
        dil: (4, 4),
        circular: false,
    };
    ops::conv(
        g,
        one(scr.s1, r),
        None,
        whole(scr.s2, r * hw),
        &att.s_dil,
        dil,
        Act::None,
    );
    ops::instance_norm(g, whole(scr.s2, 0), mb * r, hw, true);
    ops::conv(
        g,
        one(scr.s2, r),
        None,
        at(scr.scratch, scr.ms_off, hw),
        &att.s_final,
        ConvGeom::same2d(mb, h, w, 0, false),
        Act::None,
    );
}
