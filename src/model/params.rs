//! The checkpoint's parameters, read part by part as the schema ([`super::schema`])
//! lists them, every eval-mode BatchNorm folded into the conv before it
//! ([`super::fold`]), packed into one f32 array that is uploaded to the GPU as one
//! buffer ([`super::pack`]).

use super::fold::{bn_affine, compose_1x1, scale_outputs};
use super::schema::{Kind, Part, Schema};
use crate::error::{Error, Result};
use crate::model::arch::Architecture;
use crate::tensors::TensorFile;

pub use super::pack::{
    lstm_block, pack_conv_tiled, pack_lstm, pack_lstm_wino, transpose_io, ConvW, LstmW, TiledConv,
    UNIFORM_ALIGN_FLOATS, UNIFORM_WINDOW_FLOATS,
};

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
    /// Spatial gate 3x3 dilation 4 `2C/8 -> 2C/8`.
    pub s_dil: ConvW,
    /// Spatial gate 1x1 `2C/8 -> 1`.
    pub s_final: ConvW,
    /// Spatial gate 1x1 `2C -> 2C/8`, split by its input halves ([`SpatialSplit`]: the
    /// planner runs only the halves, so the reduce itself is not packed).
    pub s_split: SpatialSplit,
}

/// The spatial gate's 1x1 reduce `R [j_l | j_g] + b` split by its input halves, so the
/// planner computes `R_l j_l` once per window slot (a ring, as `j_l` is) and `R_g j_g +
/// b` once per step instead of for every slot, then adds the two per slot:
/// `plan::network::attention` says why. Derived from the reduce's tensors at load.
#[derive(Clone, Debug)]
pub struct SpatialSplit {
    /// `R_l`: `C -> 2C/8`, no bias.
    pub l: ConvW,
    /// `R_g` with the reduce's bias: `C -> 2C/8`.
    pub g: ConvW,
    /// `[I | I]`: `2 (2C/8) -> 2C/8`, the sum of the two halves (exact: 1 * a + 1 * b).
    pub sum: ConvW,
}

impl AttentionW {
    /// The block from its convs in the schema's order
    /// ([`super::schema::attention_parts`]), the spatial gate's reduce (part
    /// [`SPATIAL_REDUCE`]) as its split.
    pub fn from_parts(
        [w_l, w_g, gate_c, s_dil, s_final]: [ConvW; 5],
        s_split: SpatialSplit,
    ) -> Self {
        Self {
            w_l,
            w_g,
            gate_c,
            s_dil,
            s_final,
            s_split,
        }
    }
}

/// The index of the spatial gate's reduce among [`super::schema::attention_parts`]; the
/// other five are [`AttentionW::from_parts`]'s convs, in order ([`ATTENTION_CONVS`]).
pub const SPATIAL_REDUCE: usize = 3;

/// The attention parts packed as convs as they are (all but [`SPATIAL_REDUCE`]).
pub const ATTENTION_CONVS: [usize; 5] = [0, 1, 2, 4, 5];

/// One conv of [`split_reduce`]: weights, bias, shape `[out, in, 1, 1]`.
pub type SplitPart = (Vec<f32>, Option<Vec<f32>>, [usize; 4]);

/// [`SpatialSplit`]'s three convs from the reduce's weights `w` `[r, 2c]` and bias `b`:
/// `R_l` (`w`'s first `c` columns, no bias), `R_g` (the last `c`, with `b`) and `[I |
/// I]` `[r, 2r]`.
pub fn split_reduce(w: &[f32], b: &[f32], r: usize, c: usize) -> [SplitPart; 3] {
    let half = |k: usize| -> Vec<f32> {
        (0..r)
            .flat_map(|o| w[o * 2 * c + k * c..][..c].to_vec())
            .collect()
    };
    let sum: Vec<f32> = (0..r)
        .flat_map(|o| (0..2 * r).map(move |i| f32::from(u8::from(i % r == o))))
        .collect();
    [
        (half(0), None, [r, c, 1, 1]),
        (half(1), Some(b.to_vec()), [r, c, 1, 1]),
        (sum, None, [r, 2 * r, 1, 1]),
    ]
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
    /// Also pack the Conv-LSTM cells' Winograd blocks ([`pack_lstm_wino`]).
    winograd: bool,
}

