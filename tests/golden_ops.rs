//! Per-kernel goldens (tests/golden/ops, from tools/reference/make_goldens.py) with
//! awkward sizes: W not a multiple of 4, channel counts not multiples of 4, 1x1
//! spatial. Each runs the engine's own op builder on a one-op (or one-block) graph.
//! Tolerance 1e-4 absolute: these are single ops on O(1) data, where fp32 summation
//! order moves results by ~1e-6.

mod common;

use atppnet::model::params::{
    pack_conv_tiled, pack_lstm, pack_lstm_wino, split_reduce, transpose_io, AttentionW, Branch3dW,
    ConvW, LstmW, SpatialSplit, SplitPart, ATTENTION_CONVS, SPATIAL_REDUCE,
};
use atppnet::model::schema::attention_parts;
use atppnet::plan::graph::{Graph, Precision, Slice, Tuning};
use atppnet::plan::network::{self, at, whole, AttScratch};
use atppnet::plan::ops::{self, Act, ConvGeom, LstmIo, Src};
use atppnet::plan::tuning::Winograd;
use atppnet::plan::Plan;
use atppnet::tensors::{Tensor, TensorFile};

const TOL: f32 = 1e-4;

fn load(name: &str) -> TensorFile {
    TensorFile::read(&common::root().join(format!("tests/golden/ops/{name}.safetensors"))).unwrap()
}

fn meta3(f: &TensorFile, key: &str, default: (usize, usize, usize)) -> (usize, usize, usize) {
    match f.metadata(key) {
        None => default,
        Some(s) => {
            let v: Vec<usize> = s.split(',').map(|x| x.trim().parse().unwrap()).collect();
            if v.len() == 2 {
                (default.0, v[0], v[1])
            } else {
                (v[0], v[1], v[2])
            }
        }
    }
}

/// Packs weight tensors back to back (16-byte aligned) and returns their ConvW views.
struct Pack {
    data: Vec<f32>,
}

impl Pack {
    fn push(&mut self, v: &[f32]) -> u32 {
        while self.data.len() % 4 != 0 {
            self.data.push(0.0);
        }
        let o = self.data.len() as u32;
        self.data.extend_from_slice(v);
        o
    }
    fn conv(&mut self, w: &Tensor, b: Option<&Tensor>, transposed: bool) -> ConvW {
        let off = self.push(&w.data);
        let bias = Some(match b {
            Some(b) => self.push(&b.data),
            None => self.push(&vec![0.0; if transposed { w.shape[1] } else { w.shape[0] }]),
        });
        let mut cw = ConvW::from_shape(off, bias, &w.shape, transposed);
        let cout = cw.cout;
        // Packed for the tiled kernels too, as in the network (transposed convs as
        // [out, in, taps], the layout convt_tiled4 reads).
        let bias_data = b.map(|b| b.data.clone()).unwrap_or_else(|| vec![0.0; cout]);
        let wt = if transposed {
            transpose_io(&w.data, &cw)
        } else {
            w.data.clone()
        };
        pack_conv_tiled(&mut self.data, &wt, Some(&bias_data), &mut cw);
        cw
    }
}

/// Runs a one-op graph: the GPU forms (`tuning.gemm`) on the context holding exactly
/// `wgpu::Limits::default()`, the CPU forms on the adapter's own.
fn run(g: &Graph, pack: &Pack, inputs: &[(usize, &[f32])], outputs: &[usize]) -> Vec<Vec<f32>> {
    let ctx = match g.tuning.gemm {
        true => common::ctx_default_limits(),
        false => common::ctx(),
    };
    run_on(ctx, g, pack, inputs, outputs)
}

fn run_on(
    ctx: &atppnet::Context,
    g: &Graph,
    pack: &Pack,
    inputs: &[(usize, &[f32])],
    outputs: &[usize],
) -> Vec<Vec<f32>> {
    let ids: Vec<usize> = inputs.iter().map(|x| x.0).collect();
    let data: Vec<&[f32]> = inputs.iter().map(|x| x.1).collect();
    let plan = Plan::new(ctx, g, &pack.data, &ids, outputs).unwrap();
    plan.run(&data).unwrap()
}

/// The f16 tolerance of a GEMM-form op: inputs and the output are rounded to f16 (unit
/// roundoff u = 2^-11); weights, products and sums stay f32. The output's rounding is
/// at most u |y|; each product carries u of its own from its input, with random signs,
/// so for sums that do not cancel their total is about u |y| too, independent of K.
/// 4u max|y| (2^-9 of the output's largest magnitude) leaves a margin of 4 over the
/// largest error seen on these goldens (0.9u max|y|), while a wrong tap or channel moves
/// outputs by O(|y|).
fn tol_f16(want: &[f32]) -> f32 {
    let ymax = want.iter().fold(0f32, |m, v| m.max(v.abs()));
    (4.0 * 2f32.powi(-11) * ymax).max(TOL)
}

/// Runs `g` (one GEMM-form op) on the `Limits::default()` context and checks it against
/// `want` with tolerance `tol`, after asserting the op is one dispatch of `entry`.
fn check_gemm(
    name: &str,
    g: &Graph,
    entry: &str,
    pack: &Pack,
    io: (&[(usize, &[f32])], usize),
    want: &Tensor,
    tol: f32,
) {
    assert_eq!(g.ops.len(), 1, "{name}: one dispatch");
    assert_eq!(g.ops[0].entry, entry, "{name}: kernel under test");
    let r = run_on(common::ctx_default_limits(), g, pack, io.0, &[io.1]);
    let d = common::diff(&r[0], &want.data);
    eprintln!("{name} ({entry} {:?}): {d:?}, tol {tol:e}", g.precision);
    assert!(
        d.max_abs <= tol,
        "{name} {:?}: max abs {} > {tol}",
        g.precision,
        d.max_abs
    );
}

