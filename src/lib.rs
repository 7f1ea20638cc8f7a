//! ATPPNet inference on wgpu.
