//! The hybrid closed-loop simulator: continuous integration of each domain, guards, reset maps,
//! the relabel and the checks of every sample.

pub mod integrator;
pub mod simulate;
