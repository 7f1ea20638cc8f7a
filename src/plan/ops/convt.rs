//! The transposed conv, kernel `(kt, 2, 4)` = stride `(1, 2, 4)`: `convt_gemm` (the GPU
//! form: implicit GEMM over rows (frame, output time, input pixel) x columns (output
//! channel, spatial tap), one dispatch), `convt` (storage weights), `convt_tiled4`
//! (uniform windows, 4 pixels per invocation, one tap per workgroup row) and
//! `convt_sg4` (the same windows, 4 pixels x all 8 taps per invocation, weights shared
//! over a subgroup).

use super::conv::GemmTile;
use super::Act;
use crate::model::pack::ConvW;
use crate::plan::graph::{Graph, Res, Slice};
use crate::plan::kernels::{choose, uniform_struct, workgroup_for, KernelForm, Op};

uniform_struct! {
    /// `struct ConvTranspose` of shaders/convt.wgsl.
    ConvTransposeP = "ConvTranspose" {
        frames: u32, cin: u32, cout: u32, tin: u32,
        hin: u32, win: u32, tout: u32, kt: u32,
        in_off: u32, in_fs: u32, o_off: u32, o_fs: u32,
        w_off: u32, bias_off: u32, act: u32, co0: u32,
    }
}

/// Transposed conv, kernel `(kt, 2, 4)` = stride `(1, 2, 4)`, bias and activation fused.
/// Input extent `(T, H, W)` -> output `(T + kt - 1, 2H, 4W)`.
pub fn convt(
    g: &mut Graph,
    src: Slice,
    dst: Slice,
    w: &ConvW,
    frames: usize,
    input: (usize, usize, usize),
    act: Act,
) {
    let (t, h, ww) = input;
    let tout = t + w.kt - 1;
    let p = ConvTransposeP {
        frames: frames as u32,
        cin: w.cin as u32,
        cout: w.cout as u32,
        tin: t as u32,
        hin: h as u32,
        win: ww as u32,
        tout: tout as u32,
        kt: w.kt as u32,
        in_off: src.off,
        in_fs: src.fs,
        o_off: dst.off,
        o_fs: dst.fs,
        w_off: w.off,
        bias_off: w.bias.unwrap_or(0),
        act: act as u32,
        co0: 0,
    };
    let npix = tout * h * 2 * ww * 4;
    let flops_per_co = 2 * (frames * h * 2 * ww * 4 * tout * w.cin * w.kt.min(t)) as u64;
    let io = [("src", Res::T(src.t)), ("dst", Res::T(dst.t))];
    match (choose(&Op::ConvTranspose { w }, &g.tuning), w.tiled) {
        (KernelForm::ConvtGemm, _) => {
            let (m, n) = (frames * tout * h * ww, w.cout * 8);
            let t = GemmTile::for_convt(w.cout);
            let bind = [("src_a", io[0].1), ("dst", io[1].1), ("wts", Res::Weights)];
            let flops = flops_per_co * w.cout as u64;
            let form = KernelForm::ConvtGemm;
            g.push(form.dispatch(&p, &bind, t.groups(m, n), t.constants(), flops));
        }
        (form @ (KernelForm::ConvtTiled4 | KernelForm::ConvtSg4), Some(tc)) => {
            // convt_tiled4: workgroup row y = the spatial tap (8 of them), 64 lanes of
            // 4 (output time, input pixel) pairs; convt_sg4: row y = the vec4 of the
            // block's output channels (NB of them), each invocation 4 pairs x 8 taps.
            let pairs = tout * h * ww;
            let (groups, mut constants) = if form == KernelForm::ConvtSg4 {
                let wg = workgroup_for(pairs);
                let groups = [pairs.div_ceil(4 * wg) as u32, tc.nb, frames as u32];
                (groups, vec![("WG", wg as u64)])
            } else {
                ([pairs.div_ceil(256) as u32, 8, frames as u32], Vec::new())
            };
            constants.push(("NB", tc.nb as u64));
            for k in 0..tc.blocks {
                let mut q = p;
                q.co0 = k * tc.nb * 4;
                let n = (w.cout - (k * tc.nb * 4) as usize).min(4 * tc.nb as usize);
                let bind = [
                    io[0],
                    io[1],
                    ("wb", Res::WeightsUniform(tc.off + k * tc.stride)),
                ];
                let flops = flops_per_co * n as u64;
                g.push(form.dispatch(&q, &bind, groups, constants.clone(), flops));
            }
        }
        _ => {
            let groups = [
                npix.div_ceil(64) as u32,
                w.cout.div_ceil(4) as u32,
                frames as u32,
            ];
            let bind = [io[0], io[1], ("wts", Res::Weights)];
            let flops = flops_per_co * w.cout as u64;
            g.push(KernelForm::Convt.dispatch(&p, &bind, groups, Vec::new(), flops));
        }
    }
}
