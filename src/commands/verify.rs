//! `gaitlab verify GAIT.json`: the gait's conditions on its reconstructed orbit, and with
//! `--stability` the eigenvalues of its step-to-step map.

use gaitlab_sim::controller::Gains;
use gaitlab_sim::gait::{Gait, PerDomain};
use gaitlab_sim::outputs::output_kinds;
use gaitlab_sim::simulate::SimOptions;
use gaitlab_sim::stability::{lyapunov_constants, measured_contraction, poincare};
use gaitlab_sim::verify::{verify, walk_options, VerifyTolerances};
use gaitlab_sim::Domain;
use serde_json::json;

use crate::cli::VerifyArgs;
use crate::error::CliError;
use crate::files::write_atomic;

/// Perturbation of the Poincaré map's central differences: large against the integrator's
/// error (rtol 1e-9), small against the map's curvature.
const POINCARE_STEP: f64 = 1e-6;
/// Initial deviation (section norm) and steps of the measured contraction: small enough that
/// the deviation stays in the linear range of the step-to-step map.
const CONTRACTION_ERROR: f64 = 1e-5;
const CONTRACTION_STEPS: usize = 6;

/// `gaitlab verify`.
pub fn run(args: &VerifyArgs) -> Result<i32, CliError> {
    let gait = Gait::from_file(&args.gait)
        .map_err(|e| CliError::BadInput(format!("{}: {e}", args.gait.display())))?;
    for (name, v) in [("--kp", args.kp), ("--kd", args.kd)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(CliError::BadInput(format!(
                "{name} {v}: expected a finite gain > 0"
            )));
        }
    }
    let gains = Gains {
        kp: args.kp,
        kd: args.kd,
    };
    let base = SimOptions {
        gains: PerDomain {
            fa: gains,
            ua: gains,
            oa: gains,
        },
        ..SimOptions::default()
    };
    let report = verify(&gait, &base, &VerifyTolerances::default());
    println!(
        "{:<58} {:>11} {:>11}  verdict",
        "condition", "residual", "tolerance"
    );
    for c in &report.conditions {
        println!(
            "{:<58} {:>11.3e} {:>11.1e}  {}",
            c.name,
            c.residual,
            c.tolerance,
            if c.holds { "holds" } else { "FAILS" }
        );
    }
    let stability = if args.stability {
        Some(stability_report(&gait, &base, args.kp, args.kd)?)
    } else {
        None
    };
    let failed: Vec<&str> = report
        .conditions
        .iter()
        .filter(|c| !c.holds)
        .map(|c| c.name.as_str())
        .collect();
    if failed.is_empty() {
        println!("verified: every condition holds");
    } else {
        println!("NOT verified: {}", failed.join("; "));
    }
    if let Some(path) = &args.json {
        let v = json!({ "report": report, "stability": stability, "verified": failed.is_empty() });
        write_atomic(
            path,
            serde_json::to_string_pretty(&v)
                .expect("serializable")
                .as_bytes(),
        )?;
    }
    Ok(if failed.is_empty() { 0 } else { 1 })
}

/// The stability report (SPEC §6, as far as it goes): the Lyapunov constants per domain, the
/// linearized step-to-step map and the measured contraction, printed and as JSON. Also
/// `gaitlab simulate --stability`.
pub fn stability_report(
    gait: &Gait,
    base: &SimOptions,
    kp: f64,
    kd: f64,
) -> Result<serde_json::Value, CliError> {
    let mut lyapunov = Vec::new();
    for d in Domain::ALL {
        let c = lyapunov_constants(kp, kd, output_kinds(d).len()).expect("gains checked > 0");
        println!(
            "Lyapunov, {d}: c1 = {:.6e}, c2 = {:.6e}, c3 = {:.6e} (AᵀP + PA = −I)",
            c.c1, c.c2, c.c3
        );
        lyapunov.push(json!({ "domain": d.name(), "c1": c.c1, "c2": c.c2, "c3": c.c3 }));
    }
    let walk = walk_options(base);
    let p = poincare(gait, &walk, POINCARE_STEP)
        .map_err(|e| CliError::Failed(format!("step-to-step map: {}", e.0)))?;
    println!(
        "step-to-step map (13×13, central differences, h = {:.0e}): spectral radius {:.4} ({})",
        p.perturbation,
        p.spectral_radius,
        if p.stable { "stable" } else { "UNSTABLE" }
    );
    for e in p.eigenvalues.iter().take(4) {
        println!(
            "  eigenvalue {:+.4} {:+.4}i  |λ| = {:.4}",
            e[0],
            e[1],
            e[0].hypot(e[1])
        );
    }
    // The paper's minimum-norm torques: a torque QP can become infeasible off the orbit.
    let deviations = measured_contraction(gait, base, CONTRACTION_ERROR, CONTRACTION_STEPS)
        .map_err(|e| CliError::Failed(format!("measured contraction: {}", e.0)))?;
    let ratios: Vec<f64> = deviations.windows(2).map(|w| w[1] / w[0]).collect();
    println!(
        "measured contraction from a {CONTRACTION_ERROR:.0e} deviation, per step: {}",
        ratios
            .iter()
            .map(|r| format!("{r:.3}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    Ok(json!({
        "lyapunov": lyapunov,
        "poincare": p,
        "contraction": {
            "initial_error": CONTRACTION_ERROR,
            "deviations": deviations,
            "ratios": ratios,
        },
    }))
}
