//! GPU packing of the folded weights into the one f32 array the kernels read: the
//! checkpoint layout (for the storage-weight kernels) and the blocked layouts of 64 KiB
//! uniform windows (`conv_tiled`, `conv_sg`, `convt_tiled4`, `lstm_tiled`, `lstm_sg`).
//! Which kernel reads which layout: `plan::kernels::Packing`.

/// A convolution's weights inside [`Params::data`] (offsets in f32 elements).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvW {
    /// Offset of the weight tensor (PyTorch layout: `[out, in, (kt,) kh, kw]`,
    /// transposed convs `[in, out, (kt,) kh, kw]`).
    pub off: u32,
    /// Offset of the bias, if any (a folded BatchNorm always yields one).
    pub bias: Option<u32>,
    /// Output channels.
    pub cout: usize,
    /// Input channels.
    pub cin: usize,
    /// Kernel extent in T (1 for 2D).
    pub kt: usize,
    /// Kernel height.
    pub kh: usize,
    /// Kernel width.
    pub kw: usize,
    /// The same weights packed for `conv_tiled.wgsl`, when a block fits a window.
    pub tiled: Option<TiledConv>,
}

/// Blocks of `4 * nb` output channels, `[cin][tap][nb] x vec4` then `nb` bias vec4s,
/// block `k` at `off + k * stride` floats (64-aligned, so a uniform window can start there).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TiledConv {
    /// First block.
    pub off: u32,
    /// vec4s of output channels per block (1..=4).
    pub nb: u32,
    /// Floats between blocks.
    pub stride: u32,
    /// Number of blocks.
    pub blocks: u32,
}

/// Appends the tiled layout of a non-transposed conv (`w` `[cout, cin, taps...]`,
/// optional bias) to `data` and records it in `cw.tiled`; leaves `cw.tiled` unset when
/// even a block of 4 output channels does not fit one uniform window.
pub fn pack_conv_tiled(data: &mut Vec<f32>, w: &[f32], bias: Option<&[f32]>, cw: &mut ConvW) {
    let taps = cw.kt * cw.kh * cw.kw;
    let per = |nb: usize| (cw.cin * taps * nb + nb) * 4;
    let want = cw.cout.div_ceil(4).min(4);
    let Some(nb) = (1..=want)
        .rev()
        .find(|&nb| per(nb) <= UNIFORM_WINDOW_FLOATS)
    else {
        return;
    };
    let stride = per(nb).div_ceil(UNIFORM_ALIGN_FLOATS) * UNIFORM_ALIGN_FLOATS;
    let blocks = cw.cout.div_ceil(4 * nb);
    while data.len() % UNIFORM_ALIGN_FLOATS != 0 {
        data.push(0.0);
    }
    let off = data.len();
    data.resize(off + blocks * stride, 0.0);
    for k in 0..blocks {
        let base = off + k * stride;
        for ci in 0..cw.cin {
            for tap in 0..taps {
                for j in 0..nb {
                    for q in 0..4 {
                        let co = (k * nb + j) * 4 + q;
                        if co < cw.cout {
                            data[base + ((ci * taps + tap) * nb + j) * 4 + q] =
                                w[(co * cw.cin + ci) * taps + tap];
                        }
                    }
                }
            }
        }
        if let Some(b) = bias {
            for j in 0..nb {
                for q in 0..4 {
                    let co = (k * nb + j) * 4 + q;
                    if co < cw.cout {
                        data[base + (cw.cin * taps * nb + j) * 4 + q] = b[co];
                    }
                }
            }
        }
    }
    cw.tiled = Some(TiledConv {
        off: off as u32,
        nb: nb as u32,
        stride: stride as u32,
        blocks: blocks as u32,
    });
}

impl ConvW {
    /// Multiply-accumulates per output element.
    pub fn macs_per_output(&self) -> usize {
        self.cin * self.kt * self.kh * self.kw
    }
}

/// Floats in one uniform window (64 KiB, WebGPU's guaranteed minimum binding size).
pub const UNIFORM_WINDOW_FLOATS: usize = 16384;

/// Alignment of uniform windows in floats (256 bytes, the largest
/// `min_uniform_buffer_offset_alignment` WebGPU allows).
pub const UNIFORM_ALIGN_FLOATS: usize = 64;

