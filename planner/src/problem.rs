//! The gait problem of SPEC §7 as a sparse NLP: Hermite–Simpson collocation of FA → UA → OA,
//! transcribed on the constraint manifold.
//!
//! Every collocation point carries (q, q̇, q̈, u, λ) and satisfies the full-order dynamics and
//! held-contact accelerations, the held contacts' positions and velocities, and y = ẏ = ÿ = 0.
//! In FA and OA there are as many outputs plus held rows as coordinates (6 + 3 = 5 + 4 = 9), so
//! these rows fix (q, q̇, q̈) at every point from α and t alone: the motion needs no integration
//! and the points carry no collocation defects (defects there would repeat, up to the
//! discretization error, what the outputs already fix, which is what made the first
//! transcription's Jacobian nearly rank deficient and its multipliers reach 1e7). In UA one
//! degree of freedom is free, the hip's x (θ = x_b when the stance toe is at x = 0); its
//! Hermite–Simpson defects in (x_b, ẋ_b) integrate the zero dynamics. This departs from SPEC §7
//! note 4 (y at nodes, ÿ at midpoints, defects on the full state) for that reason; the full-order
//! dynamics still hold at every point.
//!
//! Equality rows, in this order:
//! 1. dynamics and held-contact acceleration at every point (Eqs. 2–3), `r(z_p) = 0`;
//! 2. UA's Hermite–Simpson defects of x_b (h = T_U/N):
//!    `s_c = (s_a + s_b)/2 + h/8 (ṡ_a − ṡ_b)`, `s_b − s_a = h/6 (ṡ_a + 4ṡ_c + ṡ_b)` for s = x_b, ẋ_b;
//! 3. held contacts at every point after a domain's first: position equal to the first point's,
//!    velocity zero (the first point's come from the previous domain, its guard or its impact);
//! 4. FA → UA continuity of (q, q̇);
//! 5. UA → OA: q continuous, `M(q)(q̇⁺ − q̇⁻) − Jᵀ δF = 0`, `J q̇⁺ = 0` with all OA rows (Eq. 5);
//! 6. OA → FA with periodicity: `q_F,0 = relabel(q_O,N) − L e_x`, `q̇_F,0 = relabel(q̇_O,N)` and
//!    the swing toe arriving at rest. The toe strike is impulse-free, necessarily: the swing heel
//!    is already held in OA, so the impact could only stop the toe's vertical velocity, and any
//!    such impulse changes ẋ_b, which impact invariance (Eq. 12: ẋ_b = v both before, in OA, and
//!    after, in FA) forbids. Written with impulses and a released-toe separation row (first
//!    version), the equalities pinned the impulse at 0 exactly and made those rows linearly
//!    dependent on them (measured: the separation row lay in the equality rows' span to 1e-15);
//!    a transversal-toe-strike row could never hold;
//! 7. the stance toe at x = 0 at the start of the step;
//! 8. θ_d⁺ = θ(q_d,0), θ_d⁻ = θ(q_d,N);
//! 9. guards at domain ends: λ_heel,z = 0 (FA), sw heel z = 0 (UA), sw toe z = 0 (OA);
//! 10. virtual constraints with x_d(t) = v t + x_0: y = ẏ = ÿ = 0 at every point; at a domain's
//!     first point, y = ẏ = 0 is impact invariance (Eq. 12).
//!
//! Inequality rows (≥ 0): friction cones at every point (FA's whole-foot cone), clearance of every
//! free foot point (the swing toe ≥ 0.03 m at the end of FA), admissible impacts (impulses in
//! their cones), a transversal heel strike (the heel descending at ≥ 0.01 m/s). Bounds: joint and torque limits, normal forces ≥ 0,
//! durations and step length.
//!
//! Redundant rows left out (SPEC §7 notes 1–3): contact positions and velocities at domain starts
//! already implied by a guard, an impact row or a contact held in the previous domain; the speed
//! row L = vT (implied by x_b = x_d at both ends and periodicity); the FA heel's normal-force bound
//! at the FA → UA guard; clearance rows of points that are on the ground by construction.
#![allow(non_snake_case)]

use gaitlab_sim::control::outputs::{outputs_at, tracks_global_position, DesiredPosition};
use gaitlab_sim::model::derivatives::{
    contact_derivatives, point, point_residual_jacobian, point_residuals, ContactVelocity,
    PointVariables, VelocityKinematics,
};
use gaitlab_sim::model::kinematics::Kinematics;
use gaitlab_sim::topology::ContactPoint;
use gaitlab_sim::topology::ContactSet;
use gaitlab_sim::{Domain, RobotModel, VectorQ};
use nalgebra::DMatrix;
use num_dual::DualSVec64;
use rayon::prelude::*;

use crate::layout::{DomainLayout, Layout};
use crate::nlp::{HessianBlock, Nlp};
use crate::sqp::{Globalization, SqpSettings, StepSpace};

