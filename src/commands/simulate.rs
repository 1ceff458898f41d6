//! `gaitlab simulate GAIT.json`: walk a gait and report.

use std::fmt::Write;
use std::path::Path;

use gaitlab_sim::control::controller::Gains;
use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::files::trace::trace_csv;
use gaitlab_sim::hybrid::{
    simulate, InitialCondition, SimOptions, SimResult, StepRecord, Termination,
};
use gaitlab_sim::topology::PerDomain;
use gaitlab_sim::{RobotModel, VectorQ};
use serde::Deserialize;
use serde_json::json;

use super::{exactly, load_gait, with_path};
use crate::cli::SimulateArgs;
use crate::error::CliError;
use crate::files::{refuse_output_equal_input, write_set};

/// Schema tag of `simulate --json`.
pub const SIMULATE_SCHEMA: &str = "gaitlab.simulate/1";

/// Violations listed one per line in the text report; the rest are counted.
const LISTED_VIOLATIONS: usize = 20;

/// The `--state-offset` file: offsets added to the nominal initial q and q̇ (9 values each).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StateOffset {
    #[serde(default)]
    q: Option<Vec<f64>>,
    #[serde(default)]
    dq: Option<Vec<f64>>,
}

fn state_offset(path: &Path) -> Result<(VectorQ, VectorQ), CliError> {
    let bad = |m: String| CliError::BadInput(with_path(path, m));
    let text = gaitlab_sim::files::schema::read_text(path).map_err(|e| bad(e.to_string()))?;
    let value = gaitlab_sim::files::schema::parse_json(&text, "state-offset file")
        .map_err(|e| bad(e.to_string()))?;
    gaitlab_sim::files::schema::expect_object(&value, &["q", "dq"], "state-offset file")
        .map_err(|e| bad(e.to_string()))?;
    let offset: StateOffset = serde_json::from_value(value).map_err(|e| bad(e.to_string()))?;
    let vector = |key: &str, v: Option<Vec<f64>>| -> Result<VectorQ, CliError> {
        match v {
            None => Ok(VectorQ::zeros()),
            Some(v) => Ok(VectorQ::from_vec(
                exactly(key, &v, 9).map_err(|e| bad(e.to_string()))?,
            )),
        }
    };
    Ok((vector("q", offset.q)?, vector("dq", offset.dq)?))
}

/// Refuses `--trace`/`--json` naming an input (the gait, the state offset) or each other.
fn refuse_inputs_as_outputs(args: &SimulateArgs) -> Result<(), CliError> {
    let outputs: Vec<&Path> = [&args.trace, &args.json]
        .into_iter()
        .flatten()
        .map(|p| p.as_path())
        .collect();
    let inputs: Vec<&Path> = [Some(&args.gait), args.state_offset.as_ref()]
        .into_iter()
        .flatten()
        .map(|p| p.as_path())
        .collect();
    refuse_output_equal_input(&outputs, &inputs)
}

/// The walk's gait: the file's, on the `--model-mismatch` robot when one is given.
struct Walked {
    gait: Gait,
    /// The robot the gait was planned for, when it is walked on another one.
    planned_for: Option<String>,
}

fn walked_gait(robot: Option<&RobotModel>, args: &SimulateArgs) -> Result<Walked, CliError> {
    let mut gait = load_gait(&args.gait)?;
    let planned_for = match robot {
        Some(plant) if args.model_mismatch => {
            let name = std::mem::replace(&mut gait.robot, plant.clone()).name;
            Some(name)
        }
        None if args.model_mismatch => {
            return Err(CliError::BadInput(
                "--model-mismatch: give the robot to walk the gait on with --robot FILE".into(),
            ))
        }
        _ => None,
    };
    Ok(Walked { gait, planned_for })
}

