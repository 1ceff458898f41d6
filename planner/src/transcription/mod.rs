//! The walking step as an NLP: the decision-vector index map ([`layout`]), the Hermite–Simpson
//! collocation problem of the three domains ([`problem`]) and the decision vector written back
//! as a gait file ([`solution`]).

pub mod layout;
pub mod problem;
pub mod solution;