/// Problem data of one gait optimization (immutable).
#[derive(Clone, Debug)]
pub struct GaitProblem {
    pub model: RobotModel,
    /// v (m/s) and x_0 (m) of x_d(t) = v t + x_0.
    pub speed: f64,
    pub x0: f64,
    pub layout: Layout,
    /// [lower, upper] of T_F, T_U, T_O (s) and of L (m).
    pub duration_bounds: [[f64; 2]; 3],
    pub step_length_bounds: [f64; 2],
    /// Swing-toe height at the end of FA (m).
    pub toe_clearance: f64,
    /// Least downward speed of the heel just before it strikes (m/s). SPEC §7 asks only for an
    /// admissible impact, whose cost optimum is a grazing touch-down (zero impulse, zero normal
    /// velocity): a degenerate vertex of the NLP and a guard the simulator can miss, since the
    /// hybrid model assumes guards are crossed transversally. A small margin keeps both well posed.
    pub landing_speed: f64,
    /// Least height of the swing heel at FA's collocation points (m). SPEC §7 asks for a clearance
    /// of 0, and the cost optimum lets the swing heel skim the ground late in FA so that it lands
    /// softly; but between FA's nodes (0.14 s apart at 0.10 m/s) the closed loop follows the
    /// virtual constraints, not the collocation polynomials, and there it dipped 0.19 mm below
    /// the ground (measured on F1's v0.10, which `verify` then rejects). 1 mm covers that
    /// sampling error; the heel's own strike is in UA, which this leaves alone.
    pub swing_heel_clearance: f64,
    /// Margins the plan keeps from the robot's limits (see [`Margins`]).
    pub margins: Margins,
    n_eq: usize,
    n_ineq: usize,
    elements: Vec<Option<usize>>,
    blocks: RowBlocks,
}

/// (block name, first row) of each block of constraint rows, in order.
type RowBlocks = Vec<(&'static str, usize)>;

/// The blocks of constraint rows in their order, by name: the equality blocks first
/// ([`EQUALITY_BLOCKS`] of them), then the inequality blocks.
type RowBlock = fn(&GaitProblem, &[f64], &mut Rows);
const ROW_BLOCKS: [(&str, RowBlock); 11] = [
    ("dynamics", GaitProblem::dynamics_rows),
    ("UA x_b defects", GaitProblem::collocation_rows),
    ("held contacts", GaitProblem::held_contact_rows),
    ("FA-UA continuity", GaitProblem::junction_rows),
    ("heel strike", GaitProblem::heel_strike_rows),
    ("toe strike and periodicity", GaitProblem::toe_strike_rows),
    (
        "toe x, phase range, guards",
        GaitProblem::kinematic_equality_rows,
    ),
    ("virtual constraints", GaitProblem::output_rows),
    ("friction", GaitProblem::friction_rows),
    ("clearance", GaitProblem::clearance_rows),
    (
        "impact admissibility",
        GaitProblem::impact_admissibility_rows,
    ),
];
const EQUALITY_BLOCKS: usize = 8;

/// One point's rows: each row's value and its Jacobian entries (variable, derivative).
type PointRows = Vec<(f64, Vec<(usize, f64)>)>;

/// Accumulates rows of g with their Jacobian entries and quasi-Newton element ids.
struct Rows<'a> {
    g: &'a mut Vec<f64>,
    jac: Option<&'a mut Vec<(usize, usize, f64)>>,
    elements: Vec<Option<usize>>,
    element: Option<usize>,
    next_element: usize,
    blocks: RowBlocks,
}

impl Rows<'_> {
    fn push(&mut self, value: f64, entries: &[(usize, f64)]) {
        let r = self.g.len();
        self.g.push(value);
        if let Some(j) = self.jac.as_mut() {
            j.extend(entries.iter().map(|&(c, v)| (r, c, v)));
        }
        self.elements.push(self.element);
    }
    /// Whether the Jacobian is wanted (a line-search trial needs only the values).
    fn derivatives(&self) -> bool {
        self.jac.is_some()
    }
    /// Following rows form one new nonlinear element.
    fn nonlinear(&mut self) {
        self.element = Some(self.next_element);
        self.next_element += 1;
    }
    /// Following rows belong to the block `name`.
    fn block(&mut self, name: &'static str) {
        self.blocks.push((name, self.g.len()));
    }
    /// Following rows are linear.
    fn linear(&mut self) {
        self.element = None;
    }
}

/// The outputs of a domain in f64 (at most 6).
type OutputVector = nalgebra::SVector<f64, 6>;

/// Whether the output row (kind 0: y, 1: ẏ, 2: ÿ; output i) at point p of `domain` is left out:
/// FA's ẋ_b = v at its start repeats OA's at its end (q̇ is continuous through the
/// impulse-free toe strike).
fn repeats_oa_end(domain: Domain, p: usize, kind: usize, i: usize) -> bool {
    domain == Domain::FA && p == 0 && kind == 1 && i == 0
}

/// Relabel permutation of q (SPEC §1).
fn relabel_index(i: usize) -> usize {
    match i {
        3..=5 => i + 3,
        6..=8 => i - 3,
        _ => i,
    }
}

/// Simpson weight of point p (in units of the interval length h).
fn simpson_weight(p: usize, last: usize) -> f64 {
    if p % 2 == 1 {
        4.0 / 6.0
    } else if p == 0 || p == last {
        1.0 / 6.0
    } else {
        2.0 / 6.0
    }
}

