//! Builds the ATPPNet forward pass as a [`Graph`], following the spec's "Forward pass"
//! step by step. Layout conventions:
//! - 2D features are b-major frames `[B, M, C, h, w]` (frame `b * M + t`), exactly the
//!   reference's memory, so the 3D branch's `view` is a free reinterpretation;
//! - the attention window is slot-major `[M, B, C, h, w]` (a ring of M slots);
//! - decoder outputs are b-major `[B, N, C, h, w]`, the layout the up path expects.

use super::graph::{Graph, Slice, TensorId, Tuning};
use super::ops::{self, Act, AttDims, ConvGeom, LstmIo, Src};
use crate::model::params::{AttentionW, Branch3dW, ConvW};
use crate::model::Model;

/// Ids of the pinned tensors of a built graph.
#[derive(Clone, Copy, Debug)]
pub struct Io {
    /// `past` `[B, M, C, H, W]`.
    pub past: TensorId,
    /// `rv` `[B, N, H, W]`.
    pub rv: TensorId,
    /// `mask_logits` `[B, N, H, W]`.
    pub mask: TensorId,
}

pub fn whole(t: TensorId, fs: usize) -> Slice {
    Slice {
        t,
        off: 0,
        fs: fs as u32,
    }
}

pub fn at(t: TensorId, off: usize, fs: usize) -> Slice {
    Slice {
        t,
        off: off as u32,
        fs: fs as u32,
    }
}

/// One encoder output the recurrent part reads: a b-major `[frames, c, h, w]` tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Feature {
    /// The tensor.
    pub t: TensorId,
    /// Channels.
    pub c: usize,
    /// Rows.
    pub h: usize,
    /// Columns.
    pub w: usize,
}

impl Feature {
    /// Elements per frame.
    pub fn frame_len(&self) -> usize {
        self.c * self.h * self.w
    }
}

/// What the 2D encoder hands the recurrent part: the feature of each attention level
/// (`arch.levels`, in order; the last is the deepest down block's output, which the 3D
/// branch also reads). Skips come from the decoder outputs, not from these.
pub type Features = Vec<Feature>;

/// Pinned tensors of [`build_encoder`]: the frames in, the features out.
#[derive(Clone, Debug)]
pub struct EncoderIo {
    /// `[frames, C, H, W]`.
    pub input: TensorId,
    /// The features, each pinned.
    pub features: Features,
}

/// Pinned tensors of [`build_recurrent`]: the encoder features of the M frames in
/// (b-major, time order), the heads out.
#[derive(Clone, Debug)]
pub struct RecurrentIo {
    /// Pinned `[B * M, c, h, w]` inputs, one per level.
    pub features: Features,
    /// `rv` `[B, N, H, W]`.
    pub rv: TensorId,
    /// `mask_logits` `[B, N, H, W]`.
    pub mask: TensorId,
}

/// Builds the whole pass for `batch` samples of `channels`-channel `height x width` input.
/// Shapes must already be validated (see `Model::check_shape`).
pub fn build(
    model: &Model,
    batch: usize,
    channels: usize,
    height: usize,
    width: usize,
) -> (Graph, Io) {
    build_tuned(model, batch, channels, height, width, Tuning::default())
}

/// [`build`] with the kernel choices of `tuning` (see [`Tuning::for_device_type`]): the
/// encoder on all `B * M` frames, then the recurrent part, in one graph.
pub fn build_tuned(
    model: &Model,
    batch: usize,
    channels: usize,
    height: usize,
    width: usize,
    tuning: Tuning,
) -> (Graph, Io) {
    let (b, m, n) = (batch, model.n_past(), model.n_future());
    let mut g = Graph {
        tuning,
        ..Graph::default()
    };
    let hw0 = height * width;
    let past = g.pinned(b * m * channels * hw0, "past");
    let rv = g.pinned(b * n * hw0, "rv");
    let mask = g.pinned(b * n * hw0, "mask_logits");
    let feats = encoder(&mut g, model, past, b * m, channels, height, width);
    recurrent(&mut g, model, &feats, b, rv, mask, hw0);
    (g, Io { past, rv, mask })
}

