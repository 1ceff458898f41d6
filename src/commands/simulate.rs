//! `gaitlab simulate GAIT.json`: walk a gait and report.

use std::path::Path;

use gaitlab_sim::control::controller::{Gains, TorqueSolver};
use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::files::trace::trace_csv;
use gaitlab_sim::hybrid::{simulate, InitialCondition, Push, SimOptions, SimResult, Termination};
use gaitlab_sim::topology::PerDomain;
use gaitlab_sim::VectorQ;
use serde_json::json;

use super::{load_robot, parse_vector};
use crate::cli::SimulateArgs;
use crate::error::CliError;
use crate::files::write_atomic;

pub fn parse_push(text: &str) -> Result<Push, CliError> {
    let v = text
        .split(':')
        .map(|s| s.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<Vec<_>>>()
        .filter(|v| v.len() == 3 && v[0] >= 0.0)
        .ok_or_else(|| {
            CliError::BadInput(format!(
                "--push `{text}`: expected TIME:PX:PZ, three finite numbers, TIME ≥ 0"
            ))
        })?;
    Ok(Push {
        time: v[0],
        impulse: [v[1], v[2]],
    })
}

fn state_offset(path: &Path) -> Result<(VectorQ, VectorQ), CliError> {
    let bad = |m: String| CliError::BadInput(format!("{}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let mut out = [VectorQ::zeros(), VectorQ::zeros()];
    for (i, key) in ["q", "dq"].iter().enumerate() {
        if let Some(x) = v.get(*key) {
            let list = x
                .as_array()
                .and_then(|a| a.iter().map(|e| e.as_f64()).collect::<Option<Vec<_>>>())
                .ok_or_else(|| bad(format!("field `{key}`: expected an array of 9 numbers")))?;
            out[i] = VectorQ::from_vec(parse_vector(
                key,
                &list
                    .iter()
                    .map(|x| x.to_string())
                    .collect::<Vec<_>>()
                    .join(","),
                9,
            )?);
        }
    }
    Ok((out[0], out[1]))
}

/// `gaitlab simulate`.
pub fn run(robot: Option<&Path>, args: &SimulateArgs) -> Result<i32, CliError> {
    let mut gait = Gait::from_file(&args.gait)
        .map_err(|e| CliError::BadInput(format!("{}: {e}", args.gait.display())))?;
    if robot.is_some() {
        // The simulated plant may differ from the robot the gait was planned for.
        gait.robot = load_robot(robot)?;
    }
    for (name, v) in [
        ("--kp", args.kp),
        ("--kd", args.kd),
        ("--initial-error", args.initial_error),
    ] {
        if !v.is_finite() || (name != "--initial-error" && v <= 0.0) {
            return Err(CliError::BadInput(format!(
                "{name}: {v} is not a valid value"
            )));
        }
    }
    let ratio_options = args.sampling.ratio_options()?;
    let mut init = InitialCondition::from_gait(&gait, args.initial_error);
    if let Some(p) = &args.state_offset {
        let (dq, ddq) = state_offset(p)?;
        init.q += dq;
        init.dq += ddq;
    }
    let gains = Gains {
        kp: args.kp,
        kd: args.kd,
    };
    let opts = SimOptions {
        steps: args.steps,
        gains: PerDomain {
            fa: gains,
            ua: gains,
            oa: gains,
        },
        modified_xd: !args.no_modified_xd,
        blend_start: args.blend_start,
        torque_solver: if args.torque_qp {
            TorqueSolver::Qp
        } else {
            TorqueSolver::MinimumNorm
        },
        pushes: args
            .push
            .iter()
            .map(|p| parse_push(p))
            .collect::<Result<_, _>>()?,
        ..SimOptions::default()
    };
    let result = simulate(&gait, &init, &opts);
    print!("{}", report_text(&gait, &result));
    // The stability report of the gait under this controller ends every run (SPEC §6); a
    // report that cannot be computed is said so, and the run's own outcome stands.
    let stability = if args.no_stability {
        None
    } else {
        println!(
            "\nstability of the gait under this controller (SPEC §6; --no-stability skips it):"
        );
        let base = SimOptions {
            gains: opts.gains,
            modified_xd: opts.modified_xd,
            ..SimOptions::default()
        };
        Some(
            match super::verify::stability_report(&gait, &base, &ratio_options) {
                Ok(v) => v,
                Err(e) => {
                    println!("stability report not computed: {e}");
                    json!({ "error": e.to_string() })
                }
            },
        )
    };
    if let Some(path) = &args.trace {
        write_atomic(path, trace_csv(&result.trace).as_bytes())?;
    }
    if let Some(dir) = &args.plot {
        for path in
            super::plot::write_figures(dir, &result.trace, &gait.robot, gait.speed, gait.x0, 0)?
        {
            println!("wrote {path}");
        }
    }
    if let Some(path) = &args.json {
        let mut report = report_json(&result);
        if let Some(st) = stability {
            report["stability"] = st;
        }
        let text = serde_json::to_string_pretty(&report).expect("a report serializes");
        write_atomic(path, (text + "\n").as_bytes())?;
    }
    let ok = result.termination == Termination::Completed && result.violations().next().is_none();
    Ok(if ok { 0 } else { 1 })
}

/// The per-step table and summary.
pub fn report_text(gait: &Gait, r: &SimResult) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>4}  {:>15}  {:>15}  {:>15}  {:>9} {:>9} {:>9}  {:>9} {:>9}  {:>4}",
        "step",
        "T_F/τ_F (s)",
        "T_U/τ_U (s)",
        "T_O/τ_O (s)",
        "|y|FA",
        "|y|UA",
        "|y|OA",
        "|x−x_d|",
        "|x−x̄_d|",
        "viol"
    );
    for st in &r.steps {
        let mut start = st.t_start;
        let mut cols = Vec::new();
        for (i, end) in st.switch_times.iter().enumerate() {
            let nominal = st.desired_switch_times[i] - start;
            cols.push(format!("{:.4}/{:.4}", end - start, nominal));
            start = *end;
        }
        while cols.len() < 3 {
            cols.push("—".into());
        }
        let peaks: Vec<String> = (0..3)
            .map(|i| {
                st.peak_error
                    .get(i)
                    .map_or("—".into(), |v| format!("{v:.2e}"))
            })
            .collect();
        let _ = writeln!(
            s,
            "{:>4}  {:>15}  {:>15}  {:>15}  {:>9} {:>9} {:>9}  {:>9.2e} {:>9.2e}  {:>4}",
            st.step,
            cols[0],
            cols[1],
            cols[2],
            peaks[0],
            peaks[1],
            peaks[2],
            st.peak_position_error,
            st.peak_modified_position_error,
            st.violations.len()
        );
    }
    let max_e = r
        .steps
        .iter()
        .map(|s| s.peak_position_error)
        .fold(0.0, f64::max);
    let max_me = r
        .steps
        .iter()
        .map(|s| s.peak_modified_position_error)
        .fold(0.0, f64::max);
    let _ = writeln!(
        s,
        "\ngait: v = {} m/s, x0 = {} m, L = {} m, T = {:.4} s",
        gait.speed,
        gait.x0,
        gait.step_length,
        gait.period()
    );
    let _ = writeln!(
        s,
        "steps completed: {} of {}",
        r.steps_completed(),
        r.steps_requested
    );
    let _ = writeln!(s, "termination: {}", r.termination);
    let _ = writeln!(
        s,
        "global position error vs x_d:  max {max_e:.3e} m, final {:.3e} m",
        r.final_position_error
    );
    let _ = writeln!(
        s,
        "global position error vs x̄_d: max {max_me:.3e} m, final {:.3e} m",
        r.final_modified_position_error
    );
    let violations: Vec<_> = r.violations().collect();
    let _ = writeln!(s, "violations: {}", violations.len());
    for v in violations.iter().take(20) {
        let _ = writeln!(s, "  {v}");
    }
    if violations.len() > 20 {
        let _ = writeln!(s, "  … and {} more", violations.len() - 20);
    }
    s
}

/// The report as JSON.
pub fn report_json(r: &SimResult) -> serde_json::Value {
    json!({
        "termination": r.termination,
        "steps_completed": r.steps_completed(),
        "final_position_error": r.final_position_error,
        "final_modified_position_error": r.final_modified_position_error,
        "steps": r.steps,
    })
}
