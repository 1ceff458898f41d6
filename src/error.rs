//! Errors of the command line and their exit codes (0 ok, 1 a check failed, 2 bad input).

use gaitlab_sim::SimError;

#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The input was unusable: a file, a field, an argument. Exit code 2.
    #[error("{0}")]
    BadInput(String),
    /// The model layer rejected an input. Exit code 2.
    #[error(transparent)]
    Model(#[from] SimError),
    /// A computation failed to produce a usable result (e.g. a non-finite planner iterate).
    /// Exit code 1.
    #[error("{0}")]
    Failed(String),
    /// Writing an output failed. Exit code 2.
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

impl CliError {
    /// Process exit code of this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Failed(_) => 1,
            _ => 2,
        }
    }
}
