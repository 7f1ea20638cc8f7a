//! The checkpoint's parameters, with every eval-mode BatchNorm folded into the conv
//! before it, packed into one f32 array that is uploaded to the GPU as one buffer.

use crate::error::{Error, Result};
use crate::model::arch::Architecture;
use crate::tensors::TensorFile;

const BN_EPS: f64 = 1e-5;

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
}

impl LstmW {
    /// Floats of one tiled block (weights, then biases) for `hb` hidden channels.
    pub fn block_floats(cin: usize, hb: usize) -> usize {
        (cin * 9 * hb + hb) * 4
    }
}

/// Largest hidden-channel block (<= 4, the kernel's accumulator count) whose weights fit
/// one uniform window; `None` when even one channel does not fit.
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
    let conv = |off: u32, bias: Option<u32>| ConvW {
        off,
        bias,
        cout: 4 * c,
        cin,
        kt: 1,
        kh: 3,
        kw: 3,
        tiled: None,
    };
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
    }
}

/// A 2D down block: circ-conv 3x3 (+BN+LReLU), then the (2,4)-strided conv (+BN+LReLU).
#[derive(Clone, Debug)]
pub struct DownW {
    /// 3x3 conv `c_i -> c_i`.
    pub conv0: ConvW,
    /// (2,4)/(2,4) conv `c_i -> c_{i+1}`.
    pub conv1: ConvW,
}

/// A 2D up block.
#[derive(Clone, Debug)]
pub struct UpW {
    /// Skip-concat 3x3 conv `2C -> C`, for skip blocks.
    pub skip: Option<ConvW>,
    /// (2,4) transposed conv `C -> C` (layout `[in, out, 2, 4]`).
    pub convt: ConvW,
    /// 3x3 conv `C -> C_out`.
    pub conv1: ConvW,
}

/// A 3D down block (general 3D branch).
#[derive(Clone, Debug)]
pub struct Down3W {
    /// 3x3x3 conv.
    pub conv0: ConvW,
    /// (t,2,4)/(1,2,4) conv.
    pub conv1: ConvW,
}

/// A 3D up block (general 3D branch).
#[derive(Clone, Debug)]
pub struct Up3W {
    /// (t,2,4)/(1,2,4) transposed conv, layout `[in, out, t, 2, 4]`.
    pub convt: ConvW,
    /// 3x3x3 conv.
    pub conv1: ConvW,
}

/// The 3D branch.
#[derive(Clone, Debug)]
pub enum Branch3dW {
    /// Shipped config: the two 1x1x1 convs with nothing between, folded into one `C x C`.
    Folded(ConvW),
    /// More `3D_CHANNELS` entries: the full block stack.
    General {
        /// 1x1x1 `C -> D0`.
        input: ConvW,
        /// Down blocks.
        down: Vec<Down3W>,
        /// Up blocks (deepest first).
        up: Vec<Up3W>,
        /// 1x1x1 `D0 -> C`.
        output: ConvW,
    },
}

/// One level's attention block.
#[derive(Clone, Debug)]
pub struct AttentionW {
    /// `W_l` 1x1 `C -> C`.
    pub w_l: ConvW,
    /// `W_g` 1x1 `C -> C`.
    pub w_g: ConvW,
    /// Channel gate Conv1d `2C -> C`.
    pub gate_c: ConvW,
    /// Spatial gate 1x1 `2C -> 2C/8`.
    pub s_reduce: ConvW,
    /// Spatial gate 3x3 dilation 4 `2C/8 -> 2C/8`.
    pub s_dil: ConvW,
    /// Spatial gate 1x1 `2C/8 -> 1`.
    pub s_final: ConvW,
}

/// All parameters, folded and packed.
#[derive(Clone, Debug)]
pub struct Params {
    /// Every weight and bias, back to back (16-byte aligned offsets).
    pub data: Vec<f32>,
    /// `input_layer`.
    pub input: ConvW,
    /// `DownLayers.i`.
    pub down: Vec<DownW>,
    /// `UpLayers.j` (j = 0 deepest).
    pub up: Vec<UpW>,
    /// Top-level `conv_skip` (`concat(D_last, T3)`, no BN).
    pub conv_skip: ConvW,
    /// `output_layer`.
    pub output: ConvW,
    /// `CNN3D_block`.
    pub branch3d: Branch3dW,
    /// `encoder.s.cell_list.k`.
    pub encoder: Vec<Vec<LstmW>>,
    /// `decoder.s.cell_list.k`.
    pub decoder: Vec<Vec<LstmW>>,
    /// `attention.s`.
    pub attention: Vec<AttentionW>,
    /// `norm` as per-frame scale (M values) then shift (M values).
    pub norm: u32,
}

