//! Output paths checked before any GPU work, so a run that would fail to write its
//! result fails in a second instead of after a whole forward pass.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Checks that `path` (given as `flag`) can be written as a file: it is not a
/// directory, its folder exists and a file can be created in that folder.
pub fn check_output_file(flag: &str, path: &Path) -> Result<()> {
    if path.is_dir() {
        return Err(bad(flag, path, "is a directory, expected a file name"));
    }
    let parent = folder_of(path);
    if !parent.is_dir() {
        let why = format!("folder {} does not exist", parent.display());
        return Err(bad(flag, path, &why));
    }
    probe(flag, path, &parent)
}

/// Checks that `dir` (given as `flag`) can hold output files: an existing directory
/// that is writable, or a path that does not exist yet whose nearest existing
/// ancestor is a writable directory (the command creates the rest).
pub fn check_output_dir(flag: &str, dir: &Path) -> Result<()> {
    let mut existing = dir.to_path_buf();
    while !existing.exists() {
        match existing.parent() {
            Some(p) if !p.as_os_str().is_empty() => existing = p.to_path_buf(),
            _ => {
                existing = PathBuf::from(".");
                break;
            }
        }
    }
    if !existing.is_dir() {
        let why = if existing == dir {
            "exists and is not a directory".to_string()
        } else {
            format!("{} is not a directory", existing.display())
        };
        return Err(bad(flag, dir, &why));
    }
    probe(flag, dir, &existing)
}

/// The folder a file path lives in (`.` for a bare file name).
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Creates and removes a uniquely named empty file in `folder`: permission bits do not
/// tell (root ignores them; read-only mounts and ACLs are not in them), a real create does.
fn probe(flag: &str, path: &Path, folder: &Path) -> Result<()> {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let name = format!(".atppnet-probe-{}-{nanos}", std::process::id());
    let p = folder.join(name);
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&p)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&p);
            Ok(())
        }
        Err(e) => Err(bad(
            flag,
            path,
            &format!("cannot write in {}: {e}", folder.display()),
        )),
    }
}

fn bad(flag: &str, path: &Path, why: &str) -> Error {
    Error::Input(format!("{flag} {}: {why}", path.display()))
}
