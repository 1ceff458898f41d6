//! `gaitlab plan`: plan a gait by direct collocation and write it with the planner's record.

use gaitlab_planner::error::PlannerError;
use gaitlab_planner::seed::continuation::{self, StagePlanner, MAX_STAGES};
pub use gaitlab_planner::seed::continuation::{Planned, SeedContinuation, Stage};
use gaitlab_planner::seed::{from_gait, seed, simulated_seed, SeedShape};
use gaitlab_planner::solver::sqp::{
    solve, Globalization, ReducedQpMethod, SqpSettings, SqpStatus, StepSpace,
};
use gaitlab_planner::transcription::problem::{GaitProblem, Margins, ScaledDefaults};
use gaitlab_planner::transcription::solution::to_gait;
use gaitlab_sim::analysis::verify::{verify, VerifyTolerances};
use gaitlab_sim::files::gait::{Gait, Margin, PlannerRecord};
use gaitlab_sim::hybrid::SimOptions;
use gaitlab_sim::RobotModel;

use crate::cli::{LineSearch, PlanArgs, ReducedQpArg, SolverArgs, StepSpaceArg};
use crate::error::CliError;
use crate::files::write_atomic;

mod recovery;
use recovery::MAX_INTERVALS;
pub use recovery::{
    finer_request, from_p1_if_the_seed_fails, orbit_departure, refine_if_unverified,
};

/// Walking speeds the planner accepts (m/s): far beyond any biped at either end, and inside
/// the scale its seed fit and SQP are conditioned for (1e-300 or 1e308 stalled them).
const SPEEDS: std::ops::RangeInclusive<f64> = 1e-3..=10.0;

/// Checks the arguments; the error names the option, the value and what was expected.
pub fn check(model: &RobotModel, args: &PlanRequest) -> Result<(), CliError> {
    let bad = |name: &str, value: String, expected: &str| {
        Err(CliError::BadInput(format!(
            "--{name} {value}: expected {expected}"
        )))
    };
    if !(SPEEDS.contains(&args.speed)) {
        return bad("speed", args.speed.to_string(), "a speed in [1e-3, 10] m/s");
    }
    // Beyond a leg's length behind the toe the seed's fit has no pose to reach (and its SVD
    // no scale): the hip starts behind the stance toe, within one standing hip height.
    if !(args.x0 < 0.0 && args.x0 >= -model.standing_hip_height()) {
        return bad(
            "x0",
            args.x0.to_string(),
            &format!(
                "a position in [-{}, 0) m: the hip starts behind the stance toe, within a leg",
                model.standing_hip_height()
            ),
        );
    }
    if !(1..=MAX_INTERVALS).contains(&args.intervals) {
        return bad(
            "intervals",
            args.intervals.to_string(),
            &format!("1 to {MAX_INTERVALS}"),
        );
    }
    if !(3..=12).contains(&args.bezier_order) {
        return bad("bezier-order", args.bezier_order.to_string(), "3 to 12");
    }
    if args.max_iterations == 0 {
        return bad("max-iterations", "0".into(), "at least 1");
    }
    check_solver(model, &args.solver)
}

