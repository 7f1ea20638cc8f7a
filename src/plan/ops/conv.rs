//! The direct convolution (2D or 3D) and its forms: `conv_gemm` / `conv_gemm_rows` (the
//! GPU forms, implicit GEMM, one dispatch per op, tile shape by [`GemmTile::for_cols`];
//! `_rows` stages a halo patch for 3x3 stride-1 2D convs), `conv` (storage
//! weights, no packing), `conv_tiled` / `conv_tiled4` (uniform weight windows, 1 or 4
//! pixels per invocation), `conv_sg4` / `conv_sg8` / `conv_down_sg4` / `conv1_sg4` /
//! `conv1_sg8` (subgroup row kernels on CPU adapters).

use super::{vec4_aligned, vec4_name, Act, Src};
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
    let aligned = vec4_aligned(&[p.a_off, p.a_fs, p.b_off, p.b_fs, p.win]);
    let form = choose(
        &Op::Conv {
            w,
            geom: &geom,
            aligned,
        },
        &g.tuning,
    );
    if matches!(form, KernelForm::ConvGemm | KernelForm::ConvGemmRows) {
        let bind = [io[0], io[1], io[2], ("wts", Res::Weights)];
        let flops = 2 * (w.cout * macs) as u64;
        let t = GemmTile::for_cols(w.cout);
        let (groups, mut constants) = if form == KernelForm::ConvGemmRows {
            // Tiles of wm / 8 output rows x 32 columns of one frame.
            let rows = (t.wm / 8) as usize;
            let (h, ww) = (p.hout as usize, p.wout as usize);
            let tiles = geom.frames * h.div_ceil(rows) * ww.div_ceil(32);
            (t.groups(tiles * t.bm(), w.cout), t.constants())
        } else {
            (t.groups(geom.frames * npix, w.cout), t.constants())
        };
        if form == KernelForm::ConvGemmRows {
            constants.retain(|(c, _)| *c != "BK");
        }
        g.push(form.dispatch(&p, &bind, groups, constants, flops));
        return;
    }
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

/// Output rows per `conv_sg4` / `conv_sg8` invocation for an output of `h` rows and
/// dilation `d` (its rows are `d` apart): 4 for conv_sg4 (each loaded input row then
/// feeds 3 output rows: 6 rows loaded per 4 instead of 3 per 1), 2 for conv_sg8 (its
/// 16 accumulators are 2 rows x 8 pixels), fewer where `rows x d` would pass the
/// image; 1 for the other forms.
///
/// conv_sg8 against conv_sg4 (`cargo bench --bench kernels -- conv sg4`, AVX-512
/// EPYC, interleaved, 3 runs each): 32->16 x5 at 64x2048 155 / 176 / 170 -> 150 / 143
/// / 147 ms, at 32x512 and 64->32 x5 at 32x512 the same within noise (60-72 ms both).
/// conv_sg4 with 2 rows measured no better than with 4 at 64x2048 (145-161 ms).
pub fn conv_rows(form: KernelForm, h: usize, d: usize) -> usize {
    match form {
        KernelForm::ConvSg4 => [4, 2, 1].into_iter().find(|&r| r * d <= h).unwrap_or(1),
        KernelForm::ConvSg8 => [2, 1].into_iter().find(|&r| r * d <= h).unwrap_or(1),
        _ => 1,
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
    // conv_sg4's invocations: 4 pixels of `rows` output rows each (conv_rows), `d`
    // apart; the rows come in blocks of `rows x d`, `d` invocation rows each.
    let d = p.dw as usize;
    let rows = conv_rows(form, p.hout as usize, d);
    let inv = match form {
        KernelForm::ConvSg4 | KernelForm::ConvSg8 => {
            (p.hout as usize).div_ceil(rows * d) * d * (p.wout as usize / form.pixels())
        }
        _ => npix.div_ceil(form.pixels()),
    };
    let (wg, mut constants) = if form.subgroup() {
        let wg = workgroup_for(inv * 4);
        (wg, vec![("HB", nb as u64), ("WG", wg as u64)])
    } else {
        (64, vec![("NB", nb as u64)])
    };
    if matches!(form, KernelForm::ConvSg4 | KernelForm::ConvSg8) {
        constants.push(("ROWS", rows as u64));
    }
    let groups = [inv.div_ceil(wg) as u32, 1, p.frames];
    let pair = form.desc().bindings.iter().any(|(n, _)| *n == "wb1");
    for k in (0..nblk).step_by(per) {
        let mut q = p;
        q.co0 = (k * nb * 4) as u32;
        let n = (p.cout as usize - k * nb * 4).min(per * 4 * nb);
        let mut bind = vec![io[0], io[1], io[2], ("wb", win(k))];
        if form == KernelForm::ConvDownSg4 {
            // The same sources, read as vec4s.
            for b in &mut bind[..2] {
                b.0 = vec4_name(b.0);
            }
        }
        if pair {
            bind.push(("wb1", win(k + 1)));
        }
        let flops = 2 * (n * macs) as u64;
        g.push(form.dispatch(&q, &bind, groups, constants.clone(), flops));
    }
}

/// The tile shape of one GEMM-form dispatch (`shaders/conv_gemm.wgsl`'s overrides):
/// `wm x wn` invocations, each a register tile of 4 rows (output pixels) x `tn`
/// columns (output channels), so a workgroup computes `4 wm x wn tn` outputs and stages
/// `bk` values of K per barrier pair. Every shape keeps `wn` a multiple of 4 (the A
/// loader's row stays fixed across K) and at most 2048 A values and 16 x 65 B values
/// staged (12.6 KiB of workgroup memory at f32, 8.6 KiB at f16).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GemmTile {
    /// Invocations along M (the tile has `4 * wm` rows).
    pub wm: u32,
    /// Invocations along N.
    pub wn: u32,
    /// Columns per invocation: 1, 2, 4 or 8.
    pub tn: u32,
    /// K values staged per chunk.
    pub bk: u32,
}

