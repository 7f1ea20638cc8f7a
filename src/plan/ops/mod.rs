//! One builder per GPU op, by family: each picks its kernel form
//! ([`super::kernels::choose`]), fills the form's uniform struct (a mirror of the WGSL
//! struct, see [`super::kernels::Uniform`]), names its bindings and sizes the grid.

pub mod attention;
pub mod conv;
pub mod convt;
pub mod heads;
pub mod lstm;
pub mod norm;

use super::graph::Slice;

pub use super::kernels::{sg_windows, SEQ_HW, SG8_MIN_PIXELS, SMALL_PIXELS};
pub use attention::{att_chan_gate, att_combine, window_init, AttDims};
pub use conv::{conv, ConvGeom, GemmTile};
pub use convt::convt;
pub use heads::heads;
pub use lstm::{gemm_tile, lstm, lstm_hoisted, lstm_input, LstmIo};
pub use norm::{instance_norm, plane_mean};

/// Activation fused after a conv (`activate` in shaders/math.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Act {
    /// None.
    None = 0,
    /// LeakyReLU(0.01).
    Leaky = 1,
    /// ReLU.
    Relu = 2,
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

/// Workgroups for `n` workgroups' worth of work on one axis: x up to 65535, the rest on y.
fn split_groups(n: usize, z: usize) -> [u32; 3] {
    [n.min(65535) as u32, n.div_ceil(65535) as u32, z as u32]
}

/// Whether sources at these offsets and frame strides (and plane or row sizes) can be
/// read as vec4s: every one a multiple of 4 (`lstm_pack4`, `conv_down_sg4`).
fn vec4_aligned(offsets: &[u32]) -> bool {
    offsets.iter().all(|o| o % 4 == 0)
}

/// The binding name of a source's vec4 view (`src_a` -> `src_a4`, `src_b`, `src_h`): the
/// same tensor, declared `array<vec4<f32>>` at bindings 16-18 by the kernels that read
/// it so (`lstm_pack.wgsl`, `conv_sg.wgsl`).
fn vec4_name(n: &'static str) -> &'static str {
    match n {
        "src_a" => "src_a4",
        "src_b" => "src_b4",
        "src_h" => "src_h4",
        other => other,
    }
}