/// The 2D encoder alone on `frames` frames, its features pinned. Every encoder op works
/// per frame (the frame is the dispatch's z axis; kernel choice depends on the frame's
/// size, not on the frame count), so each frame's features are bit-identical to that
/// frame's in [`build_tuned`]: a streaming predictor can encode each scan once.
pub fn build_encoder(
    model: &Model,
    frames: usize,
    channels: usize,
    height: usize,
    width: usize,
    tuning: Tuning,
) -> (Graph, EncoderIo) {
    let mut g = Graph {
        tuning,
        ..Graph::default()
    };
    let input = g.pinned(frames * channels * height * width, "frames");
    let features = encoder(&mut g, model, input, frames, channels, height, width);
    for f in &features {
        g.tensors[f.t].pinned = true;
    }
    (g, EncoderIo { input, features })
}

/// The recurrent part alone (3D branch, levels, 2D decoder) for `batch` samples, reading
/// pinned encoder features `[B * M, c, h, w]` (b-major, time order). Same ops, in the
/// same order, as the recurrent part of [`build_tuned`].
pub fn build_recurrent(
    model: &Model,
    batch: usize,
    height: usize,
    width: usize,
    tuning: Tuning,
) -> (Graph, RecurrentIo) {
    let (b, m, n) = (batch, model.n_past(), model.n_future());
    let mut g = Graph {
        tuning,
        ..Graph::default()
    };
    let hw0 = height * width;
    let rv = g.pinned(b * n * hw0, "rv");
    let mask = g.pinned(b * n * hw0, "mask_logits");
    let mut features = Vec::new();
    for (s, (c, h, w)) in feature_shapes(model, height, width).into_iter().enumerate() {
        let t = g.pinned(b * m * c * h * w, format!("level{s}.features"));
        features.push(Feature { t, c, h, w });
    }
    recurrent(&mut g, model, &features, b, rv, mask, hw0);
    (g, RecurrentIo { features, rv, mask })
}

/// Shapes `(c, h, w)` of the level features [`build_encoder`] produces for
/// `height x width` frames.
pub fn feature_shapes(model: &Model, height: usize, width: usize) -> Vec<(usize, usize, usize)> {
    let arch = model.arch();
    let (mut h, mut w) = (height, width);
    let mut levels = Vec::new();
    for i in 0..model.params().down.len() {
        (h, w) = (h / 2, w / 4);
        if arch.levels.contains(&i) {
            levels.push((arch.channels[i + 1], h, w));
        }
    }
    levels
}

/// Input layer and down blocks on `frames` frames of `past`; returns the features.
fn encoder(
    g: &mut Graph,
    model: &Model,
    past: TensorId,
    frames: usize,
    channels: usize,
    height: usize,
    width: usize,
) -> Features {
    let arch = model.arch();
    let prm = model.params();
    let hw0 = height * width;
    g.stage = "encoder2d".into();
    let bm = frames;
    let ch = &arch.channels;
    let mut cur = g.tensor(bm * ch[0] * hw0, "input_layer");
    ops::conv(
        g,
        Src {
            s: whole(past, channels * hw0),
            ch: arch.in_channels,
            relu6: false,
        },
        None,
        whole(cur, ch[0] * hw0),
        &prm.input,
        ConvGeom::same2d(bm, height, width, 0, false),
        Act::None,
    );
    let (mut h, mut w) = (height, width);
    let mut levels = Vec::new();
    for (i, d) in prm.down.iter().enumerate() {
        let a = g.tensor(bm * ch[i] * h * w, format!("down{i}.conv0"));
        conv2d(g, cur, None, a, &d.conv0, bm, h, w, 1, true, Act::Leaky);
        let (h2, w2) = (h / 2, w / 4);
        let o = g.tensor(bm * ch[i + 1] * h2 * w2, format!("down{i}.conv1"));
        let geom = ConvGeom::down(bm, (1, h, w));
        ops::conv(
            g,
            src(cur_slice(a, ch[i] * h * w), ch[i]),
            None,
            whole(o, ch[i + 1] * h2 * w2),
            &d.conv1,
            geom,
            Act::Leaky,
        );
        if arch.levels.contains(&i) {
            levels.push(Feature {
                t: o,
                c: ch[i + 1],
                h: h2,
                w: w2,
            });
        }
        cur = o;
        h = h2;
        w = w2;
    }
    levels
}

