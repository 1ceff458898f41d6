//! Versioned file types: the gait file, the simulation trace and the schema check they share
//! (SPEC §8).

pub mod gait;
pub mod schema;
pub mod trace;