impl GemmTile {
    /// The tile for `n` GEMM columns (output channels; `cout x 8` for the transposed
    /// conv): the narrowest column tile that holds them, up to 64, so narrow convs (the
    /// 16-channel full-resolution convs, the attention's 8- and 1-channel ones) do not
    /// compute 4-16x padding columns, and the rows grow as the columns shrink so every
    /// tile has 256 invocations (1-4 channels take the 4-column tile).
    /// Arithmetic intensity of `conv_gemm` as staged (2 BM BN BK FLOPs per BM BK
    /// activations and BN BK f32 weights loaded): 21.3 / 12.8 / 7.5 / 3.9 / 1.9 FLOP
    /// per byte at f32 for 64 / 32 / 16 / 8 / 4 columns, 32 / 21.3 / 14.2 / 7.5 / 3.9
    /// at f16.
    pub fn for_cols(n: usize) -> Self {
        let (wm, wn, tn, bk) = match n {
            0..=4 => (64, 4, 1, 8),
            5..=8 => (64, 4, 2, 8),
            9..=16 => (64, 4, 4, 8),
            17..=32 => (32, 8, 4, 16),
            _ => (32, 8, 8, 16),
        };
        Self { wm, wn, tn, bk }
    }

    /// The transposed conv's tile (`convt_gemm`): 8 invocations along N, one per
    /// spatial tap (its lane layout writes whole output rows, see the shader), each
    /// holding up to 8 output channels; 32 x 4 rows.
    pub fn for_convt(cout: usize) -> Self {
        let tn = match cout {
            0..=1 => 1,
            2..=3 => 2,
            4..=7 => 4,
            _ => 8,
        };
        Self {
            wm: 32,
            wn: 8,
            tn,
            bk: 16,
        }
    }

    /// Rows (GEMM M) per workgroup.
    pub fn bm(&self) -> usize {
        4 * self.wm as usize
    }

    /// Columns (GEMM N) per workgroup.
    pub fn bn(&self) -> usize {
        (self.wn * self.tn) as usize
    }

    /// Invocations per workgroup.
    pub fn invocations(&self) -> usize {
        (self.wm * self.wn) as usize
    }

