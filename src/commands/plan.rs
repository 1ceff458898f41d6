//! `gaitlab plan`: plan a gait by direct collocation and write it with the planner's record.

use gaitlab_planner::problem::{GaitProblem, Margins};
use gaitlab_planner::seed::{from_gait, seed, simulated_seed, SeedShape};
use gaitlab_planner::solution::to_gait;
use gaitlab_planner::sqp::{
    solve, Globalization, IterationLog, ReducedQpMethod, SqpSettings, SqpStatus, StepSpace,
};
use gaitlab_sim::gait::{Gait, PlannerRecord};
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
fn initial_guess(
    problem: &GaitProblem,
    req: &PlanRequest,
    init: Option<(&Gait, &str)>,
) -> Result<Vec<f64>, CliError> {
    let shape = SeedShape::for_speed(req.speed, req.x0);
    match init {
        Some((gait, label)) => {
            if gait.robot != problem.model {
                return Err(CliError::BadInput(format!(
                    "{label}: the gait was planned for another robot than the one given"
                )));
            }
            from_gait(problem, gait).map_err(|e| {
                CliError::BadInput(format!("{label}: the gait does not walk one step ({e})"))
            })
        }
        None => Ok(simulated_seed(problem, &shape).unwrap_or_else(|_| seed(problem, &shape))),
    }
}

/// Plans one gait (SPEC §7) from `init` or the seed.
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
    });
    gait.validate().map_err(|e| {
        CliError::Failed(format!(
            "the planner's last iterate is not a valid gait ({e}); nothing written"
        ))
    })?;
    Ok(Planned {
        gait,
        log: result.log,
        status: result.status,
        seconds,
    })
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
    let planned = plan_gait(model, &req, init.as_ref().map(|g| (g, label.as_str())))?;
    if !args.quiet {
        println!(
            "{:>4} {:>14} {:>10} {:>10} {:>9} {:>8} {:>8}",
            "iter", "objective", "violation", "optimality", "step", "eval s", "qp s"
        );
        for l in &planned.log {
            println!(
                "{:>4} {:>14.6e} {:>10.3e} {:>10.3e} {:>9.2e} {:>8.3} {:>8.3}",
                l.iteration, l.objective, l.violation, l.optimality, l.step, l.eval_time, l.qp_time
            );
        }
    }
    write_atomic(&args.out, planned.gait.to_json().as_bytes())?;
    let rec = planned
        .gait
        .planner
        .as_ref()
        .expect("a planned gait has its record");
    println!(
        "{}: {} iterations in {:.2} s, objective {:.6e}, violation {:.3e}, optimality {:.3e}; wrote {}",
        rec.status,
        rec.iterations,
        planned.seconds,
        rec.objective,
        rec.violation,
        rec.optimality,
        args.out.display()
    );
    Ok(if planned.status == SqpStatus::Converged {
        0
    } else {
        1
    })
}
