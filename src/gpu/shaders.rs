//! The WGSL sources, embedded at compile time: kernel files by family and the shared
//! files they include.
//!
//! Each source is validated with naga before wgpu sees it (see [`validate`]), so a
//! shader error comes back as [`Error::Shader`] naming `shaders/<file>` and the line,
//! instead of a wgpu panic deep inside pipeline creation.

use crate::error::{Error, Result};

/// Element type of the activation tensors a kernel reads and writes (WGSL `st`, see
/// `shaders/precision.wgsl`). Weights stay f32 in storage; kernels that support f16
/// convert them where they stage them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Precision {
    /// 32-bit floats everywhere (every kernel form).
    #[default]
    F32,
    /// 16-bit float activations (`enable f16`; needs `wgpu::Features::SHADER_F16`),
    /// f32 accumulation: only the GPU forms and the plain reductions support it.
    F16,
}

impl Precision {
    /// Bytes of one activation element.
    pub fn bytes(self) -> usize {
        match self {
            Precision::F32 => 4,
            Precision::F16 => 2,
        }
    }

    /// `"f32"` or `"f16"` (for reports).
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F16 => "f16",
        }
    }

    /// The precision named `name` (`f32` or `f16`, as [`Precision::name`] writes it).
    pub fn parse(name: &str) -> crate::error::Result<Self> {
        [Precision::F32, Precision::F16]
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| {
                crate::error::Error::Input(format!(
                    "unknown precision `{name}` (expected f32 or f16)"
                ))
            })
    }
}

/// The include that declares the activation type `st`: its f32 text is the file itself,
/// its f16 text `PRECISION_F16` (which must come first in a kernel file: `enable`
/// precedes every declaration in WGSL).
pub const PRECISION: &str = "precision.wgsl";
const PRECISION_F16: &str = "precision_f16.wgsl";

/// `(file, include_str!(shaders/file))` for each file name.
macro_rules! registry {
    ($($f:literal),* $(,)?) => {
        &[$(($f, include_str!(concat!("../../shaders/", $f)))),*]
    };
}

/// `(file name under shaders/, WGSL source)` for every shader file: the kernel files,
/// then the files they include, then the metrics' Chamfer kernels and the roofline
/// micro-benchmark.
pub const ALL: &[(&str, &str)] = registry![
    "conv.wgsl",
    "conv_tiled.wgsl",
    "conv_sg.wgsl",
    "conv_gemm.wgsl",
    "conv_gemm_rows.wgsl",
    "convt.wgsl",
    "convt_sg.wgsl",
    "lstm.wgsl",
    "lstm_tiled.wgsl",
    "lstm_sg.wgsl",
    "lstm_pack.wgsl",
    "lstm_wino.wgsl",
    "lstm_gemm.wgsl",
    "attention.wgsl",
    "norm.wgsl",
    "window.wgsl",
    "heads.wgsl",
    "util.wgsl",
    "math.wgsl",
    "conv_params.wgsl",
    "convt_params.wgsl",
    "lstm_common.wgsl",
    "row_common.wgsl",
    "gemm_common.wgsl",
    "precision.wgsl",
    "precision_f16.wgsl",
    "chamfer_grid.wgsl",
    "chamfer_brute.wgsl",
    "roofline.wgsl",
];

/// A line `//! include <file>` in a shader is replaced by `shaders/<file>` (one level:
/// an included file includes nothing), so kernel families share their parameter
/// structs and bindings. The expansion keeps the included text between marker lines,
/// which [`locate`] uses to map an error back to the file and line it came from.
const INCLUDE: &str = "//! include ";
const OPEN: &str = "// <<< include ";
const CLOSE: &str = "// >>> include ";

/// The source of `shaders/<file>` with its includes expanded (see [`INCLUDE`]), at f32.
pub fn source(file: &str) -> Result<std::borrow::Cow<'static, str>> {
    source_with(file, Precision::F32)
}

