//! "Any GPU" means Metal, DX12 and GL too, not only the Vulkan adapter the suite runs on:
//! every kernel variant the planner can create (each WGSL file and entry point, at each
//! precision, specialised with the override values the plans set) must translate with
//! naga's Metal, HLSL and SPIR-V writers, and the f32 ones without subgroups (the GL
//! backend's, which has no subgroups) with the GLSL ES 3.1 writer. wgpu runs exactly these
//! writers when it creates a pipeline on those backends, so a failure here is a pipeline
//! that would fail on a Mac, on Windows or on GL, found on a Linux machine without them.
//!
//! Translation alone checks what naga can reject (types, address spaces, features the
//! language version lacks). Where Debian's `spirv-val` (spirv-tools) and
//! `glslangValidator` (glslang-tools) are on the PATH, their output is validated too;
//! `.ci/run` installs both and sets `ATPPNET_REQUIRE_SHADER_TOOLS=1`, so in CI a missing
//! validator fails rather than skips. No Metal or DXC compiler exists on Linux: the MSL and
//! HLSL texts are checked by naga's writers only.
//!
//! The variants come from the planner itself: graphs built (no GPU needed) for the demo
//! checkpoint at the demo, nuScenes and KITTI sizes, batch 1 and 4, under every tuning
//! (`gpu`, the one-pixel forms, `cpu-nosg`, `cpu` with subgroups, `cpu` with the Winograd
//! forms) and precision (f16
//! forces the GPU forms, as `Tuning::for_plan` does), whole and split as the streaming
//! predictor builds them; then the metrics' Chamfer kernels and the roofline's. A form in
//! `KernelForm::ALL` that no such graph dispatches is translated with its WGSL default
//! overrides, so nothing in the contract goes unchecked.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

use atppnet::gpu::shaders;
use atppnet::plan::kernels::KernelForm;
use atppnet::plan::network::{self, BuildOptions};
use atppnet::plan::tuning::Winograd;
use atppnet::{Model, ModelOptions, Precision, Tuning};
use naga::back::PipelineConstants;
use naga::ShaderStage;

