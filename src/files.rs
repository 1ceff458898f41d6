//! Files out: every output is written to a temporary sibling, synced, then renamed over its
//! target, so a reader never sees half a file and nothing a user had is lost on failure.
//!
//! Policy for what an output path may name:
//! - **A regular file or nothing**: it is replaced, and the replacement keeps the old file's
//!   permission bits (a 0600 file stays 0600); a new file gets the default mode (umask).
//! - **A symlink is followed**: the file it points to is replaced atomically and the link is
//!   left as it is, so a link is never silently turned into a regular file with its target left
//!   stale. A dangling link creates its target.
//! - **Anything else is refused** (FIFO, device, socket, directory): writing there would block,
//!   vanish or destroy something that is not an output (exit 2).
//! - **An output is never one of the inputs** ([`refuse_output_equal_input`]): same file also
//!   through links and `..`, compared by (device, inode).
//!
//! Temporary files are named `.NAME.gaitlab-tmp.PID` beside their target; a killed run's
//! leftovers (their PID no longer alive) are removed by the next write into that folder.
//!
//! Sets of outputs: [`write_set`] writes and syncs every member before the first rename, so a
//! failure while writing (a full disk) leaves every old file in place. A set that is a folder (a
//! gait library) is built whole in a temporary sibling folder and swapped in by one
//! `renameat2(RENAME_EXCHANGE)` ([`StagedDir`]), so it appears at once. POSIX has no rename of
//! two loose files at once (`batch --out P` writes `P.csv` and `P.jsonl`; `simulate` a trace and
//! a report), so a SIGKILL between their renames cannot be prevented; it is made detectable
//! instead (decision 031). Each member `NAME.EXT` gets a manifest `NAME.set.json` naming every
//! member's size and SHA-256, renamed in *before* the members: after a kill at any rename the
//! files are all old (old manifest or none), all new (new manifest), or do not match their
//! manifest, and every reader of a set member ([`verify_set`]: `batch merge`, `plot`) refuses
//! the last case with exit 2 naming the files. A member replaced on its own drops the manifest
//! beside it that names it. Concurrent runs are serialised over their renames by a `flock` on
//! the folders, so two runs leave one run's whole set.
//!
//! For tests, `GAITLAB_TEST_KILL_AT_RENAME=N` sends the process SIGKILL just before its N-th
//! rename (1-based), to check what a killed run leaves behind.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::error::CliError;

mod set;
pub use set::verify_set;

/// The suffix of temporary files and folders, before the PID.
const TMP_TAG: &str = ".gaitlab-tmp.";

/// Writes `contents` to `path` atomically under the module's policy.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), CliError> {
    write_set(&[(path, contents)])
}

/// Writes each `(path, contents)` of a set: its manifests (more than one file) and every member
/// written and synced, then the manifests renamed in, then the members in order (module doc).
pub fn write_set(files: &[(&Path, &[u8])]) -> Result<(), CliError> {
    let manifests = if files.len() > 1 {
        set::manifests(files)?
    } else {
        Vec::new()
    };
    let all: Vec<(&Path, &[u8])> = manifests
        .iter()
        .map(|(p, b)| (p.as_path(), b.as_slice()))
        .chain(files.iter().copied())
        .collect();
    let mut staged: Vec<(PathBuf, PathBuf, &Path)> = Vec::new();
    let result = (|| {
        for (path, contents) in &all {
            let target = resolve_output(path)?;
            let tmp = stage_file(&target, contents).map_err(|e| write_error(path, e))?;
            staged.push((tmp, target, path));
        }
        Ok(())
    })();
    if let Err(e) = result {
        for (tmp, _, _) in &staged {
            let _ = std::fs::remove_file(tmp);
        }
        return Err(e);
    }
    // Two runs writing one set at once: each holds its folders' locks over its renames, so the
    // set on disk is one run's whole (the later one), never a member of each.
    let _locks = if staged.len() > 1 {
        lock_dirs(staged.iter().map(|(_, t, _)| parent_of(t)))
    } else {
        Vec::new()
    };
    if let [(path, _)] = files {
        set::drop_manifest_naming(path);
    }
    for (i, (tmp, target, path)) in staged.iter().enumerate() {
        before_rename();
        if let Err(e) = std::fs::rename(tmp, target) {
            for (t, _, _) in &staged[i..] {
                let _ = std::fs::remove_file(t);
            }
            return Err(write_error(path, e));
        }
    }
    Ok(())
}