fn check(name: &str, got: &[f32], want: &Tensor) {
    let d = common::diff(got, &want.data);
    eprintln!("{name}: {d:?}");
    assert!(d.max_abs <= TOL, "{name}: max abs {}", d.max_abs);
}

fn conv_case(name: &str) {
    let f = load(name);
    // One source `x`, or two channel-concatenated ones `xa`, `xb` (b through ReLU6 where
    // the metadata says so).
    let srcs: Vec<(Tensor, bool)> = if f.contains("x") {
        vec![(f.f32("x").unwrap(), false)]
    } else {
        let relu6 = f.metadata("relu6_b") == Some("true");
        vec![(f.f32("xa").unwrap(), false), (f.f32("xb").unwrap(), relu6)]
    };
    let x = &srcs[0].0;
    let w = f.f32("weight").unwrap();
    let b = f.contains("bias").then(|| f.f32("bias").unwrap());
    let y = f.f32("y").unwrap();
    let three_d = x.shape.len() == 5;
    let n = x.shape[0];
    let input = if three_d {
        (x.shape[2], x.shape[3], x.shape[4])
    } else {
        (1, x.shape[2], x.shape[3])
    };
    let mut pack = Pack { data: Vec::new() };
    let mut cw = pack.conv(&w, b.as_ref(), false);
    if b.is_none() {
        cw.bias = None;
    }
    let geom = ConvGeom {
        frames: n,
        input,
        stride: meta3(&f, "stride", (1, 1, 1)),
        pad: meta3(&f, "padding", (0, 0, 0)),
        dil: {
            let d = meta3(&f, "dilation", (1, 1, 1));
            (d.1, d.2)
        },
        circular: f.metadata("circular") == Some("true"),
    };
    let act = if f.metadata("act") == Some("leaky_relu") {
        Act::Leaky
    } else {
        Act::None
    };
    // Both forms of the tiled kernel: one output pixel per invocation (GPUs) and four
    // (CPU adapters; these small images end in partial invocations).
    // And the adapter's own choice (lavapipe: subgroups, so 3x3 "same" convs on widths
    // that are a multiple of 4 run conv_sg4, of 8 conv_sg8). Then the GPU form
    // (conv_gemm) at f32 and f16 on the Limits::default() context.
    for (tuning, precision) in [
        (Tuning::one_pixel(), Precision::F32),
        (
            Tuning::for_device_type(wgpu::DeviceType::Cpu),
            Precision::F32,
        ),
        (Tuning::for_context(common::ctx()), Precision::F32),
        (Tuning::gpu(), Precision::F32),
        (Tuning::gpu(), Precision::F16),
    ] {
        let mut g = Graph {
            tuning,
            precision,
            ..Graph::default()
        };
        let ins: Vec<(usize, &[f32])> = srcs
            .iter()
            .map(|(t, _)| (g.pinned(t.data.len(), "x"), &t.data[..]))
            .collect();
        let out = g.pinned(y.data.len(), "y");
        let src = |i: usize| Src {
            s: whole(ins[i].0, srcs[i].0.data.len() / n),
            ch: srcs[i].0.shape[1],
            relu6: srcs[i].1,
        };
        ops::conv(
            &mut g,
            src(0),
            (srcs.len() > 1).then(|| src(1)),
            whole(out, y.data.len() / n),
            &cw,
            geom,
            act,
        );
        if tuning.gemm {
            let tol = match precision {
                Precision::F32 => TOL,
                Precision::F16 => tol_f16(&y.data),
            };
            // 3x3 stride-1 2D convs stage a halo patch, the others im2col rows.
            let rows = !three_d
                && (cw.kh, cw.kw) == (3, 3)
                && geom.stride == (1, 1, 1)
                && geom.dil == (1, 1);
            let entry = if rows { "conv_gemm_rows" } else { "conv_gemm" };
            check_gemm(name, &g, entry, &pack, (&ins, out), &y, tol);
            continue;
        }
        if cw.tiled.is_some() {
            let d = geom.dil.0;
            let row = !three_d
                && (cw.kh, cw.kw) == (3, 3)
                && geom.stride == (1, 1, 1)
                && geom.pad == (0, d, d)
                && geom.dil == (d, d)
                && y.shape[3] % (4 * d) == 0;
            let npix: usize = y.shape[2..].iter().product();
            let one = (cw.kt, cw.kh, cw.kw) == (1, 1, 1)
                && geom.stride == (1, 1, 1)
                && geom.pad == (0, 0, 0)
                && npix % 4 == 0;
            let down = !three_d
                && (cw.kh, cw.kw) == (2, 4)
                && geom.stride == (1, 2, 4)
                && y.shape[3] % 4 == 0;
            let blocks = cw.tiled.as_ref().map_or(0, |t| t.blocks);
            let entry = match tuning.conv_pixels {
                4 if tuning.subgroups && row && y.shape[3] % (8 * d) == 0 => "conv_sg8",
                4 if tuning.subgroups && row => "conv_sg4",
                4 if tuning.subgroups && down => "conv_down_sg4",
                4 if tuning.subgroups && one && blocks > 1 => "conv1_sg8",
                4 if tuning.subgroups && one => "conv1_sg4",
                4 => "conv_tiled4",
                _ => "conv_tiled",
            };
            assert!(
                g.ops.iter().all(|o| o.entry == entry),
                "{name}: kernel under test"
            );
        }
        let r = run(&g, &pack, &ins, &[out]);
        check(&format!("{name} ({tuning:?})"), &r[0], &y);
    }
}

