//! Per-plane reductions (shaders/norm.wgsl): instance norms and plane means, one
//! workgroup per plane (a 256-wide tree) or, on CPU adapters for small planes, one
//! invocation per plane (the `*_seq` entries: no barriers).

use super::split_groups;
use crate::plan::graph::{Graph, Res, Slice};
use crate::plan::kernels::{choose, uniform_struct, KernelForm, Op};

uniform_struct! {
    /// `struct Stat` of shaders/norm.wgsl.
    StatP = "Stat" {
        planes: u32, hw: u32, src_off: u32, dst_off: u32,
        relu: u32, _p0: u32, _p1: u32, _p2: u32,
    }
}

/// Workgroups for `planes` planes: one per plane, or 64 planes each for the `*_seq`
/// entries.
fn groups(form: KernelForm, planes: usize) -> [u32; 3] {
    match form {
        KernelForm::InstanceNormSeq | KernelForm::PlaneMeanSeq => {
            split_groups(planes.div_ceil(64), 1)
        }
        _ => split_groups(planes, 1),
    }
}

/// InstanceNorm (+ReLU) in place on `planes` planes of `hw` values starting at `s.off`.
pub fn instance_norm(g: &mut Graph, s: Slice, planes: usize, hw: usize, relu: bool) {
    let p = StatP {
        planes: planes as u32,
        hw: hw as u32,
        src_off: s.off,
        relu: relu as u32,
        ..StatP::default()
    };
    let form = choose(&Op::InstanceNorm { hw }, &g.tuning);
    let bind = [("buf", Res::T(s.t))];
    let flops = (5 * planes * hw) as u64;
    g.push(form.dispatch(&p, &bind, groups(form, planes), Vec::new(), flops));
}

/// Mean of each of `planes` planes of `src` into `dst` (one value per plane).
pub fn plane_mean(g: &mut Graph, src: Slice, dst: Slice, planes: usize, hw: usize) {
    let p = StatP {
        planes: planes as u32,
        hw: hw as u32,
        src_off: src.off,
        dst_off: dst.off,
        ..StatP::default()
    };
    let form = choose(&Op::PlaneMean { hw }, &g.tuning);
    let bind = [("buf", Res::T(src.t)), ("dst", Res::T(dst.t))];
    let flops = (planes * hw) as u64;
    g.push(form.dispatch(&p, &bind, groups(form, planes), Vec::new(), flops));
}
