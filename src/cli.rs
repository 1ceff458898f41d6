//! Command-line definition (clap). Every value is typed here ([`values`]), so a malformed or
//! out-of-range value is a clap usage error naming its option, exit 2.

pub mod stability;
pub mod values;

use std::path::PathBuf;

use clap::{ArgAction, Args, Parser, Subcommand};

pub use stability::{StabilityCommand, SweepArgs};
use values::{finite, positive, whole, HipPush, Shard, SpeedRange};

/// Most steps of one walk (clap refuses more): its per-step summaries and trace are kept in
/// memory, so this bounds a run's memory (see `batch::MAX_WALK_STEPS`).
pub const MAX_STEPS: u64 = crate::batch::MAX_WALK_STEPS as u64;
/// Most perturbed walks of a stability report.
pub const MAX_SAMPLES: u64 = 10_000;
/// Most worker threads of a batch.
pub const MAX_THREADS: u64 = 256;
/// Bound of the integer options the commands range-check themselves (intervals, iterations).
const LARGE: u64 = 1_000_000;

#[derive(Parser, Debug)]
#[command(
    name = "gaitlab",
    version,
    about = "Plan, verify and simulate multi-domain walking gaits of planar bipeds"
)]
pub struct Cli {
    /// Robot file (gaitlab.robot/1 JSON) of `robot`, `plan`, `library build` and `plot` without
    /// --gait; the built-in planar7 when absent. A command that reads a gait walks the gait's
    /// own robot and refuses --robot, except `simulate --model-mismatch`.
    #[arg(long, global = true, value_name = "FILE")]
    pub robot: Option<PathBuf>,
    /// More diagnostics on stderr: -v debug, -vv trace (default: the planner's iteration log
    /// and warnings). RUST_LOG, when set, chooses instead (e.g. RUST_LOG=gaitlab=debug).
    #[arg(short, long, global = true, action = ArgAction::Count)]
    pub verbose: u8,
    /// Errors only on stderr: no iteration log, no progress bar.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Inspect, export and evaluate the robot model.
    #[command(
        subcommand,
        after_help = "Example:\n  gaitlab robot show --out my-robot.json\n  gaitlab --robot my-robot.json robot eval --domain FA"
    )]
    Robot(RobotCommand),
    /// Walk a gait under the paper's controller and report tracking, switching times and
    /// violations (exit 1 when the robot falls or a violation occurs).
    #[command(
        after_help = "Example:\n  gaitlab simulate gaits/p1-planar7-v0.20.json --steps 40 --initial-error 0.05 --trace walk.csv"
    )]
    Simulate(SimulateArgs),
    /// Plan a periodic gait by direct collocation (SPEC §7; defaults = benchmark P1) and write
    /// it with the planner's record (exit 1 when the solver does not converge; the best iterate
    /// is written all the same).
    #[command(after_help = "Example:\n  gaitlab plan --speed 0.25 --out v0.25.json")]
    Plan(PlanArgs),
    /// Check a gait from its file alone: impact invariance (Eq. 12) at every switch, switching
    /// at the desired moments, periodicity, contact, friction, limits, clearance and admissible
    /// impacts on the reconstructed orbit (exit 1 naming what fails); with --stability, the
    /// eigenvalues of the linearized step-to-step map.
    #[command(
        after_help = "Example:\n  gaitlab verify gaits/p1-planar7-v0.20.json --stability --json report.json"
    )]
    Verify(VerifyArgs),
    /// The paper's experiment end to end: verify the shipped P1 gait, walk it 40 steps from a
    /// 0.05 m global-position error, print the tracking and stability report (exit 0 when the
    /// gait verifies and the walk converges to the desired trajectory).
    #[command(after_help = "Example:\n  gaitlab reproduce --steps 40 --initial-error 0.05")]
    Reproduce(ReproduceArgs),
    /// Evaluate gaits × scenarios (initial errors, pushes, mass and inertia mismatch, ground
    /// offsets) in parallel: one row per pair in CSV and JSON lines, a summary table, a
    /// progress bar on a terminal. `gaitlab batch merge` combines the outputs of shards.
    #[command(
        after_help = "Example:\n  gaitlab batch --index lib/index.json --initial-error 0,0.05 --push 0.1:5:0 --out runs\n  gaitlab batch merge runs-1.jsonl runs-2.jsonl --out runs"
    )]
    Batch(BatchArgs),
    /// Gait libraries: plan a family over speeds by continuation, verify each member, write
    /// one gait file per member and an index.
    #[command(
        subcommand,
        after_help = "Example:\n  gaitlab library build --speeds 0.15:0.30:0.05 --out lib\n  gaitlab library plot lib"
    )]
    Library(LibraryCommand),
    /// Draw the figures of a trace (SPEC §8 CSV): the paper's Figs. 3 and 4, torques, contact
    /// forces, tracking errors, a stick-figure strip and an HTML animation of the walk.
    #[command(
        after_help = "Example:\n  gaitlab plot walk.csv --gait gaits/p1-planar7-v0.20.json --out figures"
    )]
    Plot(PlotArgs),
    /// Stability of a gait over the controller's gains: the Poincaré spectral radius, the
    /// certificate's ρ_cert and the paper's ρ (Eq. 44) on a grid, as CSV and an SVG figure.
    #[command(
        subcommand,
        after_help = "Example:\n  gaitlab stability sweep gaits/p1-planar7-v0.20.json --kp 25,100,225,400 --kd 5,15 --out p1-gains"
    )]
    Stability(StabilityCommand),
}

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Trace file written by `gaitlab simulate --trace`.
    pub trace: PathBuf,
    /// The gait that was walked, for x_d(t); without it x_d is fitted to the FA rows
    /// (x_b − y₀ = v t + x₀ holds there exactly).
    #[arg(long, value_name = "GAIT.json")]
    pub gait: Option<PathBuf>,
    /// The step (counted from 0) drawn as a stick-figure strip.
    #[arg(long, default_value_t = 0, value_name = "K", allow_negative_numbers = true,
          value_parser = whole::<usize>(0, MAX_STEPS))]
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
    #[command(after_help = "Example:\n  gaitlab library build --speeds 0.15:0.30:0.05 --out lib")]
    Build(LibraryBuildArgs),
    /// Draw a library against speed: objective, step length, durations and ρ
    /// (writes DIR/library.svg unless --out is given).
    #[command(after_help = "Example:\n  gaitlab library plot lib --out family.svg")]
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
    /// Speeds A:B:STEP (m/s), A and B inclusive, at most 1000 members.
    #[arg(long, value_name = "A:B:STEP")]
    pub speeds: SpeedRange,
    /// x_0 of every member: the hip's position relative to the stance toe at step start (m;
    /// default planar7's −0.14 m scaled by the robot's standing hip height, printed).
    #[arg(long, allow_hyphen_values = true, value_parser = finite)]
    pub x0: Option<f64>,
    /// Hermite–Simpson intervals per domain (1 to 100).
    #[arg(long, default_value_t = 10, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(0, LARGE))]
    pub intervals: usize,
    /// Order M of the Bézier polynomials (3 to 12).
    #[arg(long, default_value_t = 5, value_name = "M", allow_negative_numbers = true,
          value_parser = whole::<usize>(0, LARGE))]
    pub bezier_order: usize,
    /// SQP iterations per member at most.
    #[arg(long, default_value_t = 40, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(0, LARGE))]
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
    #[command(after_help = "Example:\n  gaitlab batch merge runs-1.jsonl runs-2.jsonl --out runs")]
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
    /// Steps per walk (1 to 1000).
    #[arg(long, default_value_t = 40, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(1, MAX_STEPS))]
    pub steps: usize,
    /// Initial global-position errors (m), comma separated: the robot starts this far ahead of
    /// x_d.
    #[arg(long, default_value = "0", value_name = "E1,E2,..", value_delimiter = ',',
          allow_hyphen_values = true, value_parser = finite)]
    pub initial_error: Vec<f64>,
    /// Hip impulses TIME:PX:PZ (s, N·s, N·s), each one scenario besides no push; repeatable.
    #[arg(long, value_name = "T:PX:PZ", allow_hyphen_values = true)]
    pub push: Vec<HipPush>,
    /// Factors (> 0) on every link mass of the simulated robot, comma separated.
    #[arg(long, default_value = "1", value_name = "S1,S2,..", value_delimiter = ',',
          allow_hyphen_values = true, value_parser = positive)]
    pub mass_scale: Vec<f64>,
    /// Factors (> 0) on every link's pitch inertia of the simulated robot, comma separated.
    #[arg(long, default_value = "1", value_name = "S1,S2,..", value_delimiter = ',',
          allow_hyphen_values = true, value_parser = positive)]
    pub inertia_scale: Vec<f64>,
    /// Heights (m) of the ground where the feet land from the first landing on (a step up or
    /// down), comma separated.
    #[arg(long, default_value = "0", value_name = "H1,H2,..", value_delimiter = ',',
          allow_hyphen_values = true, value_parser = finite)]
    pub ground_offset: Vec<f64>,
    /// How OA's torques are chosen among those that give ÿ = v: nearest the gait's planned
    /// torques (the plan itself on the orbit), minimum norm (the paper), or a QP within limits
    /// and friction cones.
    #[arg(long, value_enum, default_value_t = OaTorques::Planned)]
    pub oa_torques: OaTorques,
    /// Skip each gait's Lyapunov ratio ρ, the costliest part of a short walk.
    #[arg(long)]
    pub no_rho: bool,
    /// Worker threads, 1 to 256 (default: every core). The output does not depend on it.
    #[arg(long, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(1, MAX_THREADS))]
    pub threads: Option<usize>,
    /// Evaluate only shard K of N (1 ≤ K ≤ N): the tasks with task mod N = K − 1.
    #[arg(long, value_name = "K/N", default_value = "1/1")]
    pub shard: Shard,
    /// Output prefix: writes PREFIX.csv and PREFIX.jsonl (atomically).
    #[arg(long, value_name = "PREFIX")]
    pub out: Option<PathBuf>,
    /// The global -q/--quiet, set by `main`: no progress bar.
    #[arg(skip)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// Gait file (gaitlab.gait/1); the shipped P1 gait when absent.
    #[arg(long, value_name = "GAIT.json")]
    pub gait: Option<PathBuf>,
    /// Global-position error at the start (m): the robot starts this far ahead of x_d.
    #[arg(long, default_value_t = 0.05, allow_hyphen_values = true, value_parser = finite)]
    pub initial_error: f64,
    /// Steps to walk (1 to 1000).
    #[arg(long, default_value_t = 40, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(1, MAX_STEPS))]
    pub steps: usize,
    /// The paper's settings to the letter: no blend of the reference from the initial state
    /// (the paper modifies x_d in OA only) and minimum-norm OA torques. The default blends over
    /// the first FA and follows the planned OA torques, which walks the 5 cm start with no
    /// violation (docs/decisions/005-blend-start.md).
    #[arg(long, conflicts_with = "oa_torques")]
    pub paper_literal: bool,
    /// How OA's torques are chosen among those that give ÿ = v: nearest the gait's planned
    /// torques (the plan itself on the orbit), minimum norm (the paper), or a QP within limits
    /// and friction cones.
    #[arg(long, value_enum, default_value_t = OaTorques::Planned)]
    pub oa_torques: OaTorques,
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
    /// Proportional gain K_p of the controller that walks the gait (1/s², > 0).
    #[arg(long, default_value_t = 225.0, allow_negative_numbers = true, value_parser = positive)]
    pub kp: f64,
    /// Derivative gain K_d of the controller that walks the gait (1/s, > 0).
    #[arg(long, default_value_t = 15.0, allow_negative_numbers = true, value_parser = positive)]
    pub kd: f64,
    /// Write the report as JSON (gaitlab.verify/1) here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// The perturbed walks of the stability report (deterministic for a seed).