#[test]
fn conv2d_circular_3x3() {
    conv_case("conv2d_circ3x3");
}

#[test]
fn conv2d_1x1_rows() {
    conv_case("conv2d_1x1_w8");
}

#[test]
fn conv2d_circular_3x3_rows() {
    conv_case("conv2d_circ3x3_w8");
}

#[test]
fn conv2d_zero_padded_3x3_rows() {
    conv_case("conv2d_zero3x3_w12");
}

#[test]
fn conv2d_circular_3x3_on_1x1() {
    conv_case("conv2d_circ3x3_1x1");
}

#[test]
fn conv2d_dilated() {
    conv_case("conv2d_dil4");
}

/// conv_sg4 with pixels and rows d apart: the spatial gate's d = 4 (zero padding, a
/// partial block of rows), circular d = 4 (the wrap inside a tile), d = 2.
#[test]
fn conv2d_dilated_rows() {
    conv_case("conv2d_dil4_w32");
    conv_case("conv2d_dil4_circ_w16");
    conv_case("conv2d_dil2_w8");
}

#[test]
fn conv2d_strided_down() {
    conv_case("conv2d_down");
}

/// The subgroup form of the down blocks' strided conv (output widths a multiple of 4):
/// a partial second channel block, a partial workgroup.
#[test]
fn conv2d_strided_down_rows() {
    conv_case("conv2d_down_w12");
}

#[test]
fn conv2d_1x1_bias() {
    conv_case("conv2d_1x1_bias");
}

/// Two sources (b through ReLU6), two column tiles of conv_gemm (70 channels), 25 K
/// chunks (the last partial), a row tile across the frame boundary.
#[test]
fn conv2d_two_sources() {
    conv_case("conv2d_two_src");
}

#[test]
fn conv3d_3x3x3_circular() {
    conv_case("conv3d_3x3x3");
}

#[test]
fn conv3d_temporal_down() {
    conv_case("conv3d_down");
}

fn convt_case(name: &str) {
    let f = load(name);
    let x = f.f32("x").unwrap();
    let w = f.f32("weight").unwrap();
    let y = f.f32("y").unwrap();
    let n = x.shape[0];
    let input = if x.shape.len() == 5 {
        (x.shape[2], x.shape[3], x.shape[4])
    } else {
        (1, x.shape[2], x.shape[3])
    };
    let b = f.contains("bias").then(|| f.f32("bias").unwrap());
    let mut pack = Pack { data: Vec::new() };
    let cw = pack.conv(&w, b.as_ref(), true);
    assert!(
        cw.tiled.is_some(),
        "{name}: the tiled form is one under test"
    );
    // The plain kernel (one pixel per invocation), CPU adapters' tiled 4-pixel one, the
    // subgroup one (lavapipe's own choice), and the GPU form at f32 and f16 (on the
    // Limits::default() context).
    let sg = Tuning::for_context(common::ctx());
    assert!(sg.subgroups, "subgroup CPU adapter expected (lavapipe)");
    for (tuning, entry, precision) in [
        (Tuning::one_pixel(), "convt", Precision::F32),
        (
            Tuning::for_device_type(wgpu::DeviceType::Cpu),
            "convt_tiled4",
            Precision::F32,
        ),
        (sg, "convt_sg4", Precision::F32),
        (Tuning::gpu(), "convt_gemm", Precision::F32),
        (Tuning::gpu(), "convt_gemm", Precision::F16),
    ] {
        let mut g = Graph {
            tuning,
            precision,
            ..Graph::default()
        };
        let xin = g.pinned(x.data.len(), "x");
        let out = g.pinned(y.data.len(), "y");
        ops::convt(
            &mut g,
            whole(xin, x.data.len() / n),
            whole(out, y.data.len() / n),
            &cw,
            n,
            input,
            Act::None,
        );
        if tuning.gemm {
            let tol = match precision {
                Precision::F32 => TOL,
                Precision::F16 => tol_f16(&y.data),
            };
            check_gemm(name, &g, entry, &pack, (&[(xin, &x.data)], out), &y, tol);
            continue;
        }
        assert!(
            g.ops.iter().all(|o| o.entry == entry),
            "{name}: kernel under test"
        );
        let r = run(&g, &pack, &[(xin, &x.data)], &[out]);
        check(&format!("{name} ({entry})"), &r[0], &y);
    }
}

#[test]
fn convt2d() {
    convt_case("convt2d_basic");
}

#[test]
fn convt3d_overlapping_time_taps() {
    convt_case("convt3d_basic");
}

/// 96 GEMM columns (12 channels x 8 taps: two column tiles of convt_gemm), a partial K
/// chunk, bias.
#[test]
fn convt2d_two_column_tiles() {
    convt_case("convt2d_wide");
}

/// 37 output channels: three blocks of up to 16 (the last with one partial vec4), so
/// convt_sg4's and convt_tiled4's block offsets and channel masks are exercised; 7
/// input channels, 2x9 input pixels (18 pairs: a partial last invocation), two
/// frames, bias.
#[test]
fn convt2d_three_blocks() {
    convt_case("convt2d_blocks");
}

