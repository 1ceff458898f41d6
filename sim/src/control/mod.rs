//! The paper's controller: Bézier polynomials (Eq. 8), the virtual constraints and their errors
//! (Eqs. 6–11), input-output linearizing control (Eqs. 13–14) and its torque QP for OA.

pub mod bezier;
pub mod controller;
pub mod outputs;
pub mod torque_qp;
