//! One level of the recurrent part (spec "Forward pass", step 3): the encoder stack,
//! the window and the N decoder steps with attention.

use super::{at, attention, whole, AttScratch, Fresh, Level};
use crate::model::params::{AttentionW, LstmW};
use crate::model::Model;
use crate::plan::graph::{Graph, Slice, TensorId};
use crate::plan::kernels::hoist_lstm_input;
use crate::plan::ops::{self, LstmIo};

/// Spec "Forward pass" step 3, one level `s`: the encoder stack over M frames, the
/// normalised window, N decoder steps with attention. Returns the decoder outputs
/// `[B, N, C, h, w]`.
pub(super) fn level(g: &mut Graph, model: &Model, s: usize, lv: &Level, b: usize) -> TensorId {
    let arch = model.arch();
    let prm = model.params();
    let (m, n) = (arch.n_past, arch.n_future);
    let (c, h, w) = (lv.c, lv.h, lv.w);
    let hw = h * w;
    let chw = c * hw;
    let dec = &prm.decoder[s];
    let (seqs, cells) = level_encoder(g, &prm.encoder[s], s, lv, b, m);

    // Window: the shared time-axis BatchNorm of the last layer's outputs.
    let window = g.tensor(m * b * chw, format!("att{s}.window"));
    ops::window_init(
        g,
        whole(seqs[seqs.len() - 1], chw),
        whole(window, chw),
        prm.norm,
        b,
        m,
        chw,
    );

    let scr = AttScratch::new(g, m, b, c, hw, &format!("att{s}"));
    let out = g.tensor(b * n * chw, format!("dec{s}.out"));
    // Ping-pong hidden states of every decoder layer but the last (which writes `out`).
    let ping: Vec<[TensorId; 2]> = (0..dec.len() - 1)
        .map(|l| {
            [
                g.tensor(b * chw, format!("dec{s}.{l}.h.a")),
                g.tensor(b * chw, format!("dec{s}.{l}.h.b")),
            ]
        })
        .collect();
    // Hidden states start from the encoder's final step of each layer.
    let hcur: Vec<Slice> = seqs
        .iter()
        .map(|&q| at(q, (m - 1) * chw, m * chw))
        .collect();
    let mut state = LevelDecoder {
        dec,
        att: &prm.attention[s],
        scr,
        window,
        out,
        ping,
        cells,
        hcur,
        b,
        m,
        n,
        c,
        h,
        w,
    };
    for k in 0..n {
        state.step(g, k);
    }
    out
}

/// Spec "Forward pass" step 3, first part: level `s`'s encoder stack over the M past
/// frames of `lv`, layer-major (layer k's outputs for all t feed layer k+1). Returns
/// each layer's hidden states `[B, M, C, h, w]` and its cell `[B, C, h, w]`.
fn level_encoder(
    g: &mut Graph,
    enc: &[LstmW],
    s: usize,
    lv: &Level,
    b: usize,
    m: usize,
) -> (Vec<TensorId>, Vec<TensorId>) {
    let (c, h, w) = (lv.c, lv.h, lv.w);
    let chw = c * h * w;
    let mut seqs = Vec::new();
    let mut cells = Vec::new();
    let mut input = lv.feat;
    for (k, cw) in enc.iter().enumerate() {
        let seq = g.tensor(b * m * chw, format!("enc{s}.{k}.h"));
        let cell = g.tensor_f32(b * chw, format!("enc{s}.{k}.c"));
        // The input half for all B x M frames at once where the policy says so (the
        // inputs are b-major frames [B, M, C, h, w], so frame b * M + t is contiguous;
        // the pre-gates keep that order).
        let pre_bytes = b * m * 4 * chw * g.precision.bytes();
        let pre = hoist_lstm_input(&g.tuning, cw, pre_bytes).then(|| {
            let name = format!("enc{s}.{k}.pre");
            ops::lstm_input(g, whole(input, chw), c, cw, b * m, c, (h, w), &name)
        });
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
            match pre {
                Some(pre) => {
                    let slice = at(pre, t * 4 * chw, m * 4 * chw);
                    ops::lstm_hoisted(g, io, slice, cw, b, c, h, w);
                }
                None => ops::lstm(g, io, cw, b, c, h, w),
            }
        }
        seqs.push(seq);
        cells.push(cell);
        input = seq;
    }
    (seqs, cells)
}

/// One level's decoder (spec "Forward pass" step 3, second part): its weights, the
/// tensors its N steps read and write, and the hidden state each layer carries.
struct LevelDecoder<'a> {
    dec: &'a [LstmW],
    att: &'a AttentionW,
    scr: AttScratch,
    /// The window ring `[M, B, C, h, w]`.
    window: TensorId,
    /// The decoder outputs `[B, N, C, h, w]`.
    out: TensorId,
    /// Ping-pong hidden states of every layer but the last.
    ping: Vec<[TensorId; 2]>,
    /// Each layer's cell, carried on from the encoder.
    cells: Vec<TensorId>,
    /// Each layer's current hidden state.
    hcur: Vec<Slice>,
    b: usize,
    m: usize,
    n: usize,
    c: usize,
    h: usize,
    w: usize,
}

impl LevelDecoder<'_> {
    /// Decoder step `k`: attention of the window on the query `g` (the newest slot),
    /// then the decoder stack on concat(ctx, g); the last layer writes output frame `k`
    /// and window slot `k % M`.
    fn step(&mut self, g: &mut Graph, k: usize) {
        let (b, m, n, c, h, w) = (self.b, self.m, self.n, self.c, self.h, self.w);
        let chw = c * h * w;
        let (scratch, ctx_off) = (self.scr.scratch, self.scr.ctx_off);
        let window = self.window;
        let g_slot = (k + m - 1) % m;
        let g_off = g_slot * b * chw;
        // The previous step wrote its output into the query's slot; step 0 follows
        // window_init, which wrote them all.
        let fresh = if k == 0 {
            Fresh::All
        } else {
            Fresh::Slot(g_slot)
        };
        let win = whole(window, chw);
        attention(g, self.att, &self.scr, win, g_off, fresh, h, w);

        // Decoder stack, one time step: concat(ctx, g) -> layer 0 -> ... -> last layer.
        for (layer, cw) in self.dec.iter().enumerate() {
            let (a, a_ch, bsrc) = if layer == 0 {
                (
                    at(scratch, ctx_off, chw),
                    c,
                    Some((at(window, g_off, chw), c)),
                )
            } else {
                (self.hcur[layer - 1], c, None)
            };
            let (dst, dst2) = if layer + 1 == self.dec.len() {
                (
                    at(self.out, k * chw, n * chw),
                    Some(at(window, (k % m) * b * chw, chw)),
                )
            } else {
                (whole(self.ping[layer][k % 2], chw), None)
            };
            let io = LstmIo {
                a,
                a_ch,
                b: bsrc,
                h: Some(self.hcur[layer]),
                c: whole(self.cells[layer], chw),
                has_c: true,
                out: dst,
                out2: dst2,
            };
            ops::lstm(g, io, cw, b, c, h, w);
            self.hcur[layer] = dst;
        }
    }
}