/// The one-pixel forms (`Tuning::one_pixel`, the GPU path before `lstm_gemm`; the GPU
/// form's cases are `lstm_gemm_*`).
fn lstm_case(name: &str) {
    lstm_case_tuned(name, Tuning::one_pixel());
}

fn lstm_case_tuned(name: &str, tuning: Tuning) {
    lstm_case_at(name, tuning, 0);
}

/// The cell with its input `x` at float `x_off` of its tensor (an offset that is not a
/// multiple of 4 makes the subgroup forms pack with scalar loads, `lstm_pack`).
fn lstm_case_at(name: &str, tuning: Tuning, x_off: usize) {
    let f = load(name);
    let (x, h, c) = (
        f.f32("x").unwrap(),
        f.f32("h").unwrap(),
        f.f32("c").unwrap(),
    );
    let (w, b) = (f.f32("weight").unwrap(), f.f32("bias").unwrap());
    assert_eq!(f.metadata("relu6_input"), Some("true"));
    let (n, cx, hh, ww) = (x.shape[0], x.shape[1], x.shape[2], x.shape[3]);
    let hid = h.shape[1];
    let mut pack = Pack { data: Vec::new() };
    let mut cw = pack_lstm(&mut pack.data, &w.data, &b.data, hid, cx + hid);
    assert!(cw.tiled.is_some(), "the tiled kernel is the one under test");
    if tuning.winograd == Winograd::F2 {
        cw.wino = pack_lstm_wino(&mut pack.data, &w.data, &b.data, hid, cx + hid);
        assert!(cw.wino.is_some(), "{name}: a Winograd block fits");
    }
    let mut g = Graph {
        tuning,
        ..Graph::default()
    };
    let tx = g.pinned(x_off + x.data.len(), "x");
    let th = g.pinned(h.data.len(), "h");
    let tc = g.pinned(c.data.len(), "c");
    let to = g.pinned(h.data.len(), "h_out");
    let chw = hid * hh * ww;
    let io = LstmIo {
        a: at(tx, x_off, cx * hh * ww),
        a_ch: cx,
        b: None,
        h: Some(whole(th, chw)),
        c: whole(tc, chw),
        has_c: true,
        out: whole(to, chw),
        out2: None,
    };
    ops::lstm(&mut g, io, &cw, n, hid, hh, ww);
    let sg = tuning.lstm_pixels == 4 && tuning.subgroups && ww % 4 == 0;
    let wino = tuning.winograd_form() == Winograd::F2 && tuning.subgroups;
    if hh * ww * n >= ops::SMALL_PIXELS || sg || wino {
        let (hb, nblk) = cw.tiled.as_ref().map_or((0, 0), |t| (t.0, t.1.len()));
        let entry = match (tuning.lstm_pixels, tuning.subgroups && ww % 4 == 0) {
            _ if wino && cw.wino.is_some() && tuning.lstm_pixels == 4 => "lstm_wino2",
            (4, true) if ww % 8 == 0 && hh * ww * n >= ops::SG8_MIN_PIXELS => {
                match ops::sg_windows(hb, nblk) {
                    8 => "lstm_sg8_w8",
                    4 => "lstm_sg8_w4",
                    2 => "lstm_sg8_w2",
                    _ => "lstm_sg8_w1",
                }
            }
            (4, true) => match ops::sg_windows(hb, nblk) {
                8 => "lstm_sg_w8",
                4 => "lstm_sg_w4",
                2 => "lstm_sg_w2",
                _ => "lstm_sg_w1",
            },
            (4, false) => "lstm_tiled4",
            _ => "lstm_tiled",
        };
        // The subgroup forms read a texture a pack dispatch writes first: vec4 loads
        // where the offsets are multiples of 4, else scalar ones.
        let pack = if x_off % 4 == 0 {
            "lstm_pack4"
        } else {
            "lstm_pack"
        };
        let packs = g.ops.iter().filter(|o| o.entry == pack).count();
        assert_eq!(
            packs,
            entry.starts_with("lstm_sg") as usize,
            "{name}: {pack}"
        );
        assert!(
            g.ops.iter().all(|o| o.entry == entry || o.entry == pack),
            "{name}: kernel under test"
        );
    } else if cw.tiled.is_some() {
        // Few pixels: every block in one dispatch, weights from storage.
        assert!(
            g.ops.iter().all(|o| o.entry == "lstm_tiled_small"),
            "{name}: kernel under test"
        );
    }
    let xs: Vec<f32> = std::iter::repeat_n(f32::NAN, x_off)
        .chain(x.data.iter().copied())
        .collect();
    let r = run(
        &g,
        &pack,
        &[(tx, &xs), (th, &h.data), (tc, &c.data)],
        &[to, tc],
    );
    check(&format!("{name}.h"), &r[0], &f.f32("h_out").unwrap());
    check(&format!("{name}.c"), &r[1], &f.f32("c_out").unwrap());
}

/// The Winograd form (`lstm_wino2`, forced: `auto` keeps it off) on the subgroup
/// adapter, against the same PyTorch cells: odd heights and widths (7x37: a partial last
/// tile in both directions), a 1x1 image (one tile, three of its four outputs outside),
/// two frames of 2x8, 17 hidden channels in blocks of 2 (the last partial), 116 input
/// channels. Tolerance TOL: the transforms add O(1e-6) rounding on O(1) data.
#[test]
fn lstm_cell_winograd_f2() {
    let t = Tuning {
        winograd: Winograd::F2,
        ..Tuning::for_context(common::ctx())
    };
    assert!(t.subgroups, "subgroup CPU adapter expected (lavapipe)");
    for name in [
        "lstm_7x37",
        "lstm_1x1",
        "lstm_c5",
        "lstm_2x8_small",
        "lstm_4x64_c17",
        "lstm_4x64_hb3",
        "lstm_8x36",
    ] {
        lstm_case_tuned(name, t);
    }
}

