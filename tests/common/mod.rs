//! What the command-line tests share: running the built binary, and the shipped P1 gait.
#![allow(dead_code)] // each test binary uses its own part

use std::process::{Command, Output};

/// Runs `gaitlab` with `args` and returns its exit status and output.
pub fn gaitlab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(args)
        .output()
        .expect("the gaitlab binary runs")
}

/// The shipped P1 gait file.
pub fn p1() -> String {
    format!("{}/gaits/p1-planar7-v0.20.json", env!("CARGO_MANIFEST_DIR"))
}
