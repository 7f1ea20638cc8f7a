//! The GPU runtime works on this machine's adapter: a fill kernel round-trips.

use atppnet::gpu::{read_f32, Context};
use wgpu::util::DeviceExt;

#[test]
fn fill_kernel_round_trips() {
    let ctx = Context::new().expect("a GPU adapter (install mesa-vulkan-drivers)");
    eprintln!("adapter: {:?}", ctx.info());
    let n = 1000u32;
    let buf = ctx.device().create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: n as u64 * 4,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let params: [u32; 4] = [n, 2.5f32.to_bits(), 0, 0];
    let ubuf = ctx
        .device()
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: bytemuck::cast_slice(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
    let p = ctx.pipeline("util.wgsl", "fill", &[]).unwrap();
    let bg = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &p.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: buf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: ubuf.as_entire_binding(),
            },
        ],
    });
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&p);
        pass.set_bind_group(0, &bg, &[]);
        pass.dispatch_workgroups(n.div_ceil(256), 1, 1);
    }
    ctx.queue().submit(Some(enc.finish()));
    let out = read_f32(&ctx, &buf, 0, n as usize).unwrap();
    assert!(out.iter().all(|&v| v == 2.5));
}
