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
    /// Walk a gait under the paper's controller and report tracking, switching times and
    /// violations (exit 1 when the robot falls or a violation occurs).
    Simulate(SimulateArgs),
    /// Plan a periodic gait by direct collocation (SPEC §7; defaults = benchmark P1) and write
    /// it with the planner's record (exit 1 when the solver does not converge; the best iterate
    /// is written all the same).
    Plan(PlanArgs),
    /// Check a gait from its file alone: impact invariance (Eq. 12) at every switch, switching
    /// at the desired moments, periodicity, contact, friction, limits, clearance and admissible
    /// impacts on the reconstructed orbit (exit 1 naming what fails); with --stability, the
    /// eigenvalues of the linearized step-to-step map.
    Verify(VerifyArgs),
    /// The paper's experiment end to end: verify the shipped P1 gait, walk it 40 steps from a
    /// 0.05 m global-position error, print the tracking and stability report (exit 0 when the
    /// gait verifies and the walk converges to the desired trajectory).
    Reproduce(ReproduceArgs),
    /// Evaluate gaits × scenarios (initial errors, pushes, mass and inertia mismatch, ground
    /// offsets) in parallel: one row per pair in CSV and JSON lines, a summary table, a
    /// progress bar on a terminal. `gaitlab batch merge` combines the outputs of shards.
    Batch(BatchArgs),
    /// Gait libraries: plan a family over speeds by continuation, verify each member, write
    /// one gait file per member and an index.
    #[command(subcommand)]
    Library(LibraryCommand),
    /// Draw the figures of a trace (SPEC §8 CSV): the paper's Figs. 3 and 4, torques, contact
    /// forces, tracking errors, a stick-figure strip and an HTML animation of the walk.
    Plot(PlotArgs),
}

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Trace file written by `gaitlab simulate --trace`.
    pub trace: PathBuf,
    /// The gait that was walked, for x_d(t); without it x_d is fitted to the FA rows
    /// (x_b − y₀ = v t + x₀ holds there exactly).
    #[arg(long, value_name = "GAIT.json")]
    pub gait: Option<PathBuf>,
    /// The step drawn as a stick-figure strip.
    #[arg(long, default_value_t = 0)]
    pub step: usize,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

#[derive(Subcommand, Debug)]
pub enum LibraryCommand {
    /// Plan members at speeds A, A + STEP, …, B, each warm-started from its neighbour (a step
    /// that does not verify is retried through the midpoint speed, twice at most), verify them
    /// and write DIR/<robot>-v<speed>.json and DIR/index.json (exit 1 when a member does not
    /// verify).
    Build(LibraryBuildArgs),
    /// Draw a library against speed: objective, step length, durations and ρ
    /// (writes DIR/library.svg unless --out is given).
    Plot(LibraryPlotArgs),
}