/// The controller and simulator settings of the command line.
fn sim_options(args: &SimulateArgs) -> SimOptions {
    let gains = Gains {
        kp: args.kp,
        kd: args.kd,
    };
    SimOptions {
        steps: args.steps,
        gains: PerDomain {
            fa: gains,
            ua: gains,
            oa: gains,
        },
        modified_xd: !args.no_modified_xd,
        blend_start: args.blend_start,
        torque_solver: args.oa_torques.solver(),
        pushes: args.push.iter().map(|p| p.0).collect(),
        fall_height: args.fall_height,
        ..SimOptions::default()
    }
}

/// `gaitlab simulate`.
pub fn run(robot: Option<&RobotModel>, args: &SimulateArgs) -> Result<i32, CliError> {
    refuse_inputs_as_outputs(args)?;
    let Walked { gait, planned_for } = walked_gait(robot, args)?;
    let mut init = InitialCondition::from_gait(&gait, args.initial_error);
    if let Some(p) = &args.state_offset {
        let (dq, ddq) = state_offset(p)?;
        init.q += dq;
        init.dq += ddq;
    }
    let opts = sim_options(args);
    if let Some(name) = &planned_for {
        println!(
            "model mismatch: the gait planned for robot `{name}` walks on robot `{}` (--robot)",
            gait.robot.name
        );
    }
    println!(
        "fall: the hip below {:.4} m{} or the torso pitched beyond {} rad",
        opts.fall_height_for(&gait.robot),
        if args.fall_height.is_some() {
            " (--fall-height)"
        } else {
            " (scaled to the robot)"
        },
        opts.torso_limit
    );
    let result = simulate(&gait, &init, &opts);
    print!("{}", report_text(&gait, &result, args.steps));
    let stability = (!args.no_stability).then(|| stability(&gait, &opts, args));
    write_outputs(args, &gait, &result, planned_for.as_deref(), stability)?;
    let ok = result.termination == Termination::Completed && result.violations().next().is_none();
    Ok(if ok { 0 } else { 1 })
}

/// The stability report of the gait under this controller (SPEC §6), which ends every run; a
/// report that cannot be computed is said so, and the run's own outcome stands.
fn stability(gait: &Gait, opts: &SimOptions, args: &SimulateArgs) -> serde_json::Value {
    println!("\nstability of the gait under this controller (SPEC §6; --no-stability skips it):");
    let base = SimOptions {
        gains: opts.gains,
        modified_xd: opts.modified_xd,
        ..SimOptions::default()
    };
    match super::verify::stability_report(gait, &base, &args.sampling.ratio_options()) {
        Ok(v) => v,
        Err(e) => {
            println!("stability report not computed: {e}");
            json!({ "error": e.to_string() })
        }
    }
}

/// The trace, the figures and the JSON report that the options ask for.
fn write_outputs(
    args: &SimulateArgs,
    gait: &Gait,
    result: &SimResult,
    planned_for: Option<&str>,
    stability: Option<serde_json::Value>,
) -> Result<(), CliError> {
    if let Some(dir) = &args.plot {
        for path in
            super::plot::write_figures(dir, &result.trace, &gait.robot, gait.speed, gait.x0, 0)?
        {
            println!("wrote {path}");
        }
    }
    // The trace and the report are one set: both written and synced before either replaces
    // what was there (files::write_set).
    let trace = args.trace.as_ref().map(|p| (p, trace_csv(&result.trace)));
    let report = args.json.as_ref().map(|p| {
        let mut report = report_json(result, args.steps);
        report["robot"] = json!(gait.robot.name);
        if let Some(name) = planned_for {
            report["model_mismatch"] = json!({ "planned_for": name, "walked_on": gait.robot.name });
        }
        if let Some(st) = stability {
            report["stability"] = st;
        }
        let text = serde_json::to_string_pretty(&report).expect("a report serializes");
        (p, text + "\n")
    });
    let set: Vec<(&Path, &[u8])> = trace
        .iter()
        .chain(report.iter())
        .map(|(p, text)| (p.as_path(), text.as_bytes()))
        .collect();
    write_set(&set)
}