#[test]
fn lstm_cell_c5() {
    lstm_case("lstm_c5");
}

#[test]
fn lstm_cell_1x1() {
    lstm_case("lstm_1x1");
}

/// 7x37 = 259 pixels: the uniform-window kernels (>= 256 pixels), one pixel per
/// invocation and four (the last invocation has 3 pixels), 5 hidden channels (two
/// blocks, the second partial).
#[test]
fn lstm_cell_uniform_one_pixel() {
    lstm_case_tuned("lstm_7x37", Tuning::one_pixel());
}

#[test]
fn lstm_cell_uniform_four_pixels() {
    lstm_case_tuned("lstm_7x37", Tuning::for_device_type(wgpu::DeviceType::Cpu));
}

/// The subgroup kernel where the adapter has subgroups (lavapipe), else the 4-pixel
/// one: 8x36 (both image edges in one invocation's row, blocks of 4 hidden channels,
/// the second partial: two windows in one dispatch, `lstm_sg_w2`) and 4x64 with 116
/// input channels (blocks of 3, the second partial).
#[test]
fn lstm_cell_subgroup_rows_hb4() {
    let t = Tuning::for_context(common::ctx());
    assert_eq!(
        t.lstm_pixels, 4,
        "CPU adapter expected (lavapipe / llvmpipe)"
    );
    lstm_case_tuned("lstm_8x36", t);
}

/// 17 hidden channels in blocks of 4: two windows per dispatch (`lstm_sg_w2`, 8
/// channels per invocation), the last dispatch's second window repeating the partial
/// fifth block and storing nothing of it.
#[test]
fn lstm_cell_subgroup_partial_last_pair() {
    lstm_case_tuned("lstm_4x64_c17", Tuning::for_context(common::ctx()));
}

/// 2 frames of 2x8 pixels: below SMALL_PIXELS, where the other kernels switch to
/// weights from storage; the subgroup kernel takes it as it is (`lstm_sg_w2`).
/// The subgroup cells with an input slice at an offset that is not a multiple of 4:
/// the pack takes scalar loads (`lstm_pack`; NaN before the slice, so a vec4 load
/// from the wrong place would show), the 4-pixel and the 8-pixel cells.
#[test]
fn lstm_cell_subgroup_unaligned_input() {
    for name in ["lstm_4x64_hb2", "lstm_8x36"] {
        lstm_case_at(name, Tuning::for_context(common::ctx()), 1);
    }
}

#[test]
fn lstm_cell_subgroup_small_image() {
    lstm_case_tuned("lstm_2x8_small", Tuning::for_context(common::ctx()));
}

/// One block of 3 hidden channels: one window per dispatch (`lstm_sg_w1`).
#[test]
fn lstm_cell_subgroup_rows_one_block() {
    lstm_case_tuned("lstm_8x32_c3", Tuning::for_context(common::ctx()));
}

#[test]
fn lstm_cell_subgroup_rows_hb3() {
    lstm_case_tuned("lstm_4x64_hb3", Tuning::for_context(common::ctx()));
}

/// 159 input channels: two hidden channels per 64 KiB window, four windows per
/// dispatch (`lstm_sg_w4`; 17 = 8 + 8 + 1 hidden channels).
#[test]
fn lstm_cell_subgroup_four_windows() {
    lstm_case_tuned("lstm_4x64_hb2", Tuning::for_context(common::ctx()));
}

/// 228 input channels: one hidden channel per 64 KiB window, so the subgroup kernel
/// reads eight windows per dispatch (`lstm_sg_w8`; 9 hidden channels: one full
/// dispatch, then one whose last 7 windows repeat the ninth and store nothing).
#[test]
fn lstm_cell_subgroup_eight_windows() {
    lstm_case_tuned("lstm_4x64_hb1", Tuning::for_context(common::ctx()));
}

/// The 4-pixel kernel without subgroups (what llvmpipe-GL runs) on the same rows.
#[test]
fn lstm_cell_rows_without_subgroups() {
    lstm_case_tuned("lstm_8x36", Tuning::for_device_type(wgpu::DeviceType::Cpu));
}

/// The GPU form (`lstm_gemm`) on a context with exactly `wgpu::Limits::default()`: the
/// golden's input split into `x_a` (first `a_ch` channels) and `x_b` (the rest) when
/// `a_ch` is given, so both in-place sources are read, and a second output copy of h'.
/// Asserts the step is one dispatch of `lstm_gemm`. f32: TOL. f16: four roundings of
/// 2^-11 relative to max(1, the output's max magnitude): the output's own store (the c
/// state stays f32), x / h and the weights (and their f16 products) reaching the gates
/// through the f32 sums: with PyTorch's weight init (|w| ~ 1/sqrt(K), these goldens)
/// the K terms' independent roundings add up to about 2^-11 of a gate's magnitude, not
/// sqrt(K) times it. Measured: at most 1.8 x 2^-11 x max(1, |out|) over every golden.
fn lstm_gemm_case(name: &str, precision: Precision, a_ch: Option<usize>) {
    lstm_gemm_case_with(
        name,
        precision,
        GemmCase {
            a_ch,
            ..GemmCase::default()
        },
    )
}

