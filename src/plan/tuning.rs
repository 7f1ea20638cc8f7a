//! The planner's kernel policy per adapter: which kernel forms suit the device
//! ([`Tuning`]); [`super::kernels::choose`] applies it op by op.

use crate::error::{Error, Result};
use crate::gpu::{Context, Precision};
use crate::model::Model;

/// A named kernel-form choice, as the command line's `--tuning` and the Python
/// package's `tuning=` take it: resolved to a [`Tuning`] against an adapter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TuningChoice {
    /// What the adapter gets by default ([`Tuning::for_context`]).
    #[default]
    Auto,
    /// The GPU forms ([`Tuning::gpu`]).
    Gpu,
    /// The CPU forms, with the subgroup row kernels where the device has subgroups.
    Cpu,
    /// The CPU forms without the subgroup row kernels.
    CpuNosg,
}

impl TuningChoice {
    /// Every choice, in the order the help text lists them.
    pub const ALL: [Self; 4] = [Self::Auto, Self::Gpu, Self::Cpu, Self::CpuNosg];

    /// The name as typed: `auto`, `gpu`, `cpu`, `cpu-nosg`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Gpu => "gpu",
            Self::Cpu => "cpu",
            Self::CpuNosg => "cpu-nosg",
        }
    }

    /// The choice named `name` (one of [`TuningChoice::name`]'s), else an error listing them.
    pub fn parse(name: &str) -> Result<Self> {
        parse_named(&Self::ALL, Self::name, name, "tuning")
    }

    /// Whether the choice depends on the adapter (so naming it needs one).
    pub fn needs_adapter(self) -> bool {
        matches!(self, Self::Auto | Self::Cpu)
    }

    /// The tuning of a choice that needs no adapter (`gpu`, `cpu-nosg`); the others
    /// give their adapter-free part (`auto`: the GPU tuning, `cpu`: no subgroups).
    pub fn resolve_offline(self) -> Tuning {
        match self {
            Self::Auto | Self::Gpu => Tuning::default(),
            Self::Cpu | Self::CpuNosg => Tuning::for_device_type(wgpu::DeviceType::Cpu),
        }
    }

    /// The tuning this choice means on `ctx`'s adapter.
    pub fn resolve(self, ctx: &Context) -> Tuning {
        match self {
            Self::Auto => Tuning::for_context(ctx),
            Self::Gpu => Tuning::default(),
            Self::Cpu => Tuning::for_device(wgpu::DeviceType::Cpu, ctx.features(), ctx.info()),
            Self::CpuNosg => Tuning::for_device_type(wgpu::DeviceType::Cpu),
        }
    }
}

/// Winograd minimal filtering for the 3x3 stride-1 convs (`--winograd`): which
/// transform the forms that have one use. Forms without a Winograd variant (the GPU
/// forms today, level 2's cells whose transformed block does not fit a window) run their
/// direct form whatever this says.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Winograd {
    /// What the adapter gets by default ([`Tuning::for_device`]).
    #[default]
    Auto,
    /// The direct forms only.
    Off,
    /// F(2x2,3x3): 16 multiplications per 2x2 output tile and channel pair, not 36.
    F2,
    /// F(4x4,3x3): 36 per 4x4 tile, not 144. No form has it yet: planning with it is an
    /// error that says so.
    F4,
}

impl Winograd {
    /// Every choice, in the order the help text lists them.
    pub const ALL: [Self; 4] = [Self::Auto, Self::Off, Self::F2, Self::F4];

    /// The name as typed: `auto`, `off`, `f2`, `f4`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Off => "off",
            Self::F2 => "f2",
            Self::F4 => "f4",
        }
    }

    /// The choice named `name` (one of [`Winograd::name`]'s), else an error listing them.
    pub fn parse(name: &str) -> Result<Self> {
        parse_named(&Self::ALL, Self::name, name, "winograd")
    }
}

/// The value of `all` that `name_of` names `name`, else an error naming `what` and
/// listing the names ("unknown tuning `x` (expected auto, gpu, cpu or cpu-nosg)").
fn parse_named<T: Copy>(
    all: &[T],
    name_of: fn(T) -> &'static str,
    name: &str,
    what: &str,
) -> Result<T> {
    if let Some(v) = all.iter().copied().find(|&v| name_of(v) == name) {
        return Ok(v);
    }
    let names: Vec<&str> = all.iter().map(|&v| name_of(v)).collect();
    let list = match names.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
        _ => names.join(""),
    };
    Err(Error::Input(format!(
        "unknown {what} `{name}` (expected {list})"
    )))
}

