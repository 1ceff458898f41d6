//! `gaitlab verify GAIT.json`: the gait's conditions on its reconstructed orbit, and with
//! `--stability` the eigenvalues of its step-to-step map.

use gaitlab_sim::analysis::stability::{
    lyapunov_constants, lyapunov_ratio, measured_contraction, observed_radius, observed_radius_of,
    phase_chain, stage_maps, step_certificate, ObservedRadius, PoincareReport, RatioOptions,
    RatioReport, StageMaps, OBSERVED_TOLERANCE,
};
use gaitlab_sim::analysis::verify::{verify, walk_options, VerifyReport, VerifyTolerances};
use gaitlab_sim::control::controller::Gains;
use gaitlab_sim::control::outputs::output_kinds;
use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::hybrid::SimOptions;
use gaitlab_sim::topology::PerDomain;
use gaitlab_sim::Domain;
use serde_json::json;

use super::load_gait;
use crate::cli::{StabilityArgs, VerifyArgs};
use crate::error::CliError;
use crate::files::write_atomic;

/// Schema tag of `verify --json`.
pub const VERIFY_SCHEMA: &str = "gaitlab.verify/1";

/// Perturbation of the Poincaré map's central differences: large against the integrator's
/// error (rtol 1e-9), small against the map's curvature.
pub const POINCARE_STEP: f64 = 1e-6;
/// Initial deviation (section norm) and steps of the measured contraction: small enough that
/// the deviation stays in the linear range of the step-to-step map.
const CONTRACTION_ERROR: f64 = 1e-5;
const CONTRACTION_STEPS: usize = 6;
/// Deviations below this are the integrator's noise (tolerances 1e-9), not the map's.
const CONTRACTION_FLOOR: f64 = 1e-9;

/// `gaitlab verify`.
pub fn run(args: &VerifyArgs) -> Result<i32, CliError> {
    let gait = load_gait(&args.gait)?;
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
    let ratio_options = args.sampling.ratio_options();
    let mut report = verify(&gait, &base, &VerifyTolerances::default());
    let stability = if args.stability {
        let value = stability_report(&gait, &base, &ratio_options)?;
        report.add_stability(spectral_radius(&value));
        Some(value)
    } else {
        None
    };
    print_conditions(&report);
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
        let v = json!({
            "schema": VERIFY_SCHEMA,
            "robot": gait.robot.name,
            "report": report,
            "stability": stability,
            "verified": failed.is_empty(),
        });
        let text = serde_json::to_string_pretty(&v).expect("a report serializes") + "\n";
        write_atomic(path, text.as_bytes())?;
    }
    Ok(if failed.is_empty() { 0 } else { 1 })
}

/// The stability report (SPEC §6): the Lyapunov constants per domain, the Lyapunov ratio ρ
/// (Eq. 44) with its ingredients, the linearized step-to-step map and the measured contraction,
/// printed and as JSON. Also `gaitlab simulate --stability`.
pub fn stability_report(
    gait: &Gait,
    base: &SimOptions,
    ro: &RatioOptions,
) -> Result<serde_json::Value, CliError> {
    let mut lyapunov = Vec::new();
    for d in Domain::ALL {
        let g = base.gains.get(d);
        let c = lyapunov_constants(g.kp, g.kd, output_kinds(d).len()).expect("gains checked > 0");
        println!(
            "Lyapunov, {d}: c1 = {:.6e}, c2 = {:.6e}, c3 = {:.6e} (AᵀP + PA = −I)",
            c.c1, c.c2, c.c3
        );
        lyapunov.push(json!({ "domain": d.name(), "c1": c.c1, "c2": c.c2, "c3": c.c3 }));
    }
    // The paper's minimum-norm torques: the same closed-loop errors (ÿ = −K_p y − K_d ẏ) and the
    // same orbit as the torque QP, which can become infeasible off the orbit of a gait planned
    // without margins. A ratio that cannot be estimated is reported, and the rest goes on.
    let ratio = match lyapunov_ratio(gait, base, ro) {
        Ok(r) => {
            print_ratio(&r);
            serde_json::to_value(&r).expect("a report serializes")
        }
        Err(e) => {
            println!("Lyapunov ratio: not estimated: {e}");
            json!({ "error": e.to_string() })
        }
    };
    let walk = walk_options(base);
    let maps = stage_maps(gait, &walk, POINCARE_STEP)
        .map_err(|e| CliError::Failed(format!("step-to-step map: {e}")))?;
    let map = &maps.step;
    let p = PoincareReport::of(map, POINCARE_STEP);
    print_poincare(&p);
    // The paper's minimum-norm torques: a torque QP can become infeasible off the orbit.
    let contraction = measured_contraction(gait, base, CONTRACTION_ERROR, CONTRACTION_STEPS)
        .map_err(|e| CliError::Failed(format!("measured contraction: {e}")))?;
    let ratios: Vec<f64> = contraction
        .deviations
        .windows(2)
        .take_while(|w| w[0] >= CONTRACTION_FLOOR)
        .map(|w| w[1] / w[0])
        .collect();
    println!(
        "measured contraction from a {CONTRACTION_ERROR:.0e} deviation, per step (until the deviation is below {CONTRACTION_FLOOR:.0e}): {}{}",
        ratios
            .iter()
            .map(|r| format!("{r:.3}"))
            .collect::<Vec<_>>()
            .join(" "),
        contraction
            .stopped
            .as_ref()
            .map_or(String::new(), |why| format!(" (then the perturbed walk stopped: {why})"))
    );
    let certificate = certificate_report(gait, &walk, map, p.spectral_radius)?;
    let chain = chain_report(gait, &walk, &maps, p.spectral_radius)?;
    Ok(json!({
        "lyapunov": lyapunov,
        "ratio": ratio,
        "poincare": p,
        "certificate": certificate,
        "chain": chain,
        "contraction": {
            "initial_error": CONTRACTION_ERROR,
            "deviations": contraction.deviations,
            "ratios": ratios,
            "stopped": contraction.stopped,
        },
    }))
}

