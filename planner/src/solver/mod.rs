//! A generic sparse NLP solver: the problem interface ([`nlp`]), the SQP ([`sqp`]) with its
//! full-space step and its reduced-space step on the equality Jacobian's null space
//! ([`coordinate_basis`], [`nullspace`], [`dense_qp`], [`dependent_rows`], [`ldlt`]), the partitioned BFGS Hessian ([`bfgs`])
//! and a finite-difference derivative checker ([`check`]). Nothing here knows about gaits.

pub mod bfgs;
pub mod check;
pub mod coordinate_basis;
pub mod dense_qp;
pub mod dependent_rows;
pub mod ldlt;
pub mod nlp;
pub mod nullspace;
pub mod sqp;
