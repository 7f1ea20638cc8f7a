//! The direct convolution (2D or 3D) and its forms: `conv` (storage weights, GPUs
//! without packing), `conv_tiled` / `conv_tiled4` (uniform weight windows, 1 or 4
//! pixels per invocation), `conv_sg4` / `conv1_sg4` / `conv1_sg8` (subgroup row kernels
//! on CPU adapters).

use super::{Act, Src};
use crate::model::pack::{ConvW, TiledConv};
use crate::plan::graph::{Graph, Res, Slice};
use crate::plan::kernels::{choose, uniform_struct, workgroup_for, KernelForm, Op};

uniform_struct! {
    /// `struct Conv` of shaders/conv_params.wgsl (every direct-conv kernel).
    ConvP = "Conv" {
        frames: u32, cout: u32, tin: u32, hin: u32,
        win: u32, tout: u32, hout: u32, wout: u32,
        kt: u32, kh: u32, kw: u32, st: u32,
        sh: u32, sw: u32, pt: u32, ph: u32,
        pw: u32, dh: u32, dw: u32, circular: u32,
        act: u32, a_ch: u32, a_off: u32, a_fs: u32,
        relu6_a: u32, b_ch: u32, b_off: u32, b_fs: u32,
        relu6_b: u32, o_off: u32, o_fs: u32, w_off: u32,
        bias_off: u32, has_bias: u32, co0: u32, _pad: u32,
    }
}

/// Geometry of a convolution: input extent, stride, padding, dilation.
#[derive(Clone, Copy, Debug)]
pub struct ConvGeom {
    /// Frames (batch of independent images / volumes).
    pub frames: usize,
    /// Input extent `(T, H, W)` (T = 1 for 2D).
    pub input: (usize, usize, usize),
    /// Stride `(st, sh, sw)`.
    pub stride: (usize, usize, usize),
    /// Padding `(pt, ph, pw)`.
    pub pad: (usize, usize, usize),
    /// Dilation `(dh, dw)`.
    pub dil: (usize, usize),
    /// Circular padding in W (zeros in T and H).
    pub circular: bool,
}

impl ConvGeom {
    /// A stride-1 2D conv with `pad` on both axes, no dilation.
    pub fn same2d(frames: usize, h: usize, w: usize, pad: usize, circular: bool) -> Self {
        Self {
            frames,
            input: (1, h, w),
            stride: (1, 1, 1),
            pad: (0, pad, pad),
            dil: (1, 1),
            circular,
        }
    }

    /// The down blocks' strided conv: kernel = stride (1, 2, 4) in (T, H, W), no padding.
    pub fn down(frames: usize, input: (usize, usize, usize)) -> Self {
        Self {
            frames,
            input,
            stride: (1, 2, 4),
            pad: (0, 0, 0),
            dil: (1, 1),
            circular: false,
        }
    }

    /// Output extent for a kernel `(kt, kh, kw)`.
    pub fn output(&self, w: &ConvW) -> (usize, usize, usize) {
        let (t, h, ww) = self.input;
        let o = |n: usize, k: usize, s: usize, p: usize, d: usize| {
            (n + 2 * p - d * (k - 1) - 1) / s + 1
        };
        (
            o(t, w.kt, self.stride.0, self.pad.0, 1),
            o(h, w.kh, self.stride.1, self.pad.1, self.dil.0),
            o(ww, w.kw, self.stride.2, self.pad.2, self.dil.1),
        )
    }
}