/// Adapter-dependent kernel choices the planner makes; they change speed, not results.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tuning {
    /// Pixels per invocation of the uniform-window Conv-LSTM kernel: 1 (`lstm_tiled`) or
    /// 4 (`lstm_tiled4`, each weight read feeds 4 pixels); other values mean 1.
    pub lstm_pixels: u32,
    /// Output pixels per invocation of the uniform-window direct and transposed convs:
    /// 1 (`conv_tiled`, plain `convt`) or 4 (`conv_tiled4`, `convt_tiled4`); other
    /// values mean 1.
    pub conv_pixels: u32,
    /// The device runs subgroup operations with at least 8 lanes: with 4-pixel LSTMs,
    /// rows whose width is a multiple of 4 use `lstm_sg_w*`, which spread the weight
    /// loads over the subgroup (shaders/lstm_sg.wgsl, shaders/conv_sg.wgsl).
    pub subgroups: bool,
    /// The GPU forms: implicit-GEMM tiles staged in workgroup memory, weights from
    /// storage, one dispatch per op and time step (`shaders/*_gemm.wgsl`). When set, the
    /// pixel and subgroup fields are not used for the ops that have a GEMM form.
    pub gemm: bool,
    /// The Winograd forms to use where an op has one ([`Winograd`]; `Auto` as resolved
    /// by [`Tuning::winograd_form`]).
    pub winograd: Winograd,
}

impl Default for Tuning {
    /// The GPU forms (implicit GEMM, one dispatch per op), for hardware GPUs.
    fn default() -> Self {
        Self::gpu()
    }
}

impl Tuning {
    /// The GPU forms ([`Tuning::gemm`]).
    pub fn gpu() -> Self {
        Self {
            lstm_pixels: 1,
            conv_pixels: 1,
            subgroups: false,
            gemm: true,
            winograd: Winograd::Auto,
        }
    }

    /// The one-pixel uniform-window forms (`conv_tiled`, `lstm_tiled`: one dispatch per
    /// weight window of at most 16 output / 4 hidden channels), the GPU path before the
    /// GEMM forms; kept as the small-workgroup fallback and for A/B benchmarks.
    pub fn one_pixel() -> Self {
        Self {
            gemm: false,
            ..Self::gpu()
        }
    }

    /// Pixels per Conv-LSTM invocation the planner uses: 4 or 1.
    pub fn lstm_px(&self) -> usize {
        if self.lstm_pixels == 4 {
            4
        } else {
            1
        }
    }

    /// Pixels per direct / transposed conv invocation the planner uses: 4 or 1.
    pub fn conv_px(&self) -> usize {
        if self.conv_pixels == 4 {
            4
        } else {
            1
        }
    }

    /// The Winograd transform the forms that have one use: `winograd` itself, `Auto`
    /// resolved per adapter: off everywhere today. The one Winograd form,
    /// `lstm_wino2` (subgroup CPU adapters), ran nuScenes level 0 in 1852 ms against
    /// `lstm_sg_w4`'s 752 ms on lavapipe (`bench --kernels --winograd f2|off`): lavapipe
    /// pays about 19 cycles per invocation and loaded value (`bench --roofline`), and a
    /// 2x2 tile holds 16 transform-domain accumulators per channel where the direct form
    /// holds 4 per pixel, so an invocation covers 2 hidden channels instead of 16 and
    /// loads each input 8 times as often (ARCHITECTURE.md "Winograd on lavapipe").
    pub fn winograd_form(&self) -> Winograd {
        match self.winograd {
            Winograd::Auto => Winograd::Off,
            w => w,
        }
    }

