//! Prints the chosen adapter and the limits the planner cares about.

fn main() -> Result<(), atppnet::Error> {
    let ctx = atppnet::Context::new()?;
    let l = ctx.limits();
    println!("{:?}", ctx.info());
    println!(
        "max_storage_buffer_binding_size {}",
        l.max_storage_buffer_binding_size
    );
    println!(
        "max_uniform_buffer_binding_size {}",
        l.max_uniform_buffer_binding_size
    );
    println!("max_buffer_size {}", l.max_buffer_size);
    println!(
        "max_compute_workgroup_storage_size {}",
        l.max_compute_workgroup_storage_size
    );
    println!(
        "max_storage_buffers_per_shader_stage {}",
        l.max_storage_buffers_per_shader_stage
    );
    println!(
        "max_compute_invocations_per_workgroup {}",
        l.max_compute_invocations_per_workgroup
    );
    println!("timestamps {}", ctx.has_timestamps());
    Ok(())
}
