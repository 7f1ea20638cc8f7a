//! `atppnet bench --roofline`, and the per-kernel shares of it that `bench --kernels`
//! prints: the adapter's measured multiply-add rate and bandwidth (`gpu::roofline`).

use super::bench::BenchArgs;
use crate::error::Result;
use crate::gpu::roofline::{self, Roofline};
use crate::gpu::Precision;
use crate::plan::KernelTime;

/// Runs `bench --roofline`.
pub fn run(a: &BenchArgs) -> Result<()> {
    let ctx = a.gpu.context()?;
    let r = roofline::measure(&ctx)?;
    if a.json {
        let mut js = super::device_json::adapter_json(&ctx);
        if let (Some(o), Ok(serde_json::Value::Object(b))) =
            (js.as_object_mut(), serde_json::to_value(&r))
        {
            o.extend(b);
        }
        println!("{js}");
        return Ok(());
    }
    let info = ctx.info();
    println!(
        "adapter        {} ({:?}, {:?})",
        info.name, info.backend, info.device_type
    );
    let opt = |v: Option<f64>| v.map_or("no SHADER_F16".to_string(), |g| format!("{g:.1}"));
    println!(
        "multiply-add   GFLOP/s (2 per multiply-add, median of {} submissions of >= {} s)",
        roofline::RUNS,
        roofline::MIN_SUBMIT_S
    );
    println!("  f32 fma()    {:.1}", r.fma_f32_gflops);
    println!("  f32 a*b+c    {:.1}", r.mul_add_f32_gflops);
    println!("  f16 fma()    {}", opt(r.fma_f16_gflops));
    println!("  f16 a*b+c    {}", opt(r.mul_add_f16_gflops));
    println!(
        "  f32 single   {:.1} (one multiply-add per loop-carried write; the above chain four)",
        r.fma_single_f32_gflops
    );
    println!(
        "loads          G per second, per invocation: scalar {:.3}, vec4 {:.3}, vec4 at a uniform address {:.3}",
        r.load_scalar_gps, r.load_vec4_gps, r.load_uniform_gps
    );
    println!(
        "texel fetches  G per second, per invocation: rgba32float {:.3} (4 floats each)",
        r.load_texel_gps
    );
    println!(
        "bandwidth      {:.1} GB/s (storage copy, {:.0} MiB read + written per dispatch)",
        r.copy_gbps,
        r.copy_bytes as f64 / 1048576.0
    );
    Ok(())
}

/// A kernel's GFLOP/s and its share of the roofline's peak at `precision` (`None`
/// for kernels that do no floating-point work worth a rate).
fn rate(k: &KernelTime, roof: Option<&Roofline>, precision: Precision) -> (f64, Option<f64>) {
    let gflops = k.flops as f64 / 1e6 / k.ms.max(1e-9);
    let share = roof
        .map(|r| r.peak_gflops(precision))
        .filter(|p| *p > 0.0 && k.flops > 0)
        .map(|p| gflops / p);
    (gflops, share)
}

/// The `kernels` array of `bench --kernels --json`.
pub fn kernels_json(
    kernels: &[KernelTime],
    roof: Option<&Roofline>,
    precision: Precision,
) -> serde_json::Value {
    kernels
        .iter()
        .map(|k| {
            let (gflops, share) = rate(k, roof, precision);
            serde_json::json!({
                "stage": k.stage, "kernel": k.kernel, "dispatches": k.count,
                "ms": k.ms, "gflop": k.flops as f64 / 1e9, "gflops": gflops,
                "roofline_share": share,
            })
        })
        .collect()
}

/// The kernel table of `bench --kernels`.
pub fn print_kernels(kernels: &[KernelTime], roof: Option<&Roofline>, precision: Precision) {
    if kernels.is_empty() {
        return;
    }
    if let Some(r) = roof {
        println!(
            "roofline       {:.1} GFLOP/s at {} (best of fma() and a*b+c), {:.1} GB/s copy",
            r.peak_gflops(precision),
            precision.name(),
            r.copy_gbps
        );
    }
    println!("kernels (host timing, one submission per dispatch)");
    for k in kernels {
        let (gflops, share) = rate(k, roof, precision);
        let share = share.map_or(String::new(), |s| {
            format!(" {:>5.1}% of roofline", 100.0 * s)
        });
        println!(
            "  {:<10} {:<32} {:>5} x {:>9.1} ms {:>7.2} GFLOP/s{share}",
            k.stage, k.kernel, k.count, k.ms, gflops
        );
    }
}
