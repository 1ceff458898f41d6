//! Figures of a walk (SVG through plotters, text as SVG `<text>`, no fonts needed) and an HTML
//! animation: the paper's Fig. 3 (global position against x_d and x̄_d, domains shaded) and
//! Fig. 4 (joint phase portraits), torques with their limits, contact forces with the friction
//! margin, tracking errors per domain, a stick-figure strip of one step, and the whole walk as
//! a self-contained page; and a gait family against speed.

mod animation;
mod chart;
mod family;
mod series;
mod stick;
mod sweep;

use gaitlab_sim::hybrid::TraceRow;
use gaitlab_sim::{Domain, RobotModel};

pub use animation::animation_html;
pub use family::{family, FamilyPoint};
pub use series::{contact_forces, global_position, phase_portraits, torques, tracking_errors};
pub use stick::stick_strip;
pub use sweep::{sweep, SweepPoint};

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
