//! The crate's one way of writing a file, and its size-capped reads.
//!
//! A reader never sees half of a file: the contents go to a temporary file in the
//! destination's own directory (so the rename stays on one file system), are fsynced,
//! then renamed over the destination. The temporary name carries this process's id
//! and 64 unpredictable bits and is opened with `create_new` (`O_EXCL`, which also
//! refuses to follow a symlink planted under that name), so nobody can make a write
//! land in another file by guessing the name. An existing destination that is not a
//! regular file (device, FIFO, socket, directory) is refused: renaming over
//! `/dev/null` would replace the device. A symlink destination is followed and its
//! target replaced, so the link keeps pointing where it did. Temporary files left by a
//! killed run (their process no longer exists) are removed the first time this process
//! writes into the same directory. Folders of many files (`preprocess`) are built in a
//! temporary folder beside the destination and renamed into place at the end.

use std::collections::HashSet;
use std::fs;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use crate::error::{Error, Result};

/// Marker in the names of this crate's temporary files: `.NAME.atppnet-tmp-PID-RANDOM`.
const TMP_MARK: &str = ".atppnet-tmp-";

/// Writes `bytes` to `path` atomically (see the module docs).
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    atomic_write_with(path, |w| w.write_all(bytes))
}

/// Streams into `path` atomically: `fill` writes the contents into a buffered temp file;
/// on any error the temp file is removed and `path` is left as it was.
pub fn atomic_write_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let (tmp, file) = AtomicFile::create(path)?;
    let mut w = BufWriter::new(file);
    let filled = fill(&mut w).and_then(|()| w.into_inner().map_err(|e| e.into_error()));
    match filled {
        Ok(file) => tmp.commit(file),
        Err(e) => Err(Error::io(path, e)), // `tmp` is dropped: the temp file goes
    }
}

/// A file being written atomically for callers that need the [`fs::File`] itself (a
/// writer that seeks): [`AtomicFile::create`] gives the temporary file, [`commit`]
/// (`AtomicFile::commit`) makes it the destination, and dropping it uncommitted (an
/// error on the way) removes the temporary file, leaving the destination as it was.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    target: PathBuf,
    dir: PathBuf,
    tmp: Option<PathBuf>,
}

impl AtomicFile {
    /// Opens a new temporary file beside `path` (see the module docs for the rules).
    pub fn create(path: &Path) -> Result<(Self, fs::File)> {
        let target = resolve_symlinks(path)?;
        refuse_special(path, &target)?;
        let dir = parent_dir(&target);
        let name = target
            .file_name()
            .ok_or_else(|| Error::format(path, "not a file path"))?
            .to_string_lossy()
            .into_owned();
        remove_stale_once(&dir);
        let (tmp, file) = create_temp(&dir, &name).map_err(|e| Error::io(path, e))?;
        let me = Self {
            path: path.to_path_buf(),
            target,
            dir,
            tmp: Some(tmp),
        };
        Ok((me, file))
    }

    /// Syncs `file` (the one [`AtomicFile::create`] gave, fully written) and renames it
    /// over the destination.
    pub fn commit(mut self, file: fs::File) -> Result<()> {
        let Some(tmp) = self.tmp.take() else {
            return Ok(());
        };
        let synced = (|| -> std::io::Result<()> {
            if let Ok(meta) = fs::metadata(&self.target) {
                // Replacing a file keeps its permissions (a fresh one gets the umask's).
                file.set_permissions(meta.permissions())?;
            }
            file.sync_all()
        })();
        drop(file);
        if let Err(e) = synced {
            let _ = fs::remove_file(&tmp);
            return Err(Error::io(&self.path, e));
        }
        fs::rename(&tmp, &self.target).map_err(|e| {
            let _ = fs::remove_file(&tmp);
            Error::io(&self.path, e)
        })?;
        // The rename itself is durable once the directory is synced (best effort: not
        // every platform can open a directory).
        if let Ok(d) = fs::File::open(&self.dir) {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(tmp) = self.tmp.take() {
            let _ = fs::remove_file(tmp);
        }
    }
}

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// `path` with every symlink in its last component followed (a dangling link gives
/// the path it points to, which the write then creates).
fn resolve_symlinks(path: &Path) -> Result<PathBuf> {
    let mut p = path.to_path_buf();
    // Linux's own limit on nested links (ELOOP).
    for _ in 0..40 {
        match fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let link = fs::read_link(&p).map_err(|e| Error::io(path, e))?;
                p = if link.is_absolute() {
                    link
                } else {
                    parent_dir(&p).join(link)
                };
            }
            _ => return Ok(p),
        }
    }
    Err(Error::format(path, "too many levels of symbolic links"))
}

/// Refuses to replace anything but a regular file.
fn refuse_special(path: &Path, target: &Path) -> Result<()> {
    let Ok(meta) = fs::metadata(target) else {
        return Ok(()); // does not exist yet
    };
    if meta.is_file() {
        return Ok(());
    }
    let what = if meta.is_dir() {
        "a directory".to_string()
    } else {
        special_kind(&meta)
    };
    Err(Error::format(
        path,
        format!("exists and is {what}, not a regular file; refusing to replace it"),
    ))
}

#[cfg(unix)]
fn special_kind(meta: &fs::Metadata) -> String {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_char_device() || t.is_block_device() {
        "a device".into()
    } else if t.is_fifo() {
        "a FIFO".into()
    } else if t.is_socket() {
        "a socket".into()
    } else {
        "a special file".into()
    }
}

#[cfg(not(unix))]
fn special_kind(_meta: &fs::Metadata) -> String {
    "a special file".into()
}