struct Packer<'a> {
    f: &'a TensorFile,
    data: Vec<f32>,
}

impl<'a> Packer<'a> {
    fn push(&mut self, v: &[f32]) -> u32 {
        while self.data.len() % 4 != 0 {
            self.data.push(0.0);
        }
        let off = self.data.len() as u32;
        self.data.extend_from_slice(v);
        off
    }

    fn tensor(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let t = self.f.f32_shaped(name, shape)?;
        if let Some(i) = t.data.iter().position(|v| !v.is_finite()) {
            return Err(Error::tensor(
                name,
                format!("value {} at index {i} is not finite", t.data[i]),
            ));
        }
        Ok(t.data)
    }

    /// `(scale, shift)` of an eval-mode BatchNorm with `prefix.{weight,bias,running_*}`.
    fn bn(&self, prefix: &str, c: usize) -> Result<(Vec<f64>, Vec<f64>)> {
        let g = self.tensor(&format!("{prefix}.weight"), &[c])?;
        let b = self.tensor(&format!("{prefix}.bias"), &[c])?;
        let m = self.tensor(&format!("{prefix}.running_mean"), &[c])?;
        let v = self.tensor(&format!("{prefix}.running_var"), &[c])?;
        let mut scale = Vec::with_capacity(c);
        let mut shift = Vec::with_capacity(c);
        for i in 0..c {
            if v[i] < 0.0 {
                return Err(Error::tensor(
                    format!("{prefix}.running_var"),
                    format!("negative variance {} at {i}", v[i]),
                ));
            }
            let s = g[i] as f64 / (v[i] as f64 + BN_EPS).sqrt();
            scale.push(s);
            shift.push(b[i] as f64 - m[i] as f64 * s);
        }
        Ok((scale, shift))
    }

    /// A plain conv (`[out, in, k...]`), optional bias.
    fn conv(&mut self, name: &str, shape: &[usize], bias: bool) -> Result<ConvW> {
        let w = self.tensor(&format!("{name}.weight"), shape)?;
        let b = if bias {
            Some(self.tensor(&format!("{name}.bias"), &[shape[0]])?)
        } else {
            None
        };
        let off = self.push(&w);
        let bias_off = b.as_ref().map(|b| self.push(b));
        let mut cw = conv_w(off, bias_off, shape, false);
        pack_conv_tiled(&mut self.data, &w, b.as_deref(), &mut cw);
        Ok(cw)
    }

    /// A Conv-LSTM cell's conv (`[4C, cin, 3, 3]` + bias), packed for the tiled kernel
    /// when a block fits a 64 KiB uniform window, else in the plain layout.
    fn lstm(&mut self, name: &str, c: usize, cin: usize) -> Result<LstmW> {
        let w = self.tensor(&format!("{name}.weight"), &[4 * c, cin, 3, 3])?;
        let b = self.tensor(&format!("{name}.bias"), &[4 * c])?;
        Ok(pack_lstm(&mut self.data, &w, &b, c, cin))
    }