impl Packer<'_> {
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

    /// `(scale, shift)` of the eval-mode BatchNorm `prefix.{weight,bias,running_*}`.
    fn bn(&self, prefix: &str, c: usize) -> Result<(Vec<f64>, Vec<f64>)> {
        let t = |s: &str| self.tensor(&format!("{prefix}.{s}"), &[c]);
        let var_name = format!("{prefix}.running_var");
        bn_affine(
            &t("weight")?,
            &t("bias")?,
            &t("running_mean")?,
            &t("running_var")?,
            &var_name,
        )
    }

    /// Packs a conv's weights and bias (storage layout, then the tiled blocks).
    fn pack_conv(
        &mut self,
        w: &[f32],
        b: Option<&[f32]>,
        shape: &[usize],
        transposed: bool,
    ) -> ConvW {
        let off = self.push(w);
        let bias = b.map(|b| self.push(b));
        let mut cw = ConvW::from_shape(off, bias, shape, transposed);
        // Transposed convs as [out, in, taps]: the tiled layout is then the same as a
        // direct conv's, with tap = kz * 8 + dy * 4 + dx (convt_tiled4).
        let tiled_w = if transposed {
            std::borrow::Cow::Owned(transpose_io(w, &cw))
        } else {
            std::borrow::Cow::Borrowed(w)
        };
        pack_conv_tiled(&mut self.data, &tiled_w, b, &mut cw);
        cw
    }

    /// A conv part: plain (optional bias) or followed by a BatchNorm, folded.
    fn conv(&mut self, part: &Part) -> Result<ConvW> {
        let w = self.tensor(&part.weight, &part.shape)?;
        match &part.kind {
            Kind::Conv { bias } => {
                let b = match bias {
                    true => Some(self.tensor(&part.bias_name(), &[part.shape[0]])?),
                    false => None,
                };
                Ok(self.pack_conv(&w, b.as_deref(), &part.shape, false))
            }
            Kind::ConvBn { bn, transposed } => {
                let cout = part.shape[usize::from(*transposed)];
                let (scale, shift) = self.bn(bn, cout)?;
                let folded = scale_outputs(&w, &part.shape, &scale, *transposed);
                let bias: Vec<f32> = shift.iter().map(|v| *v as f32).collect();
                Ok(self.pack_conv(&folded, Some(&bias), &part.shape, *transposed))
            }
            other => Err(Error::tensor(
                &part.weight,
                format!("is a {other:?} part, not a conv"),
            )),
        }
    }

    /// A Conv-LSTM cell's conv, packed for the tiled kernels when a block fits a 64 KiB
    /// uniform window, else in the plain layout.
    fn lstm(&mut self, part: &Part) -> Result<LstmW> {
        let w = self.tensor(&part.weight, &part.shape)?;
        let b = self.tensor(&part.bias_name(), &[part.shape[0]])?;
        let (c, cin) = (part.shape[0] / 4, part.shape[1]);
        let mut lw = pack_lstm(&mut self.data, &w, &b, c, cin);
        if self.winograd && lw.tiled.is_some() {
            lw.wino = pack_lstm_wino(&mut self.data, &w, &b, c, cin);
        }
        Ok(lw)
    }

    /// The spatial gate's reduce `[r, 2C, 1, 1]` (with bias) split by its input halves
    /// ([`SpatialSplit`]).
    fn spatial_split(&mut self, part: &Part) -> Result<SpatialSplit> {
        let w = self.tensor(&part.weight, &part.shape)?;
        let b = self.tensor(&part.bias_name(), &[part.shape[0]])?;
        let [l, g, sum] = split_reduce(&w, &b, part.shape[0], part.shape[1] / 2);
        let mut pack = |(w, b, shape): SplitPart| self.pack_conv(&w, b.as_deref(), &shape, false);
        Ok(SpatialSplit {
            l: pack(l),
            g: pack(g),
            sum: pack(sum),
        })
    }

    fn convs<const N: usize>(&mut self, parts: &[Part; N]) -> Result<[ConvW; N]> {
        let v = parts
            .iter()
            .map(|p| self.conv(p))
            .collect::<Result<Vec<_>>>()?;
        v.try_into()
            .map_err(|_| Error::Shape("schema part count".into()))
    }

    /// One level's encoder and decoder cells, layer by layer (encoder k, decoder k).
    fn cells(&mut self, enc: &[Part], dec: &[Part]) -> Result<(Vec<LstmW>, Vec<LstmW>)> {
        let (mut e, mut d) = (Vec::new(), Vec::new());
        for (pe, pd) in enc.iter().zip(dec) {
            e.push(self.lstm(pe)?);
            d.push(self.lstm(pd)?);
        }
        Ok((e, d))
    }
}