/// One pipeline as wgpu would create it: file, entry point, precision name, override
/// values (sorted by name).
type Variant = (
    &'static str,
    &'static str,
    &'static str,
    Vec<(&'static str, u64)>,
);

fn tunings() -> Vec<(&'static str, Tuning)> {
    let cpu = Tuning::for_device_type(wgpu::DeviceType::Cpu);
    let cpu_sg = Tuning {
        subgroups: true,
        ..cpu
    };
    let cpu_winograd = Tuning {
        winograd: Winograd::F2,
        ..cpu_sg
    };
    vec![
        ("gpu", Tuning::gpu()),
        ("one-pixel", Tuning::one_pixel()),
        ("cpu-nosg", cpu),
        ("cpu", cpu_sg),
        ("cpu-winograd", cpu_winograd),
    ]
}

/// Every distinct pipeline the planner creates for the demo checkpoint.
fn plan_variants(model: &Model) -> BTreeSet<Variant> {
    let mut out = BTreeSet::new();
    let mut add = |g: &atppnet::plan::graph::Graph| {
        for op in &g.ops {
            let mut c = op.constants.clone();
            c.sort();
            out.insert((op.file, op.entry, g.precision.name(), c));
        }
    };
    let channels = model.arch().in_channels;
    for (h, w) in [(16, 512), (32, 1024), (64, 2048)] {
        for (_, t) in tunings() {
            for precision in [Precision::F32, Precision::F16] {
                // f16 plans run the GPU forms, as `Tuning::for_plan` forces.
                let gemm = t.gemm || precision == Precision::F16;
                let tuning = Tuning { gemm, ..t };
                for batch in [1, 4] {
                    let opts = BuildOptions {
                        tuning,
                        precision,
                        frame_group_bytes: network::FRAME_GROUP_BYTES,
                    };
                    add(&network::build_opts(model, batch, channels, h, w, &opts).0);
                    let tp = (tuning, precision);
                    add(&network::build_recurrent(model, batch, h, w, tp).0);
                }
                add(&network::build_encoder(model, 1, channels, h, w, (tuning, precision)).0);
            }
        }
    }
    out
}

fn variants() -> Vec<Variant> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // With the Winograd forms' weights, so `cpu-winograd` plans dispatch them.
    let opts = ModelOptions {
        winograd: true,
        ..ModelOptions::default()
    };
    let path = root.join("weights/atppnet_sim_16x512.safetensors");
    let model = Model::load_with(&path, &opts).unwrap();
    let mut out: Vec<Variant> = plan_variants(&model).into_iter().collect();
    for (f, e, ..) in &out {
        assert!(
            KernelForm::ALL
                .iter()
                .any(|k| k.desc().file == *f && k.desc().entry == *e),
            "{f}:{e} is dispatched but has no row in KernelForm::ALL"
        );
    }
    // Forms no plan above dispatches: their WGSL defaults, at every precision they have.
    for k in KernelForm::ALL {
        let (f, e) = (k.desc().file, k.desc().entry);
        for p in [Precision::F32, Precision::F16] {
            let planned = out.iter().any(|v| v.0 == f && v.1 == e && v.2 == p.name());
            if (p == Precision::F32 || shaders::supports_f16(f)) && !planned {
                eprintln!("in no plan here, checked with its WGSL defaults: {f}:{e} {p:?}");
                out.push((f, e, p.name(), Vec::new()));
            }
        }
    }
    for e in [
        "grid_count",
        "scan_reduce",
        "scan_blocks",
        "scan_apply",
        "grid_scatter",
        "grid_nearest",
    ] {
        out.push(("chamfer_grid.wgsl", e, "f32", Vec::new()));
    }
    out.push(("chamfer_brute.wgsl", "brute_nearest", "f32", Vec::new()));
    for p in ["f32", "f16"] {
        out.push(("roofline.wgsl", "mad_fma", p, Vec::new()));
        out.push(("roofline.wgsl", "mad_mul_add", p, Vec::new()));
        out.push(("roofline.wgsl", "mad_single", p, Vec::new()));
    }
    out.push(("roofline.wgsl", "stream_copy", "f32", Vec::new()));
    for e in ["load_scalar", "load_vec4", "load_uniform", "load_texel"] {
        out.push(("roofline.wgsl", e, "f32", Vec::new()));
    }
    out
}

/// The module wgpu would hand a backend writer: the expanded source at `precision`,
/// validated, with the overrides replaced by the plan's values.
fn specialise(v: &Variant) -> (naga::Module, naga::valid::ModuleInfo) {
    let (file, entry, precision, consts) = v;
    let src = shaders::source_with(file, Precision::parse(precision).unwrap()).unwrap();
    let module = shaders::validate(file, &src).unwrap_or_else(|e| panic!("{e}"));
    let info = validator().validate(&module).unwrap();
    let mut pc = PipelineConstants::default();
    for (k, val) in consts {
        pc.insert(k.to_string(), *val as f64);
    }
    let (m, i) = naga::back::pipeline_constants::process_overrides(
        &module,
        &info,
        Some((ShaderStage::Compute, entry)),
        &pc,
    )
    .unwrap_or_else(|e| panic!("{file}:{entry} overrides {consts:?}: {e}"));
    (m.into_owned(), i.into_owned())
}

fn validator() -> naga::valid::Validator {
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
}

/// Whether the module needs subgroup operations: it fails validation without them.
fn uses_subgroups(m: &naga::Module) -> bool {
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all() - naga::valid::Capabilities::SUBGROUP,
    )
    .validate(m)
    .is_err()
}

fn spirv(m: &naga::Module, i: &naga::valid::ModuleInfo, entry: &str) -> Result<Vec<u8>, String> {
    let opts = naga::back::spv::Options {
        // Vulkan 1.1's SPIR-V: subgroup operations and 16-bit storage are core there.
        lang_version: (1, 3),
        ..Default::default()
    };
    let po = naga::back::spv::PipelineOptions {
        shader_stage: ShaderStage::Compute,
        entry_point: entry.to_string(),
    };
    let words = naga::back::spv::write_vec(m, i, &opts, Some(&po)).map_err(|e| e.to_string())?;
    Ok(bytemuck::cast_slice(&words).to_vec())
}