/// What the plan leaves unused of the robot's limits, so that the closed loop has room away
/// from the orbit: the friction cones (contact forces and impact impulses) use μ (1 − `friction`),
/// the torque bounds |u_i| ≤ u_max,i (1 − `torque`) (fractions in [0, 1)), every joint stays
/// `joint` rad inside its limits and both knees `knee` rad above their lower limit (either below
/// half the narrowest range). By default only the knee margin is set, to [`KNEE_MARGIN`]; with
/// it 0 the problem is SPEC §7's P1 to the letter.
///
/// Why a knee margin: planar7's knee limit is 0 rad, the straight leg, where the stance leg's
/// Jacobian loses rank and so does the decoupling matrix of the paper's controller. A gait the
/// controller cannot track is no gait, but SPEC's problem has optima on or near that limit:
/// - at 0.10 m/s, on it: walked, the closed loop's torques grow without bound as the knee
///   straightens (measured: FA lost its heel at 0.45 s instead of 1.22 s);
/// - P1 itself, from its seed, came within 0.044 rad (cost 6 899). It walks its own orbit, but
///   from the paper's 5 cm initial error, and on a ground 1 mm lower, the decoupling matrix
///   turns singular in the first OA (a model failure).
///
/// With 0.05 rad P1 converges (cost 8 614) and walks from 5 cm, and F1 built from it has all
/// nine members verified and stable (README).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins {
    pub friction: f64,
    pub torque: f64,
    pub joint: f64,
    pub knee: f64,
}

/// The default knee margin (rad): see [`Margins`].
pub const KNEE_MARGIN: f64 = 0.05;

impl Default for Margins {
    fn default() -> Self {
        Margins {
            friction: 0.0,
            torque: 0.0,
            joint: 0.0,
            knee: KNEE_MARGIN,
        }
    }
}

impl GaitProblem {
    /// P1 of SPEC §7 with `intervals` per domain and Bézier `order`, at speed `speed` and x_0.
    pub fn new(
        model: RobotModel,
        speed: f64,
        x0: f64,
        intervals: usize,
        order: usize,
    ) -> GaitProblem {
        let mut p = GaitProblem {
            model,
            speed,
            x0,
            layout: Layout::new(intervals, order),
            duration_bounds: [[0.2, 1.5], [0.05, 0.6], [0.05, 0.6]],
            step_length_bounds: [0.1, 0.6],
            toe_clearance: 0.03,
            landing_speed: 0.01,
            swing_heel_clearance: 1e-3,
            margins: Margins::default(),
            n_eq: 0,
            n_ineq: 0,
            elements: Vec::new(),
            blocks: Vec::new(),
        };
        let x = vec![0.1; p.layout.n];
        let mut g = Vec::new();
        let (n_eq, elements, blocks) = p.rows(&x, &mut g, None);
        p.blocks = blocks;
        p.n_eq = n_eq;
        p.n_ineq = g.len() - n_eq;
        p.elements = elements;
        p
    }

    /// The SQP settings `gaitlab plan` solves gait problems with (README, "Solver"): the cost
    /// (O(1e4) in SI units) scaled by 1e-3 to O(10) like the rows, and per step space its
    /// measured best line search and proximal term. Reduced: the ℓ1 merit function, and
    /// 1e-3·I added to the first reduced Hessian; P1 from its seed converged at cost
    /// 13 635 / 10 997 / 10 368 / 8 893 with 1e-1 / 1e-2 / 3e-3 / 1e-3 and failed with 1e-4
    /// (the flat optimum has many local minima; a small term explores further). Full: the filter
    /// and a 1e-2 proximal term.
    pub fn sqp_settings(space: StepSpace, max_iterations: usize) -> SqpSettings {
        let (globalization, proximal) = match space {
            StepSpace::Reduced => (Globalization::Merit, 1e-3),
            StepSpace::Full => (Globalization::Filter, 1e-2),
        };
        SqpSettings {
            max_iterations,
            proximal,
            objective_scale: 1e-3,
            globalization,
            space,
            ..SqpSettings::default()
        }
    }

    /// The block a constraint row belongs to and its index within the block.
    pub fn row_label(&self, row: usize) -> (&'static str, usize) {
        let &(name, first) = self
            .blocks
            .iter()
            .rev()
            .find(|&&(_, first)| first <= row)
            .expect("row 0 starts the first block");
        (name, row - first)
    }

    fn z_at(&self, x: &[f64], d: &DomainLayout, p: usize) -> PointVariables {
        let mut z = PointVariables::zeros();
        let o = d.points[p];
        for j in 0..d.point_width() {
            z[j] = x[o + j];
        }
        z
    }

    fn q_at(&self, x: &[f64], d: &DomainLayout, p: usize) -> VectorQ {
        VectorQ::from_column_slice(&x[d.part(p, point::Q)])
    }

    fn dq_at(&self, x: &[f64], d: &DomainLayout, p: usize) -> VectorQ {
        VectorQ::from_column_slice(&x[d.part(p, point::DQ)])
    }

    /// Evaluates every row; returns the number of equality rows and the element ids.
    fn rows(
        &self,
        x: &[f64],
        g: &mut Vec<f64>,
        jac: Option<&mut Vec<(usize, usize, f64)>>,
    ) -> (usize, Vec<Option<usize>>, RowBlocks) {
        g.clear();
        let mut rows = Rows {
            g,
            jac,
            elements: Vec::new(),
            element: None,
            next_element: 0,
            blocks: Vec::new(),
        };
        let mut n_eq = 0;
        for (k, &(name, block)) in ROW_BLOCKS.iter().enumerate() {
            if k == EQUALITY_BLOCKS {
                n_eq = rows.g.len();
            }
            rows.block(name);
            block(self, x, &mut rows);
        }
        (n_eq, rows.elements, rows.blocks)
    }

