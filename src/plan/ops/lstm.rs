//! One Conv-LSTM cell step and its forms: `lstm_cell` (storage weights, no packing),
//! `lstm_tiled` / `lstm_tiled4` (one dispatch per hidden-channel block, weights in a
//! uniform window; `lstm_tiled_small` for small images: every block in one dispatch,
//! weights from storage), `lstm_sg_w{1,2,4,8}` (subgroup row kernels, several blocks' windows per
//! dispatch), `lstm_gemm` (the GPU form: one implicit GEMM per step for every hidden
//! channel, weights from storage in either packing).

use super::{vec4_aligned, vec4_name};
use crate::model::pack::{lstm_block_stride, LstmW};
use crate::plan::graph::{Graph, OpDesc, Res, Slice, TensorId, TexInfo};
use crate::plan::kernels::{choose, lstm_texture, uniform_struct, workgroup_for, KernelForm, Op};

uniform_struct! {
    /// `struct Lstm` of shaders/lstm_common.wgsl (every LSTM kernel).
    LstmP = "Lstm" {
        frames: u32, hid: u32, h: u32, w: u32,
        a_ch: u32, a_off: u32, a_fs: u32, b_ch: u32,
        b_off: u32, b_fs: u32, h_off: u32, h_fs: u32,
        has_h: u32, c_off: u32, c_fs: u32, has_c: u32,
        o_off: u32, o_fs: u32, o2_off: u32, o2_fs: u32,
        has_o2: u32, w_off: u32, bias_off: u32, ch0: u32,
        blk_off: u32, blk_stride: u32, nblk: u32, w_hb: u32,
        has_pre: u32, pre_off: u32, pre_fs: u32, _pad: u32,
    }
}

/// The slices one Conv-LSTM cell step reads and writes.
#[derive(Clone, Copy, Debug)]
pub struct LstmIo {
    /// First input part (`a_ch` channels; ReLU6 on read).
    pub a: Slice,
    /// Channels of `a`.
    pub a_ch: usize,
    /// Optional second input part (ReLU6 on read).
    pub b: Option<(Slice, usize)>,
    /// Previous hidden state (`None`: zeros, the first encoder step).
    pub h: Option<Slice>,
    /// Cell state, updated in place.
    pub c: Slice,
    /// Whether `c` holds a previous state (else it is taken as zeros and overwritten).
    pub has_c: bool,
    /// New hidden state.
    pub out: Slice,
    /// Optional second copy of the new hidden state.
    pub out2: Option<Slice>,
}

fn params(io: &LstmIo, w: &LstmW, frames: usize, hid: usize, h: usize, ww: usize) -> LstmP {
    let (b, b_ch) = io.b.unwrap_or((io.a, 0));
    let hs = io.h.unwrap_or(io.a);
    let o2 = io.out2.unwrap_or(io.out);
    LstmP {
        frames: frames as u32,
        hid: hid as u32,
        h: h as u32,
        w: ww as u32,
        a_ch: io.a_ch as u32,
        a_off: io.a.off,
        a_fs: io.a.fs,
        b_ch: b_ch as u32,
        b_off: b.off,
        b_fs: b.fs,
        h_off: hs.off,
        h_fs: hs.fs,
        has_h: io.h.is_some() as u32,
        c_off: io.c.off,
        c_fs: io.c.fs,
        has_c: io.has_c as u32,
        o_off: io.out.off,
        o_fs: io.out.fs,
        o2_off: o2.off,
        o2_fs: o2.fs,
        has_o2: io.out2.is_some() as u32,
        w_off: w.conv.off,
        bias_off: w.conv.bias.unwrap_or(0),
        ..LstmP::default()
    }
}

