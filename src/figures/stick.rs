//! Stick figures: the robot's links at one state, and a strip of them through one step.

use gaitlab_sim::hybrid::TraceRow;
use gaitlab_sim::model::kinematics::Kinematics;
use gaitlab_sim::topology::{Body, ContactPoint, Leg};
use gaitlab_sim::{Domain, RobotModel};
use plotters::prelude::*;

use super::chart::{colour, err, span, Chart};
use super::Walk;

/// The robot's links at one state as polylines [x, z, x, z, …]: torso, stance leg, swing leg.
pub(super) fn skeleton(model: &RobotModel, r: &TraceRow) -> [Vec<f64>; 3] {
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

/// Frames of the strip set this far apart (m): each shifted so that its hip sits at k · SPACING.
const SPACING: f64 = 0.6;

/// The instants of the strip: 10 evenly spaced through the step, and each domain's start.
fn strip_frames(rows: &[&TraceRow]) -> Vec<TraceRow> {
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
    frames.into_iter().cloned().collect()
}

/// The skeleton of each frame, shifted in x to k · [`SPACING`].
fn shifted_skeletons(model: &RobotModel, frames: &[TraceRow]) -> Vec<[Vec<f64>; 3]> {
    frames
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let shift = k as f64 * SPACING - r.q[0];
            skeleton(model, r).map(|part| {
                part.iter()
                    .enumerate()
                    .map(|(i, v)| if i % 2 == 0 { v + shift } else { *v })
                    .collect()
            })
        })
        .collect()
}

/// A strip of stick figures through step `step` (about 10 instants, each domain's start among
/// them), true to scale and set 0.6 m apart (each labelled with its domain and time): torso
/// black, stance leg blue, swing leg red.
pub fn stick_strip(walk: &Walk, step: usize) -> Result<String, String> {
    let rows: Vec<&TraceRow> = walk.rows.iter().filter(|r| r.step == step).collect();
    if rows.is_empty() {
        return Err(format!("the trace has no step {step}"));
    }
    let frames = strip_frames(&rows);
    let lines = shifted_skeletons(walk.model, &frames);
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
        draw_figures(&mut chart, &lines, &frames)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// Each frame's links (torso black, stance leg blue, swing leg red) and its label.
fn draw_figures(
    chart: &mut Chart,
    lines: &[[Vec<f64>; 3]],
    frames: &[TraceRow],
) -> Result<(), String> {
    let styles = [BLACK, colour(0), colour(1)];
    for (k, (frame, r)) in lines.iter().zip(frames).enumerate() {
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
    Ok(())
}