/// The recurrent part on `b` samples of encoder features: 3D branch, levels, decoder,
/// heads into `rv` / `mask` (`hw0` pixels per output frame).
fn recurrent(
    g: &mut Graph,
    model: &Model,
    feats: &Features,
    b: usize,
    rv: TensorId,
    mask: TensorId,
    hw0: usize,
) {
    let arch = model.arch();
    let prm = model.params();
    let sensor = model.sensor();
    let (m, n) = (arch.n_past, arch.n_future);
    let ch = &arch.channels;
    let levels: Vec<Level> = feats
        .iter()
        .map(|f| Level {
            feat: f.t,
            c: f.c,
            h: f.h,
            w: f.w,
        })
        .collect();

    // 2. The 3D branch on the last level, in the reinterpreted [B, C, M, h, w] view.
    g.stage = "branch3d".into();
    // The architecture always makes the deepest down block a level (model::arch).
    let last = levels.last().expect("at least one level");
    let t3 = branch3d(g, &prm.branch3d, last.feat, b, m, last.c, last.h, last.w);

    // 3. Per level: encoder stack, window, decoder with attention.
    let mut dec_out = Vec::new();
    for (s, lv) in levels.iter().enumerate() {
        g.stage = format!("level{s}");
        dec_out.push(level(g, model, s, lv, b));
    }

    // 4. Deepest level joins the 3D branch; up blocks with skips; heads.
    g.stage = "decoder2d".into();
    let bn = b * n;
    let deep = levels.last().expect("at least one level");
    let (c, mut h, mut w) = (deep.c, deep.h, deep.w);
    let mut x = g.tensor(bn * c * h * w, "conv_skip");
    conv2d(
        g,
        *dec_out.last().expect("level"),
        Some((t3, c)),
        x,
        &prm.conv_skip,
        bn,
        h,
        w,
        1,
        true,
        Act::None,
    );
    for (j, up) in prm.up.iter().enumerate() {
        let i = arch.n_down() - 1 - j;
        let c = ch[i + 1];
        if let Some(sw) = &up.skip {
            let s = arch
                .levels
                .iter()
                .position(|&l| l == i)
                .expect("skip level");
            let y = g.tensor(bn * c * h * w, format!("up{j}.skip"));
            conv2d(
                g,
                x,
                Some((dec_out[s], c)),
                y,
                sw,
                bn,
                h,
                w,
                1,
                true,
                Act::Leaky,
            );
            x = y;
        }
        let y = g.tensor(bn * c * h * 2 * w * 4, format!("up{j}.convt"));
        ops::convt(
            g,
            whole(x, c * h * w),
            whole(y, c * h * w * 8),
            &up.convt,
            bn,
            (1, h, w),
            Act::Leaky,
        );
        h *= 2;
        w *= 4;
        let z = g.tensor(bn * ch[i] * h * w, format!("up{j}.conv1"));
        conv2d(g, y, None, z, &up.conv1, bn, h, w, 1, true, Act::Leaky);
        x = z;
    }
    ops::heads(
        g,
        whole(x, ch[0] * hw0),
        whole(rv, hw0),
        whole(mask, hw0),
        &prm.output,
        bn,
        hw0,
        sensor.min_range,
        sensor.max_range,
    );
}

struct Level {
    feat: TensorId,
    c: usize,
    h: usize,
    w: usize,
}

fn src(s: Slice, ch: usize) -> Src {
    Src {
        s,
        ch,
        relu6: false,
    }
}

fn cur_slice(t: TensorId, fs: usize) -> Slice {
    whole(t, fs)
}

/// A stride-1 2D conv over whole b-major tensors, with an optional second source.
#[allow(clippy::too_many_arguments)]
fn conv2d(
    g: &mut Graph,
    a: TensorId,
    b: Option<(TensorId, usize)>,
    dst: TensorId,
    w: &ConvW,
    frames: usize,
    h: usize,
    ww: usize,
    pad: usize,
    circular: bool,
    act: Act,
) {
    let hw = h * ww;
    let a_ch = w.cin - b.map_or(0, |x| x.1);
    let bsrc = b.map(|(t, c)| src(whole(t, c * hw), c));
    ops::conv(
        g,
        src(whole(a, a_ch * hw), a_ch),
        bsrc,
        whole(dst, w.cout * hw),
        w,
        ConvGeom::same2d(frames, h, ww, pad, circular),
        act,
    );
}

