//! `gaitlab plan`: plan a gait by direct collocation and write it with the planner's record.

use gaitlab_planner::problem::{GaitProblem, Margins};
use gaitlab_planner::seed::{from_gait, seed, simulated_seed, SeedShape};
use gaitlab_planner::solution::to_gait;
use gaitlab_planner::sqp::{
    solve, Globalization, IterationLog, ReducedQpMethod, SqpSettings, SqpStatus, StepSpace,
};
use gaitlab_sim::analysis::verify::{verify, VerifyTolerances};
use gaitlab_sim::files::gait::{Gait, PlannerRecord};
use gaitlab_sim::hybrid::SimOptions;
use gaitlab_sim::RobotModel;

use crate::cli::{LineSearch, PlanArgs, ReducedQpArg, SolverArgs, StepSpaceArg};
use crate::error::CliError;
use crate::files::write_atomic;

/// Checks the arguments; the error names the option, the value and what was expected.
pub fn check(model: &RobotModel, args: &PlanRequest) -> Result<(), CliError> {
    let bad = |name: &str, value: String, expected: &str| {
        Err(CliError::BadInput(format!(
            "--{name} {value}: expected {expected}"
        )))
    };
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return bad("speed", args.speed.to_string(), "a finite speed > 0 (m/s)");
    }
    if !(args.x0.is_finite() && args.x0 < 0.0) {
        return bad(
            "x0",
            args.x0.to_string(),
            "a finite position < 0 (m): the hip starts behind the stance toe",
        );
    }
    if !(1..=100).contains(&args.intervals) {
        return bad("intervals", args.intervals.to_string(), "1 to 100");
    }
    if !(3..=12).contains(&args.bezier_order) {
        return bad("bezier-order", args.bezier_order.to_string(), "3 to 12");
    }
    if args.max_iterations == 0 {
        return bad("max-iterations", "0".into(), "at least 1");
    }
    if args.solver.nonmonotone == 0 {
        return bad("nonmonotone", "0".into(), "at least 1 (1: monotone)");
    }
    if let Some(p) = args
        .solver
        .proximal
        .filter(|p| !(p.is_finite() && *p >= 0.0))
    {
        return bad("proximal", p.to_string(), "a finite number ≥ 0");
    }
    for (name, v) in [
        ("friction-margin", args.solver.friction_margin),
        ("torque-margin", args.solver.torque_margin),
    ] {
        if !(0.0..1.0).contains(&v) {
            return bad(name, v.to_string(), "a fraction in [0, 1)");
        }
    }
    let half_range = 0.5 * model.narrowest_joint_range();
    for (name, v) in [
        ("joint-margin", args.solver.joint_margin),
        ("knee-margin", args.solver.knee_margin),
    ] {
        if v.is_nan() || v < 0.0 || v >= half_range {
            return bad(
                name,
                v.to_string(),
                &format!("rad in [0, {half_range}) (half the narrowest joint range)"),
            );
        }
    }
    Ok(())
}

fn status_name(s: SqpStatus) -> &'static str {
    match s {
        SqpStatus::Converged => "converged",
        SqpStatus::IterationLimit => "iteration_limit",
        SqpStatus::LocallyInfeasible => "locally_infeasible",
        SqpStatus::NumericalFailure => "numerical_failure",
    }
}

/// What to plan (the options of `gaitlab plan` other than files).
#[derive(Clone, Debug)]
pub struct PlanRequest {
    pub speed: f64,
    pub x0: f64,
    pub intervals: usize,
    pub bezier_order: usize,
    pub max_iterations: usize,
    pub solver: SolverArgs,
}

/// A planned gait (with its planner record) and how the solve went.
pub struct Planned {
    pub gait: Gait,
    pub log: Vec<IterationLog>,
    pub status: SqpStatus,
    pub seconds: f64,
}

/// The initial guess: the `init` gait walked and resampled (`label` names it in errors), else
/// the simulated seed, else (when the seed's gait cannot walk a step) the kinematic seed.
///
/// A gait planned for another robot (other parameters of the same 7-link topology) is walked on
/// its own robot and resampled as it is: its motion, not its dynamics, is the warm start, which
/// the SQP then makes the plan's robot's. Measured (README, "The planner"): torso 30 % heavier,
/// whose own seed fails, converged from P1 in 15 iterations; legs 15 % longer or shorter in 18
/// and 19, at 46 % and 43 % of the cost their own seeds reach.
fn initial_guess(
    problem: &GaitProblem,
    req: &PlanRequest,
    init: Option<(&Gait, &str)>,
) -> Result<Vec<f64>, CliError> {
    let shape = SeedShape::for_speed(req.speed, req.x0);
    match init {
        Some((gait, label)) => from_gait(problem, gait).map_err(|e| {
            CliError::BadInput(format!("{label}: the gait does not walk one step ({e})"))
        }),
        None => Ok(simulated_seed(problem, &shape).unwrap_or_else(|_| seed(problem, &shape))),
    }
}

