//! The simulation trace as SPEC §8's CSV: one header row, one row per sample, impacts twice.

use std::fmt::Write;

use crate::simulate::TraceRow;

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