/// A single-source conv between whole tensors of `vin` / `vout` elements per channel
/// (frames are samples: the channel counts come from `w`).
#[allow(clippy::too_many_arguments)]
fn conv_volumes(
    g: &mut Graph,
    x: TensorId,
    vin: usize,
    y: TensorId,
    vout: usize,
    w: &ConvW,
    geom: ConvGeom,
    act: Act,
) {
    ops::conv(
        g,
        src(whole(x, w.cin * vin), w.cin),
        None,
        whole(y, w.cout * vout),
        w,
        geom,
        act,
    );
}

/// The 3D branch: `E` `[B, M, C, h, w]` read as `[B, C, M, h, w]`; returns T3, whose
/// `[B, C, M, h, w]` memory is read back as `[B*M, C, h, w]`.
#[allow(clippy::too_many_arguments)]
pub fn branch3d(
    g: &mut Graph,
    br: &Branch3dW,
    e: TensorId,
    b: usize,
    m: usize,
    c: usize,
    h: usize,
    w: usize,
) -> TensorId {
    let vol = m * h * w;
    match br {
        Branch3dW::Folded(cw) => {
            // A 1x1x1 conv on [B, C, M*h*w]: a 1x1 2D conv on an (M*h) x w image.
            let t3 = g.tensor(b * c * vol, "branch3d");
            conv_volumes(
                g,
                e,
                vol,
                t3,
                vol,
                cw,
                ConvGeom::same2d(b, m * h, w, 0, false),
                Act::None,
            );
            t3
        }
        Branch3dW::General {
            input,
            down,
            up,
            output,
        } => {
            let geom1 = |t: usize, hh: usize, ww: usize| ConvGeom {
                frames: b,
                input: (t, hh, ww),
                stride: (1, 1, 1),
                pad: (0, 0, 0),
                dil: (1, 1),
                circular: false,
            };
            let geom3 = |t: usize, hh: usize, ww: usize| ConvGeom {
                frames: b,
                input: (t, hh, ww),
                stride: (1, 1, 1),
                pad: (1, 1, 1),
                dil: (1, 1),
                circular: true,
            };
            let (mut t, mut hh, mut ww) = (m, h, w);
            let mut x = g.tensor(b * input.cout * vol, "3d.input");
            conv_volumes(g, e, vol, x, vol, input, geom1(t, hh, ww), Act::None);
            for (k, d) in down.iter().enumerate() {
                let v = t * hh * ww;
                let y = g.tensor(b * d.conv0.cout * v, format!("3d.down{k}.conv0"));
                conv_volumes(g, x, v, y, v, &d.conv0, geom3(t, hh, ww), Act::Leaky);
                let geom = ConvGeom::down(b, (t, hh, ww));
                let (t2, h2, w2) = geom.output(&d.conv1);
                let v2 = t2 * h2 * w2;
                let z = g.tensor(b * d.conv1.cout * v2, format!("3d.down{k}.conv1"));
                conv_volumes(g, y, v, z, v2, &d.conv1, geom, Act::Leaky);
                x = z;
                (t, hh, ww) = (t2, h2, w2);
            }
            for (k, u) in up.iter().enumerate() {
                let v = t * hh * ww;
                let (t2, h2, w2) = (t + u.convt.kt - 1, hh * 2, ww * 4);
                let v2 = t2 * h2 * w2;
                let y = g.tensor(b * u.convt.cout * v2, format!("3d.up{k}.convt"));
                ops::convt(
                    g,
                    whole(x, u.convt.cin * v),
                    whole(y, u.convt.cout * v2),
                    &u.convt,
                    b,
                    (t, hh, ww),
                    Act::Leaky,
                );
                let z = g.tensor(b * u.conv1.cout * v2, format!("3d.up{k}.conv1"));
                conv_volumes(g, y, v2, z, v2, &u.conv1, geom3(t2, h2, w2), Act::Leaky);
                x = z;
                (t, hh, ww) = (t2, h2, w2);
            }
            let t3 = g.tensor(b * c * vol, "branch3d");
            conv_volumes(g, x, vol, t3, vol, output, geom1(t, hh, ww), Act::None);
            t3
        }
    }
}