/// Plans one gait (SPEC §7) from `init` or the seed, and records its verification (SPEC §8).
pub fn plan_gait(
    model: RobotModel,
    req: &PlanRequest,
    init: Option<(&Gait, &str)>,
) -> Result<Planned, CliError> {
    let mut problem = GaitProblem::new(model, req.speed, req.x0, req.intervals, req.bezier_order);
    problem.margins = Margins {
        friction: req.solver.friction_margin,
        torque: req.solver.torque_margin,
        joint: req.solver.joint_margin,
        knee: req.solver.knee_margin,
    };
    let x = initial_guess(&problem, req, init)?;
    let space = match req.solver.step_space {
        StepSpaceArg::Reduced => StepSpace::Reduced,
        StepSpaceArg::Full => StepSpace::Full,
    };
    let defaults = GaitProblem::sqp_settings(space, req.max_iterations);
    let settings = SqpSettings {
        globalization: match req.solver.line_search {
            Some(LineSearch::Filter) => Globalization::Filter,
            Some(LineSearch::Merit) => Globalization::Merit,
            None => defaults.globalization,
        },
        nonmonotone: req.solver.nonmonotone,
        proximal: req.solver.proximal.unwrap_or(defaults.proximal),
        reduced_qp: match req.solver.reduced_qp {
            ReducedQpArg::ActiveSet => ReducedQpMethod::ActiveSet,
            ReducedQpArg::InteriorPoint => ReducedQpMethod::InteriorPoint,
        },
        ..defaults
    };
    let start = std::time::Instant::now();
    let result = solve(&problem, &x, &settings);
    let seconds = start.elapsed().as_secs_f64();
    let mut gait = to_gait(&problem, &result.x);
    gait.planner = Some(PlannerRecord {
        status: status_name(result.status).into(),
        iterations: result.log.len(),
        objective: result.objective,
        violation: result.violation,
        optimality: result.optimality,
        intervals: req.intervals,
        bezier_order: req.bezier_order,
        friction_margin: req.solver.friction_margin,
        torque_margin: req.solver.torque_margin,
        joint_margin: req.solver.joint_margin,
        knee_margin: req.solver.knee_margin,
        proximal: req.solver.proximal,
        continuation: Vec::new(),
    });
    gait.validate().map_err(|e| {
        CliError::Failed(format!(
            "the planner's last iterate is not a valid gait ({e}); nothing written"
        ))
    })?;
    gait.verification =
        Some(verify(&gait, &SimOptions::default(), &VerifyTolerances::default()).record());
    Ok(Planned {
        gait,
        log: result.log,
        status: result.status,
        seconds,
    })
}

/// How a plan without a given gait reaches a speed away from its seed's (`gaitlab plan
/// --seed-speed --continuation-step`). The automatic seed is tuned at P1's speed: planned
/// directly from their own seeds, 0.15 m/s and 0.30–0.60 m/s do not converge (README, "The
/// planner"), while each is one or a few warm starts away from P1.
#[derive(Clone, Copy, Debug)]
pub struct SeedContinuation {
    /// The speed the seed is built and planned at (m/s).
    pub seed_speed: f64,
    /// The largest speed change of one warm-started stage (m/s).
    pub step: f64,
}

impl Default for SeedContinuation {
    fn default() -> Self {
        SeedContinuation {
            seed_speed: 0.2,
            step: 0.05,
        }
    }
}

/// Most stages of one continuation; how often a stage that fails is retried through the
/// midpoint of its step; most SQP iterations of a stage but the last try (warm starts converge
/// in 10–25, and one that has not in 40 is retried closer, as `library build` does).
const MAX_STAGES: usize = 100;
const MAX_HALVINGS: usize = 2;
const STAGE_ITERATIONS: usize = 40;

