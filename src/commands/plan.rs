//! `gaitlab plan`: plan a gait by direct collocation and write it with the planner's record.

use gaitlab_planner::problem::GaitProblem;
use gaitlab_planner::seed::{from_gait, seed, simulated_seed, SeedShape};
use gaitlab_planner::solution::to_gait;
use gaitlab_planner::sqp::{solve, Globalization, SqpSettings, SqpStatus};
use gaitlab_sim::gait::{Gait, PlannerRecord};
use gaitlab_sim::RobotModel;

use crate::cli::{LineSearch, PlanArgs};
use crate::error::CliError;
use crate::files::write_atomic;

/// Checks the arguments; the error names the option, the value and what was expected.
fn check(args: &PlanArgs) -> Result<(), CliError> {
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

/// The initial guess: `--init`'s gait walked and resampled, else the simulated seed, else (when
/// the seed's gait cannot walk a step) the kinematic seed.
fn initial_guess(problem: &GaitProblem, args: &PlanArgs) -> Result<Vec<f64>, CliError> {
    let shape = SeedShape::for_speed(args.speed, args.x0);
    match &args.init {
        Some(path) => {
            let gait = Gait::from_file(path)
                .map_err(|e| CliError::BadInput(format!("--init {}: {e}", path.display())))?;
            if gait.robot != problem.model {
                return Err(CliError::BadInput(format!(
                    "--init {}: the gait was planned for another robot than the one given",
                    path.display()
                )));
            }
            from_gait(problem, &gait).map_err(|e| {
                CliError::BadInput(format!(
                    "--init {}: the gait does not walk one step ({e})",
                    path.display()
                ))
            })
        }
        None => Ok(simulated_seed(problem, &shape).unwrap_or_else(|_| seed(problem, &shape))),
    }
}

/// `gaitlab plan`.
pub fn run(model: RobotModel, args: &PlanArgs) -> Result<i32, CliError> {
    check(args)?;
    let problem = GaitProblem::new(
        model,
        args.speed,
        args.x0,
        args.intervals,
        args.bezier_order,
    );
    let x = initial_guess(&problem, args)?;
    // The cost is O(1e4) in SI units; at 1e-3 it is O(10), like the rows (README, "Solver").
    let settings = SqpSettings {
        max_iterations: args.max_iterations,
        proximal: 1e-2,
        objective_scale: 1e-3,
        globalization: match args.line_search {
            LineSearch::Filter => Globalization::Filter,
            LineSearch::Merit => Globalization::Merit,
        },
        ..SqpSettings::default()
    };
    let start = std::time::Instant::now();
    let result = solve(&problem, &x, &settings);
    let seconds = start.elapsed().as_secs_f64();
    if !args.quiet {
        println!(
            "{:>4} {:>14} {:>10} {:>10} {:>9} {:>8} {:>8}",
            "iter", "objective", "violation", "optimality", "step", "eval s", "qp s"
        );
        for l in &result.log {
            println!(
                "{:>4} {:>14.6e} {:>10.3e} {:>10.3e} {:>9.2e} {:>8.3} {:>8.3}",
                l.iteration, l.objective, l.violation, l.optimality, l.step, l.eval_time, l.qp_time
            );
        }
    }
    let mut gait = to_gait(&problem, &result.x);
    gait.planner = Some(PlannerRecord {
        status: status_name(result.status).into(),
        iterations: result.log.len(),
        objective: result.objective,
        violation: result.violation,
        optimality: result.optimality,
        intervals: args.intervals,
        bezier_order: args.bezier_order,
    });
    gait.validate().map_err(|e| {
        CliError::Failed(format!(
            "the planner's last iterate is not a valid gait ({e}); nothing written"
        ))
    })?;
    write_atomic(&args.out, gait.to_json().as_bytes())?;
    println!(
        "{}: {} iterations in {seconds:.2} s, objective {:.6e}, violation {:.3e}, optimality {:.3e}; wrote {}",
        status_name(result.status),
        result.log.len(),
        result.objective,
        result.violation,
        result.optimality,
        args.out.display()
    );
    Ok(if result.status == SqpStatus::Converged {
        0
    } else {
        1
    })
}
