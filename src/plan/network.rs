//! Builds the ATPPNet forward pass as a [`Graph`], following the spec's "Forward pass"
//! step by step. Layout conventions:
//! - 2D features are b-major frames `[B, M, C, h, w]` (frame `b * M + t`), exactly the
//!   reference's memory, so the 3D branch's `view` is a free reinterpretation;
//! - the attention window is slot-major `[M, B, C, h, w]` (a ring of M slots);
//! - decoder outputs are b-major `[B, N, C, h, w]`, the layout the up path expects.

mod attention;
mod branch3d;
mod level;

pub use attention::{attention, AttScratch, Fresh};
pub use branch3d::branch3d;
use level::level;

use super::graph::{Graph, Precision, Slice, TensorId, Tuning};
use super::ops::{self, Act, ConvGeom, Src};
use crate::model::params::{ConvW, UpW};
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

/// All of tensor `t` from offset 0, frames `fs` elements apart.
pub fn whole(t: TensorId, fs: usize) -> Slice {
    Slice {
        t,
        off: 0,
        fs: fs as u32,
    }
}

/// Tensor `t` from element `off`, frames `fs` elements apart.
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
    let opts = BuildOptions {
        tuning,
        precision: Precision::F32,
        frame_group_bytes: FRAME_GROUP_BYTES,
    };
    build_opts(model, batch, channels, height, width, &opts)
}

/// Everything a graph is built with beyond the shapes.
#[derive(Clone, Copy, Debug)]
pub struct BuildOptions {
    /// Kernel choices.
    pub tuning: Tuning,
    /// Activation precision.
    pub precision: Precision,
    /// Full-resolution stages run in frame groups whose tensors stay under this many
    /// bytes ([`FRAME_GROUP_BYTES`]; tests lower it to check grouping changes nothing).
    pub frame_group_bytes: usize,
}

/// [`build_tuned`] with every option (precision, frame-group budget).
pub fn build_opts(
    model: &Model,
    batch: usize,
    channels: usize,
    height: usize,
    width: usize,
    opts: &BuildOptions,
) -> (Graph, Io) {
    let (b, m, n) = (batch, model.n_past(), model.n_future());
    let mut g = Graph {
        tuning: opts.tuning,
        precision: opts.precision,
        frame_group_bytes: opts.frame_group_bytes,
        ..Graph::default()
    };
    let hw0 = height * width;
    let past = g.pinned(b * m * channels * hw0, "past");
    let rv = g.pinned_f32(b * n * hw0, "rv");
    let mask = g.pinned_f32(b * n * hw0, "mask_logits");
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
    (tuning, precision): (Tuning, Precision),
) -> (Graph, EncoderIo) {
    let mut g = Graph {
        tuning,
        precision,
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
    (tuning, precision): (Tuning, Precision),
) -> (Graph, RecurrentIo) {
    let (b, m, n) = (batch, model.n_past(), model.n_future());
    let mut g = Graph {
        tuning,
        precision,
        ..Graph::default()
    };
    let hw0 = height * width;
    let rv = g.pinned_f32(b * n * hw0, "rv");
    let mask = g.pinned_f32(b * n * hw0, "mask_logits");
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
/// The full-resolution level runs in frame groups (see [`FRAME_GROUP_BYTES`]); every op
/// is per frame, so grouping changes no value.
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
    g.stage = "encoder2d".into();
    let (bm, ch) = (frames, &arch.channels);
    let (mut h, mut w) = (height, width);
    let mut levels = Vec::new();
    let mut cur: Option<TensorId> = None;
    for (i, d) in prm.down.iter().enumerate() {
        let (h2, w2) = (h / 2, w / 4);
        let (fin, fout) = (ch[i] * h * w, ch[i + 1] * h2 * w2);
        let o = g.tensor(bm * fout, format!("down{i}.conv1"));
        let group = match cur {
            None => frame_group(g, fin * g.precision.bytes()),
            Some(_) => bm,
        };
        for (f0, nf) in frame_groups(bm, group) {
            let x = match cur {
                Some(t) => at(t, f0 * fin, fin),
                None => input_layer(g, model, past, (f0, nf), channels, (height, width)),
            };
            let a = g.tensor(nf * fin, format!("down{i}.conv0"));
            let geom = ConvGeom::same2d(nf, h, w, 1, true);
            ops::conv(
                g,
                src(x, ch[i]),
                None,
                whole(a, fin),
                &d.conv0,
                geom,
                Act::Leaky,
            );
            let geom = ConvGeom::down(nf, (1, h, w));
            let out = at(o, f0 * fout, fout);
            ops::conv(
                g,
                src(whole(a, fin), ch[i]),
                None,
                out,
                &d.conv1,
                geom,
                Act::Leaky,
            );
        }
        if arch.levels.contains(&i) {
            levels.push(Feature {
                t: o,
                c: ch[i + 1],
                h: h2,
                w: w2,
            });
        }
        cur = Some(o);
        (h, w) = (h2, w2);
    }
    levels
}

/// Bytes a full-resolution intermediate of one frame group may take: the input layer
/// and the first conv of all frames at once would be the plan's largest tensors
/// (KITTI 64 x 2048 x 16 channels x 5 frames: 40 MiB each; in groups of 2 frames 16).
pub const FRAME_GROUP_BYTES: usize = 16 << 20;

/// Frames per group for tensors of `frame_bytes` per frame (at least 1) under the
/// graph's budget (`Graph::frame_group_bytes`, [`FRAME_GROUP_BYTES`] when 0).
fn frame_group(g: &Graph, frame_bytes: usize) -> usize {
    let budget = match g.frame_group_bytes {
        0 => FRAME_GROUP_BYTES,
        b => b,
    };
    (budget / frame_bytes.max(1)).max(1)
}

/// `(first frame, frames)` of consecutive groups of at most `group` frames.
fn frame_groups(frames: usize, group: usize) -> Vec<(usize, usize)> {
    let group = group.max(1);
    (0..frames)
        .step_by(group)
        .map(|f0| (f0, group.min(frames - f0)))
        .collect()
}

/// The 1x1 input layer on frames `f0 .. f0 + nf` of `past` into a new tensor.
fn input_layer(
    g: &mut Graph,
    model: &Model,
    past: TensorId,
    (f0, nf): (usize, usize),
    channels: usize,
    (height, width): (usize, usize),
) -> Slice {
    let arch = model.arch();
    let (hw0, c0) = (height * width, arch.channels[0]);
    let t = g.tensor(nf * c0 * hw0, "input_layer");
    let x = Src {
        s: at(past, f0 * channels * hw0, channels * hw0),
        ch: arch.in_channels,
        relu6: false,
    };
    let geom = ConvGeom::same2d(nf, height, width, 0, false);
    let out = whole(t, c0 * hw0);
    ops::conv(g, x, None, out, &model.params().input, geom, Act::None);
    out
}

/// The recurrent part on `b` samples of encoder features (spec "Forward pass", steps
/// 2-4): the 3D branch, each level, then the 2D decoder and heads into `rv` / `mask`
/// (`hw0` pixels per output frame).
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
    let m = arch.n_past;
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
    let deep = levels.last().expect("at least one level");
    decoder2d(g, model, deep, t3, &dec_out, b, (rv, mask), hw0);
}