/// Checks the solver's options ([`SolverArgs`]) for `model`; the error names the option.
fn check_solver(model: &RobotModel, solver: &SolverArgs) -> Result<(), CliError> {
    let bad = |name: &str, value: String, expected: &str| {
        Err(CliError::BadInput(format!(
            "--{name} {value}: expected {expected}"
        )))
    };
    if solver.nonmonotone == 0 {
        return bad("nonmonotone", "0".into(), "at least 1 (1: monotone)");
    }
    if let Some(p) = solver.proximal.filter(|p| !(p.is_finite() && *p >= 0.0)) {
        return bad("proximal", p.to_string(), "a finite number ≥ 0");
    }
    let v_td = solver.touchdown_speed;
    let v_max = model.max_touchdown_speed();
    if !(v_td.is_finite() && (0.0..=v_max).contains(&v_td)) {
        return bad(
            "touchdown-speed",
            v_td.to_string(),
            &format!("m/s in [0, {v_max:.3}] (up to the free-fall speed from the hip height)"),
        );
    }
    let hip = model.standing_hip_height();
    if let Some(c) = solver
        .toe_clearance
        .filter(|c| !(c.is_finite() && (0.0..hip).contains(c)))
    {
        return bad(
            "toe-clearance",
            c.to_string(),
            &format!("m in [0, {hip}) (below the standing hip height)"),
        );
    }
    let half_range = 0.5 * model.narrowest_joint_range();
    let margins = [
        ("friction-margin", solver.friction_margin, Margin::Fraction),
        ("torque-margin", solver.torque_margin, Margin::Fraction),
        ("joint-margin", solver.joint_margin, Margin::Angle),
        ("knee-margin", solver.knee_margin, Margin::Angle),
    ];
    for (name, v, kind) in margins {
        if let Err(expected) = kind.check(v, half_range) {
            return bad(name, v.to_string(), &expected);
        }
    }
    Ok(())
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

/// The initial guess: the `init` gait walked and resampled, else
/// the simulated seed, else (when the seed's gait cannot walk a step) the kinematic seed.
///
/// A gait planned for another robot (other parameters of the same 7-link topology) is walked on
/// its own robot and resampled as it is: its motion, not its dynamics, is the warm start, which
/// the SQP then makes the plan's robot's. Measured (docs/decisions/022-init-from-another-robot.md): torso 30 % heavier,
/// whose own seed fails, converged from P1 in 15 iterations; legs 15 % longer or shorter in 18
/// and 19, at 46 % and 43 % of the cost their own seeds reach.
fn initial_guess(problem: &GaitProblem, init: Option<&Gait>) -> Result<Vec<f64>, PlannerError> {
    let shape = SeedShape::for_problem(problem);
    match init {
        Some(gait) => from_gait(problem, gait),
        None => Ok(simulated_seed(problem, &shape).unwrap_or_else(|_| seed(problem, &shape))),
    }
}

/// Plans one gait (SPEC §7) from `init` or the seed, and records its verification (SPEC §8).
pub fn plan_gait(
    model: RobotModel,
    req: &PlanRequest,
    init: Option<(&Gait, &str)>,
) -> Result<Planned, CliError> {
    plan_gait_from(model, req, init.map(|(g, _)| g))?.map_err(|e| {
        let label = init.map_or("", |(_, label)| label);
        CliError::BadInput(format!("{label}: {e}"))
    })
}

/// [`plan_gait`]; the inner `Err` when `init` does not walk a step.
fn plan_gait_from(
    model: RobotModel,
    req: &PlanRequest,
    init: Option<&Gait>,
) -> Result<Result<Planned, PlannerError>, CliError> {
    let mut problem = GaitProblem::new(model, req.speed, req.x0, req.intervals, req.bezier_order);
    problem.margins = Margins {
        friction: req.solver.friction_margin,
        torque: req.solver.torque_margin,
        joint: req.solver.joint_margin,
        knee: req.solver.knee_margin,
    };
    problem.touchdown_speed = req.solver.touchdown_speed;
    if let Some(c) = req.solver.toe_clearance {
        problem.toe_clearance = c;
    }
    let x = match initial_guess(&problem, init) {
        Ok(x) => x,
        Err(e) => return Ok(Err(e)),
    };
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
        status: result.status.as_str().into(),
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
        touchdown_speed: Some(req.solver.touchdown_speed),
        toe_clearance: Some(problem.toe_clearance),
        proximal: req.solver.proximal,
        continuation: Vec::new(),
    });
    gait.validate()
        .map_err(|e| CliError::Failed(format!("the planner's last iterate is not a gait ({e})")))?;
    gait.verification =
        Some(verify(&gait, &SimOptions::default(), &VerifyTolerances::default()).record());
    Ok(Ok(Planned {
        gait,
        log: result.log,
        status: result.status,
        seconds,
        worst_rows: problem.worst_rows(&result.x, 3),
        toe_strike: problem.toe_strike(&result.x),
        dependent_rows: problem.equality_rows(&result.x, &result.dependent_rows),
    }))
}