#[derive(Args, Debug)]
pub struct LibraryPlotArgs {
    /// The library folder (holding index.json).
    pub dir: PathBuf,
    /// Where to write the SVG.
    #[arg(long, value_name = "FILE.svg")]
    pub out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct LibraryBuildArgs {
    /// Speeds A:B:STEP (m/s), inclusive.
    #[arg(long, value_name = "A:B:STEP")]
    pub speeds: String,
    /// x_0 of every member (m).
    #[arg(long, default_value_t = -0.14, allow_hyphen_values = true)]
    pub x0: f64,
    #[arg(long, default_value_t = 10)]
    pub intervals: usize,
    #[arg(long, default_value_t = 5)]
    pub bezier_order: usize,
    /// SQP iterations per member at most.
    #[arg(long, default_value_t = 40)]
    pub max_iterations: usize,
    #[command(flatten)]
    pub solver: SolverArgs,
    /// Warm start the member nearest this gait's speed from it (else the member nearest
    /// 0.2 m/s from the automatic seed, as `gaitlab plan` without --init does); the others
    /// continue outward from their neighbours. A member at the gait's own speed, x_0, margins and
    /// transcription is the gait itself.
    #[arg(long, value_name = "GAIT.json")]
    pub init: Option<PathBuf>,
    /// Skip each member's ρ and Poincaré spectral radius.
    #[arg(long)]
    pub no_stability: bool,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct BatchArgs {
    #[command(subcommand)]
    pub command: Option<BatchCommand>,
    #[command(flatten)]
    pub run: BatchRunArgs,
}

#[derive(Subcommand, Debug)]
pub enum BatchCommand {
    /// Combine the JSON-lines outputs of shards into the rows of the unsharded run.
    Merge(MergeArgs),
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The shards' `.jsonl` files, in any order.
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Output prefix: writes PREFIX.csv and PREFIX.jsonl.
    #[arg(long, value_name = "PREFIX")]
    pub out: PathBuf,
}

#[derive(Args, Debug)]
pub struct BatchRunArgs {
    /// Gait files (gaitlab.gait/1).
    pub gaits: Vec<PathBuf>,
    /// A library index (from `gaitlab library build`) whose members to evaluate.
    #[arg(long, value_name = "DIR/index.json", conflicts_with = "gaits")]
    pub index: Option<PathBuf>,
    /// Steps per walk.
    #[arg(long, default_value_t = 40)]
    pub steps: usize,
    /// Initial global-position errors (m), comma separated.
    #[arg(
        long,
        default_value = "0",
        value_name = "E1,E2,..",
        allow_hyphen_values = true
    )]
    pub initial_error: String,
    /// Hip impulses TIME:PX:PZ (s, N·s, N·s), each one scenario besides no push; repeatable.
    #[arg(long, value_name = "T:PX:PZ", allow_hyphen_values = true)]
    pub push: Vec<String>,
    /// Factors on every link mass of the simulated robot, comma separated.
    #[arg(long, default_value = "1", value_name = "S1,S2,..")]
    pub mass_scale: String,
    /// Factors on every link's pitch inertia, comma separated.
    #[arg(long, default_value = "1", value_name = "S1,S2,..")]
    pub inertia_scale: String,
    /// Heights (m) of the ground where the feet land from the first landing on (a step up or
    /// down), comma separated.
    #[arg(
        long,
        default_value = "0",
        value_name = "H1,H2,..",
        allow_hyphen_values = true
    )]
    pub ground_offset: String,
    /// In OA, torques by the QP (default: the minimum-norm solution).
    #[arg(long)]
    pub torque_qp: bool,
    /// Skip each gait's Lyapunov ratio ρ (about 0.5 s per gait).
    #[arg(long)]
    pub no_rho: bool,
    /// Worker threads (default: every core). The output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Evaluate only shard K of N (1 ≤ K ≤ N): the tasks with task mod N = K − 1.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Output prefix: writes PREFIX.csv and PREFIX.jsonl (atomically).
    #[arg(long, value_name = "PREFIX")]
    pub out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// Gait file (gaitlab.gait/1); the shipped P1 gait when absent.
    #[arg(long, value_name = "GAIT.json")]
    pub gait: Option<PathBuf>,
    /// Global-position error at the start (m): the robot starts this far ahead of x_d.
    #[arg(long, default_value_t = 0.05, allow_hyphen_values = true)]
    pub initial_error: f64,
    /// Steps to walk.
    #[arg(long, default_value_t = 40)]
    pub steps: usize,
    /// Blend the reference from the initial state over the first FA (beyond the paper, which
    /// modifies x_d in OA only).
    #[arg(long)]
    pub blend_start: bool,
    /// OA's torques by the QP that keeps limits and friction cones (the paper: minimum norm).
    #[arg(long)]
    pub torque_qp: bool,
    #[command(flatten)]
    pub sampling: StabilityArgs,
}