fn params(a: &Src, b: &Src, dst: Slice, w: &ConvW, geom: &ConvGeom, act: Act) -> ConvP {
    let (tout, hout, wout) = geom.output(w);
    ConvP {
        frames: geom.frames as u32,
        cout: w.cout as u32,
        tin: geom.input.0 as u32,
        hin: geom.input.1 as u32,
        win: geom.input.2 as u32,
        tout: tout as u32,
        hout: hout as u32,
        wout: wout as u32,
        kt: w.kt as u32,
        kh: w.kh as u32,
        kw: w.kw as u32,
        st: geom.stride.0 as u32,
        sh: geom.stride.1 as u32,
        sw: geom.stride.2 as u32,
        pt: geom.pad.0 as u32,
        ph: geom.pad.1 as u32,
        pw: geom.pad.2 as u32,
        dh: geom.dil.0 as u32,
        dw: geom.dil.1 as u32,
        circular: geom.circular as u32,
        act: act as u32,
        a_ch: a.ch as u32,
        a_off: a.s.off,
        a_fs: a.s.fs,
        relu6_a: a.relu6 as u32,
        b_ch: b.ch as u32,
        b_off: b.s.off,
        b_fs: b.s.fs,
        relu6_b: b.relu6 as u32,
        o_off: dst.off,
        o_fs: dst.fs,
        w_off: w.off,
        bias_off: w.bias.unwrap_or(0),
        has_bias: w.bias.is_some() as u32,
        co0: 0,
        _pad: 0,
    }
}

/// Direct convolution (2D or 3D) of up to two channel-concatenated sources into `dst`.
pub fn conv(
    g: &mut Graph,
    a: Src,
    b: Option<Src>,
    dst: Slice,
    w: &ConvW,
    geom: ConvGeom,
    act: Act,
) {
    let b = b.unwrap_or(Src {
        s: a.s,
        ch: 0,
        relu6: false,
    });
    debug_assert_eq!(a.ch + b.ch, w.cin);
    let p = params(&a, &b, dst, w, &geom, act);
    let npix = (p.tout * p.hout * p.wout) as usize;
    let macs = geom.frames * npix * w.macs_per_output();
    let io = [
        ("src_a", Res::T(a.s.t)),
        ("src_b", Res::T(b.s.t)),
        ("dst", Res::T(dst.t)),
    ];
    let form = choose(&Op::Conv { w, geom: &geom }, &g.tuning);
    match (form, w.tiled) {
        (KernelForm::Conv, _) | (_, None) => {
            let groups = [
                npix.div_ceil(64) as u32,
                w.cout.div_ceil(4) as u32,
                geom.frames as u32,
            ];
            let flops = 2 * (w.cout * macs) as u64;
            let bind = [io[0], io[1], io[2], ("wts", Res::Weights)];
            g.push(KernelForm::Conv.dispatch(&p, &bind, groups, Vec::new(), flops));
        }
        (form, Some(t)) => blocks(g, form, p, t, &io, npix, macs),
    }
}

/// The windowed forms: one dispatch per block of `4 * nb` output channels (two blocks
/// for `conv1_sg8`; a partial last pair repeats the last block and stores nothing of it).
fn blocks(
    g: &mut Graph,
    form: KernelForm,
    p: ConvP,
    t: TiledConv,
    io: &[(&'static str, Res); 3],
    npix: usize,
    macs: usize,
) {
    let nblk = t.blocks as usize;
    let nb = t.nb as usize;
    let per = form.windows();
    let win = |k: usize| Res::WeightsUniform(t.off + k.min(nblk - 1) as u32 * t.stride);
    let (wg, constants) = if form.subgroup() {
        let wg = workgroup_for(npix);
        (wg, vec![("HB", nb as u64), ("WG", wg as u64)])
    } else {
        (64, vec![("NB", nb as u64)])
    };
    let groups = [npix.div_ceil(wg * form.pixels()) as u32, 1, p.frames];
    let pair = form.desc().bindings.iter().any(|(n, _)| *n == "wb1");
    for k in (0..nblk).step_by(per) {
        let mut q = p;
        q.co0 = (k * nb * 4) as u32;
        let n = (p.cout as usize - k * nb * 4).min(per * 4 * nb);
        let mut bind = vec![io[0], io[1], io[2], ("wb", win(k))];
        if pair {
            bind.push(("wb1", win(k + 1)));
        }
        let flops = 2 * (n * macs) as u64;
        g.push(form.dispatch(&q, &bind, groups, constants.clone(), flops));
    }
}