/// Checks the continuation's options against the target speed; the error names the option.
fn check_continuation(c: &SeedContinuation, speed: f64) -> Result<(), CliError> {
    let bad = |name: &str, value: f64, expected: String| {
        Err(CliError::BadInput(format!(
            "--{name} {value}: expected {expected}"
        )))
    };
    if !SPEEDS.contains(&c.seed_speed) {
        return bad(
            "seed-speed",
            c.seed_speed,
            "a speed in [1e-3, 10] m/s".into(),
        );
    }
    let least = c.least_step(speed);
    if !(c.step.is_finite() && c.step > 0.0 && c.step >= least) {
        return bad(
            "continuation-step",
            c.step,
            format!("a finite speed step > 0 and ≥ {least} m/s (at most {MAX_STAGES} stages)"),
        );
    }
    Ok(())
}

/// The stages of a continuation planned by [`plan_gait`] with `req`'s options.
struct RequestPlanner<'a> {
    model: &'a RobotModel,
    req: &'a PlanRequest,
}

impl RequestPlanner<'_> {
    fn at(&self, speed: f64, max_iterations: usize) -> PlanRequest {
        PlanRequest {
            speed,
            max_iterations,
            ..self.req.clone()
        }
    }
}

impl StagePlanner for RequestPlanner<'_> {
    type Error = CliError;

    fn seeded(&mut self, speed: f64) -> Result<Planned, CliError> {
        let req = self.at(speed, self.req.max_iterations);
        plan_gait(self.model.clone(), &req, None)
    }

    fn warm_started(
        &mut self,
        speed: f64,
        from: &Gait,
        max_iterations: usize,
    ) -> Result<Result<Planned, PlannerError>, CliError> {
        let req = self.at(speed, max_iterations);
        plan_gait_from(self.model.clone(), &req, Some(from))
    }
}

/// Plans `req` from the automatic seed by continuation in speed
/// ([`gaitlab_planner::seed::continuation::plan_from_seed`]).
pub fn plan_from_seed(
    model: &RobotModel,
    req: &PlanRequest,
    continuation: SeedContinuation,
) -> Result<Vec<Stage>, CliError> {
    let mut planner = RequestPlanner { model, req };
    continuation::plan_from_seed(&mut planner, req.speed, req.max_iterations, continuation)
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
    let defaults = ScaledDefaults::for_robot(&model);
    let req = PlanRequest {
        speed: args.speed,
        x0: args.x0.unwrap_or(defaults.x0),
        intervals: args.intervals,
        bezier_order: args.bezier_order,
        max_iterations: args.max_iterations,
        solver: args.solver,
    };
    check(&model, &req)?;
    println!("{}", scaled_defaults_text(&model, &req));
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
            planned: plan_gait(model, &req, Some((gait, label.as_str()))).map_err(|e| match e {
                CliError::Failed(why) => CliError::Failed(format!("{why}; nothing written")),
                e => e,
            })?,
        }],
        None => {
            check_continuation(&continuation, req.speed)?;
            let seeded = plan_from_seed(&model, &req, continuation);
            let stages = from_p1_if_the_seed_fails(&model, &req, seeded)?;
            refine_if_unverified(&model, &req, stages)?
        }
    };
    let many = stages.len() > 1;
    for (k, stage) in stages.iter().enumerate() {
        if many {
            print_stage_header(stage);
        }
        if k + 1 < stages.len() {
            println!("  {}", summary(&stage.planned));
        }
    }
    let planned = &stages.last().expect("a stage").planned;
    write_atomic(&args.out, planned.gait.to_json().as_bytes())?;
    println!("{}; wrote {}", summary(planned), args.out.display());
    print_worst_rows(planned, req.solver.touchdown_speed);
    if many {
        let seconds: f64 = stages.iter().map(|s| s.planned.seconds).sum();
        println!(
            "{} stages in {seconds:.2} s from the seed at {} m/s",
            stages.len(),
            stages[0].speed
        );
    }
    let verified = print_verdict(&planned.gait);
    Ok(if planned.status == SqpStatus::Converged && verified {
        0
    } else {
        1
    })
}

