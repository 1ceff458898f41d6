//! # gaitlab-sim
//!
//! The shared model and simulator of gaitlab: the robot description (`gaitlab.robot/1`),
//! planar kinematics, rigid-body dynamics, contact domains FA/UA/OA, reset maps and exact
//! derivatives, all implementing the paper *Global-position tracking control of multi-domain
//! planar bipedal walking* as fixed by `SPEC.md`. The planner and the simulator both use this
//! crate, so a gait the planner finds is a gait the simulator walks.
//!
//! Layout, by concept: [`topology`] (legs, points, domains, contact sets: a leaf), [`model`]
//! (robot, kinematics, dynamics, friction cones, resets, derivatives, URDF), [`control`] (Bézier
//! polynomials, outputs, controller), [`hybrid`] (integrator and the hybrid run), [`analysis`]
//! (verify, stability) and [`files`] (gait, trace, schema). Model code is generic in the scalar
//! ([`Scalar`]) so that dual numbers give exact derivatives of exactly the code that is simulated.

pub mod analysis;
pub mod control;
pub mod error;
pub mod files;
pub mod hybrid;
pub mod model;
pub mod topology;

pub use error::{Result, SimError};
pub use model::kinematics::Kinematics;
pub use model::robot::RobotModel;
pub use topology::{ContactPoint, Domain, VectorQ, VectorU, NQ, NU};

/// The scalar of the model code: `f64`, or a num-dual number for exact derivatives.
pub trait Scalar: nalgebra::RealField + Copy {}
impl<T: nalgebra::RealField + Copy> Scalar for T {}