/// 64 bits nobody can predict from outside: the std hasher's per-process random keys
/// over the time, a counter and a stack address.
fn unpredictable() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    h.write_u128(now);
    h.write_u64(COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed));
    let local = 0u8;
    h.write_usize(&local as *const u8 as usize);
    h.finish()
}

/// A new temporary file next to `name` in `dir`, opened with `create_new`.
fn create_temp(dir: &Path, name: &str) -> std::io::Result<(PathBuf, fs::File)> {
    let mut last = None;
    for _ in 0..16 {
        let tmp = dir.join(format!(
            ".{name}{TMP_MARK}{}-{:016x}",
            std::process::id(),
            unpredictable()
        ));
        match fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some(e),
            Err(e) => return Err(e),
        }
    }
    Err(last.unwrap_or_else(|| std::io::Error::other("no free temporary name")))
}

/// Removes this crate's temporary files in `dir` whose writer is gone, once per
/// process and directory (a directory of many outputs is listed once, not per file).
fn remove_stale_once(dir: &Path) {
    static DONE: OnceLock<Mutex<HashSet<PathBuf>>> = OnceLock::new();
    let key = fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    if let Ok(mut done) = DONE.get_or_init(Default::default).lock() {
        if !done.insert(key) {
            return;
        }
    }
    let _ = remove_stale(dir);
}

/// Removes `dir`'s temporary files (and `preprocess` folders) of this crate whose
/// process has exited; returns how many. Only regular files and folders named
/// `.NAME.atppnet-tmp-PID-HEX` are touched, never what a symlink points to.
pub fn remove_stale(dir: &Path) -> std::io::Result<usize> {
    let mut removed = 0;
    for entry in fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = temp_owner(&name) else {
            continue;
        };
        if process_alive(pid) {
            continue;
        }
        let gone = match entry.file_type() {
            Ok(t) if t.is_file() => fs::remove_file(entry.path()).is_ok(),
            Ok(t) if t.is_dir() => fs::remove_dir_all(entry.path()).is_ok(),
            _ => false,
        };
        removed += gone as usize;
    }
    Ok(removed)
}

/// The writer's process id of a temporary name of this crate.
fn temp_owner(name: &str) -> Option<u32> {
    if !name.starts_with('.') {
        return None;
    }
    let (_, rest) = name.rsplit_once(TMP_MARK)?;
    let (pid, hex) = rest.split_once('-')?;
    if hex.len() != 16 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    pid.parse().ok()
}

/// Whether process `pid` exists. Without `/proc` nothing counts as stale.
fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc = Path::new("/proc");
    !proc.join("self").exists() || proc.join(pid.to_string()).exists()
}

/// A new, empty temporary directory beside `out` (same parent, so it can be renamed
/// into place), named like the temporary files so a killed run's leftovers are removed
/// by the next run.
pub fn temp_dir_beside(out: &Path) -> Result<PathBuf> {
    let parent = parent_dir(out);
    fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
    let name = out
        .file_name()
        .ok_or_else(|| Error::format(out, "not a folder path"))?
        .to_string_lossy()
        .into_owned();
    remove_stale_once(&parent);
    let mut last = None;
    for _ in 0..16 {
        let tmp = parent.join(format!(
            ".{name}{TMP_MARK}{}-{:016x}",
            std::process::id(),
            unpredictable()
        ));
        match fs::create_dir(&tmp) {
            Ok(()) => return Ok(tmp),
            Err(e) => last = Some(e),
        }
    }
    Err(Error::io(
        out,
        last.unwrap_or_else(|| std::io::Error::other("no free temporary name")),
    ))
}

/// Moves the folders `subs` of the finished temporary directory `tmp` into `out`
/// (replacing earlier ones), then removes `tmp`. Each folder appears whole: a reader
/// sees the old one or the new one, never a half-written one.
pub fn install_dirs(tmp: &Path, out: &Path, subs: &[&str]) -> Result<()> {
    fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let old = tmp.join(".replaced");
    fs::create_dir(&old).map_err(|e| Error::io(&old, e))?;
    for sub in subs {
        let dst = out.join(sub);
        if fs::symlink_metadata(&dst).is_ok() {
            fs::rename(&dst, old.join(sub)).map_err(|e| Error::io(&dst, e))?;
        }
        fs::rename(tmp.join(sub), &dst).map_err(|e| Error::io(&dst, e))?;
    }
    fs::remove_dir_all(tmp).map_err(|e| Error::io(tmp, e))
}

/// Reads at most `cap` bytes of `path`; a longer file (or an endless one such as
/// `/dev/zero`) is an error naming the file and the cap, raised as soon as the cap is
/// passed instead of after filling memory.
pub fn read_capped(path: &Path, cap: u64, what: &str) -> Result<Vec<u8>> {
    let f = fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let hint = f.metadata().map(|m| m.len()).unwrap_or(0);
    if hint > cap {
        return Err(too_big(path, cap, what));
    }
    let mut bytes = Vec::with_capacity(hint as usize);
    f.take(cap + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > cap {
        return Err(too_big(path, cap, what));
    }
    Ok(bytes)
}

fn too_big(path: &Path, cap: u64, what: &str) -> Error {
    Error::format(
        path,
        format!("is larger than the {cap}-byte limit for {what}"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_names_parse_back() {
        assert_eq!(
            temp_owner(".a.npy.atppnet-tmp-123-00ff00ff00ff00ff"),
            Some(123)
        );
        assert_eq!(temp_owner(".a.npy.atppnet-tmp-123-xyz"), None);
        assert_eq!(temp_owner("a.npy.atppnet-tmp-123-00ff00ff00ff00ff"), None);
        assert_ne!(unpredictable(), unpredictable());
    }
}