    fn dynamics_rows(&self, x: &[f64], rows: &mut Rows) {
        for d in &self.layout.domains {
            for p in 0..d.points.len() {
                let z = self.z_at(x, d, p);
                if !rows.derivatives() {
                    let r = point_residuals(&self.model, d.domain.contacts(), &z);
                    rows.nonlinear();
                    for i in 0..9 + d.n_rows {
                        rows.push(r[i], &[]);
                    }
                    continue;
                }
                let (r, jac) = point_residual_jacobian(&self.model, d.domain.contacts(), &z);
                rows.nonlinear();
                let width = d.point_width();
                for i in 0..9 + d.n_rows {
                    let entries: Vec<(usize, f64)> =
                        (0..width).map(|j| (d.points[p] + j, jac[(i, j)])).collect();
                    rows.push(r[i], &entries);
                }
            }
        }
    }

    fn collocation_rows(&self, x: &[f64], rows: &mut Rows) {
        let n = self.layout.intervals as f64;
        let d = self.layout.domain(Domain::UA);
        {
            let t = x[d.duration];
            for k in 0..self.layout.intervals {
                let (a, c, b) = (2 * k, 2 * k + 1, 2 * k + 2);
                rows.nonlinear();
                for (state, rate) in [(0usize, 9usize), (9, 18)] {
                    {
                        let i = 0;
                        let idx = |p: usize, part: usize| d.points[p] + part + i;
                        let (sa, sb, sc) = (x[idx(a, state)], x[idx(b, state)], x[idx(c, state)]);
                        let (fa, fb, fc) = (x[idx(a, rate)], x[idx(b, rate)], x[idx(c, rate)]);
                        let h8 = t / (8.0 * n);
                        rows.push(
                            sc - 0.5 * (sa + sb) - h8 * (fa - fb),
                            &[
                                (idx(c, state), 1.0),
                                (idx(a, state), -0.5),
                                (idx(b, state), -0.5),
                                (idx(a, rate), -h8),
                                (idx(b, rate), h8),
                                (d.duration, -(fa - fb) / (8.0 * n)),
                            ],
                        );
                        let h6 = t / (6.0 * n);
                        rows.push(
                            sb - sa - h6 * (fa + 4.0 * fc + fb),
                            &[
                                (idx(b, state), 1.0),
                                (idx(a, state), -1.0),
                                (idx(a, rate), -h6),
                                (idx(c, rate), -4.0 * h6),
                                (idx(b, rate), -h6),
                                (d.duration, -(fa + 4.0 * fc + fb) / (6.0 * n)),
                            ],
                        );
                    }
                }
            }
        }
    }

    /// Held contacts at points 1..=2N: position equal to point 0's and velocity zero.
    fn held_contact_rows(&self, x: &[f64], rows: &mut Rows) {
        for d in &self.layout.domains {
            let held = d.domain.contacts().rows;
            let start = Kinematics::new(&self.model, &self.q_at(x, d, 0), &VectorQ::zeros());
            let at_start: Vec<_> = held
                .iter()
                .map(|r| start.contact(&self.model, r.point))
                .collect();
            for p in 1..d.points.len() {
                let kin =
                    VelocityKinematics::new(&self.model, &self.q_at(x, d, p), &self.dq_at(x, d, p));
                rows.nonlinear();
                // A point's rows are consecutive; its contact is read once for them (the
                // constraint values measured 0.21 → 0.18 ms against a read per row).
                let mut point: Option<(ContactPoint, ContactVelocity)> = None;
                for (r, c0) in held.iter().zip(&at_start) {
                    let c = match point {
                        Some((id, c)) if id == r.point => c,
                        _ => {
                            let c = kin.contact(&self.model, r.point);
                            point = Some((r.point, c));
                            c
                        }
                    };
                    let axis = r.axis as usize;
                    let mut e: Vec<(usize, f64)> = Vec::with_capacity(18);
                    for j in 0..9 {
                        e.push((d.q(p, j), c.J[(axis, j)]));
                        e.push((d.q(0, j), -c0.J[(axis, j)]));
                    }
                    rows.push(c.p[axis] - c0.p[axis], &e);
                    let e: Vec<(usize, f64)> = (0..9)
                        .flat_map(|j| {
                            [
                                (d.q(p, j), c.dv_dq[(axis, j)]),
                                (d.dq(p, j), c.J[(axis, j)]),
                            ]
                        })
                        .collect();
                    rows.push(c.v[axis], &e);
                }
            }
        }
    }

    fn junction_rows(&self, x: &[f64], rows: &mut Rows) {
        let (f, u) = (
            self.layout.domain(Domain::FA),
            self.layout.domain(Domain::UA),
        );
        rows.linear();
        for i in 0..18 {
            let (cu, cf) = (u.points[0] + i, f.points[f.last()] + i);
            rows.push(x[cu] - x[cf], &[(cu, 1.0), (cf, -1.0)]);
        }
    }