fn msl(m: &naga::Module, i: &naga::valid::ModuleInfo, entry: &str) -> Result<String, String> {
    let opts = naga::back::msl::Options {
        // MSL 2.4 (macOS 12 / iOS 15): simdgroup functions and half are available.
        lang_version: (2, 4),
        ..Default::default()
    };
    let po = naga::back::msl::PipelineOptions {
        entry_point: Some((ShaderStage::Compute, entry.to_string())),
        ..Default::default()
    };
    naga::back::msl::write_string(m, i, &opts, &po)
        .map(|(s, _)| s)
        .map_err(|e| e.to_string())
}

fn hlsl(m: &naga::Module, i: &naga::valid::ModuleInfo, entry: &str) -> Result<String, String> {
    let opts = naga::back::hlsl::Options {
        // SM 6.2: wave intrinsics (6.0) and native 16-bit types (6.2), as wgpu's DX12
        // backend asks DXC for where the device has them.
        shader_model: naga::back::hlsl::ShaderModel::V6_2,
        ..Default::default()
    };
    let po = naga::back::hlsl::PipelineOptions {
        entry_point: Some((ShaderStage::Compute, entry.to_string())),
    };
    let mut s = String::new();
    naga::back::hlsl::Writer::new(&mut s, &opts, &po)
        .write(m, i, None)
        .map_err(|e| e.to_string())?;
    Ok(s)
}

fn glsl(m: &naga::Module, i: &naga::valid::ModuleInfo, entry: &str) -> Result<String, String> {
    let opts = naga::back::glsl::Options {
        version: naga::back::glsl::Version::Embedded {
            version: 310,
            is_webgl: false,
        },
        ..Default::default()
    };
    let po = naga::back::glsl::PipelineOptions {
        shader_stage: ShaderStage::Compute,
        entry_point: entry.to_string(),
        multiview: None,
    };
    let mut s = String::new();
    naga::back::glsl::Writer::new(&mut s, m, i, &opts, &po, Default::default())
        .and_then(|mut w| w.write().map(|_| ()))
        .map_err(|e| e.to_string())?;
    Ok(s)
}

