//! Figures of a walk (SVG through plotters, text as SVG `<text>`, no fonts needed) and an HTML
//! animation: the paper's Fig. 3 (global position against x_d and x̄_d, domains shaded) and
//! Fig. 4 (joint phase portraits), torques with their limits, contact forces with the friction
//! margin, tracking errors per domain, a stick-figure strip of one step, and the whole walk as
//! a self-contained page.

use std::fmt::Write;

use gaitlab_sim::hybrid::TraceRow;
use gaitlab_sim::model::kinematics::Kinematics;
use gaitlab_sim::topology::{Body, ContactPoint, Leg};
use gaitlab_sim::{Domain, RobotModel};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::CoordTranslate;
use plotters::prelude::*;

/// A walk to draw: its trace, the robot, and x_d(t) = v t + x_0.
pub struct Walk<'a> {
    pub rows: &'a [TraceRow],
    pub model: &'a RobotModel,
    pub speed: f64,
    pub x0: f64,
}

/// The file names [`write_all`] writes, in order.
pub const FIGURES: [&str; 7] = [
    "fig3_global_position.svg",
    "fig4_phase_portraits.svg",
    "torques.svg",
    "contact_forces.svg",
    "tracking_errors.svg",
    "stick_figures.svg",
    "walk.html",
];

const JOINTS: [&str; 6] = [
    "stance hip",
    "stance knee",
    "stance ankle",
    "swing hip",
    "swing knee",
    "swing ankle",
];

const POINTS: [&str; 4] = ["st heel", "st toe", "sw heel", "sw toe"];

fn colour(i: usize) -> RGBColor {
    [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(23, 190, 207),
    ][i % 6]
}

fn shade(d: Domain) -> RGBColor {
    match d {
        Domain::FA => RGBColor(210, 225, 245),
        Domain::UA => RGBColor(250, 225, 200),
        Domain::OA => RGBColor(215, 240, 210),
    }
}

fn err<E: std::fmt::Display>(e: E) -> String {
    format!("drawing failed: {e}")
}

/// [min, max] of values, widened by 5 % (and made non-empty).
fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9 * (1.0 + hi.abs()));
    (lo - pad, hi + pad)
}