/// Variants of [`lstm_gemm_case`].
#[derive(Clone, Copy, Default)]
struct GemmCase {
    /// Channels of x_a (the rest go to x_b); all of x when `None`.
    a_ch: Option<usize>,
    /// The weights in the checkpoint layout instead of the blocks.
    plain: bool,
    /// The input half hoisted: `lstm_gemm_pre` on all frames, then the step on the
    /// pre-gates (one source only).
    hoist: bool,
}

/// The golden's weights in the packing `plain` asks for.
fn lstm_weights(f: &TensorFile, pack: &mut Pack, plain: bool) -> LstmW {
    let (w, b) = (f.f32("weight").unwrap(), f.f32("bias").unwrap());
    let (hid, cin) = (w.shape[0] / 4, w.shape[1]);
    let cw = if plain {
        let (off, bias) = (pack.push(&w.data), pack.push(&b.data));
        LstmW {
            conv: ConvW::from_shape(off, Some(bias), &w.shape, false),
            tiled: None,
            wino: None,
        }
    } else {
        pack_lstm(&mut pack.data, &w.data, &b.data, hid, cin)
    };
    assert_eq!(cw.tiled.is_none(), plain);
    cw
}

/// f32: TOL; f16: see [`lstm_gemm_case`].
fn lstm_check(what: &str, precision: Precision, got: &[f32], want: &Tensor) {
    let tol = match precision {
        Precision::F32 => TOL,
        Precision::F16 => {
            let big = want.data.iter().fold(1f32, |m, v| m.max(v.abs()));
            4.0 * 2f32.powi(-11) * big
        }
    };
    let d = common::diff(got, &want.data);
    eprintln!("{what} {precision:?}: {d:?} (tol {tol})");
    assert!(
        d.max_abs <= tol,
        "{what} {precision:?}: max abs {}",
        d.max_abs
    );
}

fn lstm_gemm_case_with(name: &str, precision: Precision, case: GemmCase) {
    let f = load(name);
    let (x, h, c) = (
        f.f32("x").unwrap(),
        f.f32("h").unwrap(),
        f.f32("c").unwrap(),
    );
    let (n, cx, hh, ww) = (x.shape[0], x.shape[1], x.shape[2], x.shape[3]);
    let (hid, hw) = (h.shape[1], hh * ww);
    let mut pack = Pack { data: Vec::new() };
    let cw = lstm_weights(&f, &mut pack, case.plain);
    let mut g = Graph {
        tuning: Tuning::gpu(),
        precision,
        ..Graph::default()
    };
    let a_ch = case.a_ch.unwrap_or(cx);
    let b_ch = cx - a_ch;
    // x split channel-wise per frame into [n, a_ch, h, w] and [n, b_ch, h, w].
    let part = |lo: usize, hi: usize| -> Vec<f32> {
        (0..n)
            .flat_map(|i| x.data[(i * cx + lo) * hw..(i * cx + hi) * hw].to_vec())
            .collect()
    };
    let (xa, xb) = (part(0, a_ch), part(a_ch, cx));
    let ta = g.pinned(xa.len(), "x_a");
    let tb = g.pinned(xb.len().max(1), "x_b");
    let [th, to, to2] = ["h", "h_out", "h_out2"].map(|s| g.pinned(h.data.len(), s));
    // The cell state is f32 at every precision (lstm_common.wgsl), as the network's.
    let tc = g.pinned_f32(h.data.len(), "c");
    let chw = hid * hw;
    let io = LstmIo {
        a: whole(ta, a_ch * hw),
        a_ch,
        b: (b_ch > 0).then(|| (whole(tb, b_ch * hw), b_ch)),
        h: Some(whole(th, chw)),
        c: whole(tc, chw),
        has_c: true,
        out: whole(to, chw),
        out2: Some(whole(to2, chw)),
    };
    let entries: &[&str] = if case.hoist {
        assert_eq!(b_ch, 0, "the hoisted half has one source");
        let pre = ops::lstm_input(&mut g, io.a, a_ch, &cw, n, hid, (hh, ww), "pre");
        ops::lstm_hoisted(&mut g, io, whole(pre, 4 * chw), &cw, n, hid, hh, ww);
        &["lstm_gemm_pre", "lstm_gemm"]
    } else {
        ops::lstm(&mut g, io, &cw, n, hid, hh, ww);
        &["lstm_gemm"]
    };
    let got: Vec<&str> = g.ops.iter().map(|o| o.entry).collect();
    assert_eq!(got, entries, "{name}: one GEMM dispatch per step");
    let mut inputs = vec![(ta, &xa[..]), (th, &h.data[..]), (tc, &c.data[..])];
    if b_ch > 0 {
        inputs.push((tb, &xb[..]));
    }
    let ids: Vec<usize> = inputs.iter().map(|x| x.0).collect();
    let data: Vec<&[f32]> = inputs.iter().map(|x| x.1).collect();
    let outs = [to, tc, to2];
    let plan = Plan::new(common::ctx_default_limits(), &g, &pack.data, &ids, &outs);
    let r = plan.unwrap().run(&data).unwrap();
    for (out, got) in [("h_out", &r[0]), ("c_out", &r[1]), ("h_out", &r[2])] {
        lstm_check(
            &format!("{name} gemm {out}"),
            precision,
            got,
            &f.f32(out).unwrap(),
        );
    }
}