/// One level: encoder stack over M frames, the normalised window, N decoder steps with
/// attention. Returns the decoder outputs `[B, N, C, h, w]`.
fn level(g: &mut Graph, model: &Model, s: usize, lv: &Level, b: usize) -> TensorId {
    let arch = model.arch();
    let prm = model.params();
    let (m, n) = (arch.n_past, arch.n_future);
    let (c, h, w) = (lv.c, lv.h, lv.w);
    let hw = h * w;
    let chw = c * hw;
    let enc = &prm.encoder[s];
    let dec = &prm.decoder[s];
    let att = &prm.attention[s];

    // Encoder: layer-major; layer k's outputs for all t feed layer k+1.
    let mut seqs = Vec::new();
    let mut cells = Vec::new();
    let mut input = lv.feat;
    for (k, cw) in enc.iter().enumerate() {
        let seq = g.tensor(b * m * chw, format!("enc{s}.{k}.h"));
        let cell = g.tensor(b * chw, format!("enc{s}.{k}.c"));
        for t in 0..m {
            let io = LstmIo {
                a: at(input, t * chw, m * chw),
                a_ch: c,
                b: None,
                h: (t > 0).then(|| at(seq, (t - 1) * chw, m * chw)),
                c: whole(cell, chw),
                has_c: t > 0,
                out: at(seq, t * chw, m * chw),
                out2: None,
            };
            ops::lstm(g, io, cw, b, c, h, w);
        }
        seqs.push(seq);
        cells.push(cell);
        input = seq;
    }

    // Window: the shared time-axis BatchNorm of the last layer's outputs.
    let window = g.tensor(m * b * chw, format!("att{s}.window"));
    ops::window_init(
        g,
        whole(seqs[2], chw),
        whole(window, chw),
        prm.norm,
        b,
        m,
        chw,
    );

    let scr = AttScratch::new(g, m, b, c, hw, &format!("att{s}"));
    let (scratch, ctx_off) = (scr.scratch, scr.ctx_off);

    let out = g.tensor(b * n * chw, format!("dec{s}.out"));
    let ping = [
        [
            g.tensor(b * chw, format!("dec{s}.0.h.a")),
            g.tensor(b * chw, format!("dec{s}.0.h.b")),
        ],
        [
            g.tensor(b * chw, format!("dec{s}.1.h.a")),
            g.tensor(b * chw, format!("dec{s}.1.h.b")),
        ],
    ];
    // Hidden states start from the encoder's final step of each layer.
    let mut hcur: Vec<Slice> = seqs
        .iter()
        .map(|&q| at(q, (m - 1) * chw, m * chw))
        .collect();
    for k in 0..n {
        let g_off = ((k + m - 1) % m) * b * chw;
        attention(g, att, &scr, whole(window, chw), g_off, h, w);

        // Decoder stack, one time step: concat(ctx, g) -> layer 0 -> layer 1 -> layer 2.
        for (layer, cw) in dec.iter().enumerate() {
            let (a, a_ch, bsrc) = if layer == 0 {
                (
                    at(scratch, ctx_off, chw),
                    c,
                    Some((at(window, g_off, chw), c)),
                )
            } else {
                (hcur[layer - 1], c, None)
            };
            let (dst, dst2) = if layer == 2 {
                (
                    at(out, k * chw, n * chw),
                    Some(at(window, (k % m) * b * chw, chw)),
                )
            } else {
                (whole(ping[layer][k % 2], chw), None)
            };
            let io = LstmIo {
                a,
                a_ch,
                b: bsrc,
                h: Some(hcur[layer]),
                c: whole(cells[layer], chw),
                has_c: true,
                out: dst,
                out2: dst2,
            };
            ops::lstm(g, io, cw, b, c, h, w);
            hcur[layer] = dst;
        }
    }
    out
}

/// Scratch tensors of one attention block: `j` (`[M*B, 2C, hw]`), the two spatial-gate
/// planes, and one tensor holding the channel means, Mc, Ms and the context, which the
/// kernels address by offset.
pub struct AttScratch {
    /// `relu(concat(W_l l, W_g g))`.
    pub j: TensorId,
    /// First spatial-gate plane set.
    pub s1: TensorId,
    /// Second spatial-gate plane set.
    pub s2: TensorId,
    /// Means, Mc, Ms, context.
    pub scratch: TensorId,
    /// Offset of the per-channel means of `j`.
    pub means_off: usize,
    /// Offset of Mc `[M*B, C]`.
    pub mc_off: usize,
    /// Offset of Ms `[M*B, hw]`.
    pub ms_off: usize,
    /// Offset of the context `[B, C, hw]`.
    pub ctx_off: usize,
    dims: AttDims,
}

