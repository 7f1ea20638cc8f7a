//! The planner's kernel policy: which [`KernelForm`] an op takes on an adapter with a
//! given [`Tuning`] ([`choose`], the one place it is decided), and the sizes and
//! thresholds it decides by. The forms themselves, their descriptors and bindings:
//! [`super::kernels`].

use super::graph::TexInfo;
use super::kernels::KernelForm;
use super::ops::conv::ConvGeom;
use super::tuning::{Tuning, Winograd};
use crate::model::pack::{lstm_block_stride, ConvW, LstmW};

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
}
