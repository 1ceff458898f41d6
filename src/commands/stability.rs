//! `gaitlab stability sweep`: the Poincaré radius, the certificate's ρ_cert, the three-phase
//! chain's ρ_chain and the paper's ρ of one gait over a grid of gains, as CSV and an SVG figure.

use gaitlab_sim::analysis::stability::{
    lyapunov_ratio, phase_chain, stage_maps, step_certificate, PoincareReport, RatioOptions,
};
use gaitlab_sim::analysis::verify::walk_options;
use gaitlab_sim::control::controller::Gains;
use gaitlab_sim::hybrid::SimOptions;
use gaitlab_sim::topology::PerDomain;

use super::load_gait;
use super::verify::POINCARE_STEP;
use crate::cli::{StabilityCommand, SweepArgs};
use crate::error::CliError;
use crate::figures::{sweep, SweepPoint};
use crate::files::{refuse_output_equal_input, write_atomic};

/// `gaitlab stability …`.
pub fn run(command: &StabilityCommand) -> Result<i32, CliError> {
    match command {
        StabilityCommand::Sweep(args) => run_sweep(args),
    }
}

fn run_sweep(args: &SweepArgs) -> Result<i32, CliError> {
    let csv = args.out.with_extension("csv");
    let svg = args.out.with_extension("svg");
    refuse_output_equal_input(&[&csv, &svg], &[&args.gait])?;
    let gait = load_gait(&args.gait)?;
    let mut points = Vec::new();
    println!("      K_p       K_d   radius      ρ_cert     ρ_chain       ρ (Eq. 44)");
    for &kd in &args.kd {
        for &kp in &args.kp {
            let point = measure(&gait, kp, kd);
            let show = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.4e}"));
            println!(
                "{kp:>9} {kd:>9} {:>8.4} {:>11} {:>11} {:>16}",
                point.radius,
                show(point.rho_cert),
                show(point.rho_chain),
                show(point.rho_paper)
            );
            points.push(point);
        }
    }
    write_atomic(&csv, csv_text(&points).as_bytes())?;
    let figure = sweep(&points).map_err(|e| CliError::Failed(format!("figure: {e}")))?;
    write_atomic(&svg, figure.as_bytes())?;
    println!("wrote {} and {}", csv.display(), svg.display());
    Ok(0)
}

/// The report's three numbers at gains K_p, K_d in every domain; a map that cannot be computed
/// (a perturbed walk falls) has radius ∞.
fn measure(gait: &gaitlab_sim::files::gait::Gait, kp: f64, kd: f64) -> SweepPoint {
    let g = Gains { kp, kd };
    let base = SimOptions {
        gains: PerDomain {
            fa: g,
            ua: g,
            oa: g,
        },
        ..SimOptions::default()
    };
    let maps = stage_maps(gait, &walk_options(&base), POINCARE_STEP).ok();
    let radius = maps.as_ref().map_or(f64::INFINITY, |m| {
        PoincareReport::of(&m.step, POINCARE_STEP).spectral_radius
    });
    let rho_cert = maps
        .as_ref()
        .and_then(|m| step_certificate(&m.step, radius))
        .map(|c| c.rho_cert);
    let rho_chain = maps.as_ref().and_then(phase_chain).map(|c| c.rho_chain);
    let rho_paper = lyapunov_ratio(gait, &base, &RatioOptions::default())
        .ok()
        .map(|r| r.rho);
    SweepPoint {
        kp,
        kd,
        radius,
        rho_cert,
        rho_chain,
        rho_paper,
    }
}

/// `kp,kd,spectral_radius,rho_cert,rho_chain,rho_paper`, one row per point (empty where there
/// is none).
fn csv_text(points: &[SweepPoint]) -> String {
    let cell = |v: Option<f64>| {
        v.filter(|v| v.is_finite())
            .map_or(String::new(), |v| format!("{v:e}"))
    };
    let mut out = String::from("kp,kd,spectral_radius,rho_cert,rho_chain,rho_paper\n");
    for p in points {
        out.push_str(&format!(
            "{},{},{},{},{},{}\n",
            p.kp,
            p.kd,
            cell(Some(p.radius)),
            cell(p.rho_cert),
            cell(p.rho_chain),
            cell(p.rho_paper)
        ));
    }
    out
}