    /// Workgroup memory the shader declares for its tiles, in bytes, at `elem` bytes
    /// per activation (the declaration is sized for the largest tile: 2048 A values,
    /// 1040 f32 B values, 32 16-byte K-table entries).
    pub fn workgroup_bytes(elem: usize) -> usize {
        2048 * elem + 1040 * 4 + 32 * 16
    }

    /// Workgroup memory `conv_gemm_rows` declares, in bytes: its halo patch (4 channels
    /// x up to 10 rows x 35, `elem` bytes each) and B tile (36 x up to 65 f32 values).
    pub fn rows_workgroup_bytes(elem: usize) -> usize {
        1400 * elem + 2340 * 4
    }

    /// The override constants.
    pub fn constants(&self) -> Vec<(&'static str, u64)> {
        vec![
            ("WM", self.wm as u64),
            ("WN", self.wn as u64),
            ("TN", self.tn as u64),
            ("BK", self.bk as u64),
        ]
    }

    /// The grid for `m` rows and `n` columns in one dispatch: row tiles on x (and y past
    /// 65535), column tiles on z.
    pub fn groups(&self, m: usize, n: usize) -> [u32; 3] {
        let mt = m.div_ceil(self.bm());
        [
            mt.min(65535) as u32,
            mt.div_ceil(65535) as u32,
            n.div_ceil(self.bn()) as u32,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::GemmTile;

    #[test]
    fn gemm_tiles_fit_the_default_limits() {
        for n in 1..=200 {
            let t = GemmTile::for_cols(n);
            // 256 invocations, A tile <= 2048 values, B tile <= 1040 (what the shader
            // declares), the loader's row fixed across K (invocations a multiple of BM).
            assert!(t.invocations() <= 256, "{n}: {t:?}");
            assert!(t.bk as usize * t.bm() <= 2048, "{n}: {t:?}");
            assert!(t.bk as usize * (t.bn() + 1) <= 1040, "{n}: {t:?}");
            assert_eq!(t.invocations() % t.bm(), 0, "{n}: {t:?}");
            assert!([1, 2, 4, 8].contains(&t.tn), "{n}: {t:?}");
            // No more than 4x padding columns, and none past 64 columns.
            assert!(t.bn() <= 4 * n && (n < 64 || t.bn() == 64), "{n}: {t:?}");
        }
        // conv_gemm_rows: the halo patch of 4 channels x (wm / 8 + 2) rows x 35 and the
        // B tile of 36 K values fit what it declares, 1400 + 2340 values.
        for n in 1..=200 {
            let t = GemmTile::for_cols(n);
            assert_eq!(t.wm % 8, 0, "{n}: {t:?}");
            assert!(4 * (t.wm as usize / 8 + 2) * 35 <= 1400, "{n}: {t:?}");
            assert!(36 * (t.bn() + 1) <= 2340, "{n}: {t:?}");
        }
        assert_eq!(GemmTile::rows_workgroup_bytes(4), 14960);
        assert_eq!(GemmTile::rows_workgroup_bytes(2), 12160);
        for cout in 1..=200 {
            let t = GemmTile::for_convt(cout);
            assert_eq!((t.wn, t.bn() % 8), (8, 0), "{cout}: {t:?}");
            assert!(
                t.bn() <= 8 * cout && t.invocations() == 256,
                "{cout}: {t:?}"
            );
            assert!(t.bk as usize * t.bm() <= 2048 && t.bk as usize * (t.bn() + 1) <= 1040);
        }
        assert!(GemmTile::workgroup_bytes(4) <= 16384);
        assert_eq!(GemmTile::workgroup_bytes(4), 12864);
        assert_eq!(GemmTile::workgroup_bytes(2), 8768);
    }

    #[test]
    fn gemm_grid_covers_every_row_and_column() {
        let t = GemmTile::for_cols(70);
        assert_eq!(t.groups(190, 70), [2, 1, 2]);
        // Past 65535 row tiles the rest goes on y (the shader's tile is x + 65535 y).
        let g = t.groups(128 * 70000, 70);
        assert_eq!(g, [65535, 2, 2]);
        assert!(g[0] as usize * g[1] as usize >= 70000);
    }
}
