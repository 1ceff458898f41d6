//! A gait family against speed (`gaitlab library plot`).

use plotters::prelude::*;

use super::chart::{colour, err, labelled_line, legend, span};

/// One member of a family figure: speed (m/s), objective, step length (m), durations (s) and ρ.
pub struct FamilyPoint {
    pub speed: f64,
    pub objective: f64,
    pub step_length: f64,
    pub durations: [f64; 3],
    pub rho: Option<f64>,
}

/// One panel of the family figure: title, y axis, curve names, and the values it draws.
type Panel = (&'static str, &'static str, &'static [&'static str], Pick);
type Pick = fn(&FamilyPoint) -> Vec<f64>;

/// The panels drawn on a linear scale; ρ, on a log scale, is [`rho_panel`].
const PANELS: [Panel; 3] = [
    (
        "Cost ∫‖u‖²dt / L",
        "cost (N²·m·s)",
        &["objective"],
        |p| vec![p.objective],
    ),
    ("Step length", "L (m)", &["L"], |p| vec![p.step_length]),
    (
        "Domain durations",
        "duration (s)",
        &["T_F", "T_U", "T_O"],
        |p| p.durations.to_vec(),
    ),
];

type Area<'b> = DrawingArea<SVGBackend<'b>, plotters::coord::Shift>;

/// A gait family against speed: objective, step length, domain durations and ρ (log scale).
pub fn family(points: &[FamilyPoint]) -> Result<String, String> {
    if points.is_empty() {
        return Err("the library has no members".into());
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1100, 760)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled("Gait family against speed", ("sans-serif", 22))
            .map_err(err)?;
        let areas = root.split_evenly((2, 2));
        let speeds = span(points.iter().map(|p| p.speed));
        for (area, panel) in areas.iter().zip(PANELS) {
            linear_panel(area, points, speeds, panel)?;
        }
        rho_panel(&areas[3], points, speeds)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// One linear panel: each named value against speed, a line with a dot per member.
fn linear_panel(
    area: &Area,
    points: &[FamilyPoint],
    (v0, v1): (f64, f64),
    (title, desc, names, pick): Panel,
) -> Result<(), String> {
    let values: Vec<Vec<f64>> = points.iter().map(pick).collect();
    let (y0, y1) = span(values.iter().flatten().copied());
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(v0..v1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("v (m/s)")
        .y_desc(desc)
        .draw()
        .map_err(err)?;
    for (k, name) in names.iter().enumerate() {
        let c = colour(k);
        let pts: Vec<(f64, f64)> = points
            .iter()
            .zip(&values)
            .map(|(p, v)| (p.speed, v[k]))
            .collect();
        labelled_line(&mut chart, name, c, pts.clone())?;
        chart
            .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, c.filled())))
            .map_err(err)?;
    }
    legend(&mut chart, SeriesLabelPosition::MiddleRight)
}

/// The ρ a log axis draws. Plotters' log axis does not end on ranges reaching 0, ∞ or the ends
/// of f64 (ρ = 5e-324 or 1e308), and no physical ratio of Eq. 44 lies beyond 10^±100, so a ρ
/// outside is drawn as a triangle at the axis edge, labelled out of range, and logged.
const RHO_RANGE: (f64, f64) = (1e-100, 1e100);

/// Members' (speed (m/s), ρ) pairs.
type RhoPoints = Vec<(f64, f64)>;

/// The members' ρ split into (drawable, out of range).
fn split_rho(points: &[FamilyPoint]) -> (RhoPoints, RhoPoints) {
    let all = points
        .iter()
        .filter_map(|p| p.rho.filter(|r| *r > 0.0).map(|r| (p.speed, r)));
    all.partition(|(_, r)| (RHO_RANGE.0..=RHO_RANGE.1).contains(r))
}

/// ρ against speed on a log scale spanning a decade beyond the members' values (within
/// [`RHO_RANGE`]).
fn rho_panel(area: &Area, points: &[FamilyPoint], (v0, v1): (f64, f64)) -> Result<(), String> {
    let (rho, outside) = split_rho(points);
    let (lo, hi) = rho.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.1), b.max(p.1))
    });
    let (mut lo, mut hi) = if rho.is_empty() {
        (0.1, 10.0)
    } else {
        (lo / 10.0, hi * 10.0)
    };
    for (v, r) in &outside {
        tracing::warn!(
            "library plot: ρ = {r:e} at v = {v} m/s is out of range for the log axis \
             [{:e}, {:e}]; drawn as a triangle at its edge",
            RHO_RANGE.0,
            RHO_RANGE.1
        );
        if *r > 1.0 {
            hi = hi.max(10.0);
        } else {
            lo = lo.min(0.1);
        }
    }
    let mut chart = ChartBuilder::on(area)
        .caption(
            "Lyapunov ratio ρ (Eq. 44; (A3) needs ρ < 1)",
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(v0..v1, (lo..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("v (m/s)")
        .y_desc("ρ")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(rho.clone(), colour(3).stroke_width(2)))
        .map_err(err)?;
    chart
        .draw_series(
            rho.into_iter()
                .map(|p| Circle::new(p, 4, colour(3).filled())),
        )
        .map_err(err)?;
    if outside.is_empty() {
        return Ok(());
    }
    let edge = |(v, r): (f64, f64)| (v, if r > 1.0 { hi } else { lo });
    let c = colour(1);
    chart
        .draw_series(
            outside
                .into_iter()
                .map(|p| TriangleMarker::new(edge(p), 7, c.filled())),
        )
        .map_err(err)?
        .label("ρ out of range, at the edge")
        .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, c.filled()));
    legend(&mut chart, SeriesLabelPosition::UpperLeft)
}
