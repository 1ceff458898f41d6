//! The hybrid closed-loop simulator: FA → UA → OA → FA … under the controller of Eqs. (13)–(14),
//! with guards located to ≤ 1e-12 s, the reset maps of Eq. (5), the relabel, and a check of every
//! physical condition at every accepted integration step (SPEC §3–5).
//!
//! By concept: [`options`] (what a run is asked), [`run`] (the loop over steps and domains),
//! [`sample`] (one state's kinematics and controller, computed once and shared), [`events`]
//! (guards and their roots), [`checks`] (the per-sample conditions), [`reference`] (x_d and the
//! blend x̄_d), [`report`] (trace, records, termination), [`integrator`] (DOP853).

mod checks;
pub mod events;
pub mod integrator;
pub mod options;
pub mod reference;
pub mod report;
pub mod run;
pub mod sample;

pub use options::{Push, SimOptions};
pub use reference::ModifiedPosition;
pub use report::{
    FallReason, SimResult, StepRecord, Termination, TraceRow, Violation, ViolationKind,
};
pub use run::{simulate, InitialCondition, SAMPLE_FAILURE_SPAN};
pub use sample::CLOSED_LOOP_AGREEMENT;
