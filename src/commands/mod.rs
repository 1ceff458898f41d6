//! One module per command group.

pub mod batch;
pub mod library;
pub mod plan;
pub mod plot;
pub mod reproduce;
pub mod robot;
pub mod simulate;
pub mod stability;
pub mod verify;

use std::path::Path;

use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::RobotModel;

use crate::error::CliError;

/// The shipped P1 gait, built into the binary so that `reproduce` runs from any directory and
/// `plan` can warm-start another robot from it when that robot's own seed fails.
pub const SHIPPED_P1: &str = include_str!("../../gaits/p1-planar7-v0.20.json");

/// The robot of `--robot FILE`. The model's errors name the file; a message that does not
/// (an I/O error) gets it in front.
pub fn load_robot(path: &Path) -> Result<RobotModel, CliError> {
    RobotModel::from_file(path).map_err(|e| CliError::BadInput(with_path(path, e.to_string())))
}

/// `message` with `path` in front, unless it names the path already.
pub fn with_path(path: &Path, message: String) -> String {
    let shown = path.display().to_string();
    if message.contains(&shown) {
        message
    } else {
        format!("{shown}: {message}")
    }
}

/// Checks that the option `name` got exactly `n` values (clap parsed each as a finite number).
pub fn exactly(name: &str, values: &[f64], n: usize) -> Result<Vec<f64>, CliError> {
    if values.len() != n {
        return Err(CliError::BadInput(format!(
            "--{name}: expected {n} comma-separated values, got {}",
            values.len()
        )));
    }
    Ok(values.to_vec())
}

/// The gait file at `path`; its errors name the file once.
pub fn load_gait(path: &Path) -> Result<Gait, CliError> {
    Gait::from_file(path).map_err(|e| CliError::BadInput(with_path(path, e.to_string())))
}
