//! # gaitlab-planner
//!
//! The gait planner of gaitlab: direct collocation (Hermite–Simpson) of the three domains of one
//! walking step, FA → UA → OA, as a sparse nonlinear program solved by SQP (SPEC §7). Its QP
//! subproblems go to clarabel in the full space, and in the reduced space (the default) to a dual
//! active-set method for small dense QPs ([`dense_qp`]), clarabel as its fallback. Its decision
//! variables are the states, accelerations, torques and contact forces at the collocation points,
//! the three durations, the step length and the Bézier coefficients of every output of every domain; its constraints are the full-order
//! dynamics, the virtual constraints (so that impact invariance, Eq. 12, holds by construction),
//! reset maps, periodicity with relabel, speed, limits, clearance and admissible impacts.
//!
//! Every model quantity and every derivative comes from `gaitlab-sim`, the same code the
//! simulator runs, so a gait the planner finds is a gait the simulator walks.
//!
//! Errors before or after a solve are [`error::PlannerError`]. Status: the NLP interface ([`nlp`]), the SQP ([`sqp`]) with its reduced-space step on the
//! equality Jacobian's null space ([`coordinate_basis`], [`nullspace`], [`dense_qp`]) and its
//! full-space step, the finite-difference checker ([`check`]), the gait problem on the constraint
//! manifold ([`problem`]), its seed and warm start ([`seed`]), the continuation in speed from the seed
//! ([`continuation`]) and the gait-file writer
//! ([`solution`]) are written and tested. Benchmark P1 converges from its seed in 19 iterations,
//! about 0.45 s (see the README).

pub mod bfgs;
pub mod check;
pub mod continuation;
pub mod coordinate_basis;
pub mod dense_qp;
pub mod error;
pub mod layout;
pub mod nlp;
pub mod nullspace;
pub mod problem;
pub mod seed;
pub mod solution;
pub mod sqp;