/// Exclusive `flock`s on the distinct folders, taken in sorted order (no deadlock between two
/// sets); released when the returned handles drop. A folder that cannot be locked is skipped:
/// the lock only orders concurrent gaitlab runs.
fn lock_dirs<'p>(dirs: impl Iterator<Item = &'p Path>) -> Vec<std::fs::File> {
    let mut dirs: Vec<PathBuf> = dirs.filter_map(|d| std::fs::canonicalize(d).ok()).collect();
    dirs.sort();
    dirs.dedup();
    dirs.iter()
        .filter_map(|d| std::fs::File::open(d).ok())
        .inspect(lock)
        .collect()
}

#[cfg(unix)]
fn lock(f: &std::fs::File) {
    use std::os::fd::AsRawFd;
    // SAFETY: a valid open descriptor; flock blocks until the lock is granted.
    unsafe {
        libc::flock(f.as_raw_fd(), libc::LOCK_EX);
    }
}

#[cfg(not(unix))]
fn lock(_f: &std::fs::File) {}

/// Prints `text` to stdout, or writes it atomically to `out` when given.
pub fn emit(text: &str, out: Option<&Path>) -> Result<(), CliError> {
    match out {
        Some(p) => write_atomic(p, text.as_bytes()),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}

/// Refuses (exit 2) an output that is one of the inputs or another output: the same file by
/// (device, inode) when it exists, through any symlink or `..`; the same resolved path when it
/// does not exist yet.
pub fn refuse_output_equal_input(outputs: &[&Path], inputs: &[&Path]) -> Result<(), CliError> {
    for (k, out) in outputs.iter().enumerate() {
        let Some(id) = identity(out) else { continue };
        for input in inputs {
            if identity(input).as_ref() == Some(&id) {
                return Err(CliError::BadInput(format!(
                    "output {} is the input {}: refusing to overwrite an input",
                    out.display(),
                    input.display()
                )));
            }
        }
        for other in &outputs[..k] {
            if identity(other).as_ref() == Some(&id) {
                return Err(CliError::BadInput(format!(
                    "outputs {} and {} are the same file",
                    other.display(),
                    out.display()
                )));
            }
        }
    }
    Ok(())
}

/// Refuses (exit 2) a JSON output holding a non-finite number: `json!` turns NaN and ±∞ into
/// `null`, so a `null` is where the model overflowed on extreme but finite input. The message
/// names the JSON path.
pub fn refuse_non_finite(value: &serde_json::Value) -> Result<(), CliError> {
    fn find(v: &serde_json::Value, path: &str) -> Option<String> {
        match v {
            serde_json::Value::Null => Some(path.to_string()),
            serde_json::Value::Array(a) => a
                .iter()
                .enumerate()
                .find_map(|(i, x)| find(x, &format!("{path}[{i}]"))),
            serde_json::Value::Object(m) => m.iter().find_map(|(k, x)| {
                find(
                    x,
                    &if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    },
                )
            }),
            _ => None,
        }
    }
    match find(value, "") {
        Some(path) => Err(CliError::BadInput(format!(
            "the result `{path}` is not a finite number: the input is too extreme for the model in f64 (exit 2, bad input)"
        ))),
        None => Ok(()),
    }
}

/// What a path names: a file by (device, inode), or a resolved path not created yet.
#[derive(PartialEq)]
enum Identity {
    Inode(u64, u64),
    Path(PathBuf),
}

