//! The checkpoint schema, written once: every tensor of an ATPPNet state dict for an
//! [`Architecture`], with its name, shape and role, grouped the way the network uses
//! them. The loader ([`super::Params::load`]) reads the parts it describes, the name
//! check ([`super::Model::from_file`]) rejects tensors outside it, the synthesiser
//! ([`super::synth`]) fills it with random values, and `tests/golden_ops.rs` reads its
//! shapes; the names follow the reference's `state_dict` (see ATPPNET_SPEC.md).

use super::arch::Architecture;

/// What one tensor is (the synthesiser's initialisation depends on it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// A conv weight.
    Weight,
    /// A conv bias.
    Bias,
    /// A BatchNorm's `weight` (gamma).
    BnWeight,
    /// A BatchNorm's `bias` (beta).
    BnBias,
    /// A BatchNorm's `running_mean`.
    BnMean,
    /// A BatchNorm's `running_var`.
    BnVar,
}

/// How the loader treats a part.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A conv, with its own bias tensor when `bias`.
    Conv {
        /// Whether `<prefix>.bias` exists.
        bias: bool,
    },
    /// A bias-free conv followed by an eval-mode BatchNorm `<bn>.*` over its output
    /// channels, folded at load (see `model::fold`).
    ConvBn {
        /// The BatchNorm's prefix.
        bn: String,
        /// A transposed conv (`[in, out, ...]`; the BN runs over dim 1).
        transposed: bool,
    },
    /// A Conv-LSTM cell's conv `[4C, C_x + C, 3, 3]` with bias.
    Lstm,
    /// A BatchNorm on its own (the time-axis `norm`), `shape` = `[features]`.
    BatchNorm,
}

/// One parameterised layer of the state dict.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Part {
    /// The weight tensor's full name (for [`Kind::BatchNorm`], the prefix).
    pub weight: String,
    /// The weight's shape (PyTorch layout).
    pub shape: Vec<usize>,
    /// How it is loaded.
    pub kind: Kind,
}

/// One tensor of the state dict.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorSpec {
    /// Full name.
    pub name: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Role.
    pub role: Role,
}

const BN_STATS: [(&str, Role); 4] = [
    ("weight", Role::BnWeight),
    ("bias", Role::BnBias),
    ("running_mean", Role::BnMean),
    ("running_var", Role::BnVar),
];

fn bn_tensors(out: &mut Vec<TensorSpec>, prefix: &str, c: usize) {
    for (s, role) in BN_STATS {
        out.push(TensorSpec {
            name: format!("{prefix}.{s}"),
            shape: vec![c],
            role,
        });
    }
}

impl Part {
    fn conv(prefix: impl Into<String>, shape: Vec<usize>, bias: bool) -> Self {
        Self {
            weight: format!("{}.weight", prefix.into()),
            shape,
            kind: Kind::Conv { bias },
        }
    }

    fn conv_bn(weight: String, shape: Vec<usize>, bn: String, transposed: bool) -> Self {
        Self {
            weight,
            shape,
            kind: Kind::ConvBn { bn, transposed },
        }
    }

    fn lstm(prefix: String, c: usize, cin: usize) -> Self {
        Self {
            weight: format!("{prefix}.weight"),
            shape: vec![4 * c, cin, 3, 3],
            kind: Kind::Lstm,
        }
    }

    /// The name of this part's bias tensor (`<prefix>.bias`), for kinds that have one.
    pub fn bias_name(&self) -> String {
        let prefix = self.weight.strip_suffix(".weight").unwrap_or(&self.weight);
        format!("{prefix}.bias")
    }

    /// The part's tensors, weight first.
    pub fn tensors(&self) -> Vec<TensorSpec> {
        let mut out = Vec::new();
        if self.kind == Kind::BatchNorm {
            bn_tensors(&mut out, &self.weight, self.shape[0]);
            return out;
        }
        out.push(TensorSpec {
            name: self.weight.clone(),
            shape: self.shape.clone(),
            role: Role::Weight,
        });
        match &self.kind {
            Kind::Conv { bias: true } | Kind::Lstm => out.push(TensorSpec {
                name: self.bias_name(),
                shape: vec![self.shape[0]],
                role: Role::Bias,
            }),
            Kind::ConvBn { bn, transposed } => {
                let cout = self.shape[usize::from(*transposed)];
                bn_tensors(&mut out, bn, cout);
            }
            _ => {}
        }
        out
    }
}

