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

/// The roofline's multiply-add kernels compute what their FLOP count claims: each
/// invocation's stored sum equals the same recurrence run on the CPU for
/// `roofline::ITERS` iterations (shaders/roofline.wgsl's seeds, written out again
/// here). The map contracts (|m| < 1), so rounding stays ~2e-5 per lane; one missing
/// iteration moves the 32-lane sum by ~5e-3, beyond the 1e-3 allowed.
#[test]
fn roofline_kernels_do_the_work_they_count() {
    use atppnet::gpu::roofline;
    let ctx = Context::new().expect("a GPU adapter (install mesa-vulkan-drivers)");
    let expect = |i: u32| -> f32 {
        let u = (i & 1023) as f32 * (1.0 / 1024.0);
        let m = [0.999f32, 0.998, 0.997, 0.996].map(|v| v - u * 1e-3);
        let c = m.map(|v| 1.0 - v);
        let a = [u, u * 0.5, u * 0.25, u * 0.125];
        let lanes = |f: &dyn Fn(usize) -> f32| -> [f32; 4] { [f(0), f(1), f(2), f(3)] };
        let mut chains = [
            a,
            lanes(&|l| a[l] + c[l]),
            lanes(&|l| a[l] - c[l]),
            lanes(&|l| a[l] * m[l]),
            lanes(&|l| a[l] + m[l]),
            lanes(&|l| a[l] * c[l]),
            m,
            c,
        ];
        for _ in 0..roofline::ITERS {
            for ch in chains.iter_mut() {
                for l in 0..4 {
                    ch[l] = ch[l].mul_add(m[l], c[l]);
                }
            }
        }
        chains.iter().flatten().sum()
    };
    for entry in ["mad_fma", "mad_mul_add", "mad_single"] {
        let got = roofline::mad_values(&ctx, entry, 20).unwrap();
        assert_eq!(got.len(), 20 * 64);
        for (i, g) in got.iter().enumerate().step_by(97) {
            let want = expect(i as u32);
            assert!(
                (g - want).abs() <= 1e-3,
                "{entry} invocation {i}: {g} vs {want}"
            );
        }
    }
    let r = roofline::measure(&ctx).unwrap();
    eprintln!("{r:?}");
    for v in [
        r.fma_f32_gflops,
        r.mul_add_f32_gflops,
        r.fma_single_f32_gflops,
        r.load_scalar_gps,
        r.load_vec4_gps,
        r.load_uniform_gps,
        r.load_texel_gps,
        r.copy_gbps,
    ] {
        assert!(v.is_finite() && v > 0.0, "{r:?}");
    }
    assert_eq!(r.fma_f16_gflops.is_some(), ctx.has_f16(), "{r:?}");
}