/// The step-to-step map's spectral radius and its four largest eigenvalues.
fn print_poincare(p: &PoincareReport) {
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
}

/// The quadratic certificate of (A3) on the step-to-step map `map` (radius `radius`), printed,
/// with the radius of perturbed walks on which it was seen to hold; as JSON.
fn certificate_report(
    gait: &Gait,
    walk: &SimOptions,
    map: &nalgebra::DMatrix<f64>,
    radius: f64,
) -> Result<serde_json::Value, CliError> {
    let Some(c) = step_certificate(map, radius) else {
        println!(
            "certificate of (A3): none: the step-to-step map's spectral radius r = {radius:.4} is not below 1, so no \
             quadratic V_F falls over a step (the floor r² = {:.4}); the eigenvalue of largest modulus above is the mode that grows",
            radius * radius
        );
        return Ok(serde_json::Value::Null);
    };
    println!(
        "certificate of (A3) on the step-to-step map, V_F = xᵀPx with P from the Stein equation \
         (γ = {:.4}, cond P = {:.2e}, residual {:.1e}): ρ_cert = {:.4e} against the floor r² = {:.4e}: (A3) {}",
        c.gamma,
        c.condition,
        c.stein_residual,
        c.rho_cert,
        c.floor,
        if c.certified { "holds to first order" } else { "not certified" }
    );
    let observed = observed_radius(gait, walk, &c)
        .map_err(|e| CliError::Failed(format!("certificate's observed radius: {e}")))?;
    print_observed("ρ_cert", &observed);
    let mut value = serde_json::to_value(&c).expect("a certificate serializes");
    value["observed"] = serde_json::to_value(&observed).expect("serializes");
    Ok(value)
}

/// The paper's three-phase chain of (A3) with P_F, P_U, P̃_O from the periodic Stein equations
/// (decision 044), printed; as JSON.
fn chain_report(
    gait: &Gait,
    walk: &SimOptions,
    maps: &StageMaps,
    radius: f64,
) -> Result<serde_json::Value, CliError> {
    let Some(c) = phase_chain(maps) else {
        if radius < 1.0 {
            println!("three-phase chain of (A3): none (P is worse conditioned than 1e12 at every β tried)");
        } else {
            println!("three-phase chain of (A3): none (the product of the phase maps is Φ, whose radius is not below 1)");
        }
        return Ok(serde_json::Value::Null);
    };
    let [f, u, o] = c.euclidean_gains;
    println!(
        "three-phase chain of (A3), total derivatives on the states walks reach (UA: 12 of 13 directions, the 13th at {:.0e} of the rest; OA with the foothold; K_OF K_UO K_FU = Φ to {:.0e}): \
         Euclidean gains ‖K_FU‖ = {f:.3e}, ‖K_UO‖ = {u:.3e}, ‖K_OF‖ = {o:.3e} (product² {:.3e})",
        maps.ua_gap,
        maps.composition,
        (f * u * o).powi(2)
    );
    let [g1, g2, g3] = c.stage_ratios;
    println!(
        "  P_F, P_U, P̃_O ({}, {}, {}) from the periodic Stein equations (β = {:.4}, cond {:.2e}, {:.2e}, {:.2e}, residual {:.1e}): \
         stage ratios γ² = {g1:.4e} (FA → UA), {g2:.4e} (UA → OA), {g3:.4e} (OA → FA); ρ_chain = {:.4e} (P_F alone on the step: {:.4e}): (A3) {}",
        c.dims[0],
        c.dims[1],
        c.dims[2],
        c.beta,
        c.conditions[0],
        c.conditions[1],
        c.conditions[2],
        c.stein_residual,
        c.rho_chain,
        c.rho_step,
        if c.certified { "holds to first order" } else { "not certified" }
    );
    let observed = observed_radius_of(gait, walk, &c.p[0], c.rho_chain)
        .map_err(|e| CliError::Failed(format!("chain's observed radius: {e}")))?;
    print_observed("ρ_chain", &observed);
    let mut value = serde_json::to_value(&c).expect("a chain serializes");
    value["observed"] = serde_json::to_value(&observed).expect("serializes");
    Ok(value)
}

