//! `output_layer` fused with the range and mask heads (shaders/heads.wgsl).

use super::split_groups;
use crate::model::pack::ConvW;
use crate::plan::graph::{Graph, Res, Slice};
use crate::plan::kernels::{choose, uniform_struct, Op};

uniform_struct! {
    /// `struct Heads` of shaders/heads.wgsl.
    HeadsP = "Heads" {
        frames: u32, c: u32, hw: u32, w_off: u32,
        b_off: u32, min_range: f32, max_range: f32, _pad: u32,
    }
}

/// `output_layer` fused with the rv and mask heads.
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
        _pad: 0,
    };
    let bind = [
        ("src", Res::T(src.t)),
        ("rv", Res::T(rv.t)),
        ("mask", Res::T(mask.t)),
        ("wts", Res::Weights),
    ];
    let groups = split_groups(hw.div_ceil(64), frames);
    let flops = (2 * frames * 2 * w.cin * hw) as u64;
    let form = choose(&Op::Heads, &g.tuning);
    g.push(form.dispatch(&p, &bind, groups, Vec::new(), flops));
}