/// A line that marks a file including [`PRECISION`] as f32-only: its kernels use `st`
/// through shared bindings (e.g. `conv_params.wgsl`) but do their math in f32 types,
/// so they have no f16 form (the CPU adapters' row and window kernels).
pub const F32_ONLY: &str = "//! f32 only";

/// Whether `shaders/<file>` declares its activations as `st` (includes [`PRECISION`])
/// and is not marked [`F32_ONLY`], so it can be compiled at [`Precision::F16`].
pub fn supports_f16(file: &str) -> bool {
    raw_source(file).is_ok_and(|t| {
        t.lines()
            .any(|l| l.strip_prefix(INCLUDE).map(str::trim) == Some(PRECISION))
            && !t.lines().any(|l| l.trim() == F32_ONLY)
    })
}

/// [`source`] at `precision`: the include of [`PRECISION`] becomes its f16 text at
/// [`Precision::F16`]; a file without that include cannot be compiled at f16.
pub fn source_with(file: &str, precision: Precision) -> Result<std::borrow::Cow<'static, str>> {
    if precision == Precision::F16 && !supports_f16(file) {
        return Err(Error::Shader {
            file: format!("shaders/{file}"),
            line: 0,
            column: 0,
            message: format!("has no f16 form (it does not include {PRECISION})"),
        });
    }
    let text = raw_source(file)?;
    if !text.lines().any(|l| l.starts_with(INCLUDE)) {
        return Ok(text);
    }
    let mut out = String::with_capacity(text.len() * 2);
    for line in text.lines() {
        let Some(name) = line.strip_prefix(INCLUDE) else {
            out.push_str(line);
            out.push('\n');
            continue;
        };
        let name = name.trim();
        let body = match (name, precision) {
            (PRECISION, Precision::F16) => raw_source(PRECISION_F16)?,
            _ => raw_source(name)?,
        };
        if body.lines().any(|l| l.starts_with(INCLUDE)) {
            return Err(Error::Shader {
                file: format!("shaders/{name}"),
                line: 0,
                column: 0,
                message: format!("included by {file}, and includes in turn (one level only)"),
            });
        }
        out.push_str(&format!("{OPEN}{name}\n"));
        for l in body.lines() {
            out.push_str(l);
            out.push('\n');
        }
        out.push_str(&format!("{CLOSE}{name}\n"));
    }
    Ok(std::borrow::Cow::Owned(out))
}

/// `(shaders/<file>, line)` that line `n` (1-based) of `file`'s expanded source came
/// from: a line of an included file, or of `file` itself.
pub fn locate(file: &str, src: &str, n: usize) -> (String, usize) {
    let own = format!("shaders/{file}");
    let mut outer = 0;
    let mut inner: Option<(&str, usize)> = None;
    for (i, line) in src.lines().enumerate() {
        let here = i + 1 == n;
        if let Some(name) = line.strip_prefix(OPEN) {
            // The marker stands where the include line was.
            outer += 1;
            inner = Some((name, 0));
        } else if line.starts_with(CLOSE) {
            inner = None;
        } else if let Some((name, k)) = inner.as_mut() {
            *k += 1;
            if here {
                return (format!("shaders/{name}"), *k);
            }
            continue;
        } else {
            outer += 1;
        }
        if here {
            return (own, outer);
        }
    }
    (own, n)
}

