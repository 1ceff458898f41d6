//! Stability of a gait under the paper's controller (SPEC §6, the paper's §3): the Lyapunov
//! constants per domain, the switching maps in error coordinates and the Lyapunov ratio
//! ρ = 2c₂F L̄²/c₁F of Eq. (44), and the linearized step-to-step (Poincaré) map with the measured
//! contraction.

mod certificate;
mod chain;
mod lyapunov;
mod poincare;
mod ratio;
mod section;
mod switching;

pub use certificate::{
    observed_radius, observed_radius_of, quadratic_gain, quadratic_ratio, stein, step_certificate,
    ObservedRadius, StepCertificate, OBSERVED_TOLERANCE,
};
pub use chain::{phase_chain, PhaseChain};
pub use lyapunov::{lyapunov, lyapunov_constants, LyapunovConstants};
pub use poincare::{
    deviation_sequence, measured_contraction, phase_map, poincare, poincare_jacobian, stage_maps,
    start_coordinates, Contraction, DeviationSequence, PoincareReport, StageMaps, SECTION_DIM,
};
pub use ratio::{decay, lyapunov_ratio, RatioOptions, RatioReport, SwitchEstimate};
pub use section::{entry, step_sections, Section};
pub use switching::{error_coordinates, ErrorFrame, SwitchLinearization};

use crate::error::SimError;
use crate::hybrid::Termination;
use crate::topology::Domain;

/// Why a stability quantity could not be computed: bad options, a perturbed walk that failed,
/// or a singular map.
#[derive(Debug, thiserror::Error)]
pub enum StabilityError {
    /// An option of the estimate is outside its range.
    #[error("{what} {value}: expected {expected}")]
    InvalidOption {
        what: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// The Lyapunov constants need K_p, K_d > 0.
    #[error("gains of {domain} (K_p {kp}, K_d {kd}): expected both > 0")]
    InvalidGains { domain: Domain, kp: f64, kd: f64 },
    /// A one-step walk did not reach all three switches.
    #[error("a walk did not complete its step: {termination}")]
    StepNotWalked { termination: Termination },
    /// A walk's trace lacks the pre- or post-switch row of a switch.
    #[error("the switch at the end of {from} is missing from a walk: {termination}")]
    SwitchMissing {
        from: Domain,
        termination: Termination,
    },
    /// A perturbed step did not reach the next step's FA.
    #[error("a perturbed step did not reach the next FA: {termination}")]
    NextStepNotReached { termination: Termination },
    /// The walk without perturbation stopped before the steps asked for.
    #[error("the unperturbed walk stopped: {termination}")]
    NominalWalkStopped { termination: Termination },
    /// The nominal walk has no UA samples to build the error frame from.
    #[error("the nominal walk has no UA phase")]
    NoUnderactuatedPhase,
    /// The held rows of `domain` are dependent where a perturbed state is projected onto them.
    #[error("the contact rows of {domain} are singular at the perturbed state")]
    SingularContacts { domain: Domain },
    /// The error coordinates of `from` do not chart its state at the switch (singular ∂x/∂z).
    #[error("the errors of {from} are not a chart of its state at the switch (singular ∂x/∂z)")]
    NotAChart { from: Domain },
    /// The walks from FA's section do not span `domain`'s section (a singular phase map).
    #[error("the walks from FA's section do not span the section at the start of {domain}")]
    NotReached { domain: Domain },
    /// The reset map at the end of `from` failed on a perturbed state.
    #[error("switch at the end of {from}: {source}")]
    Switch {
        from: Domain,
        #[source]
        source: SimError,
    },
    /// The estimate failed on one perturbed sample.
    #[error("sample {sample}: {source}")]
    Sample {
        sample: usize,
        #[source]
        source: Box<StabilityError>,
    },
}
