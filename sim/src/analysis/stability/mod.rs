//! Stability of a gait under the paper's controller (SPEC §6, the paper's §3): the Lyapunov
//! constants per domain, the switching maps in error coordinates and the Lyapunov ratio
//! ρ = 2c₂F L̄²/c₁F of Eq. (44), and the linearized step-to-step (Poincaré) map with the measured
//! contraction.

mod lyapunov;
mod poincare;
mod ratio;
mod switching;

pub use lyapunov::{lyapunov, lyapunov_constants, LyapunovConstants};
pub use poincare::{
    measured_contraction, poincare, poincare_jacobian, Contraction, PoincareReport, SECTION_DIM,
};
pub use ratio::{lyapunov_ratio, RatioOptions, RatioReport, SwitchEstimate};
pub use switching::{error_coordinates, ErrorFrame, SwitchLinearization};

/// Why a stability quantity could not be computed (a perturbed walk failed, a map is singular).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StabilityError(pub String);
