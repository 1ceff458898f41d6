//! The paper's controller: Bézier polynomials (Eq. 8), the virtual constraints and their errors
//! (Eqs. 6–11) and input-output linearizing control (Eqs. 13–14).

pub mod bezier;
pub mod controller;
pub mod outputs;
