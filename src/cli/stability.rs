//! `gaitlab stability …`: the arguments.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use super::values::positive;

#[derive(Subcommand, Debug)]
pub enum StabilityCommand {
    /// Map the Poincaré radius, ρ_cert and the paper's ρ over K_p × K_d (every domain the same
    /// gains); writes PREFIX.csv and PREFIX.svg.
    #[command(
        after_help = "Example:\n  gaitlab stability sweep gaits/p1-planar7-v0.20.json --kp 25,100,225,400 --kd 5,15 --out p1-gains"
    )]
    Sweep(SweepArgs),
}

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// The gait file.
    pub gait: PathBuf,
    /// Proportional gains K_p (1/s², each > 0), comma-separated.
    #[arg(long, required = true, value_name = "KP1,KP2,..", value_delimiter = ',',
          allow_negative_numbers = true, value_parser = positive)]
    pub kp: Vec<f64>,
    /// Derivative gains K_d (1/s, each > 0), comma-separated.
    #[arg(long, required = true, value_name = "KD1,KD2,..", value_delimiter = ',',
          allow_negative_numbers = true, value_parser = positive)]
    pub kd: Vec<f64>,
    /// Output prefix: writes PREFIX.csv and PREFIX.svg.
    #[arg(long, value_name = "PREFIX")]
    pub out: PathBuf,
}