/// A chart of f64 × f64 on the SVG backend.
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart of t (s) against `y_desc` on `area`, with a caption of `font` points when given.
fn time_chart<'a, 'b>(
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
type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// A line series with its legend entry.
fn labelled_line(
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
fn legend<'a, 'b: 'a, CT: CoordTranslate>(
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
fn domain_spans(rows: &[TraceRow]) -> Vec<(f64, f64, Domain)> {
    let mut out: Vec<(f64, f64, Domain, usize)> = Vec::new();
    for r in rows {
        match out.last_mut() {
            Some(last) if last.2 == r.domain && last.3 == r.step => last.1 = r.t,
            _ => out.push((r.t, r.t, r.domain, r.step)),
        }
    }
    out.into_iter().map(|(a, b, d, _)| (a, b, d)).collect()
}

impl Walk<'_> {
    fn x_d(&self, t: f64) -> f64 {
        self.speed * t + self.x0
    }

    /// x̄_d: in OA the reference the controller tracked (x_b − y₀), elsewhere x_d.
    fn x_bar(&self, r: &TraceRow) -> f64 {
        match (r.domain, r.y.first()) {
            (Domain::OA, Some(y0)) => r.q[0] - y0,
            _ => self.x_d(r.t),
        }
    }

    fn t_range(&self) -> (f64, f64) {
        let t0 = self.rows.first().map_or(0.0, |r| r.t);
        let t1 = self.rows.last().map_or(1.0, |r| r.t).max(t0 + 1e-6);
        (t0, t1)
    }
}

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

/// The robot's links at one state as polylines [x, z, x, z, …]: torso, stance leg, swing leg.
fn skeleton(model: &RobotModel, r: &TraceRow) -> [Vec<f64>; 3] {
    let kin = Kinematics::new(model, &r.q, &r.dq);
    let hip = [r.q[0], r.q[1]];
    let shoulder = kin.point(Body::Torso, [0.0, model.torso.length]).p;
    let leg = |leg: Leg, heel: ContactPoint, toe: ContactPoint| {
        let knee = kin.knee(leg);
        let ankle = kin.point(Body::Foot(leg), [0.0, 0.0]).p;
        let h = kin.contact(model, heel).p;
        let t = kin.contact(model, toe).p;
        vec![
            hip[0], hip[1], knee.x, knee.y, ankle.x, ankle.y, h.x, h.y, t.x, t.y, ankle.x, ankle.y,
        ]
    };
    [
        vec![hip[0], hip[1], shoulder.x, shoulder.y],
        leg(Leg::Stance, ContactPoint::StHeel, ContactPoint::StToe),
        leg(Leg::Swing, ContactPoint::SwHeel, ContactPoint::SwToe),
    ]
}

/// A strip of stick figures through step `step` (about 10 instants, each domain's start among
/// them), true to scale and set 0.6 m apart (each labelled with its domain and time): torso
/// black, stance leg blue, swing leg red.
pub fn stick_strip(walk: &Walk, step: usize) -> Result<String, String> {
    let rows: Vec<&TraceRow> = walk.rows.iter().filter(|r| r.step == step).collect();
    if rows.is_empty() {
        return Err(format!("the trace has no step {step}"));
    }
    let (ta, tb) = (rows[0].t, rows[rows.len() - 1].t);
    let mut frames: Vec<&TraceRow> = Vec::new();
    for k in 0..10 {
        let t = ta + (tb - ta) * k as f64 / 9.0;
        if let Some(r) = rows.iter().find(|r| r.t >= t - 1e-12) {
            frames.push(r);
        }
    }
    for d in Domain::ALL {
        if let Some(r) = rows.iter().find(|r| r.domain == d) {
            frames.push(r);
        }
    }
    frames.sort_by(|a, b| a.t.total_cmp(&b.t));
    frames.dedup_by(|a, b| a.t == b.t);
    // Frames side by side, 0.6 m apart: each is shifted so that its hip sits at k · 0.6 m.
    const SPACING: f64 = 0.6;
    let lines: Vec<[Vec<f64>; 3]> = frames
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let shift = k as f64 * SPACING - r.q[0];
            skeleton(walk.model, r).map(|part| {
                part.iter()
                    .enumerate()
                    .map(|(i, v)| if i % 2 == 0 { v + shift } else { *v })
                    .collect()
            })
        })
        .collect();
    let xs = lines
        .iter()
        .flatten()
        .flat_map(|l| l.iter().step_by(2).copied());
    let (x0, x1) = span(xs);
    let (z0, z1) = (-0.05, 1.45);
    let width = 1400u32;
    let height =
        ((width as f64 - 80.0) * (z1 - z0) / (x1 - x0) + 110.0).clamp(200.0, 1400.0) as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("Step {step}: stick figures, FA → UA → OA"),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(x0..x1, z0..z1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("x (m), the frames set 0.6 m apart")
            .y_desc("z (m)")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                [(x0, 0.0), (x1, 0.0)],
                BLACK.stroke_width(2),
            ))
            .map_err(err)?;
        let styles = [BLACK, colour(0), colour(1)];
        for (k, (frame, r)) in lines.iter().zip(&frames).enumerate() {
            for (part, pts) in frame.iter().enumerate() {
                let pts: Vec<(f64, f64)> = pts.chunks(2).map(|p| (p[0], p[1])).collect();
                chart
                    .draw_series(LineSeries::new(pts, styles[part].stroke_width(2)))
                    .map_err(err)?;
            }
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{} {:.2} s", r.domain, r.t),
                    (k as f64 * SPACING - 0.08, 1.40),
                    ("sans-serif", 11),
                )))
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// The whole walk as a self-contained HTML page that plays in a browser (30 frames per
/// simulated second, the camera following the hip; play/pause and speed controls).
pub fn animation_html(walk: &Walk) -> String {
    let mut frames = String::from("[");
    let (t0, t1) = walk.t_range();
    let n = ((t1 - t0) * 30.0).ceil() as usize + 1;
    let mut k = 0;
    for i in 0..n {
        let t = t0 + i as f64 / 30.0;
        while k + 1 < walk.rows.len() && walk.rows[k + 1].t <= t {
            k += 1;
        }
        let r = &walk.rows[k];
        let parts = skeleton(walk.model, r);
        let _ = write!(
            frames,
            "{}{{\"t\":{:.4},\"s\":{},\"d\":\"{}\",\"l\":[",
            if i > 0 { "," } else { "" },
            r.t,
            r.step,
            r.domain
        );
        for (j, p) in parts.iter().enumerate() {
            let coords: Vec<String> = p.iter().map(|v| format!("{v:.4}")).collect();
            let _ = write!(
                frames,
                "{}[{}]",
                if j > 0 { "," } else { "" },
                coords.join(",")
            );
        }
        frames.push_str("]}");
    }
    frames.push(']');
    format!(
        r##"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>gaitlab walk</title>
<style>body{{font-family:sans-serif;margin:16px}} canvas{{border:1px solid #ccc}}</style></head>
<body><h3>gaitlab: the simulated walk ({n} frames, {duration:.2} s)</h3>
<canvas id="view" width="1000" height="480"></canvas><br>
<button id="play">pause</button> speed <input id="speed" type="range" min="0.1" max="2" step="0.1" value="1">
<span id="info"></span>
<script>
const frames = {frames};
const canvas = document.getElementById("view"), ctx = canvas.getContext("2d");
const colours = ["#000000", "#1f77b4", "#d62728"], scale = 320;
let playing = true, clock = 0, last = null;
document.getElementById("play").onclick = () => {{
  playing = !playing; document.getElementById("play").textContent = playing ? "pause" : "play";
}};
function draw(f) {{
  const cx = f.l[0][0];
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const X = x => canvas.width / 2 + (x - cx) * scale, Z = z => canvas.height - 30 - z * scale;
  ctx.strokeStyle = "#444"; ctx.lineWidth = 2; ctx.beginPath();
  ctx.moveTo(0, Z(0)); ctx.lineTo(canvas.width, Z(0)); ctx.stroke();
  for (let m = Math.floor(cx - 2); m <= cx + 2; m += 0.5) {{
    ctx.fillStyle = "#888"; ctx.fillRect(X(m) - 1, Z(0), 2, 8);
  }}
  f.l.forEach((p, j) => {{
    ctx.strokeStyle = colours[j]; ctx.lineWidth = 4; ctx.beginPath();
    ctx.moveTo(X(p[0]), Z(p[1]));
    for (let i = 2; i < p.length; i += 2) ctx.lineTo(X(p[i]), Z(p[i + 1]));
    ctx.stroke();
  }});
  document.getElementById("info").textContent = ` t = ${{f.t.toFixed(2)}} s, step ${{f.s}}, ${{f.d}}`;
}}
function tick() {{
  const now = performance.now();
  if (last !== null && playing) clock += (now - last) / 1000 * parseFloat(document.getElementById("speed").value);
  last = now;
  const i = Math.floor(clock * 30) % frames.length;
  draw(frames[i]);
  document.body.dataset.frame = i;
}}
document.body.dataset.frames = frames.length;
draw(frames[0]);
setInterval(tick, 1000 / 30);
</script></body></html>
"##,
        duration = t1 - t0
    )
}

/// Every figure of [`FIGURES`], as (file name, contents), stick figures of step `step`.
pub fn all_figures(walk: &Walk, step: usize) -> Result<Vec<(&'static str, String)>, String> {
    Ok(vec![
        (FIGURES[0], global_position(walk)?),
        (FIGURES[1], phase_portraits(walk)?),
        (FIGURES[2], torques(walk)?),
        (FIGURES[3], contact_forces(walk)?),
        (FIGURES[4], tracking_errors(walk)?),
        (FIGURES[5], stick_strip(walk, step)?),
        (FIGURES[6], animation_html(walk)),
    ])
}

/// One member of a family figure: speed (m/s), objective, step length (m), durations (s) and ρ.
pub struct FamilyPoint {
    pub speed: f64,
    pub objective: f64,
    pub step_length: f64,
    pub durations: [f64; 3],
    pub rho: Option<f64>,
}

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
        let (v0, v1) = span(points.iter().map(|p| p.speed));
        type Pick = fn(&FamilyPoint) -> Vec<f64>;
        let panels: [(&str, &str, Vec<&str>, Pick); 3] = [
            (
                "Cost ∫‖u‖²dt / L",
                "cost (N²·m·s)",
                vec!["objective"],
                |p| vec![p.objective],
            ),
            ("Step length", "L (m)", vec!["L"], |p| vec![p.step_length]),
            (
                "Domain durations",
                "duration (s)",
                vec!["T_F", "T_U", "T_O"],
                |p| p.durations.to_vec(),
            ),
        ];
        for (area, (title, desc, names, pick)) in areas.iter().zip(panels) {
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
            legend(&mut chart, SeriesLabelPosition::MiddleRight)?;
        }
        let rho: Vec<(f64, f64)> = points
            .iter()
            .filter_map(|p| p.rho.filter(|r| *r > 0.0).map(|r| (p.speed, r)))
            .collect();
        let (lo, hi) = rho.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
        let (lo, hi) = if rho.is_empty() {
            (0.1, 10.0)
        } else {
            (lo / 10.0, hi * 10.0)
        };
        let mut chart = ChartBuilder::on(&areas[3])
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
        root.present().map_err(err)?;
    }
    Ok(svg)
}