    /// M(q)(q̇⁺ − q̇⁻) − Jᵀ δF = 0 and J q̇⁺ = 0 for held rows `set`. `dq_plus_column(i)` is the
    /// variable holding component i of q̇⁺; q, q̇⁻ are those of point `pre` of domain `d`.
    #[allow(clippy::too_many_arguments)]
    fn impact_rows(
        &self,
        x: &[f64],
        rows: &mut Rows,
        set: &ContactSet,
        d: &DomainLayout,
        pre: usize,
        dq_plus_column: &dyn Fn(usize) -> usize,
        impulse: usize,
    ) {
        let nf = set.rows.len();
        let q = self.q_at(x, d, pre);
        let dqm = self.dq_at(x, d, pre);
        let dqp = VectorQ::from_fn(|i, _| x[dq_plus_column(i)]);
        let mut z1 = PointVariables::zeros();
        let mut z0 = PointVariables::zeros();
        let mut z2 = PointVariables::zeros();
        for i in 0..9 {
            z0[i] = q[i];
            z1[i] = q[i];
            z2[i] = q[i];
            z1[point::DDQ.start + i] = dqp[i] - dqm[i];
            z2[point::DDQ.start + i] = dqp[i];
        }
        for k in 0..nf {
            z1[point::LAMBDA.start + k] = x[impulse + k];
        }
        let (r1, j1) = point_residual_jacobian(&self.model, set, &z1);
        let (r0, j0) = point_residual_jacobian(&self.model, set, &z0);
        let (r2, j2) = point_residual_jacobian(&self.model, set, &z2);
        rows.nonlinear();
        for i in 0..9 {
            let mut e = Vec::with_capacity(27 + nf);
            for j in 0..9 {
                e.push((d.q(pre, j), j1[(i, j)] - j0[(i, j)]));
                e.push((dq_plus_column(j), j1[(i, 18 + j)]));
                e.push((d.dq(pre, j), -j1[(i, 18 + j)]));
            }
            for k in 0..nf {
                e.push((impulse + k, j1[(i, 33 + k)]));
            }
            rows.push(r1[i] - r0[i], &e);
        }
        for r in 0..nf {
            let mut e = Vec::with_capacity(18);
            for j in 0..9 {
                e.push((d.q(pre, j), j2[(9 + r, j)]));
                e.push((dq_plus_column(j), j2[(9 + r, 18 + j)]));
            }
            rows.push(r2[9 + r], &e);
        }
    }

    fn heel_strike_rows(&self, x: &[f64], rows: &mut Rows) {
        let (u, o) = (
            self.layout.domain(Domain::UA),
            self.layout.domain(Domain::OA),
        );
        rows.linear();
        for i in 0..9 {
            let (co, cu) = (o.q(0, i), u.q(u.last(), i));
            rows.push(x[co] - x[cu], &[(co, 1.0), (cu, -1.0)]);
        }
        let plus = |i: usize| o.dq(0, i);
        self.impact_rows(
            x,
            rows,
            Domain::OA.contacts(),
            u,
            u.last(),
            &plus,
            self.layout.impulse_heel,
        );
    }

    fn toe_strike_rows(&self, x: &[f64], rows: &mut Rows) {
        let (o, f) = (
            self.layout.domain(Domain::OA),
            self.layout.domain(Domain::FA),
        );
        let l = self.layout.step_length;
        rows.linear();
        for i in 0..9 {
            let (cf, co) = (f.q(0, i), o.q(o.last(), relabel_index(i)));
            let shift = if i == 0 { x[l] } else { 0.0 };
            let mut e = vec![(cf, 1.0), (co, -1.0)];
            if i == 0 {
                e.push((l, 1.0));
            }
            rows.push(x[cf] - x[co] + shift, &e);
        }
        // Impulse-free toe strike: q̇ continuous through the relabel, the toe arriving at rest.
        for i in 0..9 {
            let (cf, co) = (f.dq(0, i), o.dq(o.last(), relabel_index(i)));
            rows.push(x[cf] - x[co], &[(cf, 1.0), (co, -1.0)]);
        }
        let p = o.last();
        let (q, dq) = (self.q_at(x, o, p), self.dq_at(x, o, p));
        let cd = contact_derivatives(&self.model, ContactPoint::SwToe, &q, &dq, &VectorQ::zeros());
        let e: Vec<(usize, f64)> = (0..9)
            .flat_map(|j| [(o.q(p, j), cd.dv_dq[(1, j)]), (o.dq(p, j), cd.J[(1, j)])])
            .collect();
        rows.nonlinear();
        rows.push(cd.v[1], &e);
    }

    /// A contact point's height or x at point p as a row (value − offset).
    #[allow(clippy::too_many_arguments)]
    fn point_row(
        &self,
        x: &[f64],
        rows: &mut Rows,
        d: &DomainLayout,
        p: usize,
        c: ContactPoint,
        axis: usize,
        offset: f64,
    ) {
        let q = self.q_at(x, d, p);
        let pk = Kinematics::new(&self.model, &q, &VectorQ::zeros()).contact(&self.model, c);
        let e: Vec<(usize, f64)> = (0..9).map(|j| (d.q(p, j), pk.J[(axis, j)])).collect();
        rows.push(pk.p[axis] - offset, &e);
    }

    fn kinematic_equality_rows(&self, x: &[f64], rows: &mut Rows) {
        let f = self.layout.domain(Domain::FA);
        rows.nonlinear();
        self.point_row(x, rows, f, 0, ContactPoint::StToe, 0, 0.0);
        for d in &self.layout.domains {
            for (p, var) in [(0, d.theta_plus), (d.last(), d.theta_minus)] {
                // θ_var − θ(q) with θ = x_b − x_st_toe.
                let q = self.q_at(x, d, p);
                let pk = Kinematics::new(&self.model, &q, &VectorQ::zeros())
                    .contact(&self.model, ContactPoint::StToe);
                let mut e = vec![(var, 1.0)];
                for j in 0..9 {
                    let dtheta = if j == 0 { 1.0 } else { 0.0 } - pk.J[(0, j)];
                    e.push((d.q(p, j), -dtheta));
                }
                rows.nonlinear();
                rows.push(x[var] - (q[0] - pk.p.x), &e);
            }
        }
        rows.linear();
        let heel_z = f.lambda(f.last(), 1);
        rows.push(x[heel_z], &[(heel_z, 1.0)]);
        let u = self.layout.domain(Domain::UA);
        rows.nonlinear();
        self.point_row(x, rows, u, u.last(), ContactPoint::SwHeel, 1, 0.0);
        let o = self.layout.domain(Domain::OA);
        rows.nonlinear();
        self.point_row(x, rows, o, o.last(), ContactPoint::SwToe, 1, 0.0);
    }