/// The size-dependent settings of a plan for `model` (SPEC §7's for planar7, scaled for other
/// robots; docs/decisions/040-scaled-defaults.md), each with the option that overrides it.
pub fn scaled_defaults_text(model: &RobotModel, req: &PlanRequest) -> String {
    let d = ScaledDefaults::for_robot(model);
    let b = d.duration_bounds;
    let toe = req.solver.toe_clearance.unwrap_or(d.toe_clearance);
    format!(
        "robot `{}`: length scale {:.3}, time scale {:.3} (planar7: 1); x0 {:.4} m (--x0), \
         toe clearance {toe:.4} m (--toe-clearance), step length in [{:.3}, {:.3}] m, \
         durations FA [{:.3}, {:.3}] UA [{:.3}, {:.3}] OA [{:.3}, {:.3}] s",
        model.name,
        d.length_scale,
        d.time_scale,
        req.x0,
        d.step_length_bounds[0],
        d.step_length_bounds[1],
        b.fa[0],
        b.fa[1],
        b.ua[0],
        b.ua[1],
        b.oa[0],
        b.oa[1],
    )
}

/// An unconverged plan's most violated rows, each by where it belongs and by how much, and its
/// toe strike when the toe lands short of v_td where k(q⁻) ≠ 0 (decision 047).
fn print_worst_rows(planned: &Planned, touchdown_speed: f64) {
    if planned.status == SqpStatus::Converged || planned.worst_rows.is_empty() {
        return;
    }
    let tolerance = SqpSettings::default().tol_feasibility;
    let rows: Vec<String> = planned.worst_rows.iter().map(|r| r.to_string()).collect();
    println!(
        "most violated rows (feasibility tolerance {tolerance:.0e}): {}",
        rows.join("; ")
    );
    if let Some(first) = planned.dependent_rows.first() {
        println!(
            "dependent rows: at the last iterate {} equality rows were dependent on the others \
             and the QP held them as elastic rows (docs/decisions/057-dependent-equality-rows.md), \
             e.g. {first}",
            planned.dependent_rows.len()
        );
    }
    let Some(strike) = planned.toe_strike else {
        return;
    };
    if strike.grazing_branch(touchdown_speed, tolerance) {
        println!(
            "toe strike: lands at {:.3e} m/s with k(q⁻) = {:.3e}, the hip's change of forward \
             speed per m/s of landing speed. FA's position output stays invariant at a landing \
             of ≥ v_td only where k = 0, so the plan is held on the other branch of k ż⁻ = 0, \
             the grazing strike (docs/decisions/047-toe-strike-k.md). --touchdown-speed 0 plans a grazing \
             strike; a gait of a similar robot as --init starts elsewhere",
            strike.landing_speed, strike.k
        );
    }
}

/// Prints `gaitlab verify`'s verdict recorded in a planned gait; whether it verified.
fn print_verdict(gait: &Gait) -> bool {
    let Some(v) = gait.verification.as_ref() else {
        println!("verify: NOT verified: no verification recorded");
        return false;
    };
    if v.verified {
        println!("verify: every condition holds");
    } else {
        println!("verify: NOT verified: {}", v.failed.join("; "));
    }
    v.verified
}

fn print_stage_header(stage: &Stage) {
    match stage.from {
        None => println!("stage at {} m/s from the seed", stage.speed),
        Some(from) => println!("stage at {} m/s warm-started from {from} m/s", stage.speed),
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