/// The per-step table and the summary of a walk of `steps` steps asked for.
pub fn report_text(gait: &Gait, r: &SimResult, steps: usize) -> String {
    let mut s = step_table(&r.steps);
    let peak = |f: fn(&StepRecord) -> f64| r.steps.iter().map(f).fold(0.0, f64::max);
    let max_e = peak(|s| s.peak_position_error);
    let max_me = peak(|s| s.peak_modified_position_error);
    let _ = writeln!(
        s,
        "\ngait: v = {} m/s, x0 = {} m, L = {} m, T = {:.4} s",
        gait.speed,
        gait.x0,
        gait.step_length,
        gait.period()
    );
    let _ = writeln!(s, "steps completed: {} of {steps}", r.steps_completed());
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
    for v in violations.iter().take(LISTED_VIOLATIONS) {
        let _ = writeln!(s, "  {v}");
    }
    if violations.len() > LISTED_VIOLATIONS {
        let _ = writeln!(s, "  … and {} more", violations.len() - LISTED_VIOLATIONS);
    }
    s
}

/// One line per step: each domain's actual and nominal duration, its peak output error, the
/// peak global-position errors and the count of violations.
fn step_table(steps: &[StepRecord]) -> String {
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
    for st in steps {
        let mut start = st.t_start;
        let mut cols = Vec::new();
        for (end, desired) in st.switch_times.iter().zip(&st.desired_switch_times) {
            cols.push(format!("{:.4}/{:.4}", end - start, desired - start));
            start = *end;
        }
        cols.resize(3, "—".into());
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
    s
}

/// The report as JSON (`gaitlab.simulate/1`).
pub fn report_json(r: &SimResult, steps: usize) -> serde_json::Value {
    json!({
        "schema": SIMULATE_SCHEMA,
        "termination": r.termination,
        "steps_asked": steps,
        "steps_completed": r.steps_completed(),
        "final_position_error": r.final_position_error,
        "final_modified_position_error": r.final_modified_position_error,
        "steps": r.steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitlab_sim::hybrid::{Violation, ViolationKind};
    use gaitlab_sim::Domain;

    /// A run that fell in its first step of 40, with 23 violations.
    fn fallen() -> SimResult {
        let v = Violation {
            kind: ViolationKind::TorqueLimit,
            step: 0,
            domain: Domain::FA,
            t: 0.1,
            value: 2.0,
            limit: 1.0,
            detail: "stance knee".into(),
        };
        SimResult {
            steps: vec![StepRecord {
                step: 0,
                t_start: 0.0,
                switch_times: vec![0.5],
                desired_switch_times: vec![0.6],
                peak_error: vec![1e-3],
                peak_position_error: 1e-2,
                peak_modified_position_error: 1e-2,
                violations: vec![v; LISTED_VIOLATIONS + 3],
            }],
            trace: Vec::new(),
            termination: Termination::Fell {
                step: 0,
                t: 0.5,
                reason: gaitlab_sim::hybrid::FallReason::HipTooLow {
                    height: 0.3,
                    limit: 0.45,
                },
            },
            steps_requested: 40,
            final_position_error: 1e-2,
            final_modified_position_error: 1e-2,
        }
    }

    #[test]
    fn the_report_counts_the_steps_asked_for_and_the_violations_not_listed() {
        let gait = Gait::from_json(include_str!("../../gaits/p1-planar7-v0.20.json")).unwrap();
        let text = report_text(&gait, &fallen(), 40);
        assert!(text.contains("steps completed: 0 of 40\n"), "{text}");
        assert!(text.contains("violations: 23\n"), "{text}");
        assert!(text.contains("  … and 3 more\n"), "{text}");
        assert_eq!(text.matches("stance knee").count(), LISTED_VIOLATIONS);
    }
}
