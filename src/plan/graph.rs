//! A GPU-free description of one forward pass: symbolic tensors and the dispatches that
//! read and write them. The network builder produces it; [`super::Plan`] turns it into
//! buffers and bind groups. Being GPU-free, it also answers FLOP and memory questions
//! (`atppnet info`) without a device.

pub use super::tuning::Tuning;
pub use crate::gpu::Precision;

/// A symbolic tensor (elements of its [`TensorInfo::elem_bytes`]).
pub type TensorId = usize;

/// What a binding of a dispatch refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Res {
    /// An intermediate or pinned tensor.
    T(TensorId),
    /// The model's packed parameter buffer.
    Weights,
    /// A 64 KiB uniform window of the parameter buffer starting at this float offset.
    WeightsUniform(u32),
    /// A texture of [`Graph::textures`] (its whole array, one view for both its sampled
    /// and its storage bindings).
    Tex(TexId),
}

/// A texture of the graph (see [`Graph::texture`]).
pub type TexId = usize;

/// An rgba32float 2D array texture: `width x height`, `layers` layers (the Conv-LSTM
/// cell steps' packed inputs, `shaders/lstm_pack.wgsl`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TexInfo {
    /// Texels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Array layers.
    pub layers: u32,
}

impl TexInfo {
    /// Size in bytes (16 per texel).
    pub fn bytes(&self) -> u64 {
        self.width as u64 * self.height as u64 * self.layers as u64 * 16
    }
}

/// A tensor's size and the span of dispatches that use it.
#[derive(Clone, Debug)]
pub struct TensorInfo {
    /// Number of elements.
    pub len: usize,
    /// Bytes per element: the graph's [`Precision`] for activations, 4 for tensors made
    /// with [`Graph::pinned_f32`] (the heads' outputs are f32 at every precision).
    pub elem_bytes: usize,
    /// Index of the first dispatch using it.
    pub first: usize,
    /// Index of the last dispatch using it.
    pub last: usize,
    /// Pinned tensors (input and outputs) get their own buffer, never shared.
    pub pinned: bool,
    /// For diagnostics.
    pub name: String,
}

/// One compute dispatch.
#[derive(Clone, Debug)]
pub struct OpDesc {
    /// Shader file under `shaders/`.
    pub file: &'static str,
    /// Entry point.
    pub entry: &'static str,
    /// `(binding index, resource)` pairs; the uniform parameter block is added at
    /// binding `uniform_binding`.
    pub bindings: Vec<(u32, Res)>,
    /// Binding index of the uniform parameters.
    pub uniform_binding: u32,
    /// Uniform parameter bytes (a multiple of 16).
    pub params: Vec<u8>,
    /// Workgroup counts.
    pub groups: [u32; 3],
    /// Stage name (for per-stage timing).
    pub stage: String,
    /// Floating-point operations (2 per multiply-add), of the dense op whatever the form.
    pub flops: u64,
    /// Multiplications the form performs (`flops / 2` for the direct forms, 4/9 of that
    /// for Winograd F(2x2,3x3); see `KernelForm::mults`).
    pub mults: u64,
    /// WGSL `override` constants the pipeline is specialised with.
    pub constants: Vec<(&'static str, u64)>,
}

/// The whole forward pass.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    /// All tensors.
    pub tensors: Vec<TensorInfo>,
    /// All dispatches in execution order.
    pub ops: Vec<OpDesc>,
    /// All textures (one per distinct size: the ops that use one run one after another,
    /// each writing it before reading it).
    pub textures: Vec<TexInfo>,
    /// The stage new ops are tagged with.
    pub stage: String,
    /// Kernel choices for the adapter the graph is planned for.
    pub tuning: Tuning,
    /// Element type of the activation tensors (and the WGSL `st` of every kernel).
    pub precision: Precision,
    /// Byte budget of a frame group at full resolution (0: the default,
    /// `network::FRAME_GROUP_BYTES`).
    pub frame_group_bytes: usize,
}

/// A strided window into a tensor: frame `f` starts at `off + f * fs` (elements).
#[derive(Clone, Copy, Debug)]
pub struct Slice {
    /// The tensor.
    pub t: TensorId,
    /// Element offset of frame 0.
    pub off: u32,
    /// Element stride between frames.
    pub fs: u32,
}

impl Graph {
    /// Adds an activation tensor of `len` values (at the graph's precision).
    pub fn tensor(&mut self, len: usize, name: impl Into<String>) -> TensorId {
        self.tensors.push(TensorInfo {
            len: len.max(1),
            elem_bytes: self.precision.bytes(),
            first: usize::MAX,
            last: 0,
            pinned: false,
            name: name.into(),
        });
        self.tensors.len() - 1
    }

    /// Adds a pinned tensor (an input or output of the pass).
    pub fn pinned(&mut self, len: usize, name: impl Into<String>) -> TensorId {
        let id = self.tensor(len, name);
        self.tensors[id].pinned = true;
        id
    }

    /// Adds an unpinned tensor of f32 values whatever the precision (state that must
    /// keep f32 at f16: the Conv-LSTM cell states, the hoisted pre-gates).
    pub fn tensor_f32(&mut self, len: usize, name: impl Into<String>) -> TensorId {
        let id = self.tensor(len, name);
        self.tensors[id].elem_bytes = 4;
        id
    }

    /// Adds a pinned tensor of f32 values whatever the precision (the heads' outputs).
    pub fn pinned_f32(&mut self, len: usize, name: impl Into<String>) -> TensorId {
        let id = self.pinned(len, name);
        self.tensors[id].elem_bytes = 4;
        id
    }