fn identity(path: &Path) -> Option<Identity> {
    if let Ok(meta) = std::fs::metadata(path) {
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            return Some(Identity::Inode(meta.dev(), meta.ino()));
        }
        #[cfg(not(unix))]
        {
            let _ = meta;
            return std::fs::canonicalize(path).ok().map(Identity::Path);
        }
    }
    let target = resolve_link(path).ok()?;
    let dir = std::fs::canonicalize(parent_of(&target)).ok()?;
    Some(Identity::Path(dir.join(target.file_name()?)))
}

/// The file an output path finally names (symlinks followed), checked against the policy.
fn resolve_output(path: &Path) -> Result<PathBuf, CliError> {
    let target = resolve_link(path).map_err(|e| write_error(path, e))?;
    if target.file_name().is_none() {
        return Err(CliError::BadInput(format!(
            "output path `{}` names no file",
            path.display()
        )));
    }
    match std::fs::symlink_metadata(&target) {
        Ok(meta) if !meta.file_type().is_file() => Err(CliError::BadInput(format!(
            "output {} is a {}, not a regular file: refusing to replace it",
            path.display(),
            gaitlab_sim::files::schema::file_kind(&meta)
        ))),
        _ => Ok(target),
    }
}

/// `path` with its chain of symlinks followed (at most 40, as the kernel's ELOOP limit).
fn resolve_link(path: &Path) -> std::io::Result<PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&p)?;
                p = if to.is_absolute() {
                    to
                } else {
                    parent_of(&p).join(to)
                };
            }
            _ => return Ok(p),
        }
    }
    Err(std::io::Error::other("too many levels of symbolic links"))
}

fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// Writes `contents` to the temporary sibling of `target` (its mode copied from `target` when
/// that exists) and syncs it; returns the temporary path.
fn stage_file(target: &Path, contents: &[u8]) -> std::io::Result<PathBuf> {
    let dir = parent_of(target);
    let name = target.file_name().expect("resolve_output checked it");
    remove_stale(dir);
    let tmp = dir.join(tmp_name(name));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        if let Ok(meta) = std::fs::metadata(target) {
            f.set_permissions(meta.permissions())?;
        }
        f.write_all(contents)?;
        f.sync_all()
    })();
    match result {
        Ok(()) => Ok(tmp),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn tmp_name(name: &std::ffi::OsStr) -> String {
    format!(".{}{TMP_TAG}{}", name.to_string_lossy(), std::process::id())
}

/// Removes the temporary files and folders in `dir` left by runs that are no longer alive.
fn remove_stale(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let Some((_, pid)) = name.rsplit_once(TMP_TAG) else {
            continue;
        };
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        if !name.starts_with('.') || pid == std::process::id() || alive(pid) {
            continue;
        }
        let path = entry.path();
        let _ = match entry.file_type() {
            Ok(t) if t.is_dir() => std::fs::remove_dir_all(&path),
            _ => std::fs::remove_file(&path),
        };
    }
}

/// Whether process `pid` exists (signal 0 probes without sending anything).
#[cfg(unix)]
fn alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: kill with signal 0 only checks that the process exists and may be signalled.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

#[cfg(not(unix))]
fn alive(_pid: u32) -> bool {
    true
}

/// The test hook of the module doc: SIGKILL before the N-th rename when asked.
fn before_rename() {
    static COUNT: AtomicUsize = AtomicUsize::new(0);
    static AT: std::sync::OnceLock<Option<usize>> = std::sync::OnceLock::new();
    let at = AT.get_or_init(|| {
        std::env::var("GAITLAB_TEST_KILL_AT_RENAME")
            .ok()
            .and_then(|v| v.parse().ok())
    });
    let n = COUNT.fetch_add(1, Ordering::SeqCst) + 1;
    if *at == Some(n) {
        #[cfg(unix)]
        // SAFETY: sending SIGKILL to ourselves ends the process; nothing runs afterwards.
        unsafe {
            libc::kill(libc::getpid(), libc::SIGKILL);
        }
        std::process::abort();
    }
}

