//! Command-line definition (clap).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "gaitlab",
    version,
    about = "Plan, verify and simulate multi-domain walking gaits of planar bipeds"
)]
pub struct Cli {
    /// Robot file (gaitlab.robot/1 JSON); the built-in planar7 when absent.
    #[arg(long, global = true, value_name = "FILE")]
    pub robot: Option<PathBuf>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Inspect, export and evaluate the robot model.
    #[command(subcommand)]
    Robot(RobotCommand),
}

#[derive(Subcommand, Debug)]
pub enum RobotCommand {
    /// Print the robot file (edit a copy and pass it with --robot).
    Show(OutArgs),
    /// Export a URDF of the robot (floating base as prismatic x, prismatic z, revolute +y).
    Urdf(OutArgs),
    /// Evaluate the model at one state and print it as JSON: M, bias c, contact kinematics,
    /// and with --domain the constrained accelerations and contact forces.
    Eval(EvalArgs),
}

#[derive(Args, Debug)]
pub struct OutArgs {
    /// Write to this file (atomically) instead of standard output.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Configuration q0..q8, comma separated (default: standing).
    #[arg(long, value_name = "Q0,..,Q8", allow_hyphen_values = true)]
    pub q: Option<String>,
    /// Velocity dq0..dq8, comma separated (default: zero).
    #[arg(long, value_name = "DQ0,..,DQ8", allow_hyphen_values = true)]
    pub dq: Option<String>,
    /// Domain whose constrained dynamics to solve: FA, UA or OA.
    #[arg(long)]
    pub domain: Option<gaitlab_sim::Domain>,
    /// Joint torques u0..u5 for --domain (default: zero).
    #[arg(
        long,
        value_name = "U0,..,U5",
        allow_hyphen_values = true,
        requires = "domain"
    )]
    pub u: Option<String>,
}