    /// Time of point p of domain d: t = Σ_{d' < d} T_d' + p/(2N) T_d.
    fn time_coefficients(&self, d: Domain, p: usize) -> Vec<(usize, f64)> {
        let n = self.layout.intervals as f64;
        Domain::ALL
            .iter()
            .take(d as usize + 1)
            .map(|&k| {
                let c = if k == d { p as f64 / (2.0 * n) } else { 1.0 };
                (self.layout.domain(k).duration, c)
            })
            .collect()
    }

    /// The virtual constraints' rows. Dual numbers over q, q̇, θ⁺, θ⁻ and t (21 directions): ÿ is
    /// affine in q̈ with ∂ÿ/∂q̈ = H, which needs no dual part, and α enters affinely (below).
    fn output_rows(&self, x: &[f64], rows: &mut Rows) {
        let alphas: Vec<Vec<Vec<f64>>> = self
            .layout
            .domains
            .iter()
            .map(|d| {
                (0..d.alpha_rows)
                    .map(|r| (0..d.alpha_len).map(|k| x[d.alpha_index(r, k)]).collect())
                    .collect()
            })
            .collect();
        if !rows.derivatives() {
            for (d, alpha) in self.layout.domains.iter().zip(&alphas) {
                for p in 0..d.points.len() {
                    let tc = self.time_coefficients(d.domain, p);
                    let t: f64 = tc.iter().map(|&(i, c)| c * x[i]).sum();
                    self.output_values(x, d, p, t, alpha, rows);
                }
            }
            return;
        }
        // The points' rows are independent: computed on both threads, pushed in order.
        let points: Vec<(usize, usize)> = (0..self.layout.domains.len())
            .flat_map(|k| (0..self.layout.domains[k].points.len()).map(move |p| (k, p)))
            .collect();
        let per_point: Vec<PointRows> = points
            .par_iter()
            .with_min_len(8)
            .map(|&(k, p)| self.output_point_rows(x, &self.layout.domains[k], p, &alphas[k]))
            .collect();
        for point_rows in per_point {
            rows.nonlinear();
            for (value, entries) in point_rows {
                rows.push(value, &entries);
            }
        }
    }

    /// The virtual-constraint rows of point p (y, ẏ, ÿ of every output, less those that repeat
    /// OA's end) with their Jacobian entries.
    fn output_point_rows(
        &self,
        x: &[f64],
        d: &DomainLayout,
        p: usize,
        alpha: &[Vec<f64>],
    ) -> PointRows {
        type D = DualSVec64<21>;
        let dom = d.domain;
        let skip = tracks_global_position(dom) as usize;
        let n_out = d.alpha_rows + skip;
        let tc = self.time_coefficients(dom, p);
        let t: f64 = tc.iter().map(|&(i, c)| c * x[i]).sum();
        let var = |i: usize, dir: usize| D::from_re(x[i]).derivative(dir);
        let q: VectorQ<D> = VectorQ::from_fn(|i, _| var(d.q(p, i), i));
        let dq: VectorQ<D> = VectorQ::from_fn(|i, _| var(d.dq(p, i), 9 + i));
        let ddq: VectorQ<D> = VectorQ::from_fn(|i, _| D::from_re(x[d.ddq(p, i)]));
        let range = (var(d.theta_plus, 18), var(d.theta_minus, 19));
        let td = D::from_re(t).derivative(20);
        let xd = DesiredPosition {
            x: td * self.speed + D::from_re(self.x0),
            dx: D::from_re(self.speed),
            ddx: D::from_re(0.0),
        };
        let out = outputs_at(&self.model, dom, alpha, range, &q, &dq, &xd);
        let ddy = out.H * ddq + out.drift;
        // ∂/∂α_{i,k}: the outputs are affine in α, so differences with unit α are exact.
        let f64_out = |a: &[Vec<f64>]| self.output_values_at(x, d, p, t, a);
        let zero = vec![vec![0.0; d.alpha_len]; d.alpha_rows];
        let base = f64_out(&zero);
        let unit: Vec<_> = (0..d.alpha_len)
            .map(|k| {
                let a: Vec<Vec<f64>> = (0..d.alpha_rows)
                    .map(|_| {
                        (0..d.alpha_len)
                            .map(|j| if j == k { 1.0 } else { 0.0 })
                            .collect()
                    })
                    .collect();
                f64_out(&a)
            })
            .collect();
        let mut point_rows = Vec::with_capacity(3 * n_out);
        // (kind 0: y, 1: ẏ, 2: ÿ)
        for kind in 0..3 {
            for i in 0..n_out {
                if repeats_oa_end(dom, p, kind, i) {
                    continue;
                }
                let v = match kind {
                    0 => out.y[i],
                    1 => out.dy[i],
                    _ => ddy[i],
                };
                let eps = v.eps.unwrap_generic(nalgebra::Const::<21>, nalgebra::U1);
                let mut e = Vec::with_capacity(40);
                for j in 0..9 {
                    let by_ddq = if kind == 2 { out.H[(i, j)].re } else { 0.0 };
                    e.push((d.q(p, j), eps[j]));
                    e.push((d.dq(p, j), eps[9 + j]));
                    e.push((d.ddq(p, j), by_ddq));
                }
                e.push((d.theta_plus, eps[18]));
                e.push((d.theta_minus, eps[19]));
                for &(ti, c) in &tc {
                    e.push((ti, eps[20] * c));
                }
                if i >= skip {
                    for (k, unit_k) in unit.iter().enumerate() {
                        let pick = |o: &(OutputVector, OutputVector, OutputVector)| {
                            let (y, dy, ddy) = o;
                            match kind {
                                0 => y[i],
                                1 => dy[i],
                                _ => ddy[i],
                            }
                        };
                        e.push((d.alpha_index(i - skip, k), pick(unit_k) - pick(&base)));
                    }
                }
                point_rows.push((v.re, e));
            }
        }
        point_rows
    }