/// The radius of perturbed walks that kept V_F(k+1) ≤ `rho` V_F(k), and the worst ratio by radius.
fn print_observed(rho: &str, observed: &ObservedRadius) {
    println!(
        "  perturbed walks keep V_F(k+1) ≤ {rho} V_F(k) (to {:.0}%, the map's accuracy) up to a deviation of {:.0e} (worst ratio/{rho} by radius: {})",
        100.0 * OBSERVED_TOLERANCE,
        observed.radius,
        observed
            .worst_by_radius
            .iter()
            .map(|[r, w]| format!("{r:.0e}: {w:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
}

/// The Poincaré map's spectral radius of a [`stability_report`].
pub fn spectral_radius(report: &serde_json::Value) -> f64 {
    report["poincare"]["spectral_radius"]
        .as_f64()
        .expect("a stability report has a spectral radius")
}

/// One row per condition: residual, tolerance, verdict.
pub fn print_conditions(report: &VerifyReport) {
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
}

impl StabilityArgs {
    /// The options of the Lyapunov-ratio sampling (clap checked the ranges: samples ≥ 1,
    /// radius finite > 0).
    pub fn ratio_options(&self) -> RatioOptions {
        RatioOptions {
            samples: self.samples,
            radius: self.radius,
            seed: self.seed,
            ..RatioOptions::default()
        }
    }
}

fn print_ratio(r: &RatioReport) {
    println!(
        "switching maps in error coordinates ({} perturbed walks of radius {:.0e}, seed {}):",
        r.options.samples, r.options.radius, r.options.seed
    );
    println!(
        "  {:<9} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "switch", "L_x", "L_t", "ε", "max|T−τ|", "sample/≤", "‖Δ(τ,0)‖"
    );
    for s in &r.switches {
        println!(
            "  {:<9} {:>10.4e} {:>10.4e} {:>10.3e} {:>10.3e} {:>10.3} {:>10.2e}",
            s.switch,
            s.l_x,
            s.l_t,
            s.epsilon,
            s.max_time_error,
            s.sample_bound_ratio,
            s.linearization.nominal_post
        );
    }
    if let Some(s) = r.switches.iter().find(|s| s.linearization.l_p.is_some()) {
        println!(
            "  {}: also depends on the swing heel's foothold p, which x_O lacks: L_p = {:.4e}, max |δp| = {:.3e} m",
            s.switch,
            s.linearization.l_p.unwrap_or(0.0),
            s.max_foothold_offset.unwrap_or(0.0)
        );
    }
    println!(
        "  k_f = {:.4e}, Δτ = {:.4} / {:.4} / {:.4} s, a_F = {:.4e}, a_O = {:.4e}, g_U = {:.4e}",
        r.k_f, r.durations[0], r.durations[1], r.durations[2], r.decay_fa, r.decay_oa, r.gain_ua
    );
    println!(
        "Lyapunov ratio ρ (Eq. 44, Q = I, Euclidean) = 2 c2F L̄²/c1F = {:.4e} (N̄ = {:.4e}, L̄ = {:.4e}; with the paper's UA gain 1: ρ = {:.4e}): (A3) {}",
        r.rho,
        r.n_bar,
        r.l_bar,
        r.rho_paper_chain,
        if r.a3_holds {
            "holds (ρ < 1)"
        } else {
            "not shown (ρ ≥ 1; the condition is sufficient, not necessary)"
        }
    );
    for c in &r.corrections {
        println!("  correction: {c}");
    }
}