/// The text of `shaders/<file>` as written: the embedded one, or, when
/// `ATPPNET_SHADER_DIR` is set, `<dir>/<file>` read at run time, so a kernel can be
/// edited and re-benchmarked without rebuilding the crate (lavapipe benchmarks compete
/// with the compiler for the same cores). The file must exist in the registry either
/// way.
fn raw_source(file: &str) -> Result<std::borrow::Cow<'static, str>> {
    let embedded = ALL
        .iter()
        .find(|(name, _)| *name == file)
        .map(|(_, src)| *src)
        .ok_or_else(|| Error::Shader {
            file: file.to_string(),
            line: 0,
            column: 0,
            message: "no such shader in the registry".into(),
        })?;
    match std::env::var_os("ATPPNET_SHADER_DIR") {
        Some(dir) if !dir.is_empty() => {
            let path = std::path::Path::new(&dir).join(file);
            std::fs::read_to_string(&path)
                .map(std::borrow::Cow::Owned)
                .map_err(|e| Error::Shader {
                    file: path.display().to_string(),
                    line: 0,
                    column: 0,
                    message: format!("ATPPNET_SHADER_DIR is set but reading failed: {e}"),
                })
        }
        _ => Ok(std::borrow::Cow::Borrowed(embedded)),
    }
}

/// Parses and validates one WGSL source (as [`source`] returns it) with naga, mapping
/// errors to the file, line and column they come from (an included file's own).
pub fn validate(file: &str, src: &str) -> Result<naga::Module> {
    let path = format!("shaders/{file}");
    // Both naga error types give a location and a rendered message.
    let error = |loc: Option<naga::SourceLocation>, message: String| {
        let (f, line) = match loc {
            Some(l) => locate(file, src, l.line_number as usize),
            None => (path.clone(), 0),
        };
        Error::Shader {
            file: f,
            line,
            column: loc.map_or(0, |l| l.line_position as usize),
            message,
        }
    };
    let module = naga::front::wgsl::parse_str(src)
        .map_err(|e| error(e.location(src), e.emit_to_string_with_path(src, &path)))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .map_err(|e| error(e.location(src), e.emit_to_string_with_path(src, &path)))?;
    Ok(module)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shader_validates() {
        // Included files are fragments (they use what their includers declare); they
        // are validated as part of each file that includes them.
        let included: Vec<&str> = ALL
            .iter()
            .flat_map(|(_, src)| src.lines())
            .filter_map(|l| l.strip_prefix(INCLUDE))
            .map(str::trim)
            .collect();
        for (file, _) in ALL
            .iter()
            .filter(|(f, _)| !included.contains(f) && *f != PRECISION_F16)
        {
            let src = source(file).unwrap();
            if let Err(e) = validate(file, &src) {
                panic!("{e}");
            }
            if supports_f16(file) {
                let src = source_with(file, Precision::F16).unwrap();
                if let Err(e) = validate(file, &src) {
                    panic!("f16: {e}");
                }
            }
        }
    }

    #[test]
    fn f16_needs_the_precision_include() {
        assert!(source_with("chamfer_brute.wgsl", Precision::F16).is_err());
        assert!(source_with("chamfer_brute.wgsl", Precision::F32).is_ok());
    }

    #[test]
    fn lines_of_included_files_map_back() {
        let src = format!("a\n{OPEN}common.wgsl\nc1\nc2\n{CLOSE}common.wgsl\nb\n");
        assert_eq!(locate("k.wgsl", &src, 1), ("shaders/k.wgsl".into(), 1));
        assert_eq!(locate("k.wgsl", &src, 2), ("shaders/k.wgsl".into(), 2));
        assert_eq!(locate("k.wgsl", &src, 4), ("shaders/common.wgsl".into(), 2));
        assert_eq!(locate("k.wgsl", &src, 6), ("shaders/k.wgsl".into(), 3));
    }

    #[test]
    fn includes_expand() {
        let src = source("lstm_sg.wgsl").unwrap();
        assert!(src.contains("struct Lstm {"));
        assert!(!src.contains(INCLUDE));
    }

    #[test]
    fn errors_name_file_and_line() {
        let err = validate("broken.wgsl", "fn f() {\n  let x = ;\n}\n").unwrap_err();
        match err {
            Error::Shader { file, line, .. } => {
                assert_eq!(file, "shaders/broken.wgsl");
                assert_eq!(line, 2);
            }
            other => panic!("unexpected {other}"),
        }
    }
}