#[derive(Args, Debug, Clone)]
pub struct StabilityArgs {
    /// Perturbed walks around the nominal orbit for ε, k_f and the switching-map bounds
    /// (1 to 10000).
    #[arg(long, default_value_t = 16, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(1, MAX_SAMPLES))]
    pub samples: usize,
    /// Norm of each start perturbation (m, rad, m/s, rad/s in the Poincaré section; > 0).
    #[arg(long, default_value_t = 1e-4, allow_hyphen_values = true, value_parser = positive)]
    pub radius: f64,
    /// Seed of the perturbation directions (0 to 2⁶⁴ − 1).
    #[arg(long, default_value_t = 1, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<u64>(0, u64::MAX))]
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
    /// Plan with the friction coefficient reduced by this fraction m, 0 ≤ m < 1 (cones
    /// μ(1 − m)), so the closed loop has friction to spare away from the orbit (0 with the
    /// torque, joint and knee margins 0: SPEC's P1 to the letter; docs/decisions/037).
    #[arg(long, default_value_t = gaitlab_planner::transcription::problem::FRICTION_MARGIN)]
    pub friction_margin: f64,
    /// Plan with the torque limits reduced by this fraction, 0 ≤ m < 1.
    #[arg(long, default_value_t = gaitlab_planner::transcription::problem::TORQUE_MARGIN)]
    pub torque_margin: f64,
    /// Plan with every joint this far (rad) inside its limits: away from the straight knee,
    /// where the decoupling matrix is singular.
    #[arg(long, default_value_t = gaitlab_planner::transcription::problem::JOINT_MARGIN)]
    pub joint_margin: f64,
    /// Plan with both knees this far (rad) above their lower limit, planar7's straight and
    /// singular leg (0: SPEC's P1 to the letter, whose optimum from the seed comes close to the
    /// straight knee and cannot be tracked from the paper's 5 cm initial error;
    /// docs/decisions/014-knee-margin.md).
    #[arg(long, default_value_t = gaitlab_planner::transcription::problem::KNEE_MARGIN)]
    pub knee_margin: f64,
    /// Plan every touch-down transversal: the landing point (the swing heel at UA → OA, the
    /// swing toe at OA → FA) moves down at least this fast (m/s, SPEC §3; 0 allows grazing
    /// strikes, which the simulator's height guards cannot walk robustly; at most the robot's
    /// free-fall speed from its hip height).
    #[arg(long, default_value_t = gaitlab_sim::files::gait::TOUCHDOWN_SPEED,
          allow_hyphen_values = true)]
    pub touchdown_speed: f64,
    /// The swing toe's least height at the end of FA (m; default planar7's 0.03 m scaled by
    /// the robot's standing hip height, printed), ≥ 0.
    #[arg(long, allow_hyphen_values = true)]
    pub toe_clearance: Option<f64>,
    /// The line search compares against the largest merit of the last N iterates (1: the
    /// monotone Armijo test). More lets the SQP leave the seed's basin of the flat optimum,
    /// at the price of more iterations (README).
    #[arg(long, default_value_t = 1, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(0, LARGE))]
    pub nonmonotone: usize,
    /// The proximal term p·I added to the first reduced Hessian (reduced space; default 1e-2)
    /// or to every full-space Hessian (default 1e-2); dimensionless, ≥ 0. Larger keeps a warm
    /// start on its neighbour's branch of optima, converging in fewer iterations to a
    /// costlier gait (docs/decisions/020-first-hessian-proximal-term.md).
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

