//! The kernel contract. Every compute kernel the planner dispatches is one
//! [`KernelForm`], described once by its [`KernelDesc`] (WGSL file and entry point, the
//! uniform struct and its binding, every other binding by name, the override constants,
//! the weight packing it reads) and chosen by one function, [`choose`], from the op and
//! the adapter's [`Tuning`]. The op builders (`plan::ops::*`) fill a form's uniform
//! struct and name its bindings; [`KernelForm::dispatch`] turns names into binding
//! numbers. `tests/uniform_layout.rs` reflects every descriptor against its WGSL with
//! naga (binding names and numbers, overrides, the uniform struct's size and field
//! offsets against the Rust type), so a mismatch fails there rather than in a golden.
//!
//! Adding a form: a variant here, its row in [`KernelForm::desc`], its arm in
//! [`choose`], and the op builder's arm that fills its parameters.

use bytemuck::Pod;

use super::graph::{OpDesc, Res, TexInfo};
use super::ops::conv::ConvGeom;
use super::tuning::{Tuning, Winograd};
use crate::model::pack::{lstm_block_stride, ConvW, LstmW};

/// A Rust mirror of a WGSL uniform struct: same field names, same order, same offsets.
pub trait Uniform: Pod {
    /// Name of the WGSL struct.
    const WGSL: &'static str;
    /// `(field, byte offset)` in declaration order.
    fn fields() -> Vec<(&'static str, usize)>;
    /// The layout as data (for the reflection test).
    fn layout() -> UniformLayout {
        UniformLayout {
            wgsl: Self::WGSL,
            size: std::mem::size_of::<Self>(),
            fields: Self::fields(),
        }
    }
}

/// A uniform struct's Rust layout, compared against naga's reflection of the WGSL.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UniformLayout {
    /// WGSL struct name.
    pub wgsl: &'static str,
    /// Size in bytes.
    pub size: usize,
    /// `(field, byte offset)` in declaration order.
    pub fields: Vec<(&'static str, usize)>,
}

/// Declares a `#[repr(C)]` uniform struct mirroring the WGSL struct named by the string
/// and implements [`Uniform`] for it (offsets from `offset_of!`, so they cannot drift
/// from the Rust definition).
macro_rules! uniform_struct {
    ($(#[$m:meta])* $name:ident = $wgsl:literal { $($f:ident : $t:ty),* $(,)? }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
        pub(crate) struct $name {
            $(pub(crate) $f: $t),*
        }
        impl $crate::plan::kernels::Uniform for $name {
            const WGSL: &'static str = $wgsl;
            fn fields() -> Vec<(&'static str, usize)> {
                vec![$((stringify!($f), std::mem::offset_of!($name, $f))),*]
            }
        }
    };
}
pub(crate) use uniform_struct;

/// How a kernel reads its weights (see `model::pack`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packing {
    /// No weights.
    None,
    /// The checkpoint's own layout in the storage buffer (`ConvW::off`, `bias`).
    Storage,
    /// Blocks of `4 * nb` output channels in 64 KiB uniform windows
    /// (`model::pack::TiledConv`), one block (or two) per dispatch.
    ConvBlocks,
    /// Blocks of `hb` hidden channels x 4 gates in 64 KiB uniform windows
    /// (`LstmW::tiled`), one or more windows per dispatch.
    LstmBlocks,
    /// The LSTM blocks read from the storage copy, every block in one dispatch.
    LstmBlocksStorage,
    /// Either LSTM packing read from storage: the blocks when the cell has them, else
    /// the checkpoint layout (`lstm_gemm`, which takes every cell).
    LstmAnyStorage,
    /// Winograd F(2x2,3x3) blocks of transformed filters in 64 KiB uniform windows
    /// (`LstmW::wino`), one window per dispatch.
    LstmWino,
}

/// One kernel's contract.
#[derive(Clone, Copy, Debug)]
pub struct KernelDesc {
    /// Shader file under `shaders/`.
    pub file: &'static str,
    /// Entry point.
    pub entry: &'static str,
    /// The uniform struct's layout (its WGSL name, size and offsets).
    pub uniform: fn() -> UniformLayout,
    /// Binding number of the uniform block.
    pub uniform_binding: u32,
    /// Every other binding the entry point uses: `(WGSL variable, binding number)`.
    pub bindings: &'static [(&'static str, u32)],
    /// The `override` constants the planner sets.
    pub overrides: &'static [&'static str],
    /// The weight layout it reads.
    pub packing: Packing,
}

/// Declares [`KernelForm`] and [`KernelForm::ALL`] from one list.
macro_rules! forms {
    ($($v:ident),* $(,)?) => {
        /// Every kernel the planner can dispatch (one WGSL entry point, or one
        /// specialisation of it by an override constant).
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        #[allow(missing_docs)] // each variant is documented by its descriptor row
        pub enum KernelForm {
            $($v),*
        }

        impl KernelForm {
            /// Every form, in declaration order (for tests and benchmarks that go
            /// through all of them).
            pub const ALL: &'static [KernelForm] = &[$(KernelForm::$v),*];
        }
    };
}