/// A Conv-LSTM cell's weights.
#[derive(Clone, Debug)]
pub struct LstmW {
    /// Shape info (and, when `tiled` is `None`, the plain `[4C, cin, 3, 3]` weights).
    pub conv: ConvW,
    /// Tiled layout for `lstm_tiled.wgsl`: hidden channels per block and each block's
    /// offset (floats, 64-aligned) in the packed data.
    pub tiled: Option<(usize, Vec<u32>)>,
    /// Winograd F(2x2,3x3) layout for `lstm_wino.wgsl` ([`pack_lstm_wino`]): hidden
    /// channels per block and each block's offset (floats, 64-aligned); `None` when no
    /// block of one channel fits a 64 KiB uniform window.
    pub wino: Option<(usize, Vec<u32>)>,
}

/// The floats between consecutive LSTM blocks when they are evenly spaced (the
/// one-dispatch small-image form steps through them by a constant stride); `None` when
/// they are not. One block has stride 0.
pub fn lstm_block_stride(blocks: &[u32]) -> Option<u32> {
    let stride = if blocks.len() > 1 {
        blocks[1] - blocks[0]
    } else {
        0
    };
    blocks
        .windows(2)
        .all(|w| w[1] - w[0] == stride)
        .then_some(stride)
}

impl LstmW {
    /// Floats of one tiled block (weights, then biases) for `hb` hidden channels.
    pub fn block_floats(cin: usize, hb: usize) -> usize {
        (cin * 9 * hb + hb) * 4
    }
}

/// Largest hidden-channel block whose weights fit one uniform window; `None` when even
/// one channel does not fit. At most 4 channels: `lstm_tiled*` keep one accumulator per
/// channel of its block (4), and `lstm_sg`'s `apply_window` spreads a row's 3 x HB
/// weight vec4s over 8 lanes x 2 loads (its 16 accumulators span up to 8 windows).
pub fn lstm_block(cin: usize) -> Option<usize> {
    (1..=4)
        .rev()
        .find(|&hb| LstmW::block_floats(cin, hb) <= UNIFORM_WINDOW_FLOATS)
}

/// Packs a Conv-LSTM conv (`w` `[4C, cin, 3, 3]`, `b` `[4C]`, gates i, f, g, o) into
/// `data`: blocks of `hb` hidden channels laid out `[cin][tap][hb] x (i, f, g, o)` then
/// `hb` bias quadruples, each block 256-byte aligned; or plainly when no block fits.
pub fn pack_lstm(data: &mut Vec<f32>, w: &[f32], b: &[f32], c: usize, cin: usize) -> LstmW {
    let align = |data: &mut Vec<f32>, a: usize| {
        while data.len() % a != 0 {
            data.push(0.0);
        }
    };
    let conv =
        |off: u32, bias: Option<u32>| ConvW::from_shape(off, bias, &[4 * c, cin, 3, 3], false);
    let Some(hb) = lstm_block(cin) else {
        align(data, 4);
        let off = data.len() as u32;
        data.extend_from_slice(w);
        align(data, 4);
        let bias = data.len() as u32;
        data.extend_from_slice(b);
        return LstmW {
            conv: conv(off, Some(bias)),
            tiled: None,
            wino: None,
        };
    };
    let mut offs = Vec::new();
    for ch0 in (0..c).step_by(hb) {
        align(data, UNIFORM_ALIGN_FLOATS);
        offs.push(data.len() as u32);
        for ci in 0..cin {
            for tap in 0..9 {
                for j in 0..hb {
                    let ch = ch0 + j;
                    for gate in 0..4 {
                        data.push(if ch < c {
                            w[((gate * c + ch) * cin + ci) * 9 + tap]
                        } else {
                            0.0
                        });
                    }
                }
            }
        }
        for j in 0..hb {
            let ch = ch0 + j;
            for gate in 0..4 {
                data.push(if ch < c { b[gate * c + ch] } else { 0.0 });
            }
        }
    }
    LstmW {
        conv: conv(0, None),
        tiled: Some((hb, offs)),
        wino: None,
    }
}

