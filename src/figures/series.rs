//! The time-series figures of a walk: the paper's Fig. 3 (global position against x_d and
//! x̄_d, domains shaded) and Fig. 4 (joint phase portraits), torques with their limits, contact
//! forces with the friction margin, tracking errors per domain.

use gaitlab_sim::hybrid::TraceRow;
use gaitlab_sim::Domain;
use plotters::prelude::*;

use super::chart::*;
use super::Walk;

/// Fig. 3: x_b(t) against x_d(t) and x̄_d(t), FA/UA/OA shaded; below, x_b − x_d and x_b − x̄_d.
pub fn global_position(walk: &Walk) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 700)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (upper, lower) = root.split_vertically(420);
        let (t0, t1) = walk.t_range();
        let rows = walk.rows;
        let (y0, y1) = span(rows.iter().flat_map(|r| [r.q[0], walk.x_d(r.t)]));
        let caption = Some(("Global position (paper's Fig. 3)", 20));
        let mut chart = time_chart(&upper, caption, (t0, t1), (y0, y1), "x (m)")?;
        for (a, b, d) in domain_spans(rows) {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(a, y0), (b, y1)],
                    shade(d).filled(),
                )))
                .map_err(err)?;
        }
        let series: [Series; 3] = [
            (
                "x_b",
                colour(0),
                rows.iter().map(|r| (r.t, r.q[0])).collect(),
            ),
            (
                "x_d",
                colour(1),
                rows.iter().map(|r| (r.t, walk.x_d(r.t))).collect(),
            ),
            (
                "x̄_d",
                colour(2),
                rows.iter().map(|r| (r.t, walk.x_bar(r))).collect(),
            ),
        ];
        for (name, c, pts) in series {
            labelled_line(&mut chart, name, c, pts)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        let errors: [Series; 2] = [
            (
                "x_b − x_d",
                colour(1),
                rows.iter().map(|r| (r.t, r.q[0] - walk.x_d(r.t))).collect(),
            ),
            (
                "x_b − x̄_d",
                colour(2),
                rows.iter().map(|r| (r.t, r.q[0] - walk.x_bar(r))).collect(),
            ),
        ];
        let (e0, e1) = span(errors.iter().flat_map(|(_, _, p)| p.iter().map(|v| v.1)));
        let mut chart = time_chart(&lower, None, (t0, t1), (e0, e1), "error (m)")?;
        for (name, c, pts) in errors {
            labelled_line(&mut chart, name, c, pts)?;
        }
        legend(&mut chart, SeriesLabelPosition::MiddleRight)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// A 2 × 3 grid of panels, one per joint (or torque): `panel(i)` gives its series and limits.
fn joint_grid(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    panel: &dyn Fn(usize) -> (Vec<(f64, f64)>, Option<f64>),
) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1200, 760)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(err)?;
        for (i, area) in root.split_evenly((2, 3)).iter().enumerate() {
            let (pts, limit) = panel(i);
            let (x0, x1) = span(pts.iter().map(|p| p.0));
            let (mut y0, mut y1) = span(pts.iter().map(|p| p.1));
            if let Some(l) = limit {
                (y0, y1) = (y0.min(-l * 1.05), y1.max(l * 1.05));
            }
            let mut chart = ChartBuilder::on(area)
                .caption(JOINTS[i], ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(x_desc)
                .y_desc(y_desc)
                .x_labels(5)
                .draw()
                .map_err(err)?;
            chart
                .draw_series(LineSeries::new(pts, colour(i).stroke_width(1)))
                .map_err(err)?;
            if let Some(l) = limit {
                for s in [-l, l] {
                    chart
                        .draw_series(LineSeries::new(
                            [(x0, s), (x1, s)],
                            RGBColor(60, 60, 60).stroke_width(2),
                        ))
                        .map_err(err)?;
                }
            }
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// Fig. 4: phase portraits q_i against q̇_i of the six joints over all steps (stance/swing in
/// each step's labels, so the periodic orbit closes).
pub fn phase_portraits(walk: &Walk) -> Result<String, String> {
    joint_grid(
        "Joint phase portraits (paper's Fig. 4)",
        "q (rad)",
        "q̇ (rad/s)",
        &|i| {
            (
                walk.rows
                    .iter()
                    .map(|r| (r.q[3 + i], r.dq[3 + i]))
                    .collect(),
                None,
            )
        },
    )
}

/// Joint torques against time with ± their limits (grey).
pub fn torques(walk: &Walk) -> Result<String, String> {
    let limits = walk.model.torque_limits_u();
    joint_grid("Joint torques and limits", "t (s)", "u (N·m)", &|i| {
        (
            walk.rows.iter().map(|r| (r.t, r.u[i])).collect(),
            Some(limits[i]),
        )
    })
}

/// Normal forces of the held points, and their friction margin μλ_z − |λ_x| (≥ 0 inside the
/// cone), against time.
pub fn contact_forces(walk: &Walk) -> Result<String, String> {
    let mu = walk.model.friction_coefficient;
    let held = |r: &TraceRow, p: usize| r.lambda[2 * p + 1] != 0.0 || r.lambda[2 * p] != 0.0;
    let per_point = |f: &dyn Fn(&TraceRow, usize) -> f64| -> Vec<Vec<(f64, f64)>> {
        (0..4)
            .map(|p| {
                walk.rows
                    .iter()
                    .filter(|r| held(r, p))
                    .map(|r| (r.t, f(r, p)))
                    .collect()
            })
            .collect()
    };
    let normal = per_point(&|r, p| r.lambda[2 * p + 1]);
    let margin = per_point(&|r, p| mu * r.lambda[2 * p + 1] - r.lambda[2 * p].abs());
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 720)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (upper, lower) = root.split_vertically(360);
        let (t0, t1) = walk.t_range();
        for (area, data, title, desc) in [
            (&upper, &normal, "Contact normal forces", "λ_z (N)"),
            (
                &lower,
                &margin,
                "Friction margin μλ_z − |λ_x| (< 0: outside the cone)",
                "margin (N)",
            ),
        ] {
            let (y0, y1) = span(data.iter().flatten().map(|p| p.1).chain([0.0]));
            let mut chart = time_chart(area, Some((title, 18)), (t0, t1), (y0, y1), desc)?;
            for (p, pts) in data.iter().enumerate() {
                let c = colour(p);
                chart
                    .draw_series(pts.iter().map(|&(t, v)| Circle::new((t, v), 1, c.filled())))
                    .map_err(err)?
                    .label(POINTS[p])
                    .legend(move |(x, y)| Circle::new((x + 10, y), 3, c.filled()));
            }
            chart
                .draw_series(LineSeries::new([(t0, 0.0), (t1, 0.0)], BLACK))
                .map_err(err)?;
            legend(&mut chart, SeriesLabelPosition::MiddleRight)?;
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// max_i |y_i| (log scale) against time, one panel per domain.
pub fn tracking_errors(walk: &Walk) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (t0, t1) = walk.t_range();
        for (k, area) in root.split_evenly((3, 1)).iter().enumerate() {
            let d = Domain::ALL[k];
            let pts: Vec<(f64, f64)> = walk
                .rows
                .iter()
                .filter(|r| r.domain == d)
                .map(|r| {
                    (
                        r.t,
                        r.y.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-14),
                    )
                })
                .collect();
            let hi = pts.iter().map(|p| p.1).fold(1e-12, f64::max) * 3.0;
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("Tracking error in {d}: max |y_i|"),
                    ("sans-serif", 16),
                )
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(70)
                .build_cartesian_2d(t0..t1, (1e-14..hi).log_scale())
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("t (s)")
                .y_desc("|y| (m, rad)")
                .y_label_formatter(&|v| format!("{v:.0e}"))
                .draw()
                .map_err(err)?;
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 1, colour(k).filled())))
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}
