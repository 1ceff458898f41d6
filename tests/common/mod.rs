//! What the command-line tests share: running the built binary, and the shipped P1 gait.
#![allow(dead_code)] // each test binary uses its own part

pub mod sandbox;

use std::process::{Command, Output};

/// Runs `gaitlab` with `args` and returns its exit status and output.
pub fn gaitlab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(args)
        .output()
        .expect("the gaitlab binary runs")
}

/// The shipped F1 member `name` (e.g. `v0.30`).
pub fn f1(name: &str) -> String {
    format!(
        "{}/gaits/f1/planar7-{name}.json",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// The shipped P1 gait file.
pub fn p1() -> String {
    format!("{}/gaits/p1-planar7-v0.20.json", env!("CARGO_MANIFEST_DIR"))
}

/// planar7 with a torso 30 % heavier, written to `dir/heavy.json`: a robot whose own seed does
/// not converge (a numerical failure after 188 iterations, measured), while P1 warm-starts it.
pub fn heavy_robot(dir: &std::path::Path) -> (gaitlab::sim::RobotModel, std::path::PathBuf) {
    let mut robot = gaitlab::sim::RobotModel::planar7();
    robot.name = "planar7-heavy".into();
    robot.torso.mass *= 1.3;
    let path = dir.join("heavy.json");
    std::fs::write(&path, robot.to_json()).unwrap();
    (robot, path)
}