impl AttScratch {
    /// Allocates the scratch for a window of `m` slots of `b` frames of `c x hw`.
    pub fn new(g: &mut Graph, m: usize, b: usize, c: usize, hw: usize, name: &str) -> Self {
        let mb = m * b;
        let r = 2 * c / 8;
        let align = |x: usize| x.div_ceil(4) * 4;
        let means_off = 0;
        let mc_off = align(means_off + mb * 2 * c);
        let ms_off = align(mc_off + mb * c);
        let ctx_off = align(ms_off + mb * hw);
        Self {
            j: g.tensor(mb * 2 * c * hw, format!("{name}.j")),
            s1: g.tensor(mb * r * hw, format!("{name}.s1")),
            s2: g.tensor(mb * r * hw, format!("{name}.s2")),
            scratch: g.tensor(ctx_off + b * c * hw, format!("{name}.scratch")),
            means_off,
            mc_off,
            ms_off,
            ctx_off,
            dims: AttDims {
                frames: mb,
                batch: b,
                c,
                hw,
            },
        }
    }
}

/// The attention block: `context = sum over slots of l * sigmoid(Mc * Ms)` for the
/// window `[M*B, C, h, w]` and the query at `g_off` (B frames) in the same tensor;
/// the context lands in `scr.scratch` at `scr.ctx_off`.
pub fn attention(
    g: &mut Graph,
    att: &AttentionW,
    scr: &AttScratch,
    window: Slice,
    g_off: usize,
    h: usize,
    w: usize,
) {
    let d = scr.dims;
    let (c, hw, mb) = (d.c, d.hw, d.frames);
    let r = 2 * c / 8;
    // j = relu(concat(W_l l, W_g g)) as 1x1 convs into the two channel halves, so they
    // run on the tiled conv kernels (the dedicated att_proj kernel read its weights
    // from storage: 1.9 GFLOP/s on lavapipe, 1.5 s of a KITTI forward). W_g g is the
    // same for every window slot: one conv per batch element b over the M slots
    // (frames s*B + b), reading g's frame b with frame stride 0.
    let j_fs = (2 * c * hw) as u32;
    ops::conv(
        g,
        src(window, c),
        None,
        Slice {
            t: scr.j,
            off: 0,
            fs: j_fs,
        },
        &att.w_l,
        ConvGeom::same2d(mb, h, w, 0, false),
        Act::Relu,
    );
    let nb = d.batch;
    for b in 0..nb {
        let gs = Slice {
            t: window.t,
            off: (g_off + b * c * hw) as u32,
            fs: 0,
        };
        ops::conv(
            g,
            src(gs, c),
            None,
            Slice {
                t: scr.j,
                off: ((b * 2 * c + c) * hw) as u32,
                fs: j_fs * nb as u32,
            },
            &att.w_g,
            ConvGeom::same2d(mb / nb, h, w, 0, false),
            Act::Relu,
        );
    }
    ops::plane_mean(
        g,
        whole(scr.j, 2 * c * hw),
        at(scr.scratch, scr.means_off, 0),
        mb * 2 * c,
        hw,
    );
    ops::att_chan_gate(
        g,
        d,
        scr.scratch,
        scr.means_off as u32,
        scr.mc_off as u32,
        &att.gate_c,
    );
    let one = |t: TensorId, ch: usize| src(whole(t, ch * hw), ch);
    ops::conv(
        g,
        one(scr.j, 2 * c),
        None,
        whole(scr.s1, r * hw),
        &att.s_reduce,
        ConvGeom::same2d(mb, h, w, 0, false),
        Act::None,
    );
    ops::instance_norm(g, whole(scr.s1, 0), mb * r, hw, true);
    let dil = ConvGeom {
        frames: mb,
        input: (1, h, w),
        stride: (1, 1, 1),
        pad: (0, 4, 4),
        dil: (4, 4),
        circular: false,
    };
    ops::conv(
        g,
        one(scr.s1, r),
        None,
        whole(scr.s2, r * hw),
        &att.s_dil,
        dil,
        Act::None,
    );
    ops::instance_norm(g, whole(scr.s2, 0), mb * r, hw, true);
    ops::conv(
        g,
        one(scr.s2, r),
        None,
        at(scr.scratch, scr.ms_off, hw),
        &att.s_final,
        ConvGeom::same2d(mb, h, w, 0, false),
        Act::None,
    );
    ops::att_combine(
        g,
        d,
        window,
        scr.scratch,
        scr.ms_off as u32,
        scr.mc_off as u32,
        scr.ctx_off as u32,
    );
}
