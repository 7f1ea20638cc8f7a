//! Embedding the engine in an application that owns its wgpu device (e.g. the one its
//! renderer uses): create the device yourself, hand it to `Context::from_device`, and
//! the engine only adds buffers, pipelines and command buffers to it.
//!
//! `cargo run --release --example own_device [-- weights.safetensors]` (without an
//! argument it uses seeded random weights of a small ATPPNet, so it runs anywhere).

use atppnet::model::synth::{random_checkpoint, ArchSpec};
use atppnet::tensors::TensorFile;
use atppnet::{Context, Model, ModelOptions, SensorConfig, Session};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // 1. The application's own device.
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("my app"),
        required_limits: adapter.limits(),
        ..Default::default()
    }))?;
    let ctx = Context::from_device(device, queue, adapter.get_info());

    // 2. A model: a checkpoint from the command line, or a small random one.
    let model = match std::env::args().nth(1) {
        Some(path) => Model::load(path.as_ref())?,
        None => {
            let spec = ArchSpec {
                channels: vec![8, 16, 32, 64],
                skips: vec![16, 32],
                channels_3d: vec![64],
                temporal_kernels: vec![2],
                n_past: 5,
            };
            let mut sensor = SensorConfig::kitti();
            sensor.height = 16;
            sensor.width = 128;
            let bytes = random_checkpoint(&spec, &sensor, 1)?;
            Model::from_file(
                &TensorFile::from_bytes(&bytes, "random".as_ref())?,
                &ModelOptions::default(),
            )?
        }
    };

    // 3. A session per input shape; predict as often as needed.
    let s = model.sensor();
    let mut session = Session::new(&ctx, &model, 1, s.height, s.width)?;
    let past = vec![10.0f32; model.n_past() * s.height * s.width];
    let pred = session.predict(&past)?;
    let points = pred.mask_logits.iter().filter(|&&l| l >= 0.0).count();
    println!(
        "predicted on {}: rv {:?}, {} predicted points, plan {:.1} MiB",
        ctx.info().name,
        pred.shape(),
        points,
        session.gpu_bytes() as f64 / 1048576.0
    );
    Ok(())
}
