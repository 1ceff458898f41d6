//! # gaitlab
//!
//! Plans, verifies and simulates multi-domain walking gaits (FA → UA → OA) of planar bipedal
//! robots, after *Global-position tracking control of multi-domain planar bipedal walking*.
//! This crate is the facade and the `gaitlab` command line; the model and simulator live in
//! [`sim`] (crate `gaitlab-sim`), the gait planner in [`planner`] (crate `gaitlab-planner`).

pub use gaitlab_planner as planner;
pub use gaitlab_sim as sim;

pub mod batch;
pub mod cli;
pub mod commands;
pub mod error;
pub mod figures;
pub mod files;
pub mod library;
pub mod logging;