/// A 2D up block's parts (`UpLayers.j`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UpParts {
    /// `conv_skip` + `norm_skip` (skip blocks only).
    pub skip: Option<Part>,
    /// The transposed conv `conv0` + `norm0`.
    pub convt: Part,
    /// `conv1` + `norm1`.
    pub conv1: Part,
}

/// The 3D branch's parts (`CNN3D_block`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Branch3dParts {
    /// `input_layer.conv` (1x1x1, bias).
    pub input: Part,
    /// `DownLayers.k`: `conv0` (3x3x3) and `conv1` ((t,2,4) strided), each with a BN.
    pub down: Vec<[Part; 2]>,
    /// `UpLayers.j` (deepest first): `conv0` (transposed) and `conv1`, each with a BN.
    pub up: Vec<[Part; 2]>,
    /// `output_layer.conv` (1x1x1, bias).
    pub output: Part,
}

/// Every part of the checkpoint of one architecture.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Schema {
    /// `input_layer.conv`.
    pub input: Part,
    /// `DownLayers.i`: `conv0` (3x3) and `conv1` ((2,4) strided), each with a BN.
    pub down: Vec<[Part; 2]>,
    /// `UpLayers.j` (j = 0 deepest).
    pub up: Vec<UpParts>,
    /// Top-level `conv_skip.conv` (no bias, no BN).
    pub conv_skip: Part,
    /// `output_layer.conv`.
    pub output: Part,
    /// `CNN3D_block`.
    pub branch3d: Branch3dParts,
    /// `encoder.s.cell_list.k.conv` per level `s`, layer `k`.
    pub encoder: Vec<Vec<Part>>,
    /// `decoder.s.cell_list.k.conv`.
    pub decoder: Vec<Vec<Part>>,
    /// `attention.s`: `W_l`, `W_g`, the channel gate and the three spatial-gate convs.
    pub attention: Vec<[Part; 6]>,
    /// The time-axis BatchNorm `norm` (M features).
    pub norm: Part,
    /// Tensors a checkpoint may carry that the forward pass does not read: the deepest
    /// up block's `conv_skip` (the reference builds one when `CHANNELS[-1]` is a skip
    /// size, but no level feeds it).
    pub unused: Vec<Part>,
}

fn down_block(pre: &str, k: usize, c0: Vec<usize>, c1: Vec<usize>) -> [Part; 2] {
    let p = format!("{pre}DownLayers.{k}");
    [
        Part::conv_bn(
            format!("{p}.conv0.conv.weight"),
            c0,
            format!("{p}.norm0.norm"),
            false,
        ),
        Part::conv_bn(
            format!("{p}.conv1.conv.weight"),
            c1,
            format!("{p}.norm1.norm"),
            false,
        ),
    ]
}

fn up_skip(j: usize, c: usize) -> Part {
    Part::conv_bn(
        format!("UpLayers.{j}.conv_skip.conv.weight"),
        vec![c, 2 * c, 3, 3],
        format!("UpLayers.{j}.norm_skip.norm"),
        false,
    )
}

/// Level `s`'s attention block with `c` channels: `W_l`, `W_g`, the channel gate and
/// the three spatial-gate convs.
pub fn attention_parts(s: usize, c: usize) -> [Part; 6] {
    let a = format!("attention.{s}");
    let r = 2 * c / 8;
    [
        Part::conv(format!("{a}.W_l"), vec![c, c, 1, 1], true),
        Part::conv(format!("{a}.W_g"), vec![c, c, 1, 1], true),
        Part::conv(
            format!("{a}.gate_c.gate_c_fc_reduce0"),
            vec![c, 2 * c, 1],
            true,
        ),
        Part::conv(
            format!("{a}.gate_s.gate_s_conv_reduce0"),
            vec![r, 2 * c, 1, 1],
            true,
        ),
        Part::conv(
            format!("{a}.gate_s.gate_s_conv_reduce_di_0"),
            vec![r, r, 3, 3],
            true,
        ),
        Part::conv(
            format!("{a}.gate_s.gate_s_conv_final"),
            vec![1, r, 1, 1],
            true,
        ),
    ]
}