/// One Conv-LSTM cell step over `frames` frames of `hid` channels at `h x w`, in the
/// form [`choose`] picks for the packing of `w` and the graph's tuning.
pub fn lstm(g: &mut Graph, io: LstmIo, w: &LstmW, frames: usize, hid: usize, h: usize, ww: usize) {
    let p = params(&io, w, frames, hid, h, ww);
    // The step's input channels by part: a, b, and h where there is one.
    let parts = [
        io.a_ch,
        p.b_ch as usize,
        if io.h.is_some() { hid } else { 0 },
    ];
    let cin: usize = parts.iter().sum();
    let bind = io_bindings(&io);
    // Floating-point operations per hidden channel.
    let per_ch = 2 * (frames * 4 * h * ww * cin * 9) as u64;
    let pixels = h * ww * frames;
    let texture = lstm_texture(parts, h, ww, frames);
    let form = choose(
        &Op::Lstm {
            w,
            pixels,
            width: ww,
            texture,
        },
        &g.tuning,
    );
    if form == KernelForm::LstmGemm {
        let mut bind = bind;
        // No pre-gates: `pre` is bound to the cell (unread).
        bind.push(("pre", Res::T(io.c.t)));
        g.push(gemm(KernelForm::LstmGemm, p, w, bind, per_ch * hid as u64));
        return;
    }
    if let (KernelForm::LstmWino2, Some((hb, blocks))) = (form, &w.wino) {
        wino(g, p, bind, *hb, blocks, per_ch);
        return;
    }
    let Some((hb, blocks)) = w.tiled.as_ref().filter(|_| form != KernelForm::LstmCell) else {
        let mut bind = bind;
        bind.push(("wts", Res::Weights));
        let groups = [(h * ww).div_ceil(64) as u32, hid as u32, frames as u32];
        let flops = per_ch * hid as u64;
        g.push(KernelForm::LstmCell.dispatch(&p, &bind, groups, Vec::new(), flops));
        return;
    };
    let hb = *hb;
    if form == KernelForm::LstmTiledSmall {
        // Few pixels: one dispatch for every block (lanes span block x pixel), weights
        // from storage; blk_off / blk_stride in vec4s.
        let q = LstmP {
            blk_off: blocks[0] / 4,
            blk_stride: lstm_block_stride(blocks).unwrap_or(0) / 4,
            nblk: blocks.len() as u32,
            ..p
        };
        let mut bind = bind;
        bind.push(("wb", Res::WeightsUniform(blocks[0])));
        bind.push(("wbs", Res::Weights));
        let groups = [
            (h * ww * blocks.len()).div_ceil(64) as u32,
            1,
            frames as u32,
        ];
        let constants = vec![("HB", hb as u64), ("STORAGE", 1)];
        g.push(form.dispatch(&q, &bind, groups, constants, per_ch * hid as u64));
        return;
    }
    let bind = if form.subgroup() {
        sg_input(g, &p, bind, texture)
    } else {
        bind
    };
    windows(g, form, p, bind, hb, blocks, per_ch);
}

