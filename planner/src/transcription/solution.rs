//! From a decision vector to a gait file (SPEC §8).

use gaitlab_sim::control::outputs::{
    output_names, phase_variable, tracks_global_position, DomainOutputs, PlannedTorques,
};
use gaitlab_sim::files::gait::{Gait, StoredOutputs, StoredState, GAIT_SCHEMA};
use gaitlab_sim::topology::PerDomain;
use gaitlab_sim::Domain;
use gaitlab_sim::VectorQ;

use crate::transcription::layout::point;
use crate::transcription::problem::GaitProblem;

/// The gait that decision vector `x` of `problem` describes: durations, step length, phase
/// ranges, Bézier coefficients and the state at the start of FA.
pub fn to_gait(problem: &GaitProblem, x: &[f64]) -> Gait {
    let l = &problem.layout;
    let outputs = |d: Domain| {
        let dl = l.domain(d);
        StoredOutputs {
            names: output_names(d)[tracks_global_position(d) as usize..]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            outputs: DomainOutputs {
                theta_plus: x[dl.theta_plus],
                theta_minus: x[dl.theta_minus],
                alpha: (0..dl.alpha_rows)
                    .map(|r| (0..dl.alpha_len).map(|k| x[dl.alpha_index(r, k)]).collect())
                    .collect(),
                planned_torques: (d == Domain::OA).then(|| planned_torques(problem, x, d)),
            },
        }
    };
    let f = l.domain(Domain::FA);
    Gait {
        schema: GAIT_SCHEMA.into(),
        robot: problem.model.clone(),
        speed: problem.speed,
        x0: problem.x0,
        step_length: x[l.step_length],
        durations: PerDomain {
            fa: x[f.duration],
            ua: x[l.domain(Domain::UA).duration],
            oa: x[l.domain(Domain::OA).duration],
        },
        outputs: PerDomain {
            fa: outputs(Domain::FA),
            ua: outputs(Domain::UA),
            oa: outputs(Domain::OA),
        },
        initial_state: StoredState {
            q: x[f.part(0, point::Q)].to_vec(),
            dq: x[f.part(0, point::DQ)].to_vec(),
        },
        planner: None,
        verification: None,
    }
}

/// The planned torques of domain `d` at its collocation points, against their phase
/// s = (θ(q_p) − θ⁺)/(θ⁻ − θ⁺) (SPEC §4–5).
fn planned_torques(problem: &GaitProblem, x: &[f64], d: Domain) -> PlannedTorques {
    let dl = problem.layout.domain(d);
    let (tp, tm) = (x[dl.theta_plus], x[dl.theta_minus]);
    let mut s = Vec::new();
    let mut u = Vec::new();
    for p in 0..dl.points.len() {
        let q = VectorQ::from_fn(|i, _| x[dl.q(p, i)]);
        s.push((phase_variable(&problem.model, &q) - tp) / (tm - tp));
        u.push(std::array::from_fn(|i| x[dl.u(p, i)]));
    }
    PlannedTorques { s, u }
}