fn branch3d(arch: &Architecture, c: usize) -> Branch3dParts {
    let pre = "CNN3D_block.";
    let d0 = arch.d3_first;
    let down = arch.blocks3d.iter().enumerate().map(|(k, b)| {
        down_block(
            pre,
            k,
            vec![b.cin, b.cin, 3, 3, 3],
            vec![b.cout, b.cin, b.t, 2, 4],
        )
    });
    let up = arch.blocks3d.iter().rev().enumerate().map(|(j, b)| {
        let p = format!("{pre}UpLayers.{j}");
        [
            Part::conv_bn(
                format!("{p}.conv0.weight"),
                vec![b.cout, b.cout, b.t, 2, 4],
                format!("{p}.norm0.norm"),
                true,
            ),
            Part::conv_bn(
                format!("{p}.conv1.conv.weight"),
                vec![b.cin, b.cout, 3, 3, 3],
                format!("{p}.norm1.norm"),
                false,
            ),
        ]
    });
    Branch3dParts {
        input: Part::conv(format!("{pre}input_layer.conv"), vec![d0, c, 1, 1, 1], true),
        down: down.collect(),
        up: up.collect(),
        output: Part::conv(
            format!("{pre}output_layer.conv"),
            vec![c, d0, 1, 1, 1],
            true,
        ),
    }
}

impl Schema {
    /// The schema of `arch`.
    pub fn of(arch: &Architecture) -> Self {
        let ch = &arch.channels;
        let n_down = arch.n_down();
        let down = (0..n_down)
            .map(|i| {
                down_block(
                    "",
                    i,
                    vec![ch[i], ch[i], 3, 3],
                    vec![ch[i + 1], ch[i], 2, 4],
                )
            })
            .collect();
        let up = (0..n_down)
            .map(|j| {
                let i = n_down - 1 - j;
                let (c, co) = (ch[i + 1], ch[i]);
                UpParts {
                    skip: arch.is_skip(i).then(|| up_skip(j, c)),
                    convt: Part::conv_bn(
                        format!("UpLayers.{j}.conv0.weight"),
                        vec![c, c, 2, 4],
                        format!("UpLayers.{j}.norm0.norm"),
                        true,
                    ),
                    conv1: Part::conv_bn(
                        format!("UpLayers.{j}.conv1.conv.weight"),
                        vec![co, c, 3, 3],
                        format!("UpLayers.{j}.norm1.norm"),
                        false,
                    ),
                }
            })
            .collect();
        let c_last = ch[n_down];
        let cells = |s: usize, dec: bool| -> Vec<Part> {
            let c = arch.level_channels(s);
            let which = if dec { "decoder" } else { "encoder" };
            (0..arch.lstm_layers)
                .map(|k| {
                    // The decoder's first layer reads concat(ctx, g) besides h.
                    let cin = if dec && k == 0 { 3 * c } else { 2 * c };
                    Part::lstm(format!("{which}.{s}.cell_list.{k}.conv"), c, cin)
                })
                .collect()
        };
        let levels = 0..arch.levels.len();
        Self {
            input: Part::conv(
                "input_layer.conv",
                vec![ch[0], arch.in_channels, 1, 1],
                true,
            ),
            down,
            up,
            conv_skip: Part::conv("conv_skip.conv", vec![c_last, 2 * c_last, 3, 3], false),
            output: Part::conv("output_layer.conv", vec![2, ch[0], 1, 1], true),
            branch3d: branch3d(arch, c_last),
            encoder: levels.clone().map(|s| cells(s, false)).collect(),
            decoder: levels.clone().map(|s| cells(s, true)).collect(),
            attention: levels
                .map(|s| attention_parts(s, arch.level_channels(s)))
                .collect(),
            norm: Part {
                weight: "norm".into(),
                shape: vec![arch.n_past],
                kind: Kind::BatchNorm,
            },
            unused: vec![up_skip(0, c_last)],
        }
    }

    /// Every part the forward pass reads, in state-dict order.
    pub fn parts(&self) -> Vec<&Part> {
        let mut v = vec![&self.input];
        v.extend(self.down.iter().flatten());
        for u in &self.up {
            v.extend(u.skip.iter());
            v.push(&u.convt);
            v.push(&u.conv1);
        }
        v.push(&self.conv_skip);
        v.push(&self.output);
        let b = &self.branch3d;
        v.push(&b.input);
        v.extend(b.down.iter().flatten());
        v.extend(b.up.iter().flatten());
        v.push(&b.output);
        for s in 0..self.encoder.len() {
            for (e, d) in self.encoder[s].iter().zip(&self.decoder[s]) {
                v.push(e);
                v.push(d);
            }
            v.extend(self.attention[s].iter());
        }
        v.push(&self.norm);
        v
    }

    /// Every tensor the forward pass reads (without `num_batches_tracked`), in
    /// state-dict order.
    pub fn tensors(&self) -> Vec<TensorSpec> {
        self.parts().into_iter().flat_map(Part::tensors).collect()
    }
}