forms! {
    // Direct convs.
    Conv, ConvTiled, ConvTiled4, ConvSg4, ConvSg8, ConvDownSg4, Conv1Sg4, Conv1Sg8,
    // Transposed convs.
    Convt, ConvtTiled4, ConvtSg4,
    // The GPU forms of both (implicit GEMM, one dispatch per op).
    ConvGemm, ConvGemmRows, ConvtGemm,
    // Conv-LSTM cells.
    LstmCell, LstmTiled, LstmTiledSmall, LstmTiled4, LstmSgW1, LstmSgW2, LstmSgW4, LstmSgW8,
    LstmSg8W1, LstmSg8W2, LstmSg8W4, LstmSg8W8,
    LstmGemm, LstmGemmPre,
    // The subgroup cells' input texture.
    LstmPack, LstmPack4,
    // Winograd F(2x2,3x3) forms.
    LstmWino2,
    // Reductions, attention, heads.
    InstanceNorm, InstanceNormSeq, PlaneMean, PlaneMeanSeq, WindowInit, AttChanGate,
    AttCombine, Heads,
}

use super::ops::attention::{AttP, WinP};
use super::ops::conv::ConvP;
use super::ops::convt::ConvTransposeP;
use super::ops::heads::HeadsP;
use super::ops::lstm::LstmP;
use super::ops::norm::StatP;

const CONV_IO: [(&str, u32); 3] = [("src_a", 0), ("src_b", 1), ("dst", 2)];
const LSTM_IO: [(&str, u32); 6] = [
    ("src_a", 0),
    ("src_b", 1),
    ("src_h", 2),
    ("cell", 3),
    ("out_h", 4),
    ("out_h2", 5),
];