    /// The choices for an adapter of this type. CPU adapters (lavapipe, llvmpipe) get
    /// the CPU forms, 4 pixels per invocation: there a uniform read costs an 8-lane
    /// gather, and sharing it across 4 pixels ran the KITTI cells 1.25-2.1x faster
    /// (`benches/kernels.rs`), and the GEMM forms' 256-invocation tiles and barriers ran
    /// KITTI 10x slower than the CPU forms on lavapipe. Every other device type gets the
    /// GPU forms ([`Tuning::gpu`]; unmeasured on hardware: no GPU was lent).
    pub fn for_device_type(t: wgpu::DeviceType) -> Self {
        match t {
            wgpu::DeviceType::Cpu => Self {
                lstm_pixels: 4,
                conv_pixels: 4,
                subgroups: false,
                gemm: false,
                winograd: Winograd::Auto,
            },
            _ => Self::default(),
        }
    }

    /// [`Tuning::for_device_type`] plus what this device can do: `subgroups` where the
    /// device has [`wgpu::Features::SUBGROUP`] with subgroups of at least 8 lanes (on
    /// CPU adapters only, as only the 4-pixel kernels use them).
    pub fn for_device(
        t: wgpu::DeviceType,
        features: wgpu::Features,
        info: &wgpu::AdapterInfo,
    ) -> Self {
        let mut s = Self::for_device_type(t);
        s.subgroups = s.lstm_px() == 4
            && features.contains(wgpu::Features::SUBGROUP)
            && info.subgroup_min_size >= 8;
        s
    }

    /// The choices for `ctx`'s device ([`Tuning::for_device`] of its adapter type,
    /// enabled features and subgroup size). The planner owns this policy; the GPU
    /// runtime only reports what the device is and can do.
    pub fn for_context(ctx: &Context) -> Self {
        Self::for_device(ctx.info().device_type, ctx.features(), ctx.info())
    }

    /// The tuning a plan at `precision` runs on `ctx`: `tuning` (default:
    /// [`Tuning::for_context`]) with the GPU forms forced at f16, as the CPU forms are
    /// f32 only. f16 needs `SHADER_F16`: its absence is an error naming the device.
    pub fn for_plan(ctx: &Context, tuning: Option<Tuning>, precision: Precision) -> Result<Self> {
        let mut t = tuning.unwrap_or_else(|| Self::for_context(ctx));
        if precision == Precision::F16 {
            if !ctx.has_f16() {
                return Err(Error::Input(format!(
                    "precision f16 needs SHADER_F16, which the device `{}` lacks",
                    ctx.info().name
                )));
            }
            t.gemm = true;
        }
        t.check_winograd()?;
        Ok(t)
    }

    /// A plan that forces the Winograd forms needs their weights: a model loaded without
    /// them ([`crate::ModelOptions::winograd`]) is an error that says so, not a silent
    /// fallback to the direct forms (`Session` and `StreamPredictor` both check).
    pub fn check_winograd_weights(&self, model: &Model) -> Result<()> {
        let params = model.params();
        let mut cells = params.encoder.iter().chain(&params.decoder).flatten();
        if self.winograd_form() == Winograd::F2 && !cells.any(|c| c.wino.is_some()) {
            return Err(Error::Input(
                "winograd f2 needs the Winograd weights: load the model with \
                 ModelOptions { winograd: true } (the CLI and Python do when asked for f2)"
                    .into(),
            ));
        }
        Ok(())
    }

    /// An error for a Winograd choice no form implements (`f4`: F(4x4,3x3) has no
    /// kernel form yet).
    pub fn check_winograd(&self) -> Result<()> {
        if self.winograd == Winograd::F4 {
            return Err(Error::Input(
                "winograd f4 (F(4x4,3x3)) has no kernel form yet; use auto, off or f2".into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{TuningChoice, Winograd};

    #[test]
    fn choices_parse_their_names_and_list_them_when_unknown() {
        for c in TuningChoice::ALL {
            assert_eq!(TuningChoice::parse(c.name()).unwrap(), c);
        }
        for w in Winograd::ALL {
            assert_eq!(Winograd::parse(w.name()).unwrap(), w);
        }
        let e = TuningChoice::parse("fast").unwrap_err().to_string();
        assert!(
            e.contains("unknown tuning `fast` (expected auto, gpu, cpu or cpu-nosg)"),
            "{e}"
        );
        let e = Winograd::parse("f3").unwrap_err().to_string();
        assert!(
            e.contains("unknown winograd `f3` (expected auto, off, f2 or f4)"),
            "{e}"
        );
    }
}