    /// (y, ẏ, ÿ) of the outputs at point p (time t) with coefficients α, in f64.
    fn output_values_at(
        &self,
        x: &[f64],
        d: &DomainLayout,
        p: usize,
        t: f64,
        alpha: &[Vec<f64>],
    ) -> (OutputVector, OutputVector, OutputVector) {
        let xd = DesiredPosition {
            x: self.speed * t + self.x0,
            dx: self.speed,
            ddx: 0.0,
        };
        let range = (x[d.theta_plus], x[d.theta_minus]);
        let (q, dq) = (self.q_at(x, d, p), self.dq_at(x, d, p));
        let o = outputs_at(&self.model, d.domain, alpha, range, &q, &dq, &xd);
        let ddq = VectorQ::from_column_slice(&x[d.part(p, point::DDQ)]);
        (o.y, o.dy, o.H * ddq + o.drift)
    }

    /// [`GaitProblem::output_rows`]' values at point p, without derivatives: the same rows in
    /// the same order.
    fn output_values(
        &self,
        x: &[f64],
        d: &DomainLayout,
        p: usize,
        t: f64,
        alpha: &[Vec<f64>],
        rows: &mut Rows,
    ) {
        let n_out = d.alpha_rows + tracks_global_position(d.domain) as usize;
        let (y, dy, ddy) = self.output_values_at(x, d, p, t, alpha);
        rows.nonlinear();
        for (kind, values) in [y, dy, ddy].iter().enumerate() {
            for (i, &v) in values.iter().enumerate().take(n_out) {
                if !repeats_oa_end(d.domain, p, kind, i) {
                    rows.push(v, &[]);
                }
            }
        }
    }

    /// The friction coefficient the plan's cones use: μ (1 − friction margin).
    fn planned_friction(&self) -> f64 {
        self.model.friction_coefficient * (1.0 - self.margins.friction)
    }

    fn friction_rows(&self, x: &[f64], rows: &mut Rows) {
        let mu = self.planned_friction();
        rows.linear();
        for d in &self.layout.domains {
            let cones: &[(usize, &[usize])] = match d.domain {
                Domain::FA => &[(0, &[1, 2])],
                Domain::UA => &[(0, &[1])],
                Domain::OA => &[(0, &[1]), (2, &[3])],
            };
            for p in 0..d.points.len() {
                for &(tx, normals) in cones {
                    let n: f64 = normals.iter().map(|&k| x[d.lambda(p, k)]).sum();
                    for sign in [1.0, -1.0] {
                        let mut e: Vec<(usize, f64)> =
                            normals.iter().map(|&k| (d.lambda(p, k), mu)).collect();
                        e.push((d.lambda(p, tx), -sign));
                        rows.push(mu * n - sign * x[d.lambda(p, tx)], &e);
                    }
                }
            }
        }
    }

    fn clearance_rows(&self, x: &[f64], rows: &mut Rows) {
        use ContactPoint::{StHeel, SwHeel, SwToe};
        for d in &self.layout.domains {
            let last = d.last();
            for p in 0..d.points.len() {
                let points: Vec<ContactPoint> = match d.domain {
                    Domain::FA => [SwHeel, SwToe]
                        .into_iter()
                        .filter(|&c| !(p == 0 && c == SwToe))
                        .collect(),
                    Domain::UA => [StHeel, SwHeel, SwToe]
                        .into_iter()
                        .filter(|&c| !(p == 0 && c == StHeel || p == last && c == SwHeel))
                        .collect(),
                    Domain::OA => [StHeel, SwToe]
                        .into_iter()
                        .filter(|&c| !(p == last && c == SwToe))
                        .collect(),
                };
                rows.nonlinear();
                for c in points {
                    let offset = if d.domain == Domain::FA && p == last && c == SwToe {
                        self.toe_clearance
                    } else if d.domain == Domain::FA && c == SwHeel {
                        self.swing_heel_clearance
                    } else {
                        0.0
                    };
                    self.point_row(x, rows, d, p, c, 1, offset);
                }
            }
        }
    }

    fn impact_admissibility_rows(&self, x: &[f64], rows: &mut Rows) {
        let mu = self.planned_friction();
        let h = self.layout.impulse_heel;
        rows.linear();
        for (tx, nz) in [(h, h + 1), (h + 2, h + 3)] {
            for sign in [1.0, -1.0] {
                rows.push(mu * x[nz] - sign * x[tx], &[(nz, mu), (tx, -sign)]);
            }
        }
        // A transversal heel strike: the heel descends at ≥ `landing_speed` just before.
        let u = self.layout.domain(Domain::UA);
        let p = u.last();
        let (q, dq) = (self.q_at(x, u, p), self.dq_at(x, u, p));
        let cd = contact_derivatives(
            &self.model,
            ContactPoint::SwHeel,
            &q,
            &dq,
            &VectorQ::zeros(),
        );
        let e: Vec<(usize, f64)> = (0..9)
            .flat_map(|j| [(u.q(p, j), -cd.dv_dq[(1, j)]), (u.dq(p, j), -cd.J[(1, j)])])
            .collect();
        rows.nonlinear();
        rows.push(-cd.v[1] - self.landing_speed, &e);
    }