/// `a` then `b` (descriptor tables are built from shared prefixes at compile time).
const fn cat<const A: usize, const B: usize, const N: usize>(
    a: [(&'static str, u32); A],
    b: [(&'static str, u32); B],
) -> [(&'static str, u32); N] {
    let mut out = [("", 0); N];
    let mut i = 0;
    while i < A {
        out[i] = a[i];
        i += 1;
    }
    while i < N {
        out[i] = b[i - A];
        i += 1;
    }
    out
}

const CONV_STORAGE: [(&str, u32); 4] = cat(CONV_IO, [("wts", 3)]);
const CONV_WINDOW: [(&str, u32); 4] = cat(CONV_IO, [("wb", 3)]);
const CONV_PAIR: [(&str, u32); 5] = cat(CONV_IO, [("wb", 3), ("wb1", 5)]);
// conv_down_sg4 reads its sources as vec4s (the same tensors).
const CONV_DOWN: [(&str, u32); 4] = [("src_a4", 16), ("src_b4", 17), ("dst", 2), ("wb", 3)];
const LSTM_STORAGE: [(&str, u32); 7] = cat(LSTM_IO, [("wts", 6)]);
// The GPU form: the eight storage buffers of wgpu::Limits::default() (pre-gates at 8).
const LSTM_GEMM: [(&str, u32); 8] = cat(LSTM_STORAGE, [("pre", 8)]);
const LSTM_PRE: [(&str, u32); 5] = [
    ("src_a", 0),
    ("src_b", 1),
    ("src_h", 2),
    ("wts", 6),
    ("pre", 8),
];
const LSTM_WINDOW: [(&str, u32); 8] = cat(LSTM_IO, [("wb", 6), ("wbs", 8)]);
const LSTM_WINO: [(&str, u32); 7] = cat(LSTM_IO, [("wb", 6)]);
// The subgroup cells read their input from the texture `lstm_pack` writes.
const LSTM_SG: [(&str, u32); 12] = cat(
    [("cell", 3), ("out_h", 4), ("out_h2", 5)],
    [
        ("xt", 15),
        ("wb", 6),
        ("wb1", 8),
        ("wb2", 9),
        ("wb3", 10),
        ("wb4", 11),
        ("wb5", 12),
        ("wb6", 13),
        ("wb7", 14),
    ],
);

impl KernelForm {
    /// The form's contract (its row of [`DESCS`]: the only place a binding number is
    /// written on the Rust side).
    pub fn desc(self) -> KernelDesc {
        DESCS[self as usize].1
    }

    /// Uniform windows (weight blocks) one dispatch of a windowed form reads: 2 for
    /// `conv1_sg8`, 1 to 8 for `lstm_sg_w*`, else 1.
    pub fn windows(self) -> usize {
        match self {
            KernelForm::Conv1Sg8 | KernelForm::LstmSgW2 | KernelForm::LstmSg8W2 => 2,
            KernelForm::LstmSgW4 | KernelForm::LstmSg8W4 => 4,
            KernelForm::LstmSgW8 | KernelForm::LstmSg8W8 => 8,
            _ => 1,
        }
    }

    /// Pixels per invocation: 4 for the 4-pixel and subgroup forms (conv_sg4: per output
    /// row, `plan::ops::conv::conv_rows` rows), 8 for `lstm_wino2` (two 2x2 tiles), the
    /// 8-pixel cells and `conv_sg8` (per output row), else 1.
    pub fn pixels(self) -> usize {
        use KernelForm::*;
        match self {
            ConvTiled4 | ConvSg4 | ConvDownSg4 | Conv1Sg4 | Conv1Sg8 | ConvtTiled4 | ConvtSg4
            | LstmTiled4 | LstmSgW1 | LstmSgW2 | LstmSgW4 | LstmSgW8 => 4,
            // Two 2x2 tiles side by side; 8 pixels of a row.
            ConvSg8 | LstmWino2 | LstmSg8W1 | LstmSg8W2 | LstmSg8W4 | LstmSg8W8 => 8,
            _ => 1,
        }
    }

    /// Whether the form spreads weights over a subgroup (`conv_sg.wgsl`, `lstm_sg.wgsl`,
    /// `lstm_wino.wgsl`).
    pub fn subgroup(self) -> bool {
        let f = self.desc().file;
        f.ends_with("_sg.wgsl") || f.ends_with("_wino.wgsl")
    }

    /// One dispatch of this form: `params` is its uniform struct, `bindings` its
    /// resources by WGSL variable name (every name of the descriptor, once).
    pub fn dispatch<U: Uniform>(
        self,
        params: &U,
        bindings: &[(&str, Res)],
        groups: [u32; 3],
        constants: Vec<(&'static str, u64)>,
        flops: u64,
    ) -> OpDesc {
        let d = self.desc();
        debug_assert_eq!(U::WGSL, (d.uniform)().wgsl, "{self:?}: uniform type");
        debug_assert_eq!(bindings.len(), d.bindings.len(), "{self:?}: bindings");
        debug_assert!(constants.iter().all(|(c, _)| d.overrides.contains(c)));
        let bindings = bindings
            .iter()
            .map(
                |(name, r)| match d.bindings.iter().find(|(n, _)| n == name) {
                    Some((_, b)) => (*b, *r),
                    // A planner bug, not bad input: every op builder is exercised by the
                    // per-kernel goldens.
                    None => panic!("{self:?} ({}) has no binding `{name}`", d.entry),
                },
            )
            .collect();
        OpDesc {
            file: d.file,
            entry: d.entry,
            bindings,
            uniform_binding: d.uniform_binding,
            params: bytemuck::bytes_of(params).to_vec(),
            groups,
            stage: String::new(),
            constants,
            flops,
            mults: self.mults(flops),
        }
    }

    /// Multiplications this form performs for an op of `flops` dense FLOPs: one per
    /// multiply-add, 16 per 2x2 output tile and channel pair instead of 36 for
    /// Winograd F(2x2,3x3) (its input and output transforms are additions).
    pub fn mults(self, flops: u64) -> u64 {
        match self {
            KernelForm::LstmWino2 => flops / 2 * 4 / 9,
            _ => flops / 2,
        }
    }
}

const fn row(
    file: &'static str,
    entry: &'static str,
    uniform: fn() -> UniformLayout,
    uniform_binding: u32,
    bindings: &'static [(&'static str, u32)],
    overrides: &'static [&'static str],
    packing: Packing,
) -> KernelDesc {
    KernelDesc {
        file,
        entry,
        uniform,
        uniform_binding,
        bindings,
        overrides,
        packing,
    }
}

const CONV: fn() -> UniformLayout = ConvP::layout;
const LSTM: fn() -> UniformLayout = LstmP::layout;
const CONVT: fn() -> UniformLayout = ConvTransposeP::layout;
const STAT: fn() -> UniformLayout = StatP::layout;
const ATT: fn() -> UniformLayout = AttP::layout;
const SG: &[&str] = &["HB", "WG"];
const TILED: &[&str] = &["HB", "STORAGE"];
/// The GEMM forms' tile shape (`plan::ops::conv::GemmTile`).
const GEMM_TILE: &[&str] = &["WM", "WN", "TN", "BK"];
/// The halo-patch GEMM's (its K chunk is fixed: 4 channels x 9 taps).
const GEMM_ROWS_TILE: &[&str] = &["WM", "WN", "TN"];

const GEMM: &[&str] = &["WM", "WN"];

/// Every form's descriptor, in [`KernelForm`] order (a unit test checks the order).
#[rustfmt::skip]
const DESCS: [(KernelForm, KernelDesc); 39] = {
    use KernelForm as K;
    use Packing as P;
    [
        (K::Conv, row("conv.wgsl", "conv", CONV, 4, &CONV_STORAGE, &[], P::Storage)),
        (K::ConvTiled, row("conv_tiled.wgsl", "conv_tiled", CONV, 4, &CONV_WINDOW, &["NB"], P::ConvBlocks)),
        (K::ConvTiled4, row("conv_tiled.wgsl", "conv_tiled4", CONV, 4, &CONV_WINDOW, &["NB"], P::ConvBlocks)),
        (K::ConvSg4, row("conv_sg.wgsl", "conv_sg4", CONV, 4, &CONV_WINDOW, &["HB", "WG", "ROWS"], P::ConvBlocks)),
        (K::ConvSg8, row("conv_sg.wgsl", "conv_sg8", CONV, 4, &CONV_WINDOW, &["HB", "WG", "ROWS"], P::ConvBlocks)),
        (K::ConvDownSg4, row("conv_sg.wgsl", "conv_down_sg4", CONV, 4, &CONV_DOWN, SG, P::ConvBlocks)),
        (K::Conv1Sg4, row("conv_sg.wgsl", "conv1_sg4", CONV, 4, &CONV_PAIR, SG, P::ConvBlocks)),
        (K::Conv1Sg8, row("conv_sg.wgsl", "conv1_sg8", CONV, 4, &CONV_PAIR, SG, P::ConvBlocks)),
        (K::Convt, row("convt.wgsl", "convt", CONVT, 3, &[("src", 0), ("dst", 1), ("wts", 2)], &[], P::Storage)),
        (K::ConvtTiled4, row("convt.wgsl", "convt_tiled4", CONVT, 3, &[("src", 0), ("dst", 1), ("wb", 4)], &["NB"], P::ConvBlocks)),
        (K::ConvtSg4, row("convt_sg.wgsl", "convt_sg4", CONVT, 3, &[("src", 0), ("dst", 1), ("wb", 4)], &["NB", "WG"], P::ConvBlocks)),
        (K::ConvGemm, row("conv_gemm.wgsl", "conv_gemm", CONV, 4, &CONV_STORAGE, GEMM_TILE, P::Storage)),
        (K::ConvGemmRows, row("conv_gemm_rows.wgsl", "conv_gemm_rows", CONV, 4, &CONV_STORAGE, GEMM_ROWS_TILE, P::Storage)),
        (K::ConvtGemm, row("conv_gemm.wgsl", "convt_gemm", CONVT, 5, &[("src_a", 0), ("dst", 2), ("wts", 3)], GEMM_TILE, P::Storage)),
        (K::LstmCell, row("lstm.wgsl", "lstm_cell", LSTM, 7, &LSTM_STORAGE, &[], P::Storage)),
        (K::LstmTiled, row("lstm_tiled.wgsl", "lstm_tiled", LSTM, 7, &LSTM_WINDOW, TILED, P::LstmBlocks)),
        (K::LstmTiledSmall, row("lstm_tiled.wgsl", "lstm_tiled_small", LSTM, 7, &LSTM_WINDOW, TILED, P::LstmBlocksStorage)),
        (K::LstmTiled4, row("lstm_tiled.wgsl", "lstm_tiled4", LSTM, 7, &LSTM_WINDOW, &["HB", "STORAGE", "WG"], P::LstmBlocks)),
        (K::LstmSgW1, row("lstm_sg.wgsl", "lstm_sg_w1", LSTM, 7, &LSTM_SG, SG, P::LstmBlocks)),
        (K::LstmSgW2, row("lstm_sg.wgsl", "lstm_sg_w2", LSTM, 7, &LSTM_SG, SG, P::LstmBlocks)),
        (K::LstmSgW4, row("lstm_sg.wgsl", "lstm_sg_w4", LSTM, 7, &LSTM_SG, SG, P::LstmBlocks)),
        (K::LstmSgW8, row("lstm_sg.wgsl", "lstm_sg_w8", LSTM, 7, &LSTM_SG, SG, P::LstmBlocks)),
        (K::LstmSg8W1, row("lstm_sg.wgsl", "lstm_sg8_w1", LSTM, 7, &LSTM_SG, SG, P::LstmBlocks)),
        (K::LstmSg8W2, row("lstm_sg.wgsl", "lstm_sg8_w2", LSTM, 7, &LSTM_SG, SG, P::LstmBlocks)),
        (K::LstmSg8W4, row("lstm_sg.wgsl", "lstm_sg8_w4", LSTM, 7, &LSTM_SG, SG, P::LstmBlocks)),
        (K::LstmSg8W8, row("lstm_sg.wgsl", "lstm_sg8_w8", LSTM, 7, &LSTM_SG, SG, P::LstmBlocks)),
        (K::LstmGemm, row("lstm_gemm.wgsl", "lstm_gemm", LSTM, 7, &LSTM_GEMM, GEMM, P::LstmAnyStorage)),
        (K::LstmGemmPre, row("lstm_gemm.wgsl", "lstm_gemm_pre", LSTM, 7, &LSTM_PRE, GEMM, P::LstmAnyStorage)),
        (K::LstmPack, row("lstm_pack.wgsl", "lstm_pack", LSTM, 7, &[("src_a", 0), ("src_b", 1), ("src_h", 2), ("xt_out", 15)], &[], P::None)),
        (K::LstmPack4, row("lstm_pack.wgsl", "lstm_pack4", LSTM, 7, &[("src_a4", 16), ("src_b4", 17), ("src_h4", 18), ("xt_out", 15)], &[], P::None)),
        (K::LstmWino2, row("lstm_wino.wgsl", "lstm_wino2", LSTM, 7, &LSTM_WINO, SG, P::LstmWino)),
        (K::InstanceNorm, row("norm.wgsl", "instance_norm", STAT, 2, &[("buf", 0)], &[], P::None)),
        (K::InstanceNormSeq, row("norm.wgsl", "instance_norm_seq", STAT, 2, &[("buf", 0)], &[], P::None)),
        (K::PlaneMean, row("norm.wgsl", "plane_mean", STAT, 2, &[("buf", 0), ("dst", 1)], &[], P::None)),
        (K::PlaneMeanSeq, row("norm.wgsl", "plane_mean_seq", STAT, 2, &[("buf", 0), ("dst", 1)], &[], P::None)),
        (K::WindowInit, row("window.wgsl", "window_init", WinP::layout, 3, &[("seq", 0), ("window", 1), ("wts", 2)], &[], P::Storage)),
        (K::AttChanGate, row("attention.wgsl", "att_chan_gate", ATT, 3, &[("dst", 1), ("wts", 2)], &[], P::Storage)),
        (K::AttCombine, row("attention.wgsl", "att_combine", ATT, 3, &[("win", 0), ("dst", 1)], &[], P::None)),
        (K::Heads, row("heads.wgsl", "heads", HeadsP::layout, 4, &[("src", 0), ("rv", 1), ("mask", 2), ("wts", 3)], &[], P::Storage)),
    ]
};

/// What [`choose`] decides from: the op and the facts its forms depend on.
#[derive(Clone, Copy, Debug)]
pub enum Op<'a> {
    /// A direct conv.
    Conv {
        /// Its weights (and whether they were packed in blocks).
        w: &'a ConvW,
        /// Its geometry.
        geom: &'a ConvGeom,
        /// Whether the sources' offsets, frame strides and rows are multiples of 4 (the
        /// vec4 reads of `conv_down_sg4`).
        aligned: bool,
    },
    /// A transposed conv.
    ConvTranspose {
        /// Its weights.
        w: &'a ConvW,
    },
    /// A Conv-LSTM cell step.
    Lstm {
        /// Its weights.
        w: &'a LstmW,
        /// Pixels of the step (h * w * frames).
        pixels: usize,
        /// Image width.
        width: usize,
        /// The texture the subgroup forms would read the step's input from.
        texture: TexInfo,
    },
    /// An instance norm over planes of `hw` pixels.
    InstanceNorm {
        /// Pixels per plane.
        hw: usize,
    },
    /// Plane means over planes of `hw` pixels.
    PlaneMean {
        /// Pixels per plane.
        hw: usize,
    },
    /// The subgroup Conv-LSTM step's input texture.
    LstmPack {
        /// Whether every source offset and frame stride is a multiple of 4 (with the
        /// image's pixels, which the subgroup cells need a multiple of 4 a row).
        aligned: bool,
    },
    /// The attention window's initial fill.
    WindowInit,
    /// The attention's channel gate.
    AttChanGate,
    /// The attention's context sum.
    AttCombine,
    /// The output heads.
    Heads,
}

/// Below this many pixels (h * w * frames) a Conv-LSTM step is one dispatch reading its
/// weight blocks from storage, lanes spanning (block, pixel): with a handful of pixels
/// the per-block dispatches would be mostly idle lanes and launch overhead.
pub const SMALL_PIXELS: usize = 256;

/// The largest pre-gate tensor an encoder Conv-LSTM layer's hoisted input half may
/// write (see [`hoist_lstm_input`]).
pub const HOIST_BYTES: usize = 8 << 20;

/// Whether an encoder Conv-LSTM layer's input-to-hidden half runs as one GEMM over all
/// B x M frames before the recurrence (`lstm_gemm_pre`, then `lstm_gemm` with the
/// pre-gates for the hidden half of each step): with the GPU form, and where the
/// pre-gate tensor `[B M, 4 hid, h, w]` of `pre_bytes` is at most [`HOIST_BYTES`], so
/// the small levels, where a step has few pixels and the hoisted GEMM five times as
/// many tiles, get it and the large ones do not double their memory (KITTI b1 at f32:
/// level 2's 2.6 MB is hoisted, level 1's 10.5 MB and level 0's 42 MB are not; the plan
/// must stay under 150 MiB).
pub fn hoist_lstm_input(t: &Tuning, w: &LstmW, pre_bytes: usize) -> bool {
    let op = Op::Lstm {
        w,
        pixels: 0,
        width: 0,
        texture: TexInfo::default(),
    };
    choose(&op, t) == KernelForm::LstmGemm && pre_bytes <= HOIST_BYTES
}

/// Planes of at most this many pixels are reduced one invocation per plane on CPU
/// adapters (`norm.wgsl`'s `*_seq` entries).
pub const SEQ_HW: usize = 1024;

/// The kernel form for `op` on an adapter with `t`'s choices: the one place the
/// planner's kernel policy lives.
pub fn choose(op: &Op<'_>, t: &Tuning) -> KernelForm {
    use KernelForm as K;
    let conv4 = t.conv_px() == 4;
    match *op {
        // The GPU forms take every conv shape (tile shape per op: plan::ops::conv::GemmTile):
        // 3x3 stride-1 2D convs stage a halo patch (each input value loaded once for its
        // 9 taps), the others im2col rows.
        Op::Conv { w, geom, .. } if t.gemm && halo_patch(w, geom) => K::ConvGemmRows,
        Op::Conv { .. } if t.gemm => K::ConvGemm,
        Op::ConvTranspose { .. } if t.gemm => K::ConvtGemm,
        Op::Conv { w, geom, aligned } => {
            let Some(tiled) = w.tiled else {
                return K::Conv;
            };
            let (tout, hout, wout) = geom.output(w);
            let unit = geom.stride == (1, 1, 1);
            let sg = conv4 && t.subgroups && unit;
            // 3x3 "same" convs, dilated too (the attention's spatial gate: d = 4):
            // padding = dilation d in both axes, widths a multiple of 4 d (conv_sg4's
            // tiles are 4 pixels d apart; conv_sg8's, 8 where the width allows it:
            // each weight broadcast then feeds 8 pixels, see plan::ops::conv::conv_rows).
            let d = geom.dil.0;
            if sg
                && (w.kt, w.kh, w.kw) == (1, 3, 3)
                && geom.input.0 == 1
                && geom.dil == (d, d)
                && geom.pad == (0, d, d)
                && wout % (4 * d) == 0
            {
                if wout % (8 * d) == 0 {
                    K::ConvSg8
                } else {
                    K::ConvSg4
                }
            } else if conv4
                && t.subgroups
                && (w.kt, w.kh, w.kw) == (1, 2, 4)
                && geom.stride == (1, 2, 4)
                && geom.input.0 == 1
                && geom.pad == (0, 0, 0)
                && geom.dil == (1, 1)
                && wout % 4 == 0
                && aligned
            {
                // The down blocks' strided conv: 4 pixels of a row, their 2 x 4 patches.
                K::ConvDownSg4
            } else if sg
                && (w.kt, w.kh, w.kw) == (1, 1, 1)
                && geom.pad == (0, 0, 0)
                && (tout * hout * wout) % 4 == 0
            {
                if tiled.blocks > 1 {
                    K::Conv1Sg8
                } else {
                    K::Conv1Sg4
                }
            } else if conv4 {
                K::ConvTiled4
            } else {
                K::ConvTiled
            }
        }
        // With subgroups, all 8 spatial taps of an input value in one invocation
        // (convt_sg.wgsl); without, one tap per workgroup row.
        Op::ConvTranspose { w } => match (w.tiled, conv4) {
            (Some(_), true) if t.subgroups => K::ConvtSg4,
            (Some(_), true) => K::ConvtTiled4,
            _ => K::Convt,
        },
        // The GPU form takes every cell step in one dispatch, in either packing (the
        // blocks must be evenly spaced, which model::pack's always are).
        Op::Lstm { w, .. }
            if t.gemm
                && w.tiled
                    .as_ref()
                    .is_none_or(|(_, b)| lstm_block_stride(b).is_some()) =>
        {
            K::LstmGemm
        }
        Op::Lstm {
            w,
            pixels,
            width,
            texture,
        } => {
            let Some((hb, blocks)) = &w.tiled else {
                return K::LstmCell;
            };
            let lstm4 = t.lstm_px() == 4;
            // The subgroup row kernels take small images too: storage-mode weights are
            // per-lane gathers on CPU adapters (nuScenes level 2, 4x16: 1514 ms of a
            // 2712 ms forward on lavapipe). They need w % 4 == 0 (4 pixels of a row).
            let sg = lstm4 && t.subgroups && width % 4 == 0 && texture_fits(&texture);
            // Winograd's form takes any width (partial tiles are masked) where the
            // transformed block fits a window.
            if lstm4 && t.subgroups && w.wino.is_some() && t.winograd_form() == Winograd::F2 {
                return K::LstmWino2;
            }
            if !sg && pixels < SMALL_PIXELS && lstm_block_stride(blocks).is_some() {
                return K::LstmTiledSmall;
            }
            if !sg {
                return if lstm4 { K::LstmTiled4 } else { K::LstmTiled };
            }
            // 8 pixels of a row per invocation where the width allows and the step
            // still has 4 subgroups' worth of invocations (lavapipe spreads a dispatch
            // over its threads by workgroup: nuScenes level 2, 4x16, would be one).
            let wide = width % 8 == 0 && pixels >= SG8_MIN_PIXELS;
            match (wide, sg_windows(*hb, blocks.len())) {
                (false, 8) => K::LstmSgW8,
                (false, 4) => K::LstmSgW4,
                (false, 2) => K::LstmSgW2,
                (false, _) => K::LstmSgW1,
                (true, 8) => K::LstmSg8W8,
                (true, 4) => K::LstmSg8W4,
                (true, 2) => K::LstmSg8W2,
                (true, _) => K::LstmSg8W1,
            }
        }
        Op::InstanceNorm { hw } if conv4 && hw <= SEQ_HW => K::InstanceNormSeq,
        Op::InstanceNorm { .. } => K::InstanceNorm,
        Op::PlaneMean { hw } if conv4 && hw <= SEQ_HW => K::PlaneMeanSeq,
        Op::PlaneMean { .. } => K::PlaneMean,
        Op::LstmPack { aligned: true } => K::LstmPack4,
        Op::LstmPack { aligned: false } => K::LstmPack,
        Op::WindowInit => K::WindowInit,
        Op::AttChanGate => K::AttChanGate,
        Op::AttCombine => K::AttCombine,
        Op::Heads => K::Heads,
    }
}

/// The texture a subgroup Conv-LSTM step reads its input channels from (`lstm_pack`):
/// `w` texels wide, `h` rows per group of 4 channels, one layer per frame; each of the
/// `parts` (the channel counts of a, b and h) starts a group of its own, so a group
/// comes from one source.
pub fn lstm_texture(parts: [usize; 3], h: usize, w: usize, frames: usize) -> TexInfo {
    let groups: usize = parts.iter().map(|c| c.div_ceil(4)).sum();
    TexInfo {
        width: w as u32,
        height: (h * groups) as u32,
        layers: frames as u32,
    }
}

/// Whether `t` fits `wgpu::Limits::default()` (8192 texels a side, 256 layers), which
/// every adapter offers: else the step takes a form without the texture.
fn texture_fits(t: &TexInfo) -> bool {
    let l = wgpu::Limits::default();
    t.width.max(t.height) <= l.max_texture_dimension_2d && t.layers <= l.max_texture_array_layers
}

/// Whether a conv takes `conv_gemm_rows` under the GPU forms: 2D, 3x3, stride 1, no
/// dilation (any padding, circular or zero).
fn halo_patch(w: &ConvW, geom: &ConvGeom) -> bool {
    (w.kt, w.kh, w.kw) == (1, 3, 3)
        && geom.input.0 == 1
        && geom.stride == (1, 1, 1)
        && geom.dil == (1, 1)
        && geom.pad.0 == 0
}

/// Windows per dispatch of the subgroup LSTM for `blocks` blocks of `hb` channels: the
/// most of 8, 4, 2, 1 with at most 8 channels and no more than there are blocks. More
/// channels per input row read is the win while the accumulators fit; since the input
/// comes from a texture (`lstm_pack`) a read is cheap and the accumulators' spills
/// decide. Measured (`benches/kernels.rs lstm sg4`, min of 4, lavapipe), KITTI level
/// 0 / 1 / 2 cells: at most 16 channels 91.9 / 48.7 / 20.2 ms, 8 channels 87.0 / 42.8 /
/// 20.5, 4 channels 82.7 / 42.7 / 21.3 (16 channels reading storage: 95.3 / 57.2 /
/// 29.5). 8 keeps every entry in use (blocks of 4 or 3: 2 windows, of 2: 4, of 1: 8).
pub fn sg_windows(hb: usize, blocks: usize) -> usize {
    [8, 4, 2, 1]
        .into_iter()
        .find(|&w| w <= blocks && w * hb <= 8)
        .unwrap_or(1)
}

/// The fewest pixels (h * w * frames) a step needs for the 8-pixel cells
/// (`lstm_sg8_w*`, widths a multiple of 8; the same windows and 8 channels as the
/// 4-pixel ones, so each weight vec4 a lane loads and broadcasts feeds 8 pixels instead
/// of 4): 4 subgroups of 8 invocations, so each of lavapipe's threads (it spreads a
/// dispatch over them by workgroup) has work. Measured (`bench --preset nuscenes
/// --kernels`, interleaved twice): nuScenes level 2 (4x16: 8 invocations, one
/// workgroup) 180 / 173 ms with the 8-pixel cells, 104 / 110 ms with the 4-pixel ones;
/// KITTI level 2 (8x32: 32 invocations) 357-429 -> 295-299 ms the other way. At most 8
/// channels there too (`benches/kernels.rs lstm sg4`, AVX-512 EPYC, 3 runs each, KITTI
/// level 0 / 1 / 2 cells): 4-pixel 35.4-36.5 / 19.3-19.4 / 10.7-10.8 ms; 8-pixel with 4
/// channels 34.2-34.6 / 18.6 / 9.1-10.2; with 8 channels 34.7-35.0 / 17.6-17.7 /
/// 9.5-9.6.
pub const SG8_MIN_PIXELS: usize = 8 * 8 * 4;

/// Workgroup size of the 4-pixel kernels over `pixels`: 64, or smaller so a dispatch has
/// at least 16 workgroups. Lavapipe spreads a dispatch over its threads by workgroup;
/// measured (`benches/kernels.rs lstm sg4`): the level-1 cell (512 invocations) 41.8
/// ms with 8 workgroups of 64, 32.9 with 16 of 32; level 0 (4096) is the same with 64,
/// 32 or 128. Never below 8, one subgroup on lavapipe (the subgroup kernels need whole
/// subgroups).
pub fn workgroup_for(pixels: usize) -> usize {
    let inv = pixels.div_ceil(4);
    [64, 32, 16, 8]
        .into_iter()
        .find(|&wg| inv.div_ceil(wg) >= 16)
        .unwrap_or(8)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The subgroup cells read a texture: a step whose texture would pass
    /// `wgpu::Limits::default()` (8192 texels a side, 256 layers) takes `lstm_tiled4`.
    #[test]
    fn lstm_texture_past_the_default_limits_takes_another_form() {
        let mut t = Tuning::for_device_type(wgpu::DeviceType::Cpu);
        t.subgroups = true;
        let w = LstmW {
            conv: ConvW {
                off: 0,
                bias: None,
                cout: 64,
                cin: 32,
                kt: 1,
                kh: 3,
                kw: 3,
                tiled: None,
            },
            tiled: Some((4, vec![0, 4096])),
            wino: None,
        };
        let form_w = |cin: usize, h: usize, frames: usize, width: usize| {
            let parts = [cin, 0, 0];
            let op = Op::Lstm {
                w: &w,
                pixels: h * width * frames,
                width,
                texture: lstm_texture(parts, h, width, frames),
            };
            choose(&op, &t)
        };
        let form = |cin, h, frames| form_w(cin, h, frames, 64);
        // 2 blocks of 4 channels: two windows per dispatch, 8 pixels an invocation
        // (width 64), or 4 where the width is not a multiple of 8.
        assert_eq!(form(32, 64, 1), KernelForm::LstmSg8W2);
        assert_eq!(form_w(32, 64, 1, 36), KernelForm::LstmSgW2);
        // And where 8-pixel invocations would be fewer than 4 subgroups' worth.
        assert_eq!(form_w(32, 1, 3, 64), KernelForm::LstmSgW2);
        assert_eq!(form_w(32, 1, 4, 64), KernelForm::LstmSg8W2);
        // 2048 groups of 4 channels x 4 rows: 8192 rows, the most.
        assert_eq!(form(8192, 4, 256), KernelForm::LstmSg8W2);
        assert_eq!(form(8196, 4, 1), KernelForm::LstmTiled4);
        assert_eq!(form(32, 64, 257), KernelForm::LstmTiled4);
        // Groups of 4 per part: 5 + 2 + 4 channels take 2 + 1 + 1.
        assert_eq!(
            lstm_texture([5, 2, 4], 3, 7, 2),
            TexInfo {
                width: 7,
                height: 12,
                layers: 2
            }
        );
    }

    /// The down blocks' strided conv takes `conv_down_sg4` (vec4 reads) only where the
    /// sources are aligned to vec4s and the output width is a multiple of 4.
    #[test]
    fn strided_down_conv_needs_aligned_sources() {
        let mut t = Tuning::for_device_type(wgpu::DeviceType::Cpu);
        t.subgroups = true;
        let w = ConvW {
            off: 0,
            bias: None,
            cout: 32,
            cin: 16,
            kt: 1,
            kh: 2,
            kw: 4,
            tiled: Some(crate::model::pack::TiledConv {
                off: 0,
                nb: 4,
                blocks: 2,
                stride: 4096,
            }),
        };
        let form = |wout: usize, aligned: bool| {
            let geom = ConvGeom::down(1, (1, 8, wout * 4));
            choose(
                &Op::Conv {
                    w: &w,
                    geom: &geom,
                    aligned,
                },
                &t,
            )
        };
        assert_eq!(form(8, true), KernelForm::ConvDownSg4);
        assert_eq!(form(8, false), KernelForm::ConvTiled4);
        assert_eq!(form(6, true), KernelForm::ConvTiled4);
    }

    #[test]
    fn descriptor_rows_are_in_form_order() {
        for (i, (form, _)) in DESCS.iter().enumerate() {
            assert_eq!(*form as usize, i, "{form:?}");
            assert_eq!(KernelForm::ALL[i], *form);
        }
    }
}
