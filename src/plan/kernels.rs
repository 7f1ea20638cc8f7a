//! The kernel contract. Every compute kernel the planner dispatches is one
//! [`KernelForm`], described once by its [`KernelDesc`] (WGSL file and entry point, the
//! uniform struct and its binding, every other binding by name, the override constants,
//! the weight packing it reads) and chosen by one function, [`choose`], from the op and
//! the adapter's [`Tuning`](super::tuning::Tuning). The op builders (`plan::ops::*`)
//! fill a form's uniform struct and name its bindings; [`KernelForm::dispatch`] turns
//! names into binding numbers. `tests/uniform_layout.rs` reflects every descriptor against its WGSL with
//! naga (binding names and numbers, overrides, the uniform struct's size and field
//! offsets against the Rust type), so a mismatch fails there rather than in a golden.
//!
//! Adding a form: a variant here, its row in [`KernelForm::desc`], its arm in
//! [`choose`] (`plan/choose.rs`, re-exported here), and the op builder's arm that fills
//! its parameters.

use bytemuck::Pod;

use super::graph::{OpDesc, Res};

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

// The planner's policy (which form an op takes) lives in plan/choose.rs; re-exported
// here, where the forms are.
pub use super::choose::{
    choose, hoist_lstm_input, lstm_texture, sg_windows, workgroup_for, Op, HOIST_BYTES, SEQ_HW,
    SG8_MIN_PIXELS, SMALL_PIXELS,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptor_rows_are_in_form_order() {
        for (i, (form, _)) in DESCS.iter().enumerate() {
            assert_eq!(*form as usize, i, "{form:?}");
            assert_eq!(KernelForm::ALL[i], *form);
        }
    }
}
