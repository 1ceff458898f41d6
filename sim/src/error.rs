//! Errors of the sim crate: bad input is an `Err`, never a panic or a NaN.

use crate::topology::Domain;

/// Everything that can go wrong in the model layer.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A robot or gait file field holds a value outside what is expected.
    #[error("invalid field `{field}`: got {value}, expected {expected}")]
    InvalidField {
        field: String,
        value: String,
        expected: String,
    },
    /// A file could not be parsed (syntax, missing or unknown field); `path` is the JSON path.
    #[error("cannot read {what}: at `{path}`: {message}")]
    Parse {
        what: String,
        path: String,
        message: String,
    },
    /// A vector argument has the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    DimensionMismatch {
        what: String,
        expected: usize,
        got: usize,
    },
    /// The constrained dynamics or a reset map met a singular matrix (e.g. the mass matrix
    /// is not positive definite, or held contact rows are dependent).
    #[error("singular {what} in domain {domain}: {detail}")]
    Singular {
        what: &'static str,
        domain: Domain,
        detail: String,
    },
    /// The decoupling matrix A = (∂h/∂q) M⁻¹ B̄ is singular (or nearly): the controller is undefined.
    #[error("singular decoupling matrix in domain {domain}: condition number {condition:.3e}")]
    SingularDecoupling { domain: Domain, condition: f64 },
    /// The integrated closed-loop q̈ and the one the controller's torques give differ (a nearly
    /// singular closed loop).
    #[error("closed-loop accelerations disagree in domain {domain} at t = {t} s: by {difference:.3e} rad/s² (nearly singular decoupling)")]
    ClosedLoopMismatch {
        domain: Domain,
        t: f64,
        difference: f64,
    },
    /// No torque gives ÿ = v within the torque limits and the friction cones.
    #[error("torque QP infeasible in domain {domain}: no torque tracks the outputs within limits and friction cones")]
    TorqueQpInfeasible { domain: Domain },
    /// The integrator could not meet its tolerance with any step (the dynamics blew up).
    #[error("integration step size underflow at t = {t} s (step {h:e} s)")]
    StepSizeUnderflow { t: f64, h: f64 },
    /// A domain needed more integration steps than allowed (stiff or nearly singular dynamics).
    #[error("more than {limit} integration steps in one domain by t = {t} s (stiff or nearly singular dynamics)")]
    StepLimit { t: f64, limit: usize },
    /// A file could not be read; the caller names `path` in its message (it knows the path's
    /// role), so the message itself does not.
    #[error("I/O error: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// An input names something other than a regular file (files::schema: reading a FIFO or a
    /// device would block or never end).
    #[error("not a regular file but a {kind}: refused as an input (it could block or never end)")]
    NotRegularFile { kind: &'static str },
    /// An input file is larger than the documented limit (files::schema::MAX_INPUT_BYTES).
    #[error("larger than the input limit of {limit} bytes")]
    FileTooLarge { limit: u64 },
    /// A JSON object holds one key twice; `path` is the duplicate key's JSON path.
    #[error("cannot read {what}: duplicate key `{path}` (each key may appear once)")]
    DuplicateKey { what: String, path: String },
}

pub type Result<T> = std::result::Result<T, SimError>;