    /// The cost ∫‖u‖²dt / L (Simpson per interval), J = Σ_p c_p T_d ‖u_p‖² / L, c_p = w_p / N.
    fn cost_terms(&self) -> Vec<(usize, usize, f64)> {
        let n = self.layout.intervals as f64;
        let mut out = Vec::new();
        for d in &self.layout.domains {
            for p in 0..d.points.len() {
                out.push((d.u(p, 0), d.duration, simpson_weight(p, d.last()) / n));
            }
        }
        out
    }
}

impl Nlp for GaitProblem {
    fn n(&self) -> usize {
        self.layout.n
    }
    fn n_eq(&self) -> usize {
        self.n_eq
    }
    fn n_ineq(&self) -> usize {
        self.n_ineq
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.layout.n;
        let (mut lo, mut hi) = (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]);
        let joints = self.model.joint_limits_q();
        let torques = self
            .model
            .torque_limits_u()
            .map(|t| t * (1.0 - self.margins.torque));
        for d in &self.layout.domains {
            let normals: &[usize] = match d.domain {
                Domain::FA => &[1, 2],
                Domain::UA => &[1],
                Domain::OA => &[1, 3],
            };
            for p in 0..d.points.len() {
                for i in 0..6 {
                    let knee = if i == 1 || i == 4 {
                        self.margins.knee
                    } else {
                        0.0
                    };
                    lo[d.q(p, 3 + i)] = joints[i][0] + self.margins.joint.max(knee);
                    hi[d.q(p, 3 + i)] = joints[i][1] - self.margins.joint;
                    lo[d.u(p, i)] = -torques[i];
                    hi[d.u(p, i)] = torques[i];
                }
                for &k in normals {
                    // The FA heel's normal force is fixed by its guard row at the last point.
                    if !(d.domain == Domain::FA && p == d.last() && k == 1) {
                        lo[d.lambda(p, k)] = 0.0;
                    }
                }
            }
            let [a, b] = self.duration_bounds[d.domain as usize];
            lo[d.duration] = a;
            hi[d.duration] = b;
        }
        lo[self.layout.step_length] = self.step_length_bounds[0];
        hi[self.layout.step_length] = self.step_length_bounds[1];
        (lo, hi)
    }
    fn objective(&self, x: &[f64]) -> f64 {
        let l = x[self.layout.step_length];
        self.cost_terms()
            .iter()
            .map(|&(u, t, c)| c * x[t] * (0..6).map(|i| x[u + i] * x[u + i]).sum::<f64>() / l)
            .sum()
    }
    fn gradient(&self, x: &[f64], g: &mut [f64]) {
        g.iter_mut().for_each(|v| *v = 0.0);
        let li = self.layout.step_length;
        let l = x[li];
        for (u, t, c) in self.cost_terms() {
            let uu: f64 = (0..6).map(|i| x[u + i] * x[u + i]).sum();
            for i in 0..6 {
                g[u + i] += 2.0 * c * x[t] * x[u + i] / l;
            }
            g[t] += c * uu / l;
            g[li] -= c * x[t] * uu / (l * l);
        }
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        let mut v = Vec::with_capacity(g.len());
        self.rows(x, &mut v, None);
        g.copy_from_slice(&v);
    }
    fn jacobian(&self, x: &[f64], triplets: &mut Vec<(usize, usize, f64)>) {
        triplets.clear();
        let mut v = Vec::new();
        self.rows(x, &mut v, Some(triplets));
    }
    /// The exact Hessian of the cost; the constraints' curvature comes from the quasi-Newton
    /// elements.
    fn hessian(&self, x: &[f64], sigma: f64, _w: &[f64], blocks: &mut Vec<HessianBlock>) {
        let li = self.layout.step_length;
        let l = x[li];
        for (u, t, c) in self.cost_terms() {
            let T = x[t];
            let uu: f64 = (0..6).map(|i| x[u + i] * x[u + i]).sum();
            let mut h = DMatrix::zeros(8, 8);
            for i in 0..6 {
                h[(i, i)] = 2.0 * c * T / l;
                h[(i, 6)] = 2.0 * c * x[u + i] / l;
                h[(i, 7)] = -2.0 * c * T * x[u + i] / (l * l);
                h[(6, i)] = h[(i, 6)];
                h[(7, i)] = h[(i, 7)];
            }
            h[(6, 7)] = -c * uu / (l * l);
            h[(7, 6)] = h[(6, 7)];
            h[(7, 7)] = 2.0 * c * T * uu / (l * l * l);
            let mut indices: Vec<usize> = (0..6).map(|i| u + i).collect();
            indices.push(t);
            indices.push(li);
            blocks.push(HessianBlock {
                indices,
                values: h * sigma,
            });
        }
    }
    fn quasi_newton_elements(&self) -> Vec<Option<usize>> {
        self.elements.clone()
    }
    /// The outputs are affine in α; leaving α out of the quasi-Newton blocks loses only the
    /// α–q cross curvature and keeps each point's block from coupling the whole domain.
    fn quasi_newton_column(&self, j: usize) -> bool {
        !self
            .layout
            .domains
            .iter()
            .any(|d| j >= d.alpha && j < d.alpha + d.alpha_rows * d.alpha_len)
    }
}