impl SeedContinuation {
    /// Checks the options against the target speed; the error names the option.
    pub fn check(&self, speed: f64) -> Result<(), CliError> {
        let bad = |name: &str, value: f64, expected: String| {
            Err(CliError::BadInput(format!(
                "--{name} {value}: expected {expected}"
            )))
        };
        if !(self.seed_speed.is_finite() && self.seed_speed > 0.0) {
            return bad(
                "seed-speed",
                self.seed_speed,
                "a finite speed > 0 (m/s)".into(),
            );
        }
        let least = (speed - self.seed_speed).abs() / MAX_STAGES as f64;
        if !(self.step.is_finite() && self.step > 0.0 && self.step >= least) {
            return bad(
                "continuation-step",
                self.step,
                format!("a finite speed step > 0 and ≥ {least} m/s (at most {MAX_STAGES} stages)"),
            );
        }
        Ok(())
    }

    /// The stages' speeds after the seed's: equal steps of at most `step` to `speed`, rounded
    /// to 1e-6 m/s like `library build`'s members.
    fn speeds(&self, speed: f64) -> Vec<f64> {
        let span = speed - self.seed_speed;
        let n = (span.abs() / self.step - 1e-9).ceil().max(0.0) as usize;
        (1..=n)
            .map(|k| round_speed(self.seed_speed + span * k as f64 / n as f64))
            .collect()
    }
}

