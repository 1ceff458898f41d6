//! Gait libraries: a folder of gait files planned by continuation and its index
//! `index.json` (`gaitlab.library/1`).

use std::path::{Path, PathBuf};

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
    /// Reads an index; every error names the file and what is wrong.
    pub fn from_file(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let de = &mut serde_json::Deserializer::from_str(&text);
        let index: LibraryIndex = serde_path_to_error::deserialize(de)
            .map_err(|e| format!("{}: field `{}`: {}", path.display(), e.path(), e.inner()))?;
        if index.schema != LIBRARY_SCHEMA {
            return Err(format!(
                "{}: field `schema`: `{}`, expected `{LIBRARY_SCHEMA}`",
                path.display(),
                index.schema
            ));
        }
        Ok(index)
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