#[derive(Args, Debug)]
pub struct VerifyArgs {
    /// Gait file (gaitlab.gait/1).
    pub gait: PathBuf,
    /// Also report stability (SPEC §6): Lyapunov constants, the Lyapunov ratio ρ (Eq. 44) with
    /// its ingredients, the step-to-step (Poincaré) map's eigenvalues, the measured contraction.
    #[arg(long)]
    pub stability: bool,
    #[command(flatten)]
    pub sampling: StabilityArgs,
    /// PD gains K_p, K_d of the controller that walks the gait.
    #[arg(long, default_value_t = 225.0)]
    pub kp: f64,
    #[arg(long, default_value_t = 15.0)]
    pub kd: f64,
    /// Write the report as JSON here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// The perturbed walks of the stability report (deterministic for a seed).
#[derive(Args, Debug, Clone)]
pub struct StabilityArgs {
    /// Perturbed walks around the nominal orbit for ε, k_f and the switching-map bounds.
    #[arg(long, default_value_t = 16)]
    pub samples: usize,
    /// Norm of each start perturbation (m, rad, m/s, rad/s in the Poincaré section).
    #[arg(long, default_value_t = 1e-4, allow_hyphen_values = true)]
    pub radius: f64,
    /// Seed of the perturbation directions.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// How `gaitlab plan` and every member of `gaitlab library build` are solved.
#[derive(Args, Clone, Copy, Debug)]
pub struct SolverArgs {
    /// Step acceptance of the SQP: the ℓ1 merit function or the Wächter–Biegler filter
    /// (default: merit with --step-space reduced, filter with full).
    #[arg(long, value_enum)]
    pub line_search: Option<LineSearch>,
    /// Where the SQP computes its step: in the null space of the equality Jacobian (reduced
    /// SQP, dense BFGS on the 77 degrees of freedom of P1) or over all variables.
    #[arg(long, value_enum, default_value_t = StepSpaceArg::Reduced)]
    pub step_space: StepSpaceArg,
    /// Plan with the friction coefficient reduced by this fraction (cones μ(1 − m)), so the
    /// closed loop has friction to spare away from the orbit.
    #[arg(long, default_value_t = 0.0)]
    pub friction_margin: f64,
    /// Plan with the torque limits reduced by this fraction.
    #[arg(long, default_value_t = 0.0)]
    pub torque_margin: f64,
    /// Plan with every joint this far (rad) inside its limits: away from the straight knee,
    /// where the decoupling matrix is singular.
    #[arg(long, default_value_t = 0.0)]
    pub joint_margin: f64,
    /// Plan with both knees this far (rad) above their lower limit, planar7's straight and
    /// singular leg (0: SPEC's P1 to the letter, whose optimum from the seed comes within 0.044
    /// rad and cannot be tracked from the paper's 5 cm initial error; README, "The planner").
    #[arg(long, default_value_t = gaitlab_planner::problem::KNEE_MARGIN)]
    pub knee_margin: f64,
    /// The line search compares against the largest merit of the last N iterates (1: the
    /// monotone Armijo test). More lets the SQP leave the seed's basin of the flat optimum:
    /// P1 with 3 ends at 44 % of the default's cost in 4.5 times the iterations (README).
    #[arg(long, default_value_t = 1)]
    pub nonmonotone: usize,
    /// The proximal term p·I added to the first reduced Hessian (reduced space; default 1e-3)
    /// or to every full-space Hessian (default 1e-2). Larger keeps a warm start on its
    /// neighbour's branch of optima: with 0.1 the 0.25 m/s warm start from P1 converges in 8
    /// iterations instead of 15, to a gait 12 % costlier (README, "The planner").
    #[arg(long)]
    pub proximal: Option<f64>,
    /// How the reduced space's dense QP is solved: the dual active-set method, or clarabel's
    /// interior-point method on screened rows.
    #[arg(long, value_enum, default_value_t = ReducedQpArg::ActiveSet)]
    pub reduced_qp: ReducedQpArg,
}

/// `gaitlab plan --reduced-qp`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReducedQpArg {
    ActiveSet,
    InteriorPoint,
}

/// `gaitlab plan --step-space`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepSpaceArg {
    Reduced,
    Full,
}