fn write_error(path: &Path, source: std::io::Error) -> CliError {
    CliError::Write {
        path: path.display().to_string(),
        source,
    }
}

/// A folder output built whole in a temporary sibling, then swapped in at once (module doc).
pub struct StagedDir {
    target: PathBuf,
    staging: PathBuf,
    committed: bool,
}

impl StagedDir {
    /// Starts a staged folder for `target` (which may exist, then it must be a folder).
    pub fn begin(target: &Path) -> Result<Self, CliError> {
        let target = resolve_link(target).map_err(|e| write_error(target, e))?;
        if let Ok(meta) = std::fs::metadata(&target) {
            if !meta.is_dir() {
                return Err(CliError::BadInput(format!(
                    "output {} is a {}, not a folder",
                    target.display(),
                    gaitlab_sim::files::schema::file_kind(&meta)
                )));
            }
        }
        let name = target.file_name().ok_or_else(|| {
            CliError::BadInput(format!("output `{}` names no folder", target.display()))
        })?;
        let parent = parent_of(&target).to_path_buf();
        std::fs::create_dir_all(&parent).map_err(|e| write_error(&parent, e))?;
        remove_stale(&parent);
        let staging = parent.join(tmp_name(name));
        let _ = std::fs::remove_dir_all(&staging);
        std::fs::create_dir(&staging).map_err(|e| write_error(&staging, e))?;
        Ok(StagedDir {
            target,
            staging,
            committed: false,
        })
    }

    /// The folder to write the members into.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Swaps the staged folder in. Files of the old folder the new set does not hold (a figure,
    /// an older member) are carried over by hard link, so nothing a user had is lost.
    pub fn commit(mut self) -> Result<(), CliError> {
        let fail = |e| write_error(&self.target, e);
        if std::fs::metadata(&self.target).is_ok() {
            carry_over(&self.target, &self.staging).map_err(fail)?;
            sync_dir(&self.staging).map_err(fail)?;
            before_rename();
            exchange(&self.staging, &self.target).map_err(fail)?;
            // The old set now sits at the staging path; Drop removes it.
        } else {
            sync_dir(&self.staging).map_err(fail)?;
            before_rename();
            std::fs::rename(&self.staging, &self.target).map_err(fail)?;
            self.committed = true;
        }
        Ok(())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// Hard-links (or copies) into `to` every regular file of `from` that `to` lacks.
fn carry_over(from: &Path, to: &Path) -> std::io::Result<()> {
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let dest = to.join(entry.file_name());
        if !entry.file_type()?.is_file() || dest.exists() {
            continue;
        }
        if std::fs::hard_link(entry.path(), &dest).is_err() {
            std::fs::copy(entry.path(), &dest)?;
        }
    }
    Ok(())
}

fn sync_dir(dir: &Path) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        if entry.file_type()?.is_file() {
            std::fs::File::open(entry.path())?.sync_all()?;
        }
    }
    Ok(())
}

/// Swaps two paths atomically (Linux `renameat2(RENAME_EXCHANGE)`).
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c =
        |p: &Path| std::ffi::CString::new(p.as_os_str().as_bytes()).map_err(std::io::Error::other);
    let (a, b) = (c(a)?, c(b)?);
    // SAFETY: both are valid NUL-terminated paths; AT_FDCWD resolves them like rename does.
    let r = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            a.as_ptr(),
            libc::AT_FDCWD,
            b.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Without an exchange call: the old folder moved aside, then the new one renamed in (a kill
/// between leaves the old set beside, under the temporary name).
#[cfg(not(target_os = "linux"))]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    let aside = a.with_extension("old");
    std::fs::rename(b, &aside)?;
    std::fs::rename(a, b)?;
    std::fs::rename(&aside, a)
}