    /// The texture of this size, made on first use and shared by every op that asks for
    /// the same size (each op writes it before it reads it, and dispatches run in
    /// order).
    pub fn texture(&mut self, tex: TexInfo) -> TexId {
        match self.textures.iter().position(|t| *t == tex) {
            Some(i) => i,
            None => {
                self.textures.push(tex);
                self.textures.len() - 1
            }
        }
    }

    /// Appends a dispatch and extends the lifetimes of the tensors it binds.
    pub fn push(&mut self, mut op: OpDesc) {
        let idx = self.ops.len();
        for (_, r) in &op.bindings {
            if let Res::T(t) = r {
                let info = &mut self.tensors[*t];
                info.first = info.first.min(idx);
                info.last = info.last.max(idx);
            }
        }
        op.stage = self.stage.clone();
        self.ops.push(op);
    }

    /// Total floating-point operations.
    pub fn flops(&self) -> u64 {
        self.ops.iter().map(|o| o.flops).sum()
    }

    /// Total multiplications of the forms chosen (see [`OpDesc::mults`]).
    pub fn mults(&self) -> u64 {
        self.ops.iter().map(|o| o.mults).sum()
    }
}

impl TensorInfo {
    /// Size in bytes.
    pub fn bytes(&self) -> usize {
        self.len * self.elem_bytes
    }
}

/// Bytes of the largest tensor a dispatch binds: what must fit the adapter's
/// `max_storage_buffer_binding_size` (each tensor is bound as its own range).
pub fn largest_tensor_bytes(g: &Graph) -> u64 {
    let layout = assign_buffers(g);
    g.tensors
        .iter()
        .zip(&layout.buffer)
        .filter(|(_, &a)| a != usize::MAX)
        .map(|(t, _)| t.bytes() as u64)
        .max()
        .unwrap_or(0)
}

/// Where every tensor lives: a buffer and a byte offset in it.
#[derive(Clone, Debug, Default)]
pub struct Layout {
    /// Each tensor's buffer index (`usize::MAX`: never used).
    pub buffer: Vec<usize>,
    /// Each tensor's byte offset in its buffer (a multiple of [`TENSOR_ALIGN`]).
    pub offset: Vec<u64>,
    /// Each buffer's size in bytes.
    pub sizes: Vec<usize>,
}

/// Offset alignment of a tensor in a shared arena: wgpu's default (and every
/// adapter's at most) `min_storage_buffer_offset_alignment`.
pub const TENSOR_ALIGN: usize = 256;

/// Bytes an arena buffer may hold: wgpu's default `max_buffer_size`, which every
/// adapter offers; a plan needing more gets more arenas.
pub const ARENA_BYTES: usize = 256 << 20;

/// Places every tensor: pinned tensors (inputs and outputs) in buffers of their own;
/// the others packed into shared arenas by lifetime, greedy by size (largest first,
/// each at the lowest offset where no tensor alive at the same time lies). Tensors
/// bind as their own ranges, so the kernels never see the packing. Packing by offset
/// rather than pooling whole buffers lets a small tensor use the gap beside a big one
/// (KITTI b1: 86.6 MiB peak live, pools 123.4 MiB, packed close to the peak).
pub fn assign_buffers(g: &Graph) -> Layout {
    let n = g.tensors.len();
    let mut l = Layout {
        buffer: vec![usize::MAX; n],
        offset: vec![0; n],
        sizes: Vec::new(),
    };
    for (t, info) in g.tensors.iter().enumerate().filter(|(_, i)| i.pinned) {
        l.sizes.push(info.bytes());
        l.buffer[t] = l.sizes.len() - 1;
    }
    let mut order: Vec<TensorId> = (0..n)
        .filter(|&t| !g.tensors[t].pinned && g.tensors[t].first != usize::MAX)
        .collect();
    order.sort_by_key(|&t| {
        (
            std::cmp::Reverse(g.tensors[t].bytes()),
            g.tensors[t].first,
            t,
        )
    });
    let first_arena = l.sizes.len();
    // Per arena: (offset, end, first, last) of the tensors placed in it.
    let mut placed: Vec<Vec<(usize, usize, usize, usize)>> = Vec::new();
    for t in order {
        let info = &g.tensors[t];
        let bytes = info.bytes().div_ceil(TENSOR_ALIGN) * TENSOR_ALIGN;
        let spot = placed
            .iter()
            .enumerate()
            .map(|(a, p)| (a, lowest_gap(p, bytes, info)))
            .find(|(_, o)| o + bytes <= ARENA_BYTES);
        let (a, off) = spot.unwrap_or_else(|| {
            placed.push(Vec::new());
            (placed.len() - 1, 0)
        });
        placed[a].push((off, off + bytes, info.first, info.last));
        l.buffer[t] = first_arena + a;
        l.offset[t] = off as u64;
    }
    for p in &placed {
        l.sizes.push(p.iter().map(|x| x.1).max().unwrap_or(0));
    }
    l
}

/// The lowest offset in an arena holding `placed` where `bytes` fit beside every
/// tensor whose lifetime overlaps `info`'s.
fn lowest_gap(placed: &[(usize, usize, usize, usize)], bytes: usize, info: &TensorInfo) -> usize {
    let mut busy: Vec<(usize, usize)> = placed
        .iter()
        .filter(|p| p.2 <= info.last && info.first <= p.3)
        .map(|p| (p.0, p.1))
        .collect();
    busy.sort_unstable();
    let mut at = 0;
    for (s, e) in busy {
        if s >= at + bytes {
            return at;
        }
        at = at.max(e);
    }
    at
}
