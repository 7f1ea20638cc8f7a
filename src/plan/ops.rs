//! One function per GPU op: each fills its kernel's uniform block, picks the workgroup
//! grid and declares its bindings. The structs mirror the WGSL `struct`s field for field.

use bytemuck::{Pod, Zeroable};

use super::graph::{Graph, OpDesc, Res, Slice};
use crate::model::params::{ConvW, LstmW};

fn bytes<T: Pod>(v: &T) -> Vec<u8> {
    bytemuck::bytes_of(v).to_vec()
}

/// Activation fused after a conv.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Act {
    /// None.
    None = 0,
    /// LeakyReLU(0.01).
    Leaky = 1,
    /// ReLU.
    Relu = 2,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ConvP {
    frames: u32,
    cout: u32,
    tin: u32,
    hin: u32,
    win: u32,
    tout: u32,
    hout: u32,
    wout: u32,
    kt: u32,
    kh: u32,
    kw: u32,
    st: u32,
    sh: u32,
    sw: u32,
    pt: u32,
    ph: u32,
    pw: u32,
    dh: u32,
    dw: u32,
    circular: u32,
    act: u32,
    a_ch: u32,
    a_off: u32,
    a_fs: u32,
    relu6_a: u32,
    b_ch: u32,
    b_off: u32,
    b_fs: u32,
    relu6_b: u32,
    o_off: u32,
    o_fs: u32,
    w_off: u32,
    bias_off: u32,
    has_bias: u32,
    gx: u32,
    _pad: u32,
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

/// An input of a conv: a slice, its channel count and whether ReLU6 is applied on read.
#[derive(Clone, Copy, Debug)]
pub struct Src {
    /// Where the frames are.
    pub s: Slice,
    /// Channels read.
    pub ch: usize,
    /// Apply ReLU6 on read (Conv-LSTM stack inputs).
    pub relu6: bool,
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
    let (tout, hout, wout) = geom.output(w);
    let b_src = b.unwrap_or(Src {
        s: a.s,
        ch: 0,
        relu6: false,
    });
    debug_assert_eq!(a.ch + b_src.ch, w.cin);
    let p = ConvP {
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
        b_ch: b_src.ch as u32,
        b_off: b_src.s.off,
        b_fs: b_src.s.fs,
        relu6_b: b_src.relu6 as u32,
        o_off: dst.off,
        o_fs: dst.fs,
        w_off: w.off,
        bias_off: w.bias.unwrap_or(0),
        has_bias: w.bias.is_some() as u32,
        gx: 0,
        _pad: 0,
    };
    let npix = tout * hout * wout;
    let storage = vec![
        (0, Res::T(a.s.t)),
        (1, Res::T(b_src.s.t)),
        (2, Res::T(dst.t)),
    ];
    let macs = geom.frames * npix * w.macs_per_output();
    match w.tiled {
        None => {
            let mut bindings = storage;
            bindings.push((3, Res::Weights));
            g.push(OpDesc {
                file: "conv.wgsl",
                entry: "conv",
                bindings,
                uniform_binding: 4,
                params: bytes(&p),
                groups: [
                    npix.div_ceil(64) as u32,
                    w.cout.div_ceil(4) as u32,
                    geom.frames as u32,
                ],
                stage: String::new(),
                constants: Vec::new(),
                flops: 2 * (w.cout * macs) as u64,
            });
        }
        Some(t) => {
            let px = g.tuning.conv_px();
            // 3x3 stride-1 "same" 2D convs on CPU adapters with subgroups: row_sg.wgsl's
            // conv_sg4 (4 pixels of one row, weights spread over the subgroup).
            let sg = px == 4
                && g.tuning.subgroups
                && (w.kt, w.kh, w.kw) == (1, 3, 3)
                && geom.input.0 == 1
                && geom.stride == (1, 1, 1)
                && geom.dil == (1, 1)
                && geom.pad == (0, 1, 1)
                && wout % 4 == 0;
            // 1x1 stride-1 convs likewise: conv1_sg4 / conv1_sg8 (4 consecutive pixels,
            // two blocks per invocation where there are two).
            let one = px == 4
                && g.tuning.subgroups
                && (w.kt, w.kh, w.kw) == (1, 1, 1)
                && geom.stride == (1, 1, 1)
                && geom.pad == (0, 0, 0)
                && npix % 4 == 0;
            if sg || one {
                // One block per dispatch (conv_sg4, conv1_sg4) or two (conv1_sg8; a
                // partial last pair repeats the last block and stores nothing of it).
                let nblk = t.blocks as usize;
                let per = if one && nblk > 1 { 2 } else { 1 };
                let win = |k: usize| Res::WeightsUniform(t.off + k.min(nblk - 1) as u32 * t.stride);
                let wg = workgroup_for(npix);
                for k in (0..nblk).step_by(per) {
                    let mut q = p;
                    q.w_off = k as u32 * t.nb * 4;
                    q.bias_off = 0;
                    q.has_bias = 0;
                    let n = (w.cout - k * t.nb as usize * 4).min(per * 4 * t.nb as usize);
                    let mut bindings = vec![
                        (0, Res::T(a.s.t)),
                        (1, Res::T(b_src.s.t)),
                        (4, Res::T(dst.t)),
                        (6, win(k)),
                    ];
                    // Both 1x1 entries' layouts include the second window.
                    if one {
                        bindings.push((9, win(k + 1)));
                    }
                    g.push(OpDesc {
                        file: "row_sg.wgsl",
                        entry: match (sg, per) {
                            (true, _) => "conv_sg4",
                            (false, 2) => "conv1_sg8",
                            _ => "conv1_sg4",
                        },
                        bindings,
                        uniform_binding: 12,
                        params: bytes(&q),
                        groups: [npix.div_ceil(wg * 4) as u32, 1, geom.frames as u32],
                        stage: String::new(),
                        constants: vec![("HB", t.nb as u64), ("WG", wg as u64)],
                        flops: 2 * (n * macs) as u64,
                    });
                }
                return;
            }
            for k in 0..t.blocks {
                let mut q = p;
                // conv_tiled's struct has co0 where conv's has w_off; the rest is padding.
                q.w_off = k * t.nb * 4;
                q.bias_off = 0;
                q.has_bias = 0;
                let n = (w.cout - (k * t.nb * 4) as usize).min(4 * t.nb as usize);
                let mut bindings = storage.clone();
                bindings.push((3, Res::WeightsUniform(t.off + k * t.stride)));
                g.push(OpDesc {
                    file: "conv_tiled.wgsl",
                    entry: if px == 4 { "conv_tiled4" } else { "conv_tiled" },
                    bindings,
                    uniform_binding: 4,
                    params: bytes(&q),
                    groups: [npix.div_ceil(64 * px) as u32, 1, geom.frames as u32],
                    stage: String::new(),
                    constants: vec![("NB", t.nb as u64)],
                    flops: 2 * (n * macs) as u64,
                });
            }
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ConvTP {
    frames: u32,
    cin: u32,
    cout: u32,
    tin: u32,
    hin: u32,
    win: u32,
    tout: u32,
    kt: u32,
    in_off: u32,
    in_fs: u32,
    o_off: u32,
    o_fs: u32,
    w_off: u32,
    bias_off: u32,
    act: u32,
    _pad: u32,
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
    let p = ConvTP {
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
        _pad: 0,
    };
    let npix = tout * h * 2 * ww * 4;
    let flops_per_co = 2 * (frames * h * 2 * ww * 4 * tout * w.cin * w.kt.min(t)) as u64;
    if let (Some(tc), 4) = (w.tiled, g.tuning.conv_px()) {
        for k in 0..tc.blocks {
            let mut q = p;
            // convt_tiled4 reads the block's first output channel from w_off.
            q.w_off = k * tc.nb * 4;
            q.bias_off = 0;
            let n = (w.cout - (k * tc.nb * 4) as usize).min(4 * tc.nb as usize);
            g.push(OpDesc {
                file: "convt.wgsl",
                entry: "convt_tiled4",
                bindings: vec![
                    (0, Res::T(src.t)),
                    (1, Res::T(dst.t)),
                    (4, Res::WeightsUniform(tc.off + k * tc.stride)),
                ],
                uniform_binding: 3,
                params: bytes(&q),
                groups: [(tout * h * ww).div_ceil(256) as u32, 8, frames as u32],
                stage: String::new(),
                constants: vec![("NB", tc.nb as u64)],
                flops: flops_per_co * n as u64,
            });
        }
        return;
    }
    g.push(OpDesc {
        file: "convt.wgsl",
        entry: "convt",
        bindings: vec![(0, Res::T(src.t)), (1, Res::T(dst.t)), (2, Res::Weights)],
        uniform_binding: 3,
        params: bytes(&p),
        groups: [
            npix.div_ceil(64) as u32,
            w.cout.div_ceil(4) as u32,
            frames as u32,
        ],
        stage: String::new(),
        constants: Vec::new(),
        flops: flops_per_co * w.cout as u64,
    });
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct LstmP {
    frames: u32,
    hid: u32,
    h: u32,
    w: u32,
    a_ch: u32,
    a_off: u32,
    a_fs: u32,
    b_ch: u32,
    b_off: u32,
    b_fs: u32,
    h_off: u32,
    h_fs: u32,
    has_h: u32,
    c_off: u32,
    c_fs: u32,
    has_c: u32,
    o_off: u32,
    o_fs: u32,
    o2_off: u32,
    o2_fs: u32,
    has_o2: u32,
    w_off: u32,
    bias_off: u32,
    _pad: u32,
    nblk: u32,
    _pad2: [u32; 3],
}

/// The slices one Conv-LSTM cell step reads and writes.
#[derive(Clone, Copy, Debug)]
pub struct LstmIo {
    /// First input part (`a_ch` channels; ReLU6 on read).
    pub a: Slice,
    /// Channels of `a`.
    pub a_ch: usize,
    /// Optional second input part (ReLU6 on read).
    pub b: Option<(Slice, usize)>,
    /// Previous hidden state (`None`: zeros, the first encoder step).
    pub h: Option<Slice>,
    /// Cell state, updated in place.
    pub c: Slice,
    /// Whether `c` holds a previous state (else it is taken as zeros and overwritten).
    pub has_c: bool,
    /// New hidden state.
    pub out: Slice,
    /// Optional second copy of the new hidden state.
    pub out2: Option<Slice>,
}

/// Below this many pixels (h * w * frames) a Conv-LSTM step is one dispatch reading its
/// weight blocks from storage, lanes spanning (block, pixel): with a handful of pixels
/// the per-block dispatches would be mostly idle lanes and launch overhead.
pub const SMALL_PIXELS: usize = 256;

/// One Conv-LSTM cell step over `frames` frames of `hid` channels at `h x w`: the tiled
/// kernel (one dispatch per hidden-channel block, weights in a uniform window) when the
/// weights were packed for it, else the plain kernel.
pub fn lstm(g: &mut Graph, io: LstmIo, w: &LstmW, frames: usize, hid: usize, h: usize, ww: usize) {
    let (b, b_ch) = io.b.unwrap_or((io.a, 0));
    let hs = io.h.unwrap_or(io.a);
    let o2 = io.out2.unwrap_or(io.out);
    let p = LstmP {
        frames: frames as u32,
        hid: hid as u32,
        h: h as u32,
        w: ww as u32,
        a_ch: io.a_ch as u32,
        a_off: io.a.off,
        a_fs: io.a.fs,
        b_ch: b_ch as u32,
        b_off: b.off,
        b_fs: b.fs,
        h_off: hs.off,
        h_fs: hs.fs,
        has_h: io.h.is_some() as u32,
        c_off: io.c.off,
        c_fs: io.c.fs,
        has_c: io.has_c as u32,
        o_off: io.out.off,
        o_fs: io.out.fs,
        o2_off: o2.off,
        o2_fs: o2.fs,
        has_o2: io.out2.is_some() as u32,
        w_off: w.conv.off,
        bias_off: w.conv.bias.unwrap_or(0),
        _pad: 0,
        nblk: 0,
        _pad2: [0; 3],
    };
    let cin = io.a_ch + b_ch + if io.h.is_some() { hid } else { 0 };
    let storage = vec![
        (0, Res::T(io.a.t)),
        (1, Res::T(b.t)),
        (2, Res::T(hs.t)),
        (3, Res::T(io.c.t)),
        (4, Res::T(io.out.t)),
        (5, Res::T(o2.t)),
    ];
    match &w.tiled {
        None => {
            let mut bindings = storage;
            bindings.push((6, Res::Weights));
            g.push(OpDesc {
                file: "lstm.wgsl",
                entry: "lstm_cell",
                bindings,
                uniform_binding: 7,
                params: bytes(&p),
                groups: [(h * ww).div_ceil(64) as u32, hid as u32, frames as u32],
                stage: String::new(),
                constants: Vec::new(),
                flops: 2 * (frames * 4 * hid * h * ww * cin * 9) as u64,
            });
        }
        Some((hb, blocks)) => {
            let stride = if blocks.len() > 1 {
                blocks[1] - blocks[0]
            } else {
                0
            };
            let uniform_stride = blocks.windows(2).all(|w| w[1] - w[0] == stride);
            // The subgroup row kernels take small images too: storage-mode weights are
            // per-lane gathers on CPU adapters (nuScenes level 2, 4x16: 1514 ms of a
            // 2712 ms forward on lavapipe).
            // Subgroup form: 4 pixels of one row per invocation (needs w % 4 == 0).
            let sg = g.tuning.lstm_px() == 4 && g.tuning.subgroups && ww % 4 == 0;
            if h * ww * frames < SMALL_PIXELS && uniform_stride && !sg {
                // Few pixels: one dispatch for every block (row y), weights from storage.
                let mut q = p;
                q.w_off = 0;
                q.bias_off = blocks[0] / 4;
                q._pad = stride / 4;
                q.nblk = blocks.len() as u32;
                let mut bindings = storage;
                bindings.push((6, Res::WeightsUniform(blocks[0])));
                bindings.push((8, Res::Weights));
                g.push(OpDesc {
                    file: "lstm_tiled.wgsl",
                    entry: "lstm_tiled",
                    bindings,
                    uniform_binding: 7,
                    params: bytes(&q),
                    groups: [
                        (h * ww * blocks.len()).div_ceil(64) as u32,
                        1,
                        frames as u32,
                    ],
                    stage: String::new(),
                    constants: vec![("HB", *hb as u64), ("STORAGE", 1)],
                    flops: 2 * (frames * 4 * hid * h * ww * cin * 9) as u64,
                });
                return;
            }
            let px = g.tuning.lstm_px();
            let wg = if px == 4 { workgroup_for(h * ww) } else { 64 };
            // Several blocks' windows per dispatch (`lstm_sg_w{1,2,4,8}`): the most with
            // at most 16 channels and no more windows than blocks (a partial last
            // group repeats the last block and stores nothing of it).
            let per = if sg { sg_windows(*hb, blocks.len()) } else { 1 };
            for k in 0..blocks.len().div_ceil(per) {
                let win =
                    |j: usize| Res::WeightsUniform(blocks[(per * k + j).min(blocks.len() - 1)]);
                let mut q = p;
                // The tiled kernel's struct ends with ch0, blk_off, blk_stride where the
                // plain one has w_off, bias_off, _pad.
                q.w_off = (per * k * hb) as u32;
                q.bias_off = 0;
                q._pad = 0;
                let mut bindings = storage.clone();
                bindings.push((6, win(0)));
                if sg {
                    // row_sg.wgsl's LSTM entries share one layout: 7 more windows (window 0
                    // again where an entry reads fewer).
                    for (b, j) in [(9, 1), (10, 2), (11, 3), (13, 4), (14, 5), (15, 6), (16, 7)] {
                        bindings.push((b, win(if j < per { j } else { 0 })));
                    }
                } else {
                    bindings.push((8, Res::Weights));
                }
                let n = (per * hb).min(hid - per * k * hb);
                let (file, entry) = match (sg, per, px) {
                    (true, 8, _) => ("row_sg.wgsl", "lstm_sg_w8"),
                    (true, 4, _) => ("row_sg.wgsl", "lstm_sg_w4"),
                    (true, 2, _) => ("row_sg.wgsl", "lstm_sg_w2"),
                    (true, _, _) => ("row_sg.wgsl", "lstm_sg_w1"),
                    (false, _, 4) => ("lstm_tiled.wgsl", "lstm_tiled4"),
                    _ => ("lstm_tiled.wgsl", "lstm_tiled"),
                };
                g.push(OpDesc {
                    file,
                    entry,
                    bindings,
                    uniform_binding: 7,
                    params: bytes(&q),
                    groups: [(h * ww).div_ceil(wg * px) as u32, 1, frames as u32],
                    stage: String::new(),
                    constants: if sg {
                        vec![("HB", *hb as u64), ("WG", wg as u64)]
                    } else if px == 4 {
                        vec![("HB", *hb as u64), ("STORAGE", 0), ("WG", wg as u64)]
                    } else {
                        vec![("HB", *hb as u64), ("STORAGE", 0)]
                    },
                    flops: 2 * (frames * 4 * n * h * ww * cin * 9) as u64,
                });
            }
        }
    }
}

/// Windows per dispatch of the subgroup LSTM for `blocks` blocks of `hb` channels: the
/// most of 8, 4, 2, 1 with at most 16 channels and no more than there are blocks.
pub fn sg_windows(hb: usize, blocks: usize) -> usize {
    [8, 4, 2, 1]
        .into_iter()
        .find(|&w| w <= blocks && w * hb <= 16)
        .unwrap_or(1)
}

/// Workgroup size of the 4-pixel kernels over `pixels`: 64, or smaller so a dispatch has
/// at least 16 workgroups. Lavapipe spreads a dispatch over its threads by workgroup;
/// measured (`benches/kernels.rs lstm sg4`): the level-1 cell (512 invocations) 41.8
/// ms with 8 workgroups of 64, 32.9 with 16 of 32; level 0 (4096) is the same with 64,
/// 32 or 128. Never below 8, one subgroup on lavapipe (the subgroup kernels need whole
/// subgroups).
fn workgroup_for(pixels: usize) -> usize {
    let inv = pixels.div_ceil(4);
    [64, 32, 16, 8]
        .into_iter()
        .find(|&wg| inv.div_ceil(wg) >= 16)
        .unwrap_or(8)
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct StatP {
    planes: u32,
    hw: u32,
    src_off: u32,
    dst_off: u32,
    relu: u32,
    _p: [u32; 7],
}

/// Planes of at most this many pixels are reduced one invocation per plane on CPU
/// adapters (`norm.wgsl`'s `*_seq` entries).
pub const SEQ_HW: usize = 1024;

fn seq_planes(g: &Graph, hw: usize) -> bool {
    g.tuning.conv_px() == 4 && hw <= SEQ_HW
}

/// Workgroups for `planes` planes: one per plane, or 64 planes each for the `*_seq`
/// entries.
fn norm_groups(seq: bool, planes: usize) -> [u32; 3] {
    if seq {
        plane_groups(planes.div_ceil(64))
    } else {
        plane_groups(planes)
    }
}

fn plane_groups(planes: usize) -> [u32; 3] {
    let x = planes.min(65535);
    [x as u32, planes.div_ceil(65535) as u32, 1]
}

/// InstanceNorm (+ReLU) in place on `planes` planes of `hw` values starting at `s.off`.
pub fn instance_norm(g: &mut Graph, s: Slice, planes: usize, hw: usize, relu: bool) {
    let p = StatP {
        planes: planes as u32,
        hw: hw as u32,
        src_off: s.off,
        dst_off: 0,
        relu: relu as u32,
        _p: [0; 7],
    };
    let seq = seq_planes(g, hw);
    g.push(OpDesc {
        file: "norm.wgsl",
        entry: if seq {
            "instance_norm_seq"
        } else {
            "instance_norm"
        },
        bindings: vec![(0, Res::T(s.t))],
        uniform_binding: 2,
        params: bytes(&p),
        groups: norm_groups(seq, planes),
        stage: String::new(),
        constants: Vec::new(),
        flops: (5 * planes * hw) as u64,
    });
}

/// Mean of each of `planes` planes of `src` into `dst` (one value per plane).
pub fn plane_mean(g: &mut Graph, src: Slice, dst: Slice, planes: usize, hw: usize) {
    let seq = seq_planes(g, hw);
    let p = StatP {
        planes: planes as u32,
        hw: hw as u32,
        src_off: src.off,
        dst_off: dst.off,
        relu: 0,
        _p: [0; 7],
    };
    g.push(OpDesc {
        file: "norm.wgsl",
        entry: if seq { "plane_mean_seq" } else { "plane_mean" },
        bindings: vec![(0, Res::T(src.t)), (1, Res::T(dst.t))],
        uniform_binding: 2,
        params: bytes(&p),
        groups: norm_groups(seq, planes),
        stage: String::new(),
        constants: Vec::new(),
        flops: (planes * hw) as u64,
    });
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct WinP {
    batch: u32,
    m: u32,
    chw: u32,
    src_off: u32,
    dst_off: u32,
    norm_off: u32,
    _p: [u32; 2],
}

/// Fills the attention window (slot-major) from the encoder's last layer (b-major)
/// through the shared time-axis BatchNorm.
pub fn window_init(
    g: &mut Graph,
    seq: Slice,
    window: Slice,
    norm_off: u32,
    batch: usize,
    m: usize,
    chw: usize,
) {
    let p = WinP {
        batch: batch as u32,
        m: m as u32,
        chw: chw as u32,
        src_off: seq.off,
        dst_off: window.off,
        norm_off,
        _p: [0; 2],
    };
    let groups = chw.div_ceil(256);
    g.push(OpDesc {
        file: "window.wgsl",
        entry: "window_init",
        bindings: vec![(0, Res::T(seq.t)), (1, Res::T(window.t)), (2, Res::Weights)],
        uniform_binding: 3,
        params: bytes(&p),
        groups: [
            groups.min(65535) as u32,
            groups.div_ceil(65535) as u32,
            (m * batch) as u32,
        ],
        stage: String::new(),
        constants: Vec::new(),
        flops: (2 * m * batch * chw) as u64,
    });
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct AttP {
    frames: u32,
    batch: u32,
    c: u32,
    hw: u32,
    l_off: u32,
    g_off: u32,
    o_off: u32,
    wl_off: u32,
    bl_off: u32,
    wg_off: u32,
    bg_off: u32,
    wc_off: u32,
    bc_off: u32,
    s_off: u32,
    mc_off: u32,
    _pad: u32,
}

/// Offsets and sizes the attention kernels share.
#[derive(Clone, Copy, Debug)]
pub struct AttDims {
    /// Window frames (M * B).
    pub frames: usize,
    /// Batch.
    pub batch: usize,
    /// Channels.
    pub c: usize,
    /// Pixels per plane.
    pub hw: usize,
}

fn att_params(d: AttDims) -> AttP {
    AttP {
        frames: d.frames as u32,
        batch: d.batch as u32,
        c: d.c as u32,
        hw: d.hw as u32,
        l_off: 0,
        g_off: 0,
        o_off: 0,
        wl_off: 0,
        bl_off: 0,
        wg_off: 0,
        bg_off: 0,
        wc_off: 0,
        bc_off: 0,
        s_off: 0,
        mc_off: 0,
        _pad: 0,
    }
}

/// Channel gate `Mc` from the per-channel means of `j` (at `means` in `scratch`).
pub fn att_chan_gate(
    g: &mut Graph,
    d: AttDims,
    scratch: crate::plan::graph::TensorId,
    means_off: u32,
    mc_off: u32,
    wc: &ConvW,
) {
    let mut p = att_params(d);
    p.s_off = means_off;
    p.mc_off = mc_off;
    p.wc_off = wc.off;
    p.bc_off = wc.bias.unwrap_or(0);
    g.push(OpDesc {
        file: "attention.wgsl",
        entry: "att_chan_gate",
        bindings: vec![(1, Res::T(scratch)), (2, Res::Weights)],
        uniform_binding: 3,
        params: bytes(&p),
        groups: [d.frames as u32, 1, 1],
        stage: String::new(),
        constants: Vec::new(),
        flops: (2 * d.frames * 2 * d.c * d.c) as u64,
    });
}

/// `ctx = sum over slots of l * sigmoid(Mc * Ms)` into `scratch` at `ctx_off`.
pub fn att_combine(
    g: &mut Graph,
    d: AttDims,
    window: Slice,
    scratch: crate::plan::graph::TensorId,
    ms_off: u32,
    mc_off: u32,
    ctx_off: u32,
) {
    let mut p = att_params(d);
    p.l_off = window.off;
    p.s_off = ms_off;
    p.mc_off = mc_off;
    p.o_off = ctx_off;
    g.push(OpDesc {
        file: "attention.wgsl",
        entry: "att_combine",
        bindings: vec![(0, Res::T(window.t)), (1, Res::T(scratch))],
        uniform_binding: 3,
        params: bytes(&p),
        groups: [d.hw.div_ceil(64) as u32, d.c as u32, d.batch as u32],
        stage: String::new(),
        constants: Vec::new(),
        flops: (4 * d.frames * d.c * d.hw) as u64,
    });
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct HeadsP {
    frames: u32,
    c: u32,
    hw: u32,
    w_off: u32,
    b_off: u32,
    min_range: f32,
    max_range: f32,
    _pad: u32,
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
    let groups = hw.div_ceil(64);
    g.push(OpDesc {
        file: "heads.wgsl",
        entry: "heads",
        bindings: vec![
            (0, Res::T(src.t)),
            (1, Res::T(rv.t)),
            (2, Res::T(mask.t)),
            (3, Res::Weights),
        ],
        uniform_binding: 4,
        params: bytes(&p),
        groups: [
            groups.min(65535) as u32,
            groups.div_ceil(65535) as u32,
            frames as u32,
        ],
        stage: String::new(),
        constants: Vec::new(),
        flops: (2 * frames * 2 * w.cin * hw) as u64,
    });
}
