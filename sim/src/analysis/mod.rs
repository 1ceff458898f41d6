//! Analysis of a gait: verification from its file alone (SPEC §6) and stability (the Lyapunov
//! ratio of Eq. 44 and the step-to-step map).

pub mod stability;
pub mod verify;
