//! The stability of one gait over a grid of gains (`gaitlab stability sweep`).

use plotters::prelude::*;

use super::chart::{colour, err, legend, span};

/// One grid point: the gains and what the stability report measures there.
pub struct SweepPoint {
    pub kp: f64,
    pub kd: f64,
    /// The step-to-step map's spectral radius.
    pub radius: f64,
    /// The certificate's ρ_cert (none when the map is not stable).
    pub rho_cert: Option<f64>,
    /// The three-phase chain's ρ_chain (none when no chain certificate was found).
    pub rho_chain: Option<f64>,
    /// The paper-literal ρ of Eq. 44 (none when it could not be estimated).
    pub rho_paper: Option<f64>,
}

type Pick = fn(&SweepPoint) -> Option<f64>;

/// The panels: title, y axis, the value drawn, and whether the line y = 1 marks the verdict.
const PANELS: [(&str, &str, Pick); 3] = [
    ("Poincaré spectral radius (stable < 1)", "r", |p| {
        Some(p.radius)
    }),
    ("Certificate ρ_cert ((A3) holds < 1)", "ρ_cert", |p| {
        p.rho_cert
    }),
    ("Paper's ρ, Eq. 44 (Q = I, Euclidean)", "ρ", |p| {
        p.rho_paper
    }),
];

/// No ratio beyond 10^±100 is physical, and plotters' log axis cannot span 0 or ∞.
const RANGE: (f64, f64) = (1e-100, 1e100);

type Area<'b> = DrawingArea<SVGBackend<'b>, plotters::coord::Shift>;

/// Three log-scale panels against K_p, one line per K_d.
pub fn sweep(points: &[SweepPoint]) -> Result<String, String> {
    if points.is_empty() {
        return Err("the sweep has no points".into());
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1500, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled("Stability against the gains", ("sans-serif", 22))
            .map_err(err)?;
        let areas = root.split_evenly((1, 3));
        for (area, panel) in areas.iter().zip(PANELS) {
            log_panel(area, points, panel)?;
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// One panel: `pick` against K_p on a log scale, a line per K_d, and the line y = 1.
fn log_panel(
    area: &Area,
    points: &[SweepPoint],
    (title, desc, pick): (&str, &str, Pick),
) -> Result<(), String> {
    let drawable = |p: &SweepPoint| pick(p).filter(|v| (RANGE.0..=RANGE.1).contains(v));
    let values: Vec<f64> = points.iter().filter_map(drawable).collect();
    let lo = values.iter().copied().fold(1.0, f64::min) / 10.0;
    let hi = values.iter().copied().fold(1.0, f64::max) * 10.0;
    let (k0, k1) = span(points.iter().map(|p| p.kp));
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(k0..k1, (lo..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("K_p (1/s²)")
        .y_desc(desc)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new([(k0, 1.0), (k1, 1.0)], BLACK.mix(0.5)))
        .map_err(err)?;
    let mut kds: Vec<f64> = points.iter().map(|p| p.kd).collect();
    kds.sort_by(f64::total_cmp);
    kds.dedup();
    for (i, kd) in kds.iter().enumerate() {
        let c = colour(i);
        let line: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.kd == *kd)
            .filter_map(|p| drawable(p).map(|v| (p.kp, v)))
            .collect();
        chart
            .draw_series(LineSeries::new(line.clone(), c.stroke_width(2)))
            .map_err(err)?
            .label(format!("K_d = {kd}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        chart
            .draw_series(line.into_iter().map(|p| Circle::new(p, 4, c.filled())))
            .map_err(err)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}
