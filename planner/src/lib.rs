//! # gaitlab-planner
//!
//! The gait planner of gaitlab: direct collocation (Hermite–Simpson) of the three domains of one
//! walking step, FA → UA → OA, as a sparse nonlinear program solved by SQP (SPEC §7). Its QP
//! subproblems go to clarabel in the full space, and in the reduced space (the default) to a dual
//! active-set method for small dense QPs ([`solver::dense_qp`]), clarabel as its fallback. Its decision
//! variables are the states, accelerations, torques and contact forces at the collocation points,
//! the three durations, the step length and the Bézier coefficients of every output of every
//! domain; its constraints are the full-order dynamics, the virtual constraints (so that impact invariance, Eq. 12, holds by construction),
//! reset maps, periodicity with relabel, speed, limits, clearance and admissible impacts.
//!
//! Every model quantity and every derivative comes from `gaitlab-sim`, the same code the
//! simulator runs, so a gait the planner finds is a gait the simulator walks.
//!
//! Layout:
//! - [`solver`]: the generic sparse NLP solver (SQP, reduced- and full-space QP steps, dense
//!   dual active-set QP, BFGS, derivative checker); it knows nothing about gaits.
//! - [`transcription`]: the gait as an NLP ([`transcription::problem`]), its decision-vector
//!   index map ([`transcription::layout`]) and the gait-file writer ([`transcription::solution`]).
//! - [`seed`]: the automatic initial guess and warm start from a gait, and the continuation in
//!   speed from the seed ([`seed::continuation`]).
//! - [`error`]: [`error::PlannerError`], for failures before or after a solve.

pub mod error;
pub mod seed;
pub mod solver;
pub mod transcription;
