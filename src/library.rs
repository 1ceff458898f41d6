//! Gait libraries: a folder of gait files planned by continuation and its index
//! `index.json` (`gaitlab.library/1`).

use std::collections::HashSet;
use std::path::{Component, Path, PathBuf};

use gaitlab_sim::files::schema;

use serde::{Deserialize, Serialize};

/// Schema tag of a library index.
pub const LIBRARY_SCHEMA: &str = "gaitlab.library/1";

/// One member of a library.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LibraryMember {
    /// Its name, e.g. `v0.20`.
    pub member: String,
    /// The gait file, relative to the index's folder.
    pub file: String,
    /// Parameters: desired speed v (m/s) and x_0 (m).
    pub speed: f64,
    pub x0: f64,
    /// The planner's status (`converged`, `iteration_limit`, …) and the gait's cost,
    /// constraint violation, step length (m) and period (s).
    pub status: String,
    pub objective: f64,
    pub violation: f64,
    pub step_length: f64,
    pub period: f64,
    /// Whether `gaitlab verify` passes it, and the first failing condition if not.
    pub verified: bool,
    pub failed_condition: Option<String>,
    /// ρ = 2c₂F L̄²/c₁F (Eq. 44) at the paper's gains, and the Poincaré spectral radius.
    pub rho: Option<f64>,
    pub spectral_radius: Option<f64>,
    /// The gaits it was warm-started through, its neighbour first: `v0.15`, or through midpoint
    /// speeds when the direct step did not verify, `v0.15 → v0.125 → v0.1125`; `seed`, or `copy`
    /// for an anchor taken as it is. Absent in indices written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned_from: Option<String>,
}

/// `index.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LibraryIndex {
    pub schema: String,
    /// The robot's name.
    pub robot: String,
    pub members: Vec<LibraryMember>,
}

impl LibraryIndex {
    /// Reads an index; every error names the file and what is wrong. Beside the schema, an index
    /// is refused when a member's `file` is absolute or leaves the index's folder (`..`), or when
    /// two members share a name or a file: a library's members are distinct files inside it.
    pub fn from_file(path: &Path) -> Result<Self, String> {
        let at = |e: String| format!("{}: {e}", path.display());
        let text = schema::read_text(path).map_err(|e| at(e.to_string()))?;
        let index: LibraryIndex = schema::parse_versioned(&text, LIBRARY_SCHEMA, "library index")
            .map_err(|e| at(e.to_string()))?;
        index.check_members().map_err(at)?;
        Ok(index)
    }

    /// Member files inside the folder, member names and files distinct.
    fn check_members(&self) -> Result<(), String> {
        let mut names = HashSet::new();
        let mut files = HashSet::new();
        for (i, m) in self.members.iter().enumerate() {
            let inside = !m.file.is_empty()
                && Path::new(&m.file)
                    .components()
                    .all(|c| matches!(c, Component::Normal(_)));
            if !inside {
                return Err(format!(
                    "field `members[{i}].file`: `{}`, expected a path inside the index's folder (relative, no `..`)",
                    m.file
                ));
            }
            if !names.insert(m.member.as_str()) {
                return Err(format!(
                    "field `members[{i}].member`: `{}` appears twice",
                    m.member
                ));
            }
            if !files.insert(m.file.as_str()) {
                return Err(format!(
                    "field `members[{i}].file`: `{}` appears twice",
                    m.file
                ));
            }
        }
        Ok(())
    }

    /// The member files' paths, resolved against the index's folder.
    pub fn member_paths(&self, index_path: &Path) -> Vec<(String, PathBuf)> {
        let dir = index_path.parent().unwrap_or(Path::new("."));
        self.members
            .iter()
            .map(|m| (m.member.clone(), dir.join(&m.file)))
            .collect()
    }
}

/// Refuses a name used as a file-name stem (a robot's name in a library's member files) unless
/// it is made of `A-Z a-z 0-9 . _ -` and is not `.` or `..`: so a member file stays in its folder.
pub fn check_file_stem(field: &str, name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name != "."
        && name != ".."
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "field `{field}`: `{name}`, expected a file-name stem of A-Z a-z 0-9 . _ - (not `.` or `..`)"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_stems_stay_in_their_folder() {
        for good in ["planar7", "planar7-heavy", "a.b_c"] {
            assert!(check_file_stem("name", good).is_ok(), "{good}");
        }
        for bad in ["", ".", "..", "../x", "a/b", "/abs", "a b", "a\\b"] {
            let e = check_file_stem("name", bad).unwrap_err();
            assert!(e.contains("field `name`"), "{e}");
        }
    }
}