/// `gaitlab plan --line-search`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineSearch {
    Filter,
    Merit,
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// Average speed v of x_d(t) = v t + x_0 (m/s).
    #[arg(long, default_value_t = 0.2, allow_hyphen_values = true)]
    pub speed: f64,
    /// x_0 of x_d(t): the hip's position relative to the stance toe at step start (m).
    #[arg(long, default_value_t = -0.14, allow_hyphen_values = true)]
    pub x0: f64,
    /// Hermite–Simpson intervals per domain.
    #[arg(long, default_value_t = 10)]
    pub intervals: usize,
    /// Order M of the Bézier polynomials.
    #[arg(long, default_value_t = 5)]
    pub bezier_order: usize,
    /// SQP iterations at most.
    #[arg(long, default_value_t = 200)]
    pub max_iterations: usize,
    #[command(flatten)]
    pub solver: SolverArgs,
    /// Warm start from this gait (e.g. one planned at a neighbouring speed).
    #[arg(long, value_name = "GAIT.json")]
    pub init: Option<PathBuf>,
    /// Without --init: the speed (m/s) the automatic seed is built and planned at. Away from
    /// it the plan is continued to --speed in warm-started stages (the seed is tuned at P1's
    /// speed; planned directly from their own seeds, 0.15 and 0.30–0.60 m/s do not converge).
    #[arg(long, default_value_t = 0.2, conflicts_with = "init")]
    pub seed_speed: f64,
    /// The largest speed change (m/s) of one continuation stage.
    #[arg(long, default_value_t = 0.05, conflicts_with = "init")]
    pub continuation_step: f64,
    /// Where to write the gait (gaitlab.gait/1), atomically.
    #[arg(long, value_name = "GAIT.json")]
    pub out: PathBuf,
    /// Print no iteration log.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Gait file (gaitlab.gait/1).
    pub gait: PathBuf,
    /// Steps to walk.
    #[arg(long, default_value_t = 40)]
    pub steps: usize,
    /// Global-position error at the start (m): the robot starts this far ahead of x_d.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub initial_error: f64,
    /// JSON file {"q": [9 values], "dq": [9 values]} added to the nominal initial state.
    #[arg(long, value_name = "FILE")]
    pub state_offset: Option<PathBuf>,
    /// Impulse at the hip, TIME:PX:PZ (s, N·s, N·s); repeatable.
    #[arg(long, value_name = "T:PX:PZ", allow_hyphen_values = true)]
    pub push: Vec<String>,
    /// Track the original x_d in OA instead of the modified x̄_d.
    #[arg(long)]
    pub no_modified_xd: bool,
    /// Also blend the reference from the initial state over the first FA (as x̄_d does in OA),
    /// so that an initial error is taken out smoothly.
    #[arg(long)]
    pub blend_start: bool,
    /// In OA, choose torques by a QP that also keeps them within limits and the contact forces
    /// in their friction cones (default: the minimum-norm solution).
    #[arg(long)]
    pub torque_qp: bool,
    /// PD gains K_p, K_d for every domain.
    #[arg(long, default_value_t = 225.0)]
    pub kp: f64,
    #[arg(long, default_value_t = 15.0)]
    pub kd: f64,
    /// Skip the stability report that ends every run (Lyapunov constants, the Lyapunov ratio
    /// ρ, step-to-step map eigenvalues, measured contraction; about 3 s).
    #[arg(long)]
    pub no_stability: bool,
    #[command(flatten)]
    pub sampling: StabilityArgs,
    /// Write the trace (SPEC §8 CSV) here.
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    /// Write the figures of the walk into this folder (as `gaitlab plot`).
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Write the report as JSON here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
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