/// The subgroup forms' input: an `lstm_pack` dispatch writing the step's input channels
/// into `texture` (one invocation per texel); returns the cell's bindings, the texture
/// in place of the three inputs.
fn sg_input(
    g: &mut Graph,
    p: &LstmP,
    io: Vec<(&'static str, Res)>,
    texture: TexInfo,
) -> Vec<(&'static str, Res)> {
    let tex = Res::Tex(g.texture(texture));
    let (inputs, mut cell): (Vec<_>, Vec<_>) =
        io.into_iter().partition(|(n, _)| n.starts_with("src_"));
    let aligned = vec4_aligned(&[p.h * p.w, p.a_off, p.a_fs, p.b_off, p.b_fs, p.h_off, p.h_fs]);
    let form = choose(&Op::LstmPack { aligned }, &g.tuning);
    let layers = texture.height / p.h.max(1);
    let (mut pack, groups) = if form == KernelForm::LstmPack4 {
        // The same tensors read as vec4s; one invocation per 4 texels of a group.
        let v4 = inputs.into_iter().map(|(n, r)| (vec4_name(n), r)).collect();
        (v4, [(p.h * p.w).div_ceil(256), 1, layers])
    } else {
        (inputs, [p.w.div_ceil(64), p.h, layers])
    };
    pack.push(("xt_out", tex));
    g.push(form.dispatch(p, &pack, groups, Vec::new(), 0));
    cell.push(("xt", tex));
    cell
}

/// The GPU form's workgroup, `(WM, WN)` invocations: WN hidden channels (4, 8 or 16:
/// the fewest multiple of 4 that holds `hid`, at most 16), WM groups of 4 pixels (a
/// power of two up to 256 / WN and 32, the ta tile's 128 pixels, no more than the
/// step's `m` pixels need). So KITTI level 2 (8x32 at batch 1, hid 128) runs 16 x 16
/// tiles of 64 pixels x 16 channels without an idle lane, and a 1x1 image of 2 frames
/// one invocation row of 4 pixel slots.
pub fn gemm_tile(m: usize, hid: usize) -> (u32, u32) {
    let wn = hid.next_multiple_of(4).clamp(4, 16).next_power_of_two();
    let wm = m.div_ceil(4).next_power_of_two().min(256 / wn).min(32);
    (wm as u32, wn as u32)
}

/// The six slices of a cell step by WGSL name (absent ones bound to a present tensor,
/// unread).
fn io_bindings(io: &LstmIo) -> Vec<(&'static str, Res)> {
    let t = |s: Slice| Res::T(s.t);
    vec![
        ("src_a", t(io.a)),
        ("src_b", t(io.b.map_or(io.a, |b| b.0))),
        ("src_h", t(io.h.unwrap_or(io.a))),
        ("cell", t(io.c)),
        ("out_h", t(io.out)),
        ("out_h2", t(io.out2.unwrap_or(io.out))),
    ]
}

/// The pre-gates `[frames, 4 hid, h, w]` (bias included) of the input half of a
/// Conv-LSTM layer, `conv3x3(relu6(x))` for all `frames` frames of `x` (`x_ch`
/// channels) in one GEMM (`lstm_gemm_pre`): the hoisted part of an encoder layer, whose
/// steps then run [`lstm_hoisted`]. Only for the GPU form (see
/// [`crate::plan::kernels::hoist_lstm_input`]).
#[allow(clippy::too_many_arguments)]
pub fn lstm_input(
    g: &mut Graph,
    x: Slice,
    x_ch: usize,
    w: &LstmW,
    frames: usize,
    hid: usize,
    (h, ww): (usize, usize),
    name: &str,
) -> TensorId {
    let hw = h * ww;
    let pre = g.tensor(frames * 4 * hid * hw, name);
    let p = LstmP {
        frames: frames as u32,
        hid: hid as u32,
        h: h as u32,
        w: ww as u32,
        a_ch: x_ch as u32,
        a_off: x.off,
        a_fs: x.fs,
        b_off: x.off,
        b_fs: x.fs,
        h_off: x.off,
        h_fs: x.fs,
        w_off: w.conv.off,
        bias_off: w.conv.bias.unwrap_or(0),
        pre_fs: (4 * hid * hw) as u32,
        ..LstmP::default()
    };
    let bind = vec![
        ("src_a", Res::T(x.t)),
        ("src_b", Res::T(x.t)),
        ("src_h", Res::T(x.t)),
        ("pre", Res::T(pre)),
    ];
    let flops = 2 * (frames * 4 * hid * hw * x_ch * 9) as u64;
    g.push(gemm(KernelForm::LstmGemmPre, p, w, bind, flops));
    pre
}

/// A cell step whose input half was hoisted ([`lstm_input`]): `pre` is this step's
/// slice of the pre-gates (frame `f` at `pre.off + f * pre.fs`), which take the place of
/// `io.a`'s part of the conv (and of the bias); only the hidden-to-hidden half runs.
/// `io.a` / `io.a_ch` still name the input (its channel count places h's weights).
#[allow(clippy::too_many_arguments)]
pub fn lstm_hoisted(
    g: &mut Graph,
    io: LstmIo,
    pre: Slice,
    w: &LstmW,
    frames: usize,
    hid: usize,
    h: usize,
    ww: usize,
) {
    let p = LstmP {
        has_pre: 1,
        pre_off: pre.off,
        pre_fs: pre.fs,
        ..params(&io, w, frames, hid, h, ww)
    };
    let mut bind = io_bindings(&io);
    bind.push(("pre", Res::T(pre.t)));
    let cin = if io.h.is_some() { hid } else { 0 };
    let flops = 2 * (frames * 4 * hid * h * ww * cin * 9) as u64;
    g.push(gemm(KernelForm::LstmGemm, p, w, bind, flops));
}

/// Workgroups per dispatch dimension (`wgpu::Limits::default()`).
const MAX_GROUPS: usize = 65535;

/// A GPU-form dispatch (`lstm_gemm` or `lstm_gemm_pre`): one dispatch, tiles of 4 WM
/// pixels x WN channels, the weight fields for `w`'s packing.
fn gemm(
    form: KernelForm,
    p: LstmP,
    w: &LstmW,
    mut bind: Vec<(&'static str, Res)>,
    flops: u64,
) -> OpDesc {
    let (hid, m) = (p.hid as usize, (p.frames * p.h * p.w) as usize);
    let q = match &w.tiled {
        // blk_off / blk_stride in vec4s (choose() sent only evenly spaced blocks here).
        Some((hb, blocks)) => LstmP {
            w_hb: *hb as u32,
            blk_off: blocks[0] / 4,
            blk_stride: lstm_block_stride(blocks).unwrap_or(0) / 4,
            nblk: blocks.len() as u32,
            ..p
        },
        None => p,
    };
    bind.push(("wts", Res::Weights));
    let (wm, wn) = gemm_tile(m, hid);
    // Pixel tiles along x, in z rows where there are more than a dimension's 65535.
    let tiles = m.div_ceil(4 * wm as usize);
    let gx = tiles.min(MAX_GROUPS);
    let groups = [
        gx as u32,
        hid.div_ceil(wn as usize) as u32,
        tiles.div_ceil(gx.max(1)) as u32,
    ];
    let constants = vec![("WM", wm as u64), ("WN", wn as u64)];
    form.dispatch(&q, &bind, groups, constants, flops)
}

/// The windowed forms: `form.windows()` blocks per dispatch (a partial last group
/// repeats the last block and stores nothing of it).
fn windows(
    g: &mut Graph,
    form: KernelForm,
    p: LstmP,
    io: Vec<(&'static str, Res)>,
    hb: usize,
    blocks: &[u32],
    per_ch: u64,
) {
    let (hw, hid) = ((p.h * p.w) as usize, p.hid as usize);
    let px = form.pixels();
    // workgroup_for counts 4-pixel invocations: the 8-pixel cells' are half as many.
    let wg = if px >= 4 {
        workgroup_for(hw * 4 / px)
    } else {
        64
    };
    let per = form.windows();
    let constants = match form {
        _ if form.subgroup() => vec![("HB", hb as u64), ("WG", wg as u64)],
        KernelForm::LstmTiled4 => vec![("HB", hb as u64), ("STORAGE", 0), ("WG", wg as u64)],
        _ => vec![("HB", hb as u64), ("STORAGE", 0)],
    };
    let groups = [hw.div_ceil(wg * px) as u32, 1, p.frames];
    const MORE: [&str; 7] = ["wb1", "wb2", "wb3", "wb4", "wb5", "wb6", "wb7"];
    for k in 0..blocks.len().div_ceil(per) {
        let win = |j: usize| Res::WeightsUniform(blocks[(per * k + j).min(blocks.len() - 1)]);
        let q = LstmP {
            ch0: (per * k * hb) as u32,
            ..p
        };
        let mut bind = io.clone();
        bind.push(("wb", win(0)));
        if form.subgroup() {
            // Every subgroup entry's layout has all 8 windows: window 0 again where an
            // entry reads fewer.
            for (j, name) in MORE.into_iter().enumerate() {
                bind.push((name, win(if j + 1 < per { j + 1 } else { 0 })));
            }
        } else {
            bind.push(("wbs", Res::Weights));
        }
        let n = (per * hb).min(hid - per * k * hb);
        g.push(form.dispatch(&q, &bind, groups, constants.clone(), per_ch * n as u64));
    }
}

/// The Winograd form (`lstm_wino2`): one dispatch per block of `hb` channels, one
/// invocation per two 2x2 output tiles side by side.
fn wino(
    g: &mut Graph,
    p: LstmP,
    io: Vec<(&'static str, Res)>,
    hb: usize,
    blocks: &[u32],
    per_ch: u64,
) {
    let form = KernelForm::LstmWino2;
    let (h, w, hid) = (p.h as usize, p.w as usize, p.hid as usize);
    let inv = h.div_ceil(2) * w.div_ceil(4);
    let wg = workgroup_for(inv * 4);
    let groups = [inv.div_ceil(wg) as u32, 1, p.frames];
    let constants = vec![("HB", hb as u64), ("WG", wg as u64)];
    for (k, &off) in blocks.iter().enumerate() {
        let q = LstmP {
            ch0: (k * hb) as u32,
            ..p
        };
        let mut bind = io.clone();
        bind.push(("wb", Res::WeightsUniform(off)));
        let n = hb.min(hid - k * hb);
        g.push(form.dispatch(&q, &bind, groups, constants.clone(), per_ch * n as u64));
    }
}

#[cfg(test)]
mod tests {
    use super::gemm_tile;

    #[test]
    fn gemm_tiles_fit_the_default_limits() {
        // KITTI b1 levels 0-2 (hid 32 / 64 / 128): 64 pixels x 16 channels, no idle lane.
        for (m, hid) in [(16384, 32), (2048, 64), (256, 128)] {
            assert_eq!(gemm_tile(m, hid), (16, 16));
        }
        // A 1x1 image of 2 frames, 5 hidden channels: one pixel group, 8 channels.
        assert_eq!(gemm_tile(2, 5), (1, 8));
        assert_eq!(gemm_tile(1 << 20, 3), (32, 4));
        for m in [1, 3, 4, 5, 63, 64, 65, 1000, 1 << 20] {
            for hid in 1..40 {
                let (wm, wn) = gemm_tile(m, hid);
                // <= 256 invocations, the ta tile's 32 pixel groups, WN a multiple of 4
                // (each invocation's A loads keep one pixel: kstep = WN / 4).
                assert!(wm * wn <= 256 && wm <= 32 && wn % 4 == 0 && wn <= 16);
                assert!(wn as usize >= hid.min(16));
            }
        }
    }
}
