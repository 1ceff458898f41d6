//! The robot model: its description, planar kinematics, rigid-body dynamics, the friction cones
//! of each domain's contacts, the reset maps of Eq. (5) and their exact derivatives. Immutable
//! data ([`robot::RobotModel`]) beside functions of the state; generic in the scalar so that dual
//! numbers differentiate exactly the code that is simulated.

pub mod dense;
pub mod derivatives;
pub mod domain;
pub mod dynamics;
pub mod kinematics;
pub mod reset;
pub mod robot;
pub mod urdf;
