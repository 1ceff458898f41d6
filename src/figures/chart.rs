//! What every figure shares: colours, the domains' shading, axis spans, a time chart with its
//! mesh, labelled lines and legends.

use gaitlab_sim::hybrid::TraceRow;
use gaitlab_sim::Domain;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::CoordTranslate;
use plotters::prelude::*;

pub const JOINTS: [&str; 6] = [
    "stance hip",
    "stance knee",
    "stance ankle",
    "swing hip",
    "swing knee",
    "swing ankle",
];

pub const POINTS: [&str; 4] = ["st heel", "st toe", "sw heel", "sw toe"];

pub fn colour(i: usize) -> RGBColor {
    [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(23, 190, 207),
    ][i % 6]
}

pub fn shade(d: Domain) -> RGBColor {
    match d {
        Domain::FA => RGBColor(210, 225, 245),
        Domain::UA => RGBColor(250, 225, 200),
        Domain::OA => RGBColor(215, 240, 210),
    }
}

pub fn err<E: std::fmt::Display>(e: E) -> String {
    format!("drawing failed: {e}")
}

/// [min, max] of values, widened by 5 % (and made non-empty), finite for finite values.
pub fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    // Scaled before subtracting, and kept finite: values near ±f64::MAX must not widen to ∞,
    // on which plotters' axes do not end.
    let pad = (0.05 * hi - 0.05 * lo).max(1e-9 * (1.0 + hi.abs()));
    ((lo - pad).max(f64::MIN), (hi + pad).min(f64::MAX))
}

/// A chart of f64 × f64 on the SVG backend.
pub type Chart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart of t (s) against `y_desc` on `area`, with a caption of `font` points when given.
pub fn time_chart<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    caption: Option<(&str, u32)>,
    (t0, t1): (f64, f64),
    (y0, y1): (f64, f64),
    y_desc: &str,
) -> Result<Chart<'a, 'b>, String> {
    let mut builder = ChartBuilder::on(area);
    if let Some((text, font)) = caption {
        builder.caption(text, ("sans-serif", font));
    }
    let mut chart = builder
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// A named, coloured curve.
pub type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// A line series with its legend entry.
pub fn labelled_line(
    chart: &mut Chart,
    name: &str,
    c: RGBColor,
    pts: Vec<(f64, f64)>,
) -> Result<(), String> {
    chart
        .draw_series(LineSeries::new(pts, c.stroke_width(2)))
        .map_err(err)?
        .label(name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
    Ok(())
}

/// The legend box of a chart, at `position` (plotters' default is `MiddleRight`).
pub fn legend<'a, 'b: 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, SVGBackend<'b>, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(err)
}

/// Consecutive runs of one (step, domain): (t start, t end, domain).
pub fn domain_spans(rows: &[TraceRow]) -> Vec<(f64, f64, Domain)> {
    let mut out: Vec<(f64, f64, Domain, usize)> = Vec::new();
    for r in rows {
        match out.last_mut() {
            Some(last) if last.2 == r.domain && last.3 == r.step => last.1 = r.t,
            _ => out.push((r.t, r.t, r.domain, r.step)),
        }
    }
    out.into_iter().map(|(a, b, d, _)| (a, b, d)).collect()
}
