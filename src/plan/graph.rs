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
    /// Floating-point operations (2 per multiply-add).
    pub flops: u64,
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
    /// The stage new ops are tagged with.
    pub stage: String,
    /// Kernel choices for the adapter the graph is planned for.
    pub tuning: Tuning,
    /// Element type of the activation tensors (and the WGSL `st` of every kernel).
    pub precision: Precision,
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

    /// Adds a pinned tensor of f32 values whatever the precision (the heads' outputs).
    pub fn pinned_f32(&mut self, len: usize, name: impl Into<String>) -> TensorId {
        let id = self.pinned(len, name);
        self.tensors[id].elem_bytes = 4;
        id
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
}

impl TensorInfo {
    /// Size in bytes.
    pub fn bytes(&self) -> usize {
        self.len * self.elem_bytes
    }
}

/// Bytes of the largest tensor a dispatch binds: what must fit the adapter's
/// `max_storage_buffer_binding_size` (each tensor's arena buffer is bound whole, and an
/// arena is as large as its largest tensor).
pub fn largest_tensor_bytes(g: &Graph) -> u64 {
    let (assign, _) = assign_buffers(g);
    g.tensors
        .iter()
        .zip(&assign)
        .filter(|(_, &a)| a != usize::MAX)
        .map(|(t, _)| t.bytes() as u64)
        .max()
        .unwrap_or(0)
}

/// Assigns every unpinned tensor to a physical buffer so that tensors whose lifetimes
/// do not overlap share memory (greedy in order of first use: the smallest free buffer
/// that fits, else the largest free one grown to fit, else a new one). Returns each
/// tensor's buffer index and each buffer's size in bytes.
pub fn assign_buffers(g: &Graph) -> (Vec<usize>, Vec<usize>) {
    let mut order: Vec<TensorId> = (0..g.tensors.len()).collect();
    order.sort_by_key(|&t| (g.tensors[t].first, t));
    let mut sizes: Vec<usize> = Vec::new();
    let mut busy_until: Vec<usize> = Vec::new();
    let mut shared: Vec<bool> = Vec::new();
    let mut assign = vec![usize::MAX; g.tensors.len()];
    for t in order {
        let info = &g.tensors[t];
        if info.first == usize::MAX && !info.pinned {
            continue; // never used
        }
        let bytes = info.bytes();
        if info.pinned {
            sizes.push(bytes);
            busy_until.push(usize::MAX);
            shared.push(false);
            assign[t] = sizes.len() - 1;
            continue;
        }
        let free: Vec<usize> = (0..sizes.len())
            .filter(|&b| shared[b] && busy_until[b] < info.first)
            .collect();
        let fit = free
            .iter()
            .copied()
            .filter(|&b| sizes[b] >= bytes)
            .min_by_key(|&b| sizes[b]);
        let chosen = fit.or_else(|| free.iter().copied().max_by_key(|&b| sizes[b]));
        let b = match chosen {
            Some(b) => {
                sizes[b] = sizes[b].max(bytes);
                b
            }
            None => {
                sizes.push(bytes);
                busy_until.push(0);
                shared.push(true);
                sizes.len() - 1
            }
        };
        busy_until[b] = info.last;
        assign[t] = b;
    }
    (assign, sizes)
}
