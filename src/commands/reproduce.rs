//! `gaitlab reproduce`: the paper's experiment (§4) end to end on the defaults. Verify the shipped
//! P1 gait, walk it 40 steps from an initial global-position error under K_p = 225, K_d = 15
//! with the modified x̄_d in OA (and, by default, the reference blended from the initial state
//! and the planned OA torques; `--paper-literal` drops both), and print the tracking and
//! stability report.

use gaitlab_sim::analysis::verify::{verify, VerifyTolerances};
use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::hybrid::{simulate, InitialCondition, SimOptions, Termination};

use super::simulate::report_text;
use super::verify::{print_conditions, stability_report};
use super::{load_gait, SHIPPED_P1};
use crate::cli::{OaTorques, ReproduceArgs};
use crate::error::CliError;

/// The global-position error (m) below which the walk has converged to the desired trajectory.
const CONVERGED: f64 = 1e-3;

/// `gaitlab reproduce`: exit 0 when the gait verifies, every step is walked with no limit
/// violation and the final global-position error is below 1 mm (the paper's claim:
/// convergence to x̄_d, hence to x_d); otherwise 1, with the failing part printed.
pub fn run(args: &ReproduceArgs) -> Result<i32, CliError> {
    let gait = match &args.gait {
        Some(path) => load_gait(path)?,
        None => Gait::from_json(SHIPPED_P1)
            .map_err(|e| CliError::BadInput(format!("the built-in P1 gait: {e}")))?,
    };
    let ratio_options = args.sampling.ratio_options();
    let base = SimOptions::default();
    println!(
        "== 1. verify the gait (v = {} m/s, x0 = {} m, L = {:.4} m, T = {:.4} s)",
        gait.speed,
        gait.x0,
        gait.step_length,
        gait.period()
    );
    let report = verify(&gait, &base, &VerifyTolerances::default());
    print_conditions(&report);
    let verified = report.conditions.iter().all(|c| c.holds);
    if verified {
        println!("verified: every condition holds");
    } else {
        let failed: Vec<&str> = report
            .conditions
            .iter()
            .filter(|c| !c.holds)
            .map(|c| c.name.as_str())
            .collect();
        println!("NOT verified: {}", failed.join("; "));
    }
    let (blend_start, oa_torques) = match args.paper_literal {
        true => (false, OaTorques::MinimumNorm),
        false => (true, args.oa_torques),
    };
    println!(
        "\n== 2. walk {} steps from a {} m global-position error (K_p = 225, K_d = 15, modified x̄_d in OA{}, OA torques {})",
        args.steps,
        args.initial_error,
        if blend_start { " and blended from the start" } else { "" },
        match oa_torques {
            OaTorques::Planned => "following the plan",
            OaTorques::MinimumNorm => "of minimum norm (the paper)",
            OaTorques::Qp => "by the QP",
        }
    );
    let opts = SimOptions {
        steps: args.steps,
        blend_start,
        torque_solver: oa_torques.solver(),
        ..base.clone()
    };
    let walk = simulate(
        &gait,
        &InitialCondition::from_gait(&gait, args.initial_error),
        &opts,
    );
    print!("{}", report_text(&gait, &walk, args.steps));
    println!("\n== 3. stability (SPEC §6)");
    stability_report(&gait, &base, &ratio_options)?;
    let walked = walk.termination == Termination::Completed;
    let converged = walk.final_position_error < CONVERGED;
    let violations = walk.violations().count();
    println!(
        "\nreproduced: gait verified {}, {} of {} steps walked, final global-position error {:.3e} m ({} 1 mm), {} limit violations on the way",
        if verified { "yes" } else { "NO" },
        walk.steps_completed(),
        args.steps,
        walk.final_position_error,
        if converged { "below" } else { "NOT below" },
        violations
    );
    Ok(if verified && walked && converged && violations == 0 {
        0
    } else {
        1
    })
}