    /// A conv followed by an eval-mode BatchNorm, folded: `w' = w * s`, `b' = shift`.
    /// `transposed`: the weight is `[in, out, ...]` and the BN runs over `out` (dim 1).
    fn conv_bn(
        &mut self,
        wname: &str,
        shape: &[usize],
        bn: &str,
        transposed: bool,
    ) -> Result<ConvW> {
        let w = self.tensor(wname, shape)?;
        let cout = if transposed { shape[1] } else { shape[0] };
        let (scale, shift) = self.bn(bn, cout)?;
        let inner: usize = shape[2..].iter().product();
        let mut folded = vec![0f32; w.len()];
        for (idx, v) in w.iter().enumerate() {
            let o = if transposed {
                (idx / inner) % cout
            } else {
                idx / (inner * shape[1])
            };
            folded[idx] = (*v as f64 * scale[o]) as f32;
        }
        let bias: Vec<f32> = shift.iter().map(|v| *v as f32).collect();
        let off = self.push(&folded);
        let b = self.push(&bias);
        let mut cw = conv_w(off, Some(b), shape, transposed);
        // Transposed convs as [out, in, taps]: the tiled layout is then the same as a
        // direct conv's, with tap = kz * 8 + dy * 4 + dx (convt_tiled4).
        let tiled_w = if transposed {
            std::borrow::Cow::Owned(transpose_io(&folded, &cw))
        } else {
            std::borrow::Cow::Borrowed(&folded[..])
        };
        pack_conv_tiled(&mut self.data, &tiled_w, Some(&bias), &mut cw);
        Ok(cw)
    }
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

fn conv_w(off: u32, bias: Option<u32>, shape: &[usize], transposed: bool) -> ConvW {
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

impl Params {
    /// Reads, checks and folds every parameter of `arch` from `f`.
    pub fn load(f: &TensorFile, arch: &Architecture) -> Result<Self> {
        let mut p = Packer {
            f,
            data: Vec::new(),
        };
        let ch = &arch.channels;
        let input = p.conv("input_layer.conv", &[ch[0], arch.in_channels, 1, 1], true)?;
        let mut down = Vec::new();
        for i in 0..arch.n_down() {
            let conv0 = p.conv_bn(
                &format!("DownLayers.{i}.conv0.conv.weight"),
                &[ch[i], ch[i], 3, 3],
                &format!("DownLayers.{i}.norm0.norm"),
                false,
            )?;
            let conv1 = p.conv_bn(
                &format!("DownLayers.{i}.conv1.conv.weight"),
                &[ch[i + 1], ch[i], 2, 4],
                &format!("DownLayers.{i}.norm1.norm"),
                false,
            )?;
            down.push(DownW { conv0, conv1 });
        }
        let mut up = Vec::new();
        for j in 0..arch.n_down() {
            let i = arch.n_down() - 1 - j;
            let (c, co) = (ch[i + 1], ch[i]);
            let skip = if arch.is_skip(i) {
                Some(p.conv_bn(
                    &format!("UpLayers.{j}.conv_skip.conv.weight"),
                    &[c, 2 * c, 3, 3],
                    &format!("UpLayers.{j}.norm_skip.norm"),
                    false,
                )?)
            } else {
                None
            };
            let convt = p.conv_bn(
                &format!("UpLayers.{j}.conv0.weight"),
                &[c, c, 2, 4],
                &format!("UpLayers.{j}.norm0.norm"),
                true,
            )?;
            let conv1 = p.conv_bn(
                &format!("UpLayers.{j}.conv1.conv.weight"),
                &[co, c, 3, 3],
                &format!("UpLayers.{j}.norm1.norm"),
                false,
            )?;
            up.push(UpW { skip, convt, conv1 });
        }
        let c_last = ch[arch.n_down()];
        let conv_skip = p.conv("conv_skip.conv", &[c_last, 2 * c_last, 3, 3], false)?;
        let output = p.conv("output_layer.conv", &[2, ch[0], 1, 1], true)?;
        let branch3d = Self::load_3d(&mut p, arch, c_last)?;
        let mut encoder = Vec::new();
        let mut decoder = Vec::new();
        let mut attention = Vec::new();
        for s in 0..arch.levels.len() {
            let c = arch.level_channels(s);
            let mut enc = Vec::new();
            let mut dec = Vec::new();
            for k in 0..3 {
                enc.push(p.lstm(&format!("encoder.{s}.cell_list.{k}.conv"), c, 2 * c)?);
                let cin = if k == 0 { 3 * c } else { 2 * c };
                dec.push(p.lstm(&format!("decoder.{s}.cell_list.{k}.conv"), c, cin)?);
            }
            encoder.push(enc);
            decoder.push(dec);
            let a = format!("attention.{s}");
            let r = 2 * c / 8;
            attention.push(AttentionW {
                w_l: p.conv(&format!("{a}.W_l"), &[c, c, 1, 1], true)?,
                w_g: p.conv(&format!("{a}.W_g"), &[c, c, 1, 1], true)?,
                gate_c: p.conv(
                    &format!("{a}.gate_c.gate_c_fc_reduce0"),
                    &[c, 2 * c, 1],
                    true,
                )?,
                s_reduce: p.conv(
                    &format!("{a}.gate_s.gate_s_conv_reduce0"),
                    &[r, 2 * c, 1, 1],
                    true,
                )?,
                s_dil: p.conv(
                    &format!("{a}.gate_s.gate_s_conv_reduce_di_0"),
                    &[r, r, 3, 3],
                    true,
                )?,
                s_final: p.conv(
                    &format!("{a}.gate_s.gate_s_conv_final"),
                    &[1, r, 1, 1],
                    true,
                )?,
            });
        }
        let m = arch.n_past;
        let (scale, shift) = p.bn("norm", m)?;
        let mut ns: Vec<f32> = scale.iter().map(|v| *v as f32).collect();
        ns.extend(shift.iter().map(|v| *v as f32));
        let norm = p.push(&ns);
        Ok(Self {
            data: p.data,
            input,
            down,
            up,
            conv_skip,
            output,
            branch3d,
            encoder,
            decoder,
            attention,
            norm,
        })
    }

    fn load_3d(p: &mut Packer<'_>, arch: &Architecture, c: usize) -> Result<Branch3dW> {
        let d0 = arch.d3_first;
        let pre = "CNN3D_block";
        if arch.blocks3d.is_empty() {
            // out(in(x)) with no nonlinearity between: W = W_out W_in, b = W_out b_in + b_out.
            let wi = p.tensor(&format!("{pre}.input_layer.conv.weight"), &[d0, c, 1, 1, 1])?;
            let bi = p.tensor(&format!("{pre}.input_layer.conv.bias"), &[d0])?;
            let wo = p.tensor(
                &format!("{pre}.output_layer.conv.weight"),
                &[c, d0, 1, 1, 1],
            )?;
            let bo = p.tensor(&format!("{pre}.output_layer.conv.bias"), &[c])?;
            let mut w = vec![0f32; c * c];
            let mut b = vec![0f32; c];
            for o in 0..c {
                let mut acc_b = bo[o] as f64;
                for d in 0..d0 {
                    acc_b += wo[o * d0 + d] as f64 * bi[d] as f64;
                }
                b[o] = acc_b as f32;
                for i in 0..c {
                    let mut acc = 0f64;
                    for d in 0..d0 {
                        acc += wo[o * d0 + d] as f64 * wi[d * c + i] as f64;
                    }
                    w[o * c + i] = acc as f32;
                }
            }
            let off = p.push(&w);
            let bias = p.push(&b);
            let mut cw = conv_w(off, Some(bias), &[c, c, 1, 1], false);
            pack_conv_tiled(&mut p.data, &w, Some(&b), &mut cw);
            return Ok(Branch3dW::Folded(cw));
        }
        let input = p.conv(&format!("{pre}.input_layer.conv"), &[d0, c, 1, 1, 1], true)?;
        let mut down = Vec::new();
        for (k, b) in arch.blocks3d.iter().enumerate() {
            let conv0 = p.conv_bn(
                &format!("{pre}.DownLayers.{k}.conv0.conv.weight"),
                &[b.cin, b.cin, 3, 3, 3],
                &format!("{pre}.DownLayers.{k}.norm0.norm"),
                false,
            )?;
            let conv1 = p.conv_bn(
                &format!("{pre}.DownLayers.{k}.conv1.conv.weight"),
                &[b.cout, b.cin, b.t, 2, 4],
                &format!("{pre}.DownLayers.{k}.norm1.norm"),
                false,
            )?;
            down.push(Down3W { conv0, conv1 });
        }
        let mut up = Vec::new();
        let n3 = arch.blocks3d.len();
        for j in 0..n3 {
            let b = &arch.blocks3d[n3 - 1 - j];
            let convt = p.conv_bn(
                &format!("{pre}.UpLayers.{j}.conv0.weight"),
                &[b.cout, b.cout, b.t, 2, 4],
                &format!("{pre}.UpLayers.{j}.norm0.norm"),
                true,
            )?;
            let conv1 = p.conv_bn(
                &format!("{pre}.UpLayers.{j}.conv1.conv.weight"),
                &[b.cin, b.cout, 3, 3, 3],
                &format!("{pre}.UpLayers.{j}.norm1.norm"),
                false,
            )?;
            up.push(Up3W { convt, conv1 });
        }
        let output = p.conv(&format!("{pre}.output_layer.conv"), &[c, d0, 1, 1, 1], true)?;
        Ok(Branch3dW::General {
            input,
            down,
            up,
            output,
        })
    }
}
