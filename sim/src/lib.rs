//! # gaitlab-sim
//!
//! The shared model and simulator of gaitlab: the robot description (`gaitlab.robot/1`),
//! planar kinematics, rigid-body dynamics, contact domains FA/UA/OA, reset maps and exact
//! derivatives, all implementing the paper *Global-position tracking control of multi-domain
//! planar bipedal walking* as fixed by `SPEC.md`. The planner and the simulator both use this
//! crate, so a gait the planner finds is a gait the simulator walks.
//!
//! Layout: [`robot`] (immutable [`RobotModel`]), [`kinematics`], [`dynamics`], [`domain`],
//! [`reset`], [`derivatives`], [`urdf`]. Model code is generic in the scalar ([`Scalar`]) so that
//! dual numbers give exact derivatives of exactly the code that is simulated.

pub mod bezier;
pub mod controller;
pub mod dense;
pub mod derivatives;
pub mod domain;
pub mod dynamics;
pub mod error;
pub mod gait;
pub mod integrator;
pub mod kinematics;
pub mod outputs;
pub mod reset;
pub mod robot;
pub mod schema;
pub mod simulate;
pub mod stability;
pub mod trace;
pub mod urdf;
pub mod verify;

pub use domain::Domain;
pub use error::{Result, SimError};
pub use kinematics::{ContactPoint, Kinematics, VectorQ, VectorU, NQ, NU};
pub use robot::RobotModel;

/// The scalar of the model code: `f64`, or a num-dual number for exact derivatives.
pub trait Scalar: nalgebra::RealField + Copy {}
impl<T: nalgebra::RealField + Copy> Scalar for T {}
