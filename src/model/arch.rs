//! The network's architecture, read off the checkpoint's tensor shapes.

use crate::error::{Error, Result};
use crate::tensors::TensorFile;

/// One 3D down block of the 3D branch (`CNN3D_block.DownLayers.k`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Block3d {
    /// Channels in.
    pub cin: usize,
    /// Channels out.
    pub cout: usize,
    /// Temporal kernel size `t` (T shrinks by `t - 1`).
    pub t: usize,
}

/// Everything architectural, inferred from shapes (never from the YAML, which can lie).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Architecture {
    /// Input channels of `input_layer` (1 for the shipped models: range only).
    pub in_channels: usize,
    /// `MODEL.CHANNELS`: `channels[0]` after the input layer, then one per down block.
    pub channels: Vec<usize>,
    /// Indices `i` of down blocks whose output is a level (skip levels, then the last).
    pub levels: Vec<usize>,
    /// Past frames `M` (from `norm.weight`).
    pub n_past: usize,
    /// Future frames `N` (equal to `M`: the 3D branch joins M frames with N decoder frames).
    pub n_future: usize,
    /// Width of the 3D branch's 1x1x1 input conv (`3D_CHANNELS[0]`).
    pub d3_first: usize,
    /// Optional 3D down blocks (more `3D_CHANNELS` entries).
    pub blocks3d: Vec<Block3d>,
    /// Layers of every Conv-LSTM stack (encoder and decoder, every level; the reference
    /// has [`LSTM_LAYERS`]).
    pub lstm_layers: usize,
}

/// Conv-LSTM layers of the reference's stacks (ATPPNET_SPEC.md: "Conv-LSTMs have 3
/// layers"; no config key sets it). Checkpoints are read for whatever count they hold.
pub const LSTM_LAYERS: usize = 3;

impl Architecture {
    /// Number of 2D down blocks.
    pub fn n_down(&self) -> usize {
        self.channels.len() - 1
    }

    /// Channel count of level `s`.
    pub fn level_channels(&self, s: usize) -> usize {
        self.channels[self.levels[s] + 1]
    }

    /// Channel count of every level, in level order (`atppnet info`'s `levels`).
    pub fn level_channel_list(&self) -> Vec<usize> {
        (0..self.levels.len())
            .map(|s| self.level_channels(s))
            .collect()
    }

    /// The 3D branch's widths: its 1x1x1 input conv, then each 3D down block's output
    /// (`MODEL.3D_CHANNELS`).
    pub fn channels_3d(&self) -> Vec<usize> {
        std::iter::once(self.d3_first)
            .chain(self.blocks3d.iter().map(|b| b.cout))
            .collect()
    }

    /// Whether down block `i`'s output channel count is a skip level (and so up block
    /// `i` has a `conv_skip`).
    pub fn is_skip(&self, i: usize) -> bool {
        i + 1 < self.channels.len() - 1 && self.levels.contains(&i)
    }

    /// `(H, W)` divisors a range image must satisfy.
    pub fn size_divisors(&self) -> (usize, usize) {
        let k = self.n_down() + self.blocks3d.len();
        (1 << k, 1 << (2 * k))
    }

    /// Layers of the Conv-LSTM stacks: the `encoder.0.cell_list.k` present (at least 1).
    fn infer_lstm_layers(f: &TensorFile) -> Result<usize> {
        let name = |k: usize| format!("encoder.0.cell_list.{k}.conv.weight");
        let n = (0..).take_while(|&k| f.contains(&name(k))).count();
        if n == 0 {
            return Err(Error::tensor(
                name(0),
                format!("missing from {}", f.path().display()),
            ));
        }
        Ok(n)
    }

    /// Reads the architecture from the tensor shapes of a checkpoint.
    pub fn infer(f: &TensorFile) -> Result<Self> {
        let inp = shape(f, "input_layer.conv.weight")?;
        if inp.len() != 4 || inp[2] != 1 || inp[3] != 1 || inp[0] == 0 || inp[1] == 0 {
            return Err(Error::tensor(
                "input_layer.conv.weight",
                format!("has shape {inp:?}, expected [C0, C_in, 1, 1]"),
            ));
        }
        let channels = down_channels(f, inp[0])?;
        let n_down = channels.len() - 1;
        let norm = shape(f, "norm.weight")?;
        if norm.len() != 1 || norm[0] == 0 {
            return Err(Error::tensor(
                "norm.weight",
                format!("has shape {norm:?}, expected [M]"),
            ));
        }
        let c_last = channels[n_down];
        let d3 = shape(f, "CNN3D_block.input_layer.conv.weight")?;
        if d3.len() != 5 || d3[1] != c_last || d3[2..] != [1, 1, 1] {
            return Err(Error::tensor(
                "CNN3D_block.input_layer.conv.weight",
                format!("has shape {d3:?}, expected [D, {c_last}, 1, 1, 1]"),
            ));
        }
        let mut arch = Self {
            in_channels: inp[1],
            levels: skip_levels(f, n_down),
            channels,
            n_past: norm[0],
            n_future: norm[0],
            d3_first: d3[0],
            blocks3d: blocks_3d(f, d3[0])?,
            lstm_layers: 0,
        };
        arch.cross_check(f)?;
        arch.lstm_layers = Self::infer_lstm_layers(f)?;
        Ok(arch)
    }