/// Every LSTM golden under the GPU form, f32 and f16: 1x1 and 2x8 images (tiles of one
/// and four pixel groups), W not a multiple of 4, 5 / 9 / 17 hidden channels (partial
/// channel tiles), 116-228 input channels in blocks of 1 to 4.
#[test]
fn lstm_gemm_every_golden() {
    let names = [
        "lstm_c5",
        "lstm_1x1",
        "lstm_7x37",
        "lstm_8x36",
        "lstm_2x8_small",
        "lstm_4x64_c17",
        "lstm_8x32_c3",
        "lstm_4x64_hb3",
        "lstm_4x64_hb2",
        "lstm_4x64_hb1",
    ];
    for name in names {
        lstm_gemm_case(name, Precision::F32, None);
        lstm_gemm_case(name, Precision::F16, None);
    }
}

/// Both in-place input sources (x split into x_a and x_b, as the decoder's
/// concat(ctx, g)), f32 and f16.
#[test]
fn lstm_gemm_two_sources() {
    for p in [Precision::F32, Precision::F16] {
        lstm_gemm_case("lstm_7x37", p, Some(3));
        lstm_gemm_case("lstm_4x64_hb1", p, Some(100));
    }
}

/// The checkpoint layout (what the packer keeps when no block fits a 64 KiB window):
/// the GPU form reads `[4 hid][cin][3][3]` at `w_off`, the bias at `bias_off`.
#[test]
fn lstm_gemm_plain_layout() {
    for p in [Precision::F32, Precision::F16] {
        let plain = |a_ch| GemmCase {
            a_ch,
            plain: true,
            ..GemmCase::default()
        };
        lstm_gemm_case_with("lstm_7x37", p, plain(Some(3)));
        lstm_gemm_case_with("lstm_1x1", p, plain(None));
    }
}

/// The hoisted input half (`lstm_gemm_pre` over the golden's frames into pre-gates,
/// then `lstm_gemm` adding the hidden half to them), f32 and f16, in both packings:
/// the same golden as the one-dispatch step.
#[test]
fn lstm_gemm_hoisted() {
    for p in [Precision::F32, Precision::F16] {
        for (name, plain) in [
            ("lstm_7x37", false),
            ("lstm_4x64_hb1", false),
            ("lstm_2x8_small", true),
        ] {
            let case = GemmCase {
                plain,
                hoist: true,
                ..GemmCase::default()
            };
            lstm_gemm_case_with(name, p, case);
        }
    }
}

fn attention_case(name: &str) {
    let f = load(name);
    let l = f.f32("l").unwrap();
    let q = f.f32("g").unwrap();
    let want = f.f32("context").unwrap();
    let (b, m, c, h, w) = (l.shape[0], l.shape[1], l.shape[2], l.shape[3], l.shape[4]);
    let chw = c * h * w;
    let mut pack = Pack { data: Vec::new() };
    let t = |n: &str| f.f32(n).unwrap();
    // The schema's parts of one attention block, by the golden's (unprefixed) names;
    // the reference's shapes must be the schema's.
    let parts = attention_parts(0, c);
    let local = |n: &str| n.strip_prefix("attention.0.").unwrap().to_string();
    let convs = ATTENTION_CONVS.map(|i| {
        let part = &parts[i];
        let (w, b) = (t(&local(&part.weight)), t(&local(&part.bias_name())));
        assert_eq!(w.shape, part.shape, "{}", part.weight);
        pack.conv(&w, Some(&b), false)
    });
    // The spatial gate's reduce split by its input halves, as the loader does.
    let reduce = &parts[SPATIAL_REDUCE];
    let (rw, rb) = (t(&local(&reduce.weight)), t(&local(&reduce.bias_name())));
    assert_eq!(rw.shape, reduce.shape, "{}", reduce.weight);
    let [rl, rg, sum] = split_reduce(&rw.data, &rb.data, rw.shape[0], rw.shape[1] / 2);
    let mut split = |(w, b, shape): SplitPart| {
        let tensor = |data: Vec<f32>, shape: Vec<usize>| Tensor { shape, data };
        let bias = b.map(|b| tensor(b, vec![shape[0]]));
        pack.conv(&tensor(w, shape.to_vec()), bias.as_ref(), false)
    };
    let s_split = SpatialSplit {
        l: split(rl),
        g: split(rg),
        sum: split(sum),
    };
    let att = AttentionW::from_parts(convs, s_split);
    // The engine's window is slot-major [M, B, C, h, w]; put the query in an extra slot.
    let mut win = vec![0f32; (m + 1) * b * chw];
    for bi in 0..b {
        for s in 0..m {
            let src = &l.data[(bi * m + s) * chw..][..chw];
            win[(s * b + bi) * chw..][..chw].copy_from_slice(src);
        }
        win[(m * b + bi) * chw..][..chw].copy_from_slice(&q.data[bi * chw..][..chw]);
    }
    // GPU choices and the adapter's own (lavapipe: the 1x1 subgroup convs and the
    // one-invocation-per-plane reductions).
    for tuning in [Tuning::default(), Tuning::for_context(common::ctx())] {
        // Each tuning twice: every slot computed (a decoder's step 0), and with one slot
        // stale (a later step: the cached slots kept, the one written since recomputed).
        for stale in [None, Some(m / 2)] {
            attention_run(
                name,
                &att,
                (&win, stale),
                &want,
                (m, b, c, h, w),
                (tuning, Precision::F32),
                &pack,
            );
        }
    }
    let f16 = (Tuning::gpu(), Precision::F16);
    attention_run(name, &att, (&win, None), &want, (m, b, c, h, w), f16, &pack);
}

