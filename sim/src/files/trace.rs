//! The simulation trace as SPEC §8's CSV: one header row, one row per sample, impacts twice.

use std::fmt::Write;

use crate::hybrid::TraceRow;

/// The header row of a trace file.
pub fn trace_header() -> String {
    let mut cols = vec!["t".to_string(), "step".into(), "domain".into()];
    for p in ["q", "dq", "ddq"] {
        cols.extend((0..9).map(|i| format!("{p}{i}")));
    }
    cols.extend((0..6).map(|i| format!("u{i}")));
    for point in ["st_heel", "st_toe", "sw_heel", "sw_toe"] {
        cols.push(format!("lam_{point}_x"));
        cols.push(format!("lam_{point}_z"));
    }
    cols.extend((0..6).map(|i| format!("y{i}")));
    cols.extend((0..6).map(|i| format!("dy{i}")));
    cols.join(",")
}

/// The whole trace as CSV text. Numbers are written in Rust's shortest round-trip form, so the
/// file holds every bit of every f64 (≥ 12 significant digits as SPEC §8 asks, and exact).
pub fn trace_csv(rows: &[TraceRow]) -> String {
    let mut s = trace_header();
    s.push('\n');
    for r in rows {
        let _ = write!(s, "{},{},{}", r.t, r.step, r.domain);
        for v in
            r.q.iter()
                .chain(r.dq.iter())
                .chain(r.ddq.iter())
                .chain(r.u.iter())
                .chain(r.lambda.iter())
        {
            let _ = write!(s, ",{v}");
        }
        for part in [&r.y, &r.dy] {
            for i in 0..6 {
                match part.get(i) {
                    Some(v) => {
                        let _ = write!(s, ",{v}");
                    }
                    None => s.push(','),
                }
            }
        }
        s.push('\n');
    }
    s
}

/// Reads a trace written by [`trace_csv`] (SPEC §8). Errors name the line and the column.
pub fn parse_trace_csv(text: &str) -> Result<Vec<TraceRow>, String> {
    use crate::topology::Domain;
    use crate::topology::VectorQ;
    let mut lines = text.lines();
    let header = lines.next().ok_or("the trace is empty")?;
    if header.trim() != trace_header() {
        return Err("line 1: not a gaitlab trace header (SPEC §8 columns)".into());
    }
    let names: Vec<String> = trace_header().split(',').map(String::from).collect();
    let mut rows = Vec::new();
    for (k, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let n = k + 2;
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != names.len() {
            return Err(format!(
                "line {n}: {} columns, expected {}",
                cells.len(),
                names.len()
            ));
        }
        let num = |i: usize| -> Result<f64, String> {
            cells[i]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    format!(
                        "line {n}, column `{}`: `{}` is not a finite number",
                        names[i], cells[i]
                    )
                })
        };
        let step = cells[1].parse::<usize>().map_err(|_| {
            format!(
                "line {n}, column `step`: `{}` is not a step number",
                cells[1]
            )
        })?;
        let domain: Domain = cells[2].parse().map_err(|_| {
            format!(
                "line {n}, column `domain`: `{}` is not FA, UA or OA",
                cells[2]
            )
        })?;
        let vec9 = |first: usize| -> Result<VectorQ, String> {
            let mut v = VectorQ::zeros();
            for i in 0..9 {
                v[i] = num(first + i)?;
            }
            Ok(v)
        };
        let mut u = [0.0; 6];
        for (i, x) in u.iter_mut().enumerate() {
            *x = num(30 + i)?;
        }
        let mut lambda = [0.0; 8];
        for (i, x) in lambda.iter_mut().enumerate() {
            *x = num(36 + i)?;
        }
        let optional = |first: usize| -> Result<Vec<f64>, String> {
            (first..first + 6)
                .take_while(|&i| !cells[i].is_empty())
                .map(num)
                .collect()
        };
        rows.push(TraceRow {
            t: num(0)?,
            step,
            domain,
            q: vec9(3)?,
            dq: vec9(12)?,
            ddq: vec9(21)?,
            u,
            lambda,
            y: optional(44)?,
            dy: optional(50)?,
        });
    }
    Ok(rows)
}
