//! `output_layer` fused with the range and mask heads (shaders/heads.wgsl).

use super::split_groups;
use crate::model::pack::ConvW;
use crate::plan::graph::{Graph, Res, Slice};
use crate::plan::kernels::{choose, uniform_struct, Op};

uniform_struct! {
    /// `struct Heads` of shaders/heads.wgsl.
    HeadsP = "Heads" {
        frames: u32, c: u32, hw: u32, w_off: u32,
        b_off: u32, min_range: f32, max_range: f32, s_off: u32,
        o_off: u32, _p0: u32, _p1: u32, _p2: u32,
    }
}

/// `output_layer` fused with the rv and mask heads: `frames` contiguous frames of `src`
/// from its offset into `rv` and `mask` from theirs (`rv.off` must equal `mask.off`).
#[allow(clippy::too_many_arguments)]
pub fn heads(
    g: &mut Graph,
    src: Slice,
    rv: Slice,
    mask: Slice,
    w: &ConvW,
    frames: usize,
    hw: usize,
    min_range: f32,
    max_range: f32,
) {
    let p = HeadsP {
        frames: frames as u32,
        c: w.cin as u32,
        hw: hw as u32,
        w_off: w.off,
        b_off: w.bias.unwrap_or(0),
        min_range,
        max_range,
        s_off: src.off,
        o_off: rv.off,
        ..HeadsP::default()
    };
    debug_assert_eq!(rv.off, mask.off, "heads: rv and mask share one offset");
    let bind = [
        ("src", Res::T(src.t)),
        ("rv", Res::T(rv.t)),
        ("mask", Res::T(mask.t)),
        ("wts", Res::Weights),
    ];
    // 8 pixels an invocation, 64 invocations a workgroup.
    let groups = split_groups(hw.div_ceil(512), frames);
    let flops = (2 * frames * 2 * w.cin * hw) as u64;
    let form = choose(&Op::Heads, &g.tuning);
    g.push(form.dispatch(&p, &bind, groups, Vec::new(), flops));
}