/// One attention golden. With `stale = Some(s)` the window's slot s first holds other
/// values (the slot's frames negated and shifted); the block runs on that window with
/// every slot fresh, an identity conv then writes the true slot s into the window, and
/// the block runs again with only slot s fresh ([`network::Fresh::Slot`]): the context
/// must be the golden's, so the kept slots' `W_l l` and means are right and slot s's
/// were recomputed.
fn attention_run(
    name: &str,
    att: &AttentionW,
    (win, stale): (&[f32], Option<usize>),
    want: &Tensor,
    (m, b, c, h, w): (usize, usize, usize, usize, usize),
    (tuning, precision): (Tuning, Precision),
    pack: &Pack,
) {
    let chw = c * h * w;
    let mut pack = Pack {
        data: pack.data.clone(),
    };
    let mut g = Graph {
        tuning,
        precision,
        ..Graph::default()
    };
    let mut eye = vec![0f32; c * c];
    for i in 0..c {
        eye[i * c + i] = 1.0;
    }
    let id = Tensor::new(vec![c, c, 1, 1], eye).unwrap();
    let idw = pack.conv(&id, None, false);
    // A 1x1 identity conv copies `frames` frames (a pinned output needs a dispatch).
    let copy = |g: &mut Graph, from: Slice, to: Slice, frames: usize| {
        let s = Src {
            s: from,
            ch: c,
            relu6: false,
        };
        let geom = ConvGeom::same2d(frames, h, w, 0, false);
        ops::conv(g, s, None, to, &idw, geom, Act::None);
    };
    let tw = g.pinned(win.len(), "window");
    let scr = AttScratch::new(&mut g, m, b, c, h * w, "att");
    let q_off = m * b * chw;
    let mut inputs = Vec::new();
    let mut input = win.to_vec();
    let fresh = match stale {
        None => network::Fresh::All,
        Some(s) => {
            let slot = s * b * chw..(s + 1) * b * chw;
            let truth = g.pinned(b * chw, "slot");
            for v in &mut input[slot.clone()] {
                *v = 0.5 - *v;
            }
            inputs.push((truth, &win[slot]));
            let all = network::Fresh::All;
            network::attention(&mut g, att, &scr, whole(tw, chw), q_off, all, h, w);
            copy(&mut g, whole(truth, chw), at(tw, s * b * chw, chw), b);
            network::Fresh::Slot(s)
        }
    };
    inputs.push((tw, &input));
    network::attention(&mut g, att, &scr, whole(tw, chw), q_off, fresh, h, w);
    let out = g.pinned(b * chw, "context");
    copy(
        &mut g,
        at(scr.scratch, scr.ctx_off, chw),
        whole(out, chw),
        b,
    );
    let r = run(&g, &pack, &inputs, &[out]);
    let stale = stale.map_or(String::new(), |s| format!(", slot {s} stale"));
    let what = format!("{name} ({tuning:?}, {precision:?}{stale})");
    if precision == Precision::F16 {
        // f16 window, scratch and context (u = 2^-11 each): the gates' instance norms
        // divide by a plane's spread, so a rounding of a value near its plane's mean
        // grows; measured at most 1.4 u of the context's magnitude, bounded at 4 u.
        let big = want.data.iter().fold(1f32, |a, v| a.max(v.abs()));
        let d = common::diff(&r[0], &want.data);
        eprintln!(
            "{what}: {d:?} ({:.2} u of max)",
            d.max_abs / (big * 2f32.powi(-11))
        );
        assert!(d.max_abs <= 4.0 * 2f32.powi(-11) * big, "{what}: {d:?}");
    } else {
        check(&what, &r[0], want);
    }
}

#[test]
fn attention_c8() {
    attention_case("attention_c8");
}

#[test]
fn attention_c24() {
    attention_case("attention_c24");
}

#[test]
fn attention_1x1_spatial() {
    attention_case("attention_1x1");
}

#[test]
fn branch3d_view_and_folded_convs() {
    let f = load("view3d_basic");
    let e = f.f32("e").unwrap();
    let (b, m, c, h, w) = (e.shape[0], e.shape[1], e.shape[2], e.shape[3], e.shape[4]);
    let (iw, ib, ow, ob) = (
        f.f32("in_w").unwrap(),
        f.f32("in_b").unwrap(),
        f.f32("out_w").unwrap(),
        f.f32("out_b").unwrap(),
    );
    let d = iw.shape[0];
    // Fold as the loader does: W = W_out W_in, b = W_out b_in + b_out.
    let mut wf = vec![0f32; c * c];
    let mut bf = ob.data.clone();
    for o in 0..c {
        for k in 0..d {
            bf[o] += ow.data[o * d + k] * ib.data[k];
            for i in 0..c {
                wf[o * c + i] += ow.data[o * d + k] * iw.data[k * c + i];
            }
        }
    }
    let mut pack = Pack { data: Vec::new() };
    let cw = pack.conv(
        &Tensor::new(vec![c, c, 1, 1], wf).unwrap(),
        Some(&Tensor::new(vec![c], bf).unwrap()),
        false,
    );
    let mut g = Graph::default();
    let te = g.pinned(e.data.len(), "e");
    let t3 = network::branch3d(&mut g, &Branch3dW::Folded(cw), te, b, m, c, h, w);
    g.tensors[t3].pinned = true;
    let r = run(&g, &pack, &[(te, &e.data)], &[t3]);
    check("view3d_basic", &r[0], &f.f32("t3").unwrap());
}