impl Params {
    /// Reads, checks and folds every parameter of `arch` from `f`.
    pub fn load(f: &TensorFile, arch: &Architecture) -> Result<Self> {
        Self::load_with(f, arch, false)
    }

    /// [`Params::load`], with the Conv-LSTM cells' Winograd F(2x2,3x3) blocks packed
    /// too when `winograd` (the `lstm_wino2` form's weights; 16/9 of the cells'
    /// weights again, +16.4 MiB for the KITTI architecture).
    pub fn load_with(f: &TensorFile, arch: &Architecture, winograd: bool) -> Result<Self> {
        let schema = Schema::of(arch);
        let mut p = Packer {
            f,
            data: Vec::new(),
            winograd,
        };
        let input = p.conv(&schema.input)?;
        let mut down = Vec::new();
        for parts in &schema.down {
            let [conv0, conv1] = p.convs(parts)?;
            down.push(DownW { conv0, conv1 });
        }
        let mut up = Vec::new();
        for u in &schema.up {
            let skip = u.skip.as_ref().map(|s| p.conv(s)).transpose()?;
            let convt = p.conv(&u.convt)?;
            let conv1 = p.conv(&u.conv1)?;
            up.push(UpW { skip, convt, conv1 });
        }
        let conv_skip = p.conv(&schema.conv_skip)?;
        let output = p.conv(&schema.output)?;
        let branch3d = Self::load_3d(&mut p, &schema)?;
        let mut encoder = Vec::new();
        let mut decoder = Vec::new();
        let mut attention = Vec::new();
        for s in 0..schema.encoder.len() {
            let (enc, dec) = p.cells(&schema.encoder[s], &schema.decoder[s])?;
            encoder.push(enc);
            decoder.push(dec);
            let parts = &schema.attention[s];
            let convs = p.convs(&ATTENTION_CONVS.map(|i| parts[i].clone()))?;
            let split = p.spatial_split(&parts[SPATIAL_REDUCE])?;
            attention.push(AttentionW::from_parts(convs, split));
        }
        let (scale, shift) = p.bn(&schema.norm.weight, schema.norm.shape[0])?;
        let ns: Vec<f32> = scale.iter().chain(&shift).map(|v| *v as f32).collect();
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

    fn load_3d(p: &mut Packer<'_>, schema: &Schema) -> Result<Branch3dW> {
        let b = &schema.branch3d;
        if b.down.is_empty() {
            // The shipped config: input and output 1x1x1 convs with nothing between.
            let (i, o) = (&b.input, &b.output);
            let wi = p.tensor(&i.weight, &i.shape)?;
            let bi = p.tensor(&i.bias_name(), &[i.shape[0]])?;
            let wo = p.tensor(&o.weight, &o.shape)?;
            let bo = p.tensor(&o.bias_name(), &[o.shape[0]])?;
            let (w, bias) = compose_1x1(&wi, &bi, &wo, &bo);
            let c = o.shape[0];
            return Ok(Branch3dW::Folded(p.pack_conv(
                &w,
                Some(&bias),
                &[c, c, 1, 1],
                false,
            )));
        }
        let input = p.conv(&b.input)?;
        let mut down = Vec::new();
        for parts in &b.down {
            let [conv0, conv1] = p.convs(parts)?;
            down.push(Down3W { conv0, conv1 });
        }
        let mut up = Vec::new();
        for parts in &b.up {
            let [convt, conv1] = p.convs(parts)?;
            up.push(Up3W { convt, conv1 });
        }
        let output = p.conv(&b.output)?;
        Ok(Branch3dW::General {
            input,
            down,
            up,
            output,
        })
    }
}