/// An external validator: `Some(true)` when it accepted `text`, `Some(false)` (with
/// its output printed) when it did not, `None` when the tool is not installed.
fn external(tool: &str, args: &[&str], file: &Path, bytes: &[u8]) -> Option<bool> {
    std::fs::write(file, bytes).unwrap();
    let out = match Command::new(tool).args(args).arg(file).output() {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
        Err(e) => panic!("{tool}: {e}"),
    };
    if !out.status.success() {
        eprintln!(
            "{tool} rejected {}:\n{}{}",
            file.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Some(out.status.success())
}

/// `spirv-val` on a SPIR-V module, for the Vulkan 1.1 that wgpu's Vulkan backend asks for.
fn spirv_val(file: &Path, spv: &[u8]) -> Option<bool> {
    external("spirv-val", &["--target-env", "vulkan1.1"], file, spv)
}

/// `glslangValidator` on a GLSL text (the stage from the `.comp` file name).
fn glslang(file: &Path, text: &str) -> Option<bool> {
    external("glslangValidator", &[], file, text.as_bytes())
}

/// `ATPPNET_REQUIRE_SHADER_TOOLS=1` (set by `.ci/run`): a missing validator fails.
fn tools_required() -> bool {
    std::env::var("ATPPNET_REQUIRE_SHADER_TOOLS").is_ok_and(|v| v == "1")
}

/// A fresh scratch folder for the validators' input files.
fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("atppnet-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn every_kernel_variant_translates_for_every_backend() {
    let require = tools_required();
    let dir = scratch("shader-backends");
    let vs = variants();
    let mut failures = Vec::new();
    let mut tools: BTreeMap<&str, (usize, bool)> = BTreeMap::new();
    let mut glsl_count = 0;
    for (n, v) in vs.iter().enumerate() {
        let (file, entry, precision, consts) = v;
        let what = format!("{file}:{entry} {precision} {consts:?}");
        let (m, i) = specialise(v);
        let mut fail = |backend: &str, e: String| failures.push(format!("{what}: {backend}: {e}"));
        match spirv(&m, &i, entry) {
            Ok(bytes) => {
                let f = dir.join(format!("{n}.spv"));
                let ok = spirv_val(&f, &bytes);
                let e = tools.entry("spirv-val").or_insert((0, false));
                match ok {
                    Some(true) => e.0 += 1,
                    Some(false) => fail("spirv-val", format!("rejected {}", f.display())),
                    None => e.1 = true,
                }
            }
            Err(e) => fail("spv-out", e),
        }
        if let Err(e) = msl(&m, &i, entry) {
            fail("msl-out", e);
        }
        if let Err(e) = hlsl(&m, &i, entry) {
            fail("hlsl-out", e);
        }
        // The GL backend runs f32 plans without subgroups (no SHADER_F16, no SUBGROUP).
        if *precision == "f32" && !uses_subgroups(&m) {
            glsl_count += 1;
            match glsl(&m, &i, entry) {
                Ok(text) => {
                    let f = dir.join(format!("{n}.comp"));
                    let ok = glslang(&f, &text);
                    let e = tools.entry("glslangValidator").or_insert((0, false));
                    match ok {
                        Some(true) => e.0 += 1,
                        Some(false) => {
                            fail("glslangValidator", format!("rejected {}", f.display()))
                        }
                        None => e.1 = true,
                    }
                }
                Err(e) => fail("glsl-out (ES 3.1)", e),
            }
        }
    }
    eprintln!(
        "{} variants: spv, msl, hlsl each; {glsl_count} of them also GLSL ES 3.1",
        vs.len()
    );
    for (tool, (count, missing)) in &tools {
        if *missing {
            eprintln!("{tool} not installed: its check was skipped");
            assert!(
                !require,
                "ATPPNET_REQUIRE_SHADER_TOOLS=1 but {tool} is not on PATH"
            );
        } else {
            eprintln!("{tool} accepted {count}");
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_broken_translation_is_rejected() {
    // Each check above can fail. A validator that is called wrongly (a flag it ignores, a
    // stage it cannot infer from the file name) might accept everything, so the same
    // `external` calls are shown a module broken on purpose: spirv-val a SPIR-V module
    // whose id bound is 1 (every id out of range), glslangValidator a GLSL ES text that
    // uses an undeclared name. And naga's GLSL ES writer refuses the f16 forms (GLSL ES
    // 3.1 has no 16-bit floats), the reason the test sends only f32 variants to it.
    let require = tools_required();
    let dir = scratch("shader-broken");
    let vs = variants();
    let v = vs
        .iter()
        .find(|(f, _, p, _)| *f == "conv.wgsl" && *p == "f32")
        .expect("an f32 conv variant");
    let (m, i) = specialise(v);

    let mut spv = spirv(&m, &i, v.1).expect("SPIR-V");
    let f = dir.join("ok.spv");
    if let Some(ok) = spirv_val(&f, &spv) {
        assert!(ok, "spirv-val rejected the unbroken module");
        spv[12..16].copy_from_slice(&1u32.to_le_bytes());
        let f = dir.join("broken.spv");
        let ok = spirv_val(&f, &spv);
        assert_eq!(
            ok,
            Some(false),
            "spirv-val accepted a module with id bound 1"
        );
    } else {
        assert!(!require, "spirv-val is not on PATH");
    }

    let text = glsl(&m, &i, v.1).expect("GLSL ES");
    let f = dir.join("ok.comp");
    if let Some(ok) = glslang(&f, &text) {
        assert!(ok, "glslangValidator rejected the unbroken shader");
        let broken = format!("{text}\nvoid atppnet_broken() {{ undeclared_name = 1.0; }}\n");
        let f = dir.join("broken.comp");
        let ok = glslang(&f, &broken);
        assert_eq!(
            ok,
            Some(false),
            "glslangValidator accepted an undeclared name"
        );
    } else {
        assert!(!require, "glslangValidator is not on PATH");
    }

    let h = vs
        .iter()
        .find(|(_, _, p, _)| *p == "f16")
        .expect("an f16 variant");
    let (m, i) = specialise(h);
    assert!(
        glsl(&m, &i, h.1).is_err(),
        "{}:{} f16 translated to GLSL ES 3.1",
        h.0,
        h.1
    );
    std::fs::remove_dir_all(&dir).ok();
}
