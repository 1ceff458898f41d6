//! `gaitlab plot TRACE.csv --out DIR` (and `gaitlab simulate --plot DIR`): the figures of a walk.

use std::path::Path;

use gaitlab_sim::files::trace::parse_trace_csv;
use gaitlab_sim::hybrid::TraceRow;
use gaitlab_sim::{Domain, RobotModel};

use super::{load_gait, with_path};
use crate::cli::PlotArgs;
use crate::error::CliError;
use crate::figures::{all_figures, Walk};
use crate::files::write_atomic;

/// Writes every figure of the walk into `dir`; returns the paths written.
pub fn write_figures(
    dir: &Path,
    rows: &[TraceRow],
    model: &RobotModel,
    speed: f64,
    x0: f64,
    step: usize,
) -> Result<Vec<String>, CliError> {
    if rows.is_empty() {
        return Err(CliError::BadInput("the walk has no samples to draw".into()));
    }
    let walk = Walk {
        rows,
        model,
        speed,
        x0,
    };
    let figures = all_figures(&walk, step).map_err(CliError::BadInput)?;
    std::fs::create_dir_all(dir).map_err(|e| CliError::Write {
        path: dir.display().to_string(),
        source: e,
    })?;
    let mut written = Vec::new();
    for (name, text) in figures {
        let path = dir.join(name);
        write_atomic(&path, text.as_bytes())?;
        written.push(path.display().to_string());
    }
    Ok(written)
}

/// x_d(t) = v t + x₀ fitted by least squares to x_b − y₀ on the FA rows.
fn fit_desired(rows: &[TraceRow]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.domain == Domain::FA)
        .filter_map(|r| r.y.first().map(|y0| (r.t, r.q[0] - y0)))
        .collect();
    let n = pts.len() as f64;
    let (st, sx) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mt, mx) = (st / n, sx / n);
    let (stt, stx) = pts.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mt).powi(2), a.1 + (p.0 - mt) * (p.1 - mx))
    });
    (pts.len() >= 2 && stt > 0.0).then(|| (stx / stt, mx - stx / stt * mt))
}

/// `gaitlab plot`.
pub fn run(model: RobotModel, args: &PlotArgs) -> Result<i32, CliError> {
    let bad = |m: String| CliError::BadInput(with_path(&args.trace, m));
    crate::files::verify_set(&args.trace)?;
    let text =
        gaitlab_sim::files::schema::read_text(&args.trace).map_err(|e| bad(e.to_string()))?;
    let rows = parse_trace_csv(&text).map_err(bad)?;
    let (model, speed, x0) = match &args.gait {
        Some(p) => {
            let g = load_gait(p)?;
            (g.robot.clone(), g.speed, g.x0)
        }
        None => {
            let (v, x0) = fit_desired(&rows)
                .ok_or_else(|| bad("no FA rows to recover x_d(t) from; give --gait".into()))?;
            (model, v, x0)
        }
    };
    for path in write_figures(&args.out, &rows, &model, speed, x0, args.step)? {
        println!("wrote {path}");
    }
    Ok(0)
}
