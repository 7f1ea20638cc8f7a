//! The adapter and its limits as JSON, for `bench --json` (and any report that must say
//! which device and limits a number came from).

pub(super) fn adapter_json(ctx: &crate::Context) -> serde_json::Value {
    let info = ctx.info();
    serde_json::json!({
        "adapter": info.name,
        "backend": format!("{:?}", info.backend),
        "device_type": format!("{:?}", info.device_type),
        "driver": info.driver_info,
        "shader_f16": ctx.has_f16(),
        "subgroups": [info.subgroup_min_size, info.subgroup_max_size],
        "cooperative_matrices": ctx.offered().map(|o| o
            .cooperative_matrices
            .iter()
            .map(|c| format!("{}x{}x{} {:?}->{:?}", c.m_size, c.n_size, c.k_size, c.ab_type, c.cr_type))
            .collect::<Vec<_>>()),
        "offers_cooperative_matrix": ctx.offered().map(|o| o
            .features
            .contains(wgpu::Features::EXPERIMENTAL_COOPERATIVE_MATRIX)),
    })
}

/// The device limits the run had (`--limits` and the numbers the GPU forms depend on).
pub(super) fn limits_json(
    requested: crate::gpu::LimitsChoice,
    ctx: &crate::Context,
) -> serde_json::Value {
    let l = ctx.limits();
    serde_json::json!({
        "requested": requested.name(),
        "max_compute_workgroup_storage_size": l.max_compute_workgroup_storage_size,
        "max_storage_buffers_per_shader_stage": l.max_storage_buffers_per_shader_stage,
        "max_compute_invocations_per_workgroup": l.max_compute_invocations_per_workgroup,
        "max_storage_buffer_binding_size": l.max_storage_buffer_binding_size,
    })
}