/// `--oa-torques`: how the controller picks OA's torques among those that give ÿ = v (SPEC §5;
/// FA and UA have one solution).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum OaTorques {
    /// Nearest the gait's planned torques: the plan itself on the orbit (the default).
    Planned,
    /// Minimum norm, the paper's rule (which need not keep the planned cones and limits).
    MinimumNorm,
    /// A QP that keeps torque limits and friction cones (clarabel).
    Qp,
}

impl OaTorques {
    pub fn solver(self) -> gaitlab_sim::control::controller::TorqueSolver {
        use gaitlab_sim::control::controller::TorqueSolver;
        match self {
            OaTorques::Planned => TorqueSolver::Planned,
            OaTorques::MinimumNorm => TorqueSolver::MinimumNorm,
            OaTorques::Qp => TorqueSolver::Qp,
        }
    }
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
    /// x_0 of x_d(t): the hip's position relative to the stance toe at step start (m;
    /// default planar7's −0.14 m scaled by the robot's standing hip height, printed).
    #[arg(long, allow_hyphen_values = true)]
    pub x0: Option<f64>,
    /// Hermite–Simpson intervals per domain (1 to 100).
    #[arg(long, default_value_t = 10, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(0, LARGE))]
    pub intervals: usize,
    /// Order M of the Bézier polynomials (3 to 12).
    #[arg(long, default_value_t = 5, value_name = "M", allow_negative_numbers = true,
          value_parser = whole::<usize>(0, LARGE))]
    pub bezier_order: usize,
    /// SQP iterations at most.
    #[arg(long, default_value_t = 200, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(0, LARGE))]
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
    /// The global -q/--quiet, set by `main`: no per-stage lines on stdout.
    #[arg(skip)]
    pub quiet: bool,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Gait file (gaitlab.gait/1).
    pub gait: PathBuf,
    /// Steps to walk (1 to 1000).
    #[arg(long, default_value_t = 40, value_name = "N", allow_negative_numbers = true,
          value_parser = whole::<usize>(1, MAX_STEPS))]
    pub steps: usize,
    /// Global-position error at the start (m): the robot starts this far ahead of x_d.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = finite)]
    pub initial_error: f64,
    /// JSON file {"q": [9 values], "dq": [9 values]} added to the nominal initial state.
    #[arg(long, value_name = "FILE")]
    pub state_offset: Option<PathBuf>,
    /// Impulse at the hip, TIME:PX:PZ (s, N·s, N·s); repeatable.
    #[arg(long, value_name = "T:PX:PZ", allow_hyphen_values = true)]
    pub push: Vec<HipPush>,
    /// Track the original x_d in OA instead of the modified x̄_d.
    #[arg(long)]
    pub no_modified_xd: bool,
    /// Also blend the reference from the initial state over the first FA (as x̄_d does in OA),
    /// so that an initial error is taken out smoothly.
    #[arg(long)]
    pub blend_start: bool,
    /// How OA's torques are chosen among those that give ÿ = v: nearest the gait's planned
    /// torques (the plan itself on the orbit), minimum norm (the paper), or a QP within limits
    /// and friction cones.
    #[arg(long, value_enum, default_value_t = OaTorques::Planned)]
    pub oa_torques: OaTorques,
    /// Proportional gain K_p of every domain (1/s², > 0).
    #[arg(long, default_value_t = 225.0, allow_negative_numbers = true, value_parser = positive)]
    pub kp: f64,
    /// Derivative gain K_d of every domain (1/s, > 0).
    #[arg(long, default_value_t = 15.0, allow_negative_numbers = true, value_parser = positive)]
    pub kd: f64,
    /// Walk the gait on the --robot plant instead of the gait's own robot: a deliberate
    /// model-mismatch study (the report names both robots).
    #[arg(long)]
    pub model_mismatch: bool,
    /// A fall is the hip below this height (m, > 0; default planar7's 0.45 m scaled by the
    /// robot's standing hip height, printed).
    #[arg(long, allow_negative_numbers = true, value_parser = positive)]
    pub fall_height: Option<f64>,
    /// Skip the stability report that ends every run (Lyapunov constants, the Lyapunov ratio
    /// ρ, step-to-step map eigenvalues, measured contraction), the costliest part of a short
    /// walk.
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
    /// Write the report as JSON (gaitlab.simulate/1) here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