/// Winograd F(2x2,3x3)'s filter transform `G g G^T` of one 3x3 kernel `g` (row-major),
/// in f64: `G = [1 0 0; 1/2 1/2 1/2; 1/2 -1/2 1/2; 0 0 1]` (Lavin & Gray 2016). The
/// 4 x 4 result row-major.
pub fn wino2_filter(g: &[f32]) -> [f64; 16] {
    const G: [[f64; 3]; 4] = [
        [1.0, 0.0, 0.0],
        [0.5, 0.5, 0.5],
        [0.5, -0.5, 0.5],
        [0.0, 0.0, 1.0],
    ];
    let mut gg = [[0f64; 3]; 4];
    for (r, gr) in G.iter().enumerate() {
        for c in 0..3 {
            gg[r][c] = (0..3).map(|k| gr[k] * g[k * 3 + c] as f64).sum();
        }
    }
    let mut u = [0f64; 16];
    for r in 0..4 {
        for (s, gs) in G.iter().enumerate() {
            u[r * 4 + s] = (0..3).map(|k| gg[r][k] * gs[k]).sum();
        }
    }
    u
}

/// Hidden channels per Winograd block for `cin` input channels: 2 when such a block
/// fits one uniform window, else 1, else `None`.
pub fn lstm_wino_block(cin: usize) -> Option<usize> {
    [2, 1]
        .into_iter()
        .find(|&hb| (cin * 16 * hb + hb) * 4 <= UNIFORM_WINDOW_FLOATS)
}

/// Packs a Conv-LSTM conv for `lstm_wino.wgsl`: blocks of `hb` ([`lstm_wino_block`])
/// hidden channels, each `[cin][r][hb][s] x (i, f, g, o)` of the transformed filters
/// `U = G g G^T` ([`wino2_filter`], computed in f64, stored as f32), then `hb` bias
/// quadruples; 256-byte aligned. `None` (nothing written) when no block fits.
pub fn pack_lstm_wino(
    data: &mut Vec<f32>,
    w: &[f32],
    b: &[f32],
    c: usize,
    cin: usize,
) -> Option<(usize, Vec<u32>)> {
    let hb = lstm_wino_block(cin)?;
    let mut offs = Vec::new();
    for ch0 in (0..c).step_by(hb) {
        while data.len() % UNIFORM_ALIGN_FLOATS != 0 {
            data.push(0.0);
        }
        offs.push(data.len() as u32);
        let start = data.len();
        data.resize(start + (cin * 16 * hb + hb) * 4, 0.0);
        for j in (0..hb).filter(|j| ch0 + j < c) {
            let ch = ch0 + j;
            for gate in 0..4 {
                for ci in 0..cin {
                    let k = ((gate * c + ch) * cin + ci) * 9;
                    let u = wino2_filter(&w[k..k + 9]);
                    for r in 0..4 {
                        for s in 0..4 {
                            let i = (((ci * 4 + r) * hb + j) * 4 + s) * 4 + gate;
                            data[start + i] = u[r * 4 + s] as f32;
                        }
                    }
                }
                data[start + (cin * 16 * hb + j) * 4 + gate] = b[gate * c + ch];
            }
        }
    }
    Some((hb, offs))
}

/// A transposed conv's `[in, out, taps]` weights as `[out, in, taps]`.
pub fn transpose_io(w: &[f32], cw: &ConvW) -> Vec<f32> {
    let taps = cw.kt * cw.kh * cw.kw;
    let mut out = vec![0f32; w.len()];
    for ci in 0..cw.cin {
        for co in 0..cw.cout {
            let (src, dst) = ((ci * cw.cout + co) * taps, (co * cw.cin + ci) * taps);
            out[dst..dst + taps].copy_from_slice(&w[src..src + taps]);
        }
    }
    out
}

impl ConvW {
    /// A conv's view from its PyTorch weight shape (`[out, in, k...]`, transposed convs
    /// `[in, out, k...]`; 1 to 3 kernel dimensions, missing leading ones are 1), its
    /// weights at `off` and bias at `bias` in the packed data.
    pub fn from_shape(off: u32, bias: Option<u32>, shape: &[usize], transposed: bool) -> Self {
        let (cout, cin) = if transposed {
            (shape[1], shape[0])
        } else {
            (shape[0], shape[1])
        };
        let k = &shape[2..];
        let (kt, kh, kw) = match k.len() {
            0 => (1, 1, 1),
            1 => (1, 1, k[0]),
            2 => (1, k[0], k[1]),
            _ => (k[0], k[1], k[2]),
        };
        ConvW {
            off,
            bias,
            cout,
            cin,
            kt,
            kh,
            kw,
            tiled: None,
        }
    }
}
