//! The attention block of one level (spec: "Attention"): scratch layout and dispatches.

use super::{at, src, whole};
use crate::model::params::{AttentionW, ConvW};
use crate::plan::graph::{Graph, Slice, TensorId};
use crate::plan::ops::{self, Act, AttDims, ConvGeom};

/// Scratch tensors of one attention block: the two halves of
/// `j = relu(concat(W_l l, W_g g))` (`jl` for one window slot, `jg` per batch element:
/// the query's half is the same for every slot), the spatial gate's reduce of `jl` per
/// slot (`sl`), its two plane sets, and one tensor holding the channel means, Mc, Ms
/// and the context, which the kernels address by offset.
///
/// `sl` and the means of `jl` are a ring beside the window: a decoder step changes one
/// window slot (the query's), so step k >= 1 recomputes that slot's `W_l l`, its means
/// and `R_l relu(W_l l)` and keeps the other M - 1 ([`Fresh`]). Step 0 computes every
/// slot, so each forward starts over.
pub struct AttScratch {
    /// `relu(W_l l)` of the slot being computed, `[B, C, hw]`.
    pub jl: TensorId,
    /// `relu(W_g g)` per batch element, `[B, C, hw]`.
    pub jg: TensorId,
    /// `R_l jl` per window frame (the spatial gate's reduce, `jl`'s half), `[M*B, 2C/8,
    /// hw]`.
    pub sl: TensorId,
    /// First spatial-gate plane set.
    pub s1: TensorId,
    /// Second spatial-gate plane set.
    pub s2: TensorId,
    /// Means, Mc, Ms, context.
    pub scratch: TensorId,
    /// Offset of the plane means of `jl` (`[M*B, C]`).
    pub ml_off: usize,
    /// Offset of the plane means of `jg` (`[B, C]`).
    pub mg_off: usize,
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
        let ml_off = 0;
        let mg_off = align(ml_off + mb * c);
        let mc_off = align(mg_off + b * c);
        let ms_off = align(mc_off + mb * c);
        let ctx_off = align(ms_off + mb * hw);
        Self {
            jl: g.tensor(b * c * hw, format!("{name}.jl")),
            jg: g.tensor(b * c * hw, format!("{name}.jg")),
            sl: g.tensor(mb * r * hw, format!("{name}.sl")),
            s1: g.tensor(mb * r * hw, format!("{name}.s1")),
            s2: g.tensor(mb * r * hw, format!("{name}.s2")),
            scratch: g.tensor(ctx_off + b * c * hw, format!("{name}.scratch")),
            ml_off,
            mg_off,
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

/// Which window slots changed since the attention last ran in this forward.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fresh {
    /// All of them (decoder step 0: the window was just filled).
    All,
    /// One slot (a later step: the previous step wrote its output there).
    Slot(usize),
}

/// The attention block (spec "The attention block"): `context = sum over slots of
/// l * sigmoid(Mc * Ms)` for the window `[M*B, C, h, w]` and the query at `g_off`
/// (B frames) in the same tensor; the context lands in `scr.scratch` at `scr.ctx_off`.
/// Only the `fresh` slots' `W_l l` and its means are computed (the rest are kept from
/// the step before, bit for bit what recomputing them would give).
#[allow(clippy::too_many_arguments)]
pub fn attention(
    g: &mut Graph,
    att: &AttentionW,
    scr: &AttScratch,
    window: Slice,
    g_off: usize,
    fresh: Fresh,
    h: usize,
    w: usize,
) {
    project(g, att, scr, window, g_off, fresh, h, w);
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

/// The attention's `j = relu(concat(W_l l, W_g g))`: for each `fresh` window slot,
/// `relu(W_l l)` into `scr.jl`, its plane means (the channel gate's input) into
/// `scr.scratch` and the spatial gate's `R_l jl` into the slot's frames of `scr.sl`;
/// for the query at `g_off`, `relu(W_g g)` into `scr.jg`, its means, and `R_g jg + b`
/// into `scr.s2` (free until the spatial gate's dilated conv writes it).
#[allow(clippy::too_many_arguments)]
fn project(
    g: &mut Graph,
    att: &AttentionW,
    scr: &AttScratch,
    window: Slice,
    g_off: usize,
    fresh: Fresh,
    h: usize,
    w: usize,
) {
    let d = scr.dims;
    let (c, hw, b) = (d.c, d.hw, d.batch);
    let (chw, r) = (c * hw, 2 * c / 8);
    let m = d.frames / b;
    // 1x1 convs on the tiled conv kernels (the dedicated att_proj kernel read its
    // weights from storage: 1.9 GFLOP/s on lavapipe, 1.5 s of a KITTI forward). A slot's
    // B frames are contiguous (frame s * B + b), so a slot is one conv over B frames.
    let slots = match fresh {
        Fresh::All => 0..m,
        Fresh::Slot(s) => s..s + 1,
    };
    let one = ConvGeom::same2d(b, h, w, 0, false);
    for s in slots {
        let l = at(window.t, window.off as usize + s * b * chw, chw);
        let means = (scr.scratch, scr.ml_off + s * b * c);
        let reduced = at(scr.sl, s * b * r * hw, r * hw);
        half(
            g,
            (l, c, one),
            scr.jl,
            (&att.w_l, &att.s_split.l),
            means,
            reduced,
        );
    }
    let q = at(window.t, g_off, chw);
    let reduced = whole(scr.s2, r * hw);
    let means = (scr.scratch, scr.mg_off);
    half(
        g,
        (q, c, one),
        scr.jg,
        (&att.w_g, &att.s_split.g),
        means,
        reduced,
    );
}

/// One half of `j` for the `geom.frames` frames of `x` (`ch` channels): `relu(W x)`
/// into `j` (`jl` or `jg`), its plane means at `means` (a tensor and offset) and the
/// spatial gate's reduce of it, `R j` (`R_l`, or `R_g` with the reduce's bias), into
/// `reduced`.
fn half(
    g: &mut Graph,
    (x, ch, geom): (Slice, usize, ConvGeom),
    j: TensorId,
    (w, r): (&ConvW, &ConvW),
    (scratch, means): (TensorId, usize),
    reduced: Slice,
) {
    let hw = geom.input.1 * geom.input.2;
    ops::conv(g, src(x, ch), None, whole(j, ch * hw), w, geom, Act::Relu);
    ops::plane_mean(g, whole(j, hw), at(scratch, means, 0), geom.frames * ch, hw);
    ops::conv(
        g,
        src(whole(j, ch * hw), ch),
        None,
        reduced,
        r,
        geom,
        Act::None,
    );
}

/// The attention's channel gate `Mc` `[M*B, C]` from the plane means of `j` (the
/// Conv1d, channel-axis normalisation and ReLU, one kernel), into `scr.mc_off`.
fn channel_gate(g: &mut Graph, att: &AttentionW, scr: &AttScratch) {
    ops::att_chan_gate(
        g,
        scr.dims,
        scr.scratch,
        (scr.ml_off as u32, scr.mg_off as u32),
        scr.mc_off as u32,
        &att.gate_c,
    );
}

/// The attention's spatial gate `Ms` `[M*B, hw]`: 1x1 reduce, InstanceNorm + ReLU,
/// the dilation-4 3x3 conv, InstanceNorm + ReLU, 1x1 to one plane at `scr.ms_off`.
fn spatial_gate(g: &mut Graph, att: &AttentionW, scr: &AttScratch, h: usize, w: usize) {
    let d = scr.dims;
    let (c, hw, mb) = (d.c, d.hw, d.frames);
    let (r, b, m) = (2 * c / 8, d.batch, mb / d.batch);
    let one = |t: TensorId, ch: usize| src(whole(t, ch * hw), ch);
    // The 1x1 reduce of concat(jl, jg), R_l jl + (R_g jg + b), per batch element b: the
    // M frames s * B + b of sl with the query's half (in s2, see project) at frame b,
    // frame stride 0, summed by [I | I]. Per step this reads 2 (2C/8) channels a slot
    // where the reduce itself read 2C, and the reduce runs on one slot and one query
    // (KITTI level 0: C = 32, so 64 -> 16 channels a slot; bench --kernels, level 0's
    // conv1_sg4: see ARCHITECTURE.md).
    for k in 0..b {
        ops::conv(
            g,
            src(at(scr.sl, k * r * hw, b * r * hw), r),
            Some(src(at(scr.s2, k * r * hw, 0), r)),
            at(scr.s1, k * r * hw, b * r * hw),
            &att.s_split.sum,
            ConvGeom::same2d(m, h, w, 0, false),
            Act::None,
        );
    }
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