fn round_speed(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

/// One plan of a continuation.
pub struct Stage {
    pub speed: f64,
    /// The speed of the gait it was warm-started from; none for a seed.
    pub from: Option<f64>,
    /// Whether the continuation went on from it (a converged stage).
    pub kept: bool,
    pub planned: Planned,
}

/// Plans `req` from the automatic seed. At the seed speed directly; elsewhere the seed is
/// planned at the seed speed and the plan continued to `req.speed` in warm-started stages
/// ([`SeedContinuation::speeds`]) of at most [`STAGE_ITERATIONS`] each. A stage that does not
/// converge is retried through the midpoint of its step, up to [`MAX_HALVINGS`] times (and all
/// stages within a budget); then `req.speed` is planned from the last converged stage with
/// `req.max_iterations`, and when the seed's own plan does not converge, directly from its seed. So
/// the last stage is always at `req.speed`; its record lists the kept stages' speeds before it.
pub fn plan_from_seed(
    model: &RobotModel,
    req: &PlanRequest,
    continuation: SeedContinuation,
) -> Result<Vec<Stage>, CliError> {
    let at = |speed: f64| PlanRequest {
        speed,
        ..req.clone()
    };
    let direct = |speed: f64| -> Result<Stage, CliError> {
        Ok(Stage {
            speed,
            from: None,
            kept: true,
            planned: plan_gait(model.clone(), &at(speed), None)?,
        })
    };
    let continuation = SeedContinuation {
        seed_speed: round_speed(continuation.seed_speed),
        ..continuation
    };
    let seed_speed = continuation.seed_speed;
    if (seed_speed - req.speed).abs() < 1e-9 {
        return Ok(vec![direct(req.speed)?]);
    }
    let mut stages = vec![direct(seed_speed)?];
    if stages[0].planned.status != SqpStatus::Converged {
        stages[0].kept = false;
        stages.push(direct(req.speed)?);
        return Ok(stages);
    }
    let mut targets = continuation.speeds(req.speed);
    // Successes at midpoints can approach a speed that keeps failing without end: a budget.
    let budget = targets.len() + 4 * MAX_HALVINGS;
    let mut halvings = 0;
    while let Some(&speed) = targets.first() {
        let from = stages
            .iter()
            .rev()
            .find(|s| s.kept)
            .expect("the seed's stage is kept");
        let last_try = halvings > MAX_HALVINGS || stages.len() >= budget;
        let speed = if last_try { req.speed } else { speed };
        let label = format!("the continuation's stage at {} m/s", from.speed);
        let stage_req = PlanRequest {
            max_iterations: match last_try {
                true => req.max_iterations,
                false => req.max_iterations.min(STAGE_ITERATIONS),
            },
            ..at(speed)
        };
        let attempt = plan_gait(
            model.clone(),
            &stage_req,
            Some((&from.planned.gait, &label)),
        );
        let converged = matches!(&attempt, Ok(p) if p.status == SqpStatus::Converged);
        let from_speed = from.speed;
        match attempt {
            Ok(planned) => stages.push(Stage {
                speed,
                from: Some(from_speed),
                kept: converged,
                planned,
            }),
            // The last stage's gait does not walk a step: no warm start, the seed instead.
            Err(CliError::BadInput(_)) if last_try => stages.push(direct(req.speed)?),
            Err(CliError::BadInput(_)) => {}
            Err(e) => return Err(e),
        }
        if last_try {
            break;
        }
        if converged {
            targets.remove(0);
            halvings = 0;
        } else {
            targets.insert(0, round_speed((from_speed + speed) / 2.0));
            halvings += 1;
        }
    }
    // The kept stages are the chain the last one was warm-started through (none when it
    // fell back to its own seed).
    let kept: Vec<f64> = stages[..stages.len() - 1]
        .iter()
        .filter(|s| s.kept)
        .map(|s| s.speed)
        .collect();
    let last = stages.last_mut().expect("at least the seed's stage");
    if let (Some(record), Some(_)) = (last.planned.gait.planner.as_mut(), last.from) {
        record.continuation = kept;
    }
    Ok(stages)
}

/// `gaitlab plan`.
pub fn run(model: RobotModel, args: &PlanArgs) -> Result<i32, CliError> {
    let init = match &args.init {
        Some(path) => Some(
            Gait::from_file(path)
                .map_err(|e| CliError::BadInput(format!("--init {}: {e}", path.display())))?,
        ),
        None => None,
    };
    let label = args
        .init
        .as_ref()
        .map(|p| format!("--init {}", p.display()))
        .unwrap_or_default();
    let req = PlanRequest {
        speed: args.speed,
        x0: args.x0,
        intervals: args.intervals,
        bezier_order: args.bezier_order,
        max_iterations: args.max_iterations,
        solver: args.solver,
    };
    check(&model, &req)?;
    if let Some(gait) = init.as_ref().filter(|g| g.robot != model) {
        println!(
            "{label} was planned for another robot ({}): its walk is resampled as the warm start",
            gait.robot.name
        );
    }
    let continuation = SeedContinuation {
        seed_speed: args.seed_speed,
        step: args.continuation_step,
    };
    let stages = match &init {
        Some(gait) => vec![Stage {
            speed: req.speed,
            from: Some(gait.speed),
            kept: true,
            planned: plan_gait(model, &req, Some((gait, label.as_str())))?,
        }],
        None => {
            continuation.check(req.speed)?;
            plan_from_seed(&model, &req, continuation)?
        }
    };
    let many = stages.len() > 1;
    for (k, stage) in stages.iter().enumerate() {
        if many {
            print_stage_header(stage);
        }
        if !args.quiet {
            print_log(&stage.planned.log);
        }
        if k + 1 < stages.len() {
            println!("  {}", summary(&stage.planned));
        }
    }
    let planned = &stages.last().expect("a stage").planned;
    write_atomic(&args.out, planned.gait.to_json().as_bytes())?;
    println!("{}; wrote {}", summary(planned), args.out.display());
    if many {
        let seconds: f64 = stages.iter().map(|s| s.planned.seconds).sum();
        println!(
            "{} stages in {seconds:.2} s from the seed at {} m/s",
            stages.len(),
            stages[0].speed
        );
    }
    let seed_failed = stages[0].from.is_none() && stages[0].planned.status != SqpStatus::Converged;
    if seed_failed && stages[0].planned.gait.robot != RobotModel::planar7() {
        println!(
            "the automatic seed did not converge for this robot; a gait of a similar robot, e.g. \
             the shipped P1, may as --init (README, \"The planner\")"
        );
    }
    Ok(if planned.status == SqpStatus::Converged {
        0
    } else {
        1
    })
}

fn print_stage_header(stage: &Stage) {
    match stage.from {
        None => println!("stage at {} m/s from the seed", stage.speed),
        Some(from) => println!("stage at {} m/s warm-started from {from} m/s", stage.speed),
    }
}

fn print_log(log: &[IterationLog]) {
    println!(
        "{:>4} {:>14} {:>10} {:>10} {:>9} {:>8} {:>8}",
        "iter", "objective", "violation", "optimality", "step", "eval s", "qp s"
    );
    for l in log {
        println!(
            "{:>4} {:>14.6e} {:>10.3e} {:>10.3e} {:>9.2e} {:>8.3} {:>8.3}",
            l.iteration, l.objective, l.violation, l.optimality, l.step, l.eval_time, l.qp_time
        );
    }
}

/// `status: N iterations in T s, objective …, violation …, optimality …`.
fn summary(planned: &Planned) -> String {
    let rec = planned
        .gait
        .planner
        .as_ref()
        .expect("a planned gait has its record");
    format!(
        "{}: {} iterations in {:.2} s, objective {:.6e}, violation {:.3e}, optimality {:.3e}",
        rec.status, rec.iterations, planned.seconds, rec.objective, rec.violation, rec.optimality,
    )
}