    /// A few dependent shapes and constraints, so a mixed-up file fails here, by name.
    fn cross_check(&self, f: &TensorFile) -> Result<()> {
        let expect = |name: &str, want: &[usize]| -> Result<()> {
            let got = shape(f, name)?;
            if got == want {
                return Ok(());
            }
            Err(Error::tensor(
                name,
                format!("has shape {got:?}, expected {want:?} for this architecture"),
            ))
        };
        let c_last = self.channels[self.n_down()];
        expect("output_layer.conv.weight", &[2, self.channels[0], 1, 1])?;
        expect("conv_skip.conv.weight", &[c_last, 2 * c_last, 3, 3])?;
        for s in 0..self.levels.len() {
            let c = self.level_channels(s);
            if c % 8 != 0 && (2 * c) % 8 != 0 {
                return Err(Error::tensor(
                    format!("attention.{s}.gate_s.gate_s_conv_reduce0.weight"),
                    format!("level {s} has {c} channels; 2C/8 must be an integer"),
                ));
            }
        }
        let t_total: usize = self.blocks3d.iter().map(|b| b.t - 1).sum();
        if t_total >= self.n_past {
            return Err(Error::Shape(format!(
                "3D branch temporal kernels shrink {} frames to nothing",
                self.n_past
            )));
        }
        Ok(())
    }
}

fn shape(f: &TensorFile, name: &str) -> Result<Vec<usize>> {
    f.shape(name)
        .map(<[usize]>::to_vec)
        .ok_or_else(|| Error::tensor(name, format!("missing from {}", f.path().display())))
}

/// `CHANNELS`: `c0`, then each `DownLayers.i`'s output channels (at least one block).
fn down_channels(f: &TensorFile, c0: usize) -> Result<Vec<usize>> {
    let mut channels = vec![c0];
    let name = |i: usize| format!("DownLayers.{i}.conv1.conv.weight");
    while f.contains(&name(channels.len() - 1)) {
        let n = name(channels.len() - 1);
        let s = shape(f, &n)?;
        let c = *channels.last().unwrap_or(&0);
        if s.len() != 4 || s[1] != c || s[2] != 2 || s[3] != 4 {
            return Err(Error::tensor(
                &n,
                format!("has shape {s:?}, expected [C_out, {c}, 2, 4]"),
            ));
        }
        channels.push(s[0]);
    }
    if channels.len() < 2 {
        return Err(Error::tensor(
            name(0),
            format!("missing from {}: no down blocks", f.path().display()),
        ));
    }
    Ok(channels)
}

/// Levels: down blocks whose up block (j = n_down-1-i mirrors i) has a conv_skip, then
/// the last down block.
fn skip_levels(f: &TensorFile, n_down: usize) -> Vec<usize> {
    let mut levels: Vec<usize> = (0..n_down - 1)
        .filter(|i| {
            f.contains(&format!(
                "UpLayers.{}.conv_skip.conv.weight",
                n_down - 1 - i
            ))
        })
        .collect();
    levels.push(n_down - 1);
    levels
}

/// The 3D branch's optional down blocks, from a `d0`-channel input conv.
fn blocks_3d(f: &TensorFile, d0: usize) -> Result<Vec<Block3d>> {
    let mut blocks = Vec::new();
    let mut d = d0;
    let name = |k: usize| format!("CNN3D_block.DownLayers.{k}.conv1.conv.weight");
    while f.contains(&name(blocks.len())) {
        let n = name(blocks.len());
        let s = shape(f, &n)?;
        if s.len() != 5 || s[1] != d || s[3] != 2 || s[4] != 4 || s[2] == 0 {
            return Err(Error::tensor(
                &n,
                format!("has shape {s:?}, expected [D_out, {d}, t, 2, 4]"),
            ));
        }
        blocks.push(Block3d {
            cin: d,
            cout: s[0],
            t: s[2],
        });
        d = s[0];
    }
    Ok(blocks)
}
