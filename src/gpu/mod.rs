//! The GPU runtime: device context, shader registry and pipeline cache, buffer helpers.
//!
//! Everything above this module (the network plan, the Chamfer kernels) talks to wgpu
//! through [`Context`], so a caller can hand in their own `wgpu::Device` and the engine
//! shares it.

mod buffers;
mod context;
mod readback;
pub mod roofline;
pub mod shaders;

pub use buffers::{dispatch_once, storage_buffer, uniform_buffer};
pub use context::{
    backends_from_env, list_adapters, parse_backends, Context, ContextOptions, LimitsChoice,
    Offered,
};
pub(crate) use readback::map_and_copy_async;
pub use readback::{read_f32, read_u32};
pub use shaders::Precision;