pub enum RobotCommand {
    /// Print the robot file (edit a copy and pass it with --robot).
    #[command(after_help = "Example:\n  gaitlab robot show --out my-robot.json")]
    Show(OutArgs),
    /// Export a URDF of the robot (floating base as prismatic x, prismatic z, revolute +y).
    #[command(
        after_help = "Example:\n  gaitlab --robot my-robot.json robot urdf --out my-robot.urdf"
    )]
    Urdf(OutArgs),
    /// Evaluate the model at one state and print it as JSON (gaitlab.robot-eval/1): M, bias c,
    /// contact kinematics, and with --domain the constrained accelerations and contact forces.
    #[command(
        after_help = "Example:\n  gaitlab robot eval --q 0,0.8,0,0.2,-0.4,0.2,0.2,-0.4,0.2 --domain FA --u 0,0,0,0,0,0"
    )]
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
    /// Configuration q0..q8, nine comma-separated values (m for x_b, z_b; rad for the angles;
    /// default: standing).
    #[arg(long, value_name = "Q0,..,Q8", allow_hyphen_values = true, value_delimiter = ',',
          value_parser = finite)]
    pub q: Option<Vec<f64>>,
    /// Velocity dq0..dq8, nine comma-separated values (m/s, rad/s; default: zero).
    #[arg(long, value_name = "DQ0,..,DQ8", allow_hyphen_values = true, value_delimiter = ',',
          value_parser = finite)]
    pub dq: Option<Vec<f64>>,
    /// Domain whose constrained dynamics to solve: FA, UA or OA.
    #[arg(long)]
    pub domain: Option<gaitlab_sim::Domain>,
    /// Joint torques u0..u5 for --domain, six comma-separated values (N·m; default: zero).
    #[arg(long, value_name = "U0,..,U5", allow_hyphen_values = true, value_delimiter = ',',
          value_parser = finite, requires = "domain")]
    pub u: Option<Vec<f64>>,
}