/// Spec "Forward pass" step 4, the 2D decoder on `b` samples: the deepest level's
/// decoder output joined with the 3D branch's `t3` (conv_skip), the up blocks with
/// their skips from `dec_out`, then the heads into `heads` = (`rv`, `mask`).
#[allow(clippy::too_many_arguments)]
fn decoder2d(
    g: &mut Graph,
    model: &Model,
    deep: &Level,
    t3: TensorId,
    dec_out: &[TensorId],
    b: usize,
    heads: (TensorId, TensorId),
    hw0: usize,
) {
    let arch = model.arch();
    let prm = model.params();
    let sensor = model.sensor();
    let bn = b * arch.n_future;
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
    let last = prm.up.len().saturating_sub(1);
    for (j, up) in prm.up.iter().enumerate() {
        let (h2, w2) = (h * 2, w * 4);
        // The last block is at full resolution: its transposed conv's output of all
        // frames is the plan's largest tensor (KITTI: 80 MiB), so it and the heads run
        // in frame groups (every op is per frame: no value changes).
        let convt_frame = arch.channels[arch.n_down() - j] * h2 * w2 * g.precision.bytes();
        let group = if j == last {
            frame_group(g, convt_frame)
        } else {
            bn
        };
        let mut next = None;
        for (f0, nf) in frame_groups(bn, group) {
            let z = up_block(g, model, j, up, x, dec_out, (f0, nf), (h, w));
            if j == last {
                let c0 = arch.channels[0];
                let o = at(heads.0, f0 * hw0, hw0);
                let m = at(heads.1, f0 * hw0, hw0);
                let (lo, hi) = (sensor.min_range, sensor.max_range);
                ops::heads(g, whole(z, c0 * hw0), o, m, &prm.output, nf, hw0, lo, hi);
            } else {
                next = Some(z);
            }
        }
        if let Some(z) = next {
            x = z;
        }
        (h, w) = (h2, w2);
    }
    debug_assert!(
        !prm.up.is_empty(),
        "the architecture has up blocks (model::arch)"
    );
}

/// Up block `j` of the 2D decoder (spec "Building blocks") on frames `f0 .. f0 + nf`
/// of `x` `[bn, C, h, w]`: the skip conv with its level's decoder output where the
/// block has one, the transposed conv (rows x2, columns x4), conv1. Returns a new
/// `[nf, C', 2h, 4w]` tensor.
#[allow(clippy::too_many_arguments)]
fn up_block(
    g: &mut Graph,
    model: &Model,
    j: usize,
    up: &UpW,
    x: TensorId,
    dec_out: &[TensorId],
    (f0, nf): (usize, usize),
    (h, w): (usize, usize),
) -> TensorId {
    let arch = model.arch();
    let ch = &arch.channels;
    let i = arch.n_down() - 1 - j;
    let (c, hw) = (ch[i + 1], h * w);
    let mut x = at(x, f0 * c * hw, c * hw);
    if let Some(sw) = &up.skip {
        let s = arch
            .levels
            .iter()
            .position(|&l| l == i)
            .expect("skip level");
        let y = g.tensor(nf * c * hw, format!("up{j}.skip"));
        let skip = src(at(dec_out[s], f0 * c * hw, c * hw), c);
        let geom = ConvGeom::same2d(nf, h, w, 1, true);
        ops::conv(
            g,
            src(x, c),
            Some(skip),
            whole(y, c * hw),
            sw,
            geom,
            Act::Leaky,
        );
        x = whole(y, c * hw);
    }
    let y = g.tensor(nf * c * hw * 8, format!("up{j}.convt"));
    let yw = whole(y, c * hw * 8);
    ops::convt(g, x, yw, &up.convt, nf, (1, h, w), Act::Leaky);
    let (h, w) = (h * 2, w * 4);
    let z = g.tensor(nf * ch[i] * h * w, format!("up{j}.conv1"));
    let geom = ConvGeom::same2d(nf, h, w, 1, true);
    let zw = whole(z, ch[i] * h * w);
    ops::conv(g, src(yw, c), None, zw, &up.conv1, geom, Act::Leaky);
    z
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
