//! The WGSL sources, embedded at compile time, one file per kernel family.
//!
//! Each source is validated with naga before wgpu sees it (see [`validate`]), so a
//! shader error comes back as [`Error::Shader`] naming `shaders/<file>` and the line,
//! instead of a wgpu panic deep inside pipeline creation.

use crate::error::{Error, Result};

/// `(file name under shaders/, WGSL source)` for every kernel family.
pub const ALL: &[(&str, &str)] = &[
    ("util.wgsl", include_str!("../../shaders/util.wgsl")),
    ("conv.wgsl", include_str!("../../shaders/conv.wgsl")),
    (
        "conv_tiled.wgsl",
        include_str!("../../shaders/conv_tiled.wgsl"),
    ),
    ("convt.wgsl", include_str!("../../shaders/convt.wgsl")),
    ("lstm.wgsl", include_str!("../../shaders/lstm.wgsl")),
    (
        "lstm_tiled.wgsl",
        include_str!("../../shaders/lstm_tiled.wgsl"),
    ),
    ("row_sg.wgsl", include_str!("../../shaders/row_sg.wgsl")),
    (
        "attention.wgsl",
        include_str!("../../shaders/attention.wgsl"),
    ),
    ("norm.wgsl", include_str!("../../shaders/norm.wgsl")),
    ("window.wgsl", include_str!("../../shaders/window.wgsl")),
    ("heads.wgsl", include_str!("../../shaders/heads.wgsl")),
    (
        "chamfer_sort.wgsl",
        include_str!("../../shaders/chamfer_sort.wgsl"),
    ),
    (
        "chamfer_query.wgsl",
        include_str!("../../shaders/chamfer_query.wgsl"),
    ),
    (
        "chamfer_grid.wgsl",
        include_str!("../../shaders/chamfer_grid.wgsl"),
    ),
    (
        "chamfer_brute.wgsl",
        include_str!("../../shaders/chamfer_brute.wgsl"),
    ),
];

/// The source of `shaders/<file>`: the embedded one, or, when `ATPPNET_SHADER_DIR` is
/// set, `<dir>/<file>` read at run time, so a kernel can be edited and re-benchmarked
/// without rebuilding the crate (lavapipe benchmarks compete with the compiler for
/// the same cores). The file must exist in the registry either way.
pub fn source(file: &str) -> Result<std::borrow::Cow<'static, str>> {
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

/// Parses and validates one WGSL source with naga, mapping errors to file:line:column.
pub fn validate(file: &str, src: &str) -> Result<naga::Module> {
    let path = format!("shaders/{file}");
    let module = naga::front::wgsl::parse_str(src).map_err(|e| {
        let loc = e.location(src);
        Error::Shader {
            file: path.clone(),
            line: loc.map_or(0, |l| l.line_number as usize),
            column: loc.map_or(0, |l| l.line_position as usize),
            message: e.emit_to_string_with_path(src, &path),
        }
    })?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .map_err(|e| {
        let loc = e.location(src);
        Error::Shader {
            file: path.clone(),
            line: loc.map_or(0, |l| l.line_number as usize),
            column: loc.map_or(0, |l| l.line_position as usize),
            message: e.emit_to_string_with_path(src, &path),
        }
    })?;
    Ok(module)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shader_validates() {
        for (file, src) in ALL {
            if let Err(e) = validate(file, src) {
                panic!("{e}");
            }
        }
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
