//! One module per command group.

pub mod batch;
pub mod library;
pub mod plan;
pub mod plot;
pub mod reproduce;
pub mod robot;
pub mod simulate;
pub mod verify;

use std::path::Path;

use gaitlab_sim::RobotModel;

use crate::error::CliError;

/// The robot of `--robot FILE`, or the built-in planar7.
pub fn load_robot(path: Option<&Path>) -> Result<RobotModel, CliError> {
    match path {
        Some(p) => RobotModel::from_file(p)
            .map_err(|e| CliError::BadInput(format!("{}: {e}", p.display()))),
        None => Ok(RobotModel::planar7()),
    }
}

/// Parses a comma-separated list of exactly `n` finite numbers for the option `name`.
pub fn parse_vector(name: &str, text: &str, n: usize) -> Result<Vec<f64>, CliError> {
    let values = text
        .split(',')
        .map(|s| {
            let s = s.trim();
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    CliError::BadInput(format!("--{name}: `{s}` is not a finite number"))
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    if values.len() != n {
        return Err(CliError::BadInput(format!(
            "--{name}: expected {n} comma-separated values, got {}",
            values.len()
        )));
    }
    Ok(values)
}
