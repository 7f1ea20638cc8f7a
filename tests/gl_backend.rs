//! The same goldens on wgpu's GL backend (llvmpipe through EGL on CI), so the suite
//! proves both software paths, not only the preferred Vulkan one. No GL adapter fails.

mod common;

use atppnet::gpu::{Context, ContextOptions};
use atppnet::Session;

#[test]
fn kitti_16x128_on_gl() {
    let ctx = Context::with_options(&ContextOptions {
        adapter_name: None,
        backends: Some(wgpu::Backends::GL),
        ..ContextOptions::default()
    })
    .expect("a GL adapter (llvmpipe via EGL)");
    assert_eq!(ctx.info().backend, wgpu::Backend::Gl);
    let (model, io) = common::golden_case("kitti_16x128");
    let past = io.f32("past").unwrap();
    let s = &past.shape;
    let mut sess = Session::with_channels(&ctx, &model, s[0], s[2], s[3], s[4]).unwrap();
    let pred = sess.predict(&past.data).unwrap();
    let d = common::diff(&pred.rv, &io.f32("rv").unwrap().data);
    let dm = common::diff(&pred.mask_logits, &io.f32("mask_logits").unwrap().data);
    eprintln!("GL: rv {d:?} mask {dm:?}");
    // Same tolerances as tests/golden_net.rs.
    assert!(d.max_abs <= 0.05 && d.mean_abs <= 2e-3, "{d:?}");
    assert!(dm.max_abs <= 0.02, "{dm:?}");
}
