//! Manifests of loose output sets (module doc of `files`, decision 031).
//!
//! A set's member `DIR/NAME.EXT` has its manifest at `DIR/NAME.set.json`:
//! `{"schema": "gaitlab.set/1", "files": [{"file", "bytes", "sha256"}, …]}` naming every member of
//! the set, by file name when it shares the manifest's folder and by absolute path otherwise.
//! The manifests are renamed in before any member, so after a kill at any rename the files on
//! disk either match their manifest (all old or all new) or do not, and a reader tells which.

use std::path::{Path, PathBuf};

use gaitlab_sim::files::schema;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::CliError;

const SCHEMA: &str = "gaitlab.set/1";

#[derive(Serialize, Deserialize)]
struct Manifest {
    schema: String,
    files: Vec<Entry>,
}

#[derive(Serialize, Deserialize)]
struct Entry {
    file: String,
    bytes: u64,
    sha256: String,
}

/// Where the manifest of a set holding `member` lives: `NAME.EXT` → `NAME.set.json`.
pub fn manifest_path(member: &Path) -> PathBuf {
    member.with_extension("set.json")
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The manifests of the set `files`, one per distinct manifest path, each naming every member.
/// Refuses (exit 2) a manifest path that is a member, or that holds a file which is not a
/// manifest (it could be an input or something of the user's).
pub fn manifests(files: &[(&Path, &[u8])]) -> Result<Vec<(PathBuf, Vec<u8>)>, CliError> {
    let mut paths: Vec<PathBuf> = files.iter().map(|(p, _)| manifest_path(p)).collect();
    paths.sort();
    paths.dedup();
    let mut out = Vec::new();
    for m in paths {
        if let Some((p, _)) = files.iter().find(|(p, _)| *p == m.as_path()) {
            return Err(CliError::BadInput(format!(
                "output {} is where its set's manifest goes ({}): choose another name",
                p.display(),
                m.display()
            )));
        }
        if std::fs::symlink_metadata(&m).is_ok() && read_manifest(&m).is_err() {
            return Err(CliError::BadInput(format!(
                "{} exists and is not a gaitlab set manifest: refusing to replace it with the \
                 manifest of this set",
                m.display()
            )));
        }
        let entries = files
            .iter()
            .map(|(p, bytes)| Entry {
                file: relative_to(&m, p),
                bytes: bytes.len() as u64,
                sha256: sha256_hex(bytes),
            })
            .collect();
        let manifest = Manifest {
            schema: SCHEMA.into(),
            files: entries,
        };
        let text = serde_json::to_string_pretty(&manifest).expect("a manifest serializes") + "\n";
        out.push((m, text.into_bytes()));
    }
    Ok(out)
}

/// `member` as the manifest `m` names it: its file name when both share a folder, else its
/// absolute path.
fn relative_to(m: &Path, member: &Path) -> String {
    if m.parent() == member.parent() {
        if let Some(name) = member.file_name() {
            return name.to_string_lossy().into_owned();
        }
    }
    std::path::absolute(member)
        .unwrap_or_else(|_| member.to_path_buf())
        .display()
        .to_string()
}

fn read_manifest(m: &Path) -> Result<Manifest, String> {
    let text = schema::read_text(m).map_err(|e| e.to_string())?;
    let manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| format!("not a set manifest: {e}"))?;
    if manifest.schema != SCHEMA {
        return Err(format!("schema `{}`, expected `{SCHEMA}`", manifest.schema));
    }
    Ok(manifest)
}

/// The file an entry of manifest `m` names.
fn entry_path(m: &Path, entry: &Entry) -> PathBuf {
    let p = Path::new(&entry.file);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        m.parent().unwrap_or(Path::new("")).join(p)
    }
}

/// Whether `a` and `b` name one file (by resolved folder and name; neither need exist).
fn same_file(a: &Path, b: &Path) -> bool {
    let resolved = |p: &Path| {
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        Some(std::fs::canonicalize(dir).ok()?.join(p.file_name()?))
    };
    match (resolved(a), resolved(b)) {
        (Some(a), Some(b)) => a == b,
        _ => false,
    }
}

/// Before reading `member`: when a manifest beside it names it, every member of that set must
/// match the manifest, or the set is mixed (a run killed between its renames, or a member
/// changed since) and is refused with exit 2 naming the files. A file with no manifest naming
/// it is a lone file and is read as it is.
pub fn verify_set(member: &Path) -> Result<(), CliError> {
    let m = manifest_path(member);
    if std::fs::symlink_metadata(&m).is_err() {
        return Ok(());
    }
    let manifest =
        read_manifest(&m).map_err(|e| CliError::BadInput(format!("{}: {e}", m.display())))?;
    if !manifest
        .files
        .iter()
        .any(|e| same_file(&entry_path(&m, e), member))
    {
        return Ok(());
    }
    let stale: Vec<String> = manifest
        .files
        .iter()
        .filter_map(|e| {
            let p = entry_path(&m, e);
            let why = match schema::read_text(&p) {
                Err(e) => e.to_string(),
                Ok(t) if t.len() as u64 != e.bytes || sha256_hex(t.as_bytes()) != e.sha256 => {
                    "its contents differ".into()
                }
                Ok(_) => return None,
            };
            Some(format!("{} ({why})", p.display()))
        })
        .collect();
    if stale.is_empty() {
        return Ok(());
    }
    Err(CliError::BadInput(format!(
        "mixed output set: the manifest {} does not match {}; a run was killed between its \
         renames or a file was changed since. Run the command that wrote the set again (or \
         delete the manifest to read the files as they are)",
        m.display(),
        stale.join(", ")
    )))
}

/// Before `member` is replaced on its own: a manifest beside it that names it stops being
/// true, so it is removed (a later reader then reads the member as a lone file).
pub fn drop_manifest_naming(member: &Path) {
    let m = manifest_path(member);
    if let Ok(manifest) = read_manifest(&m) {
        if manifest
            .files
            .iter()
            .any(|e| same_file(&entry_path(&m, e), member))
        {
            let _ = std::fs::remove_file(&m);
        }
    }
}
