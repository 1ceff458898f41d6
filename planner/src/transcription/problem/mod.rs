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
//! 6. OA → FA with periodicity: `q_F,0 = relabel(q_O,N) − L e_x`, and the toe strike (Eq. 5)
//!    into FA's first point, `M(q)(q̇⁺ − q̇⁻) − Jᵀ δF_toe = 0`, `J q̇⁺ = 0` with the swing heel
//!    (x, z) and toe (z) held, `q̇⁺ = relabel(q̇_F,0)`. The swing heel is already held in OA, so
//!    the impact stops only the toe's descent ż⁻ (≥ v_td, an inequality below), and FA's impact
//!    invariance of ẋ_b − v then asks that the toe's impulse leave ẋ_b alone: k(q⁻) ż⁻ = 0 with
//!    k the hip's speed change per m/s of landing speed, so k(q⁻) = 0 on a transversal strike;
//! 7. the stance toe at x = 0 at the start of the step;
//! 8. θ_d⁺ = θ(q_d,0), θ_d⁻ = θ(q_d,N);
//! 9. guards at domain ends: λ_heel,z = 0 (FA), sw heel z = 0 (UA), sw toe z = 0 (OA);
//! 10. virtual constraints with x_d(t) = v t + x_0: y = ẏ = ÿ = 0 at every point; at a domain's
//!     first point, y = ẏ = 0 is impact invariance (Eq. 12).
//!
//! Inequality rows (≥ 0): friction cones at every point (FA's whole-foot cone), clearance of every
//! free foot point (the swing toe ≥ 0.03 m at the end of FA), admissible impacts (impulses in
//! their cones), transversal touch-downs (the swing heel at UA → OA and the swing toe at OA → FA
//! descending at ≥ v_td) and the released stance toe rising. Bounds: joint and torque limits,
//! normal forces ≥ 0, durations and step length.
//!
//! Redundant rows left out (SPEC §7 notes 1–3): contact positions and velocities at domain starts
//! already implied by a guard, an impact row or a contact held in the previous domain; the speed
//! row L = vT (implied by x_b = x_d at both ends and periodicity); the FA heel's normal-force bound
//! at the FA → UA guard; clearance rows of points that are on the ground by construction.
#![allow(non_snake_case)]

mod cost;
mod dynamics;
mod impact;
mod inequalities;
mod labels;
mod virtual_constraints;

pub use labels::{RowPlace, RowViolation, ToeStrike};

use gaitlab_sim::control::outputs::{outputs_at, tracks_global_position, DesiredPosition};
use gaitlab_sim::model::derivatives::{
    contact_derivatives, point, point_residual_jacobian, point_residuals, ContactVelocity,
    PointVariables, VelocityKinematics,
};
use gaitlab_sim::model::kinematics::Kinematics;
use gaitlab_sim::model::reset::relabel_index;
use gaitlab_sim::topology::ContactPoint;
use gaitlab_sim::topology::{Cone, ContactSet, PerDomain, FA_GUARD_ROW, TOE_STRIKE_CONTACTS};
use gaitlab_sim::{Domain, RobotModel, VectorQ};
use nalgebra::DMatrix;
use num_dual::DualSVec64;
use rayon::prelude::*;
use std::sync::Arc;

use crate::solver::nlp::{HessianBlock, Nlp};
use crate::solver::sqp::{Globalization, SqpSettings, StepSpace};
use crate::transcription::layout::{DomainLayout, Layout};

/// Problem data of one gait optimization (immutable).
#[derive(Clone, Debug)]
pub struct GaitProblem {
    pub model: RobotModel,
    /// v (m/s) and x_0 (m) of x_d(t) = v t + x_0.
    pub speed: f64,
    pub x0: f64,
    pub layout: Layout,
    /// [lower, upper] of T_F, T_U, T_O (s) and of L (m).
    pub duration_bounds: PerDomain<[f64; 2]>,
    pub step_length_bounds: [f64; 2],
    /// Swing-toe height at the end of FA (m).
    pub toe_clearance: f64,
    /// v_td, the least downward speed (m/s) of the landing point just before each touch-down:
    /// the swing heel at UA → OA, the swing toe at OA → FA (SPEC §3, §7). Without it the cost
    /// optimum is a grazing touch-down (zero impulse, zero normal velocity): a degenerate vertex
    /// of the NLP, and a guard crossed at a time that moves with the square root of a
    /// perturbation, which the simulator can only detect with a surrogate guard.
    pub touchdown_speed: f64,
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
    /// (first row, place) of each run of rows, in order ([`RowPlace`]).
    places: Vec<(usize, RowPlace)>,
    /// The Jacobian's pattern (the rows' entries in the order [`GaitProblem::rows`] gives them).
    jacobian_pattern: Arc<[(usize, usize)]>,
}

/// (block name, first row) of each block of constraint rows, in order.
type RowBlocks = Vec<(&'static str, usize)>;

/// The blocks of constraint rows in their order, by name: the equality blocks first
/// ([`EQUALITY_BLOCKS`] of them), then the inequality blocks.
type RowBlock = fn(&GaitProblem, &[f64], &mut Rows);
const ROW_BLOCKS: [(&str, RowBlock); 11] = [
    (DYNAMICS, GaitProblem::dynamics_rows),
    ("UA x_b defects", GaitProblem::collocation_rows),
    ("held contacts", GaitProblem::held_contact_rows),
    ("FA-UA continuity", GaitProblem::junction_rows),
    ("heel strike", GaitProblem::heel_strike_rows),
    ("toe strike and periodicity", GaitProblem::toe_strike_rows),
    (
        "toe x, phase range, guards",
        GaitProblem::kinematic_equality_rows,
    ),
    (VIRTUAL_CONSTRAINTS, GaitProblem::output_rows),
    ("friction", GaitProblem::friction_rows),
    ("clearance", GaitProblem::clearance_rows),
    (
        "impact admissibility",
        GaitProblem::impact_admissibility_rows,
    ),
];
const EQUALITY_BLOCKS: usize = 8;
/// The names of the blocks whose rows [`RowViolation`] decodes further.
const DYNAMICS: &str = "dynamics";
const VIRTUAL_CONSTRAINTS: &str = "virtual constraints";

/// Rows built apart from [`Rows`] (one point's, on another thread): their values and their
/// Jacobian entries (variable, derivative) end to end, row k's ending at `ends[k]`.
#[derive(Default)]
struct PointRows {
    values: Vec<f64>,
    ends: Vec<usize>,
    entries: Vec<(usize, f64)>,
}

impl PointRows {
    /// Ends the row whose entries were appended to `entries` since the last one.
    fn finish(&mut self, value: f64) {
        self.values.push(value);
        self.ends.push(self.entries.len());
    }
    /// Pushes every row onto `rows`, in order.
    fn push_onto(&self, rows: &mut Rows) {
        let mut start = 0;
        for (&value, &end) in self.values.iter().zip(&self.ends) {
            rows.push(value, &self.entries[start..end]);
            start = end;
        }
    }
}

/// Where [`Rows`] writes the Jacobian's entries.
enum Entries<'a> {
    /// Nowhere: the values of g alone (a line-search trial).
    None,
    /// The pattern (row, column), once per problem ([`GaitProblem::new`]).
    Pattern(&'a mut Vec<(usize, usize)>),
    /// The values, in the order of `pattern` (whose columns debug builds check), from
    /// `out[next]` on.
    Values {
        out: &'a mut [f64],
        next: usize,
        pattern: &'a [(usize, usize)],
    },
}

/// Accumulates rows of g with their Jacobian entries and quasi-Newton element ids.
struct Rows<'a> {
    g: &'a mut Vec<f64>,
    jac: Entries<'a>,
    elements: Vec<Option<usize>>,
    element: Option<usize>,
    next_element: usize,
    blocks: RowBlocks,
    /// The next row's Jacobian entries ([`Rows::entries`]), kept between rows.
    scratch: Vec<(usize, f64)>,
    /// (first row, place) of each run of rows ([`Rows::at`]).
    places: Vec<(usize, RowPlace)>,
}

impl Rows<'_> {
    /// The (cleared) buffer for the next row's entries, which [`Rows::push_entries`] pushes.
    fn entries(&mut self) -> &mut Vec<(usize, f64)> {
        self.scratch.clear();
        &mut self.scratch
    }
    /// Pushes a row of value `value` whose entries are in [`Rows::entries`]' buffer.
    fn push_entries(&mut self, value: f64) {
        let entries = std::mem::take(&mut self.scratch);
        self.push(value, &entries);
        self.scratch = entries;
    }
    fn push(&mut self, value: f64, entries: &[(usize, f64)]) {
        let r = self.g.len();
        self.g.push(value);
        match &mut self.jac {
            Entries::None => {}
            Entries::Pattern(pattern) => pattern.extend(entries.iter().map(|&(c, _)| (r, c))),
            Entries::Values { out, next, pattern } => {
                let at = *next..*next + entries.len();
                debug_assert!(
                    pattern[at.clone()]
                        .iter()
                        .zip(entries)
                        .all(|(&(i, j), &(c, _))| (i, j) == (r, c)),
                    "row {r}'s entries follow the Jacobian's pattern"
                );
                for (slot, &(_, v)) in out[at].iter_mut().zip(entries) {
                    *slot = v;
                }
                *next += entries.len();
            }
        }
        self.elements.push(self.element);
    }
    /// Whether the Jacobian is wanted (a line-search trial needs only the values).
    fn derivatives(&self) -> bool {
        !matches!(self.jac, Entries::None)
    }
    /// Following rows form one new nonlinear element.
    fn nonlinear(&mut self) {
        self.element = Some(self.next_element);
        self.next_element += 1;
    }
    /// Following rows belong to `place` (a point of a domain or a condition of the step).
    fn at(&mut self, place: RowPlace) {
        self.places.push((self.g.len(), place));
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

pub use gaitlab_sim::files::gait::TOUCHDOWN_SPEED;

/// planar7's (SPEC §7's P1) duration bounds of FA, UA, OA (s), step-length bounds (m), swing-toe
/// clearance at the end of FA (m) and swing-heel clearance at FA's points (m). A problem for
/// another robot scales the lengths by its [`length_scale`](RobotModel::length_scale) and the
/// durations by its [`time_scale`](RobotModel::time_scale), so that a robot of twice planar7's
/// size is asked what planar7 is asked, in its own units; for planar7 both scales are 1.
pub const DURATION_BOUNDS: PerDomain<[f64; 2]> = PerDomain {
    fa: [0.2, 1.5],
    ua: [0.05, 0.6],
    oa: [0.05, 0.6],
};
pub const STEP_LENGTH_BOUNDS: [f64; 2] = [0.1, 0.6];
pub const TOE_CLEARANCE: f64 = 0.03;
pub const SWING_HEEL_CLEARANCE: f64 = 1e-3;
/// planar7's x_0 (m): the hip 0.14 m behind the stance toe at step start (SPEC §7), scaled by
/// the robot's length scale in `plan` and `library build` when `--x0` is not given.
pub const X0: f64 = -0.14;

/// The defaults of a problem that depend on the robot's size, scaled from planar7's constants
/// above by [`RobotModel::length_scale`] (lengths) and [`RobotModel::time_scale`] (durations).
/// `plan` and `library build` print them where they are used; each can be overridden.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaledDefaults {
    /// Length and time scale relative to planar7 (both 1 for planar7).
    pub length_scale: f64,
    pub time_scale: f64,
    /// x_0 (m).
    pub x0: f64,
    /// Duration bounds of FA, UA, OA (s).
    pub duration_bounds: PerDomain<[f64; 2]>,
    /// Step-length bounds (m).
    pub step_length_bounds: [f64; 2],
    /// Swing-toe clearance at the end of FA and swing-heel clearance at FA's points (m).
    pub toe_clearance: f64,
    pub swing_heel_clearance: f64,
}

impl ScaledDefaults {
    /// planar7's defaults scaled to `model`.
    pub fn for_robot(model: &RobotModel) -> ScaledDefaults {
        let (s, tau) = (model.length_scale(), model.time_scale());
        let scaled = |[a, b]: [f64; 2], k: f64| [a * k, b * k];
        ScaledDefaults {
            length_scale: s,
            time_scale: tau,
            x0: X0 * s,
            duration_bounds: PerDomain {
                fa: scaled(DURATION_BOUNDS.fa, tau),
                ua: scaled(DURATION_BOUNDS.ua, tau),
                oa: scaled(DURATION_BOUNDS.oa, tau),
            },
            step_length_bounds: scaled(STEP_LENGTH_BOUNDS, s),
            toe_clearance: TOE_CLEARANCE * s,
            swing_heel_clearance: SWING_HEEL_CLEARANCE * s,
        }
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
/// half the narrowest range). The defaults are [`FRICTION_MARGIN`], [`TORQUE_MARGIN`],
/// [`JOINT_MARGIN`] and [`KNEE_MARGIN`]; with all four 0 the problem is SPEC §7's P1 to the
/// letter.
///
/// Why friction, torque and joint margins by default: with transversal touch-downs, F1 built
/// without them verified 3 of 9 members (the others failed clearance, OA torques or did not
/// converge past 0.40 m/s, where the ankle's −0.8 rad limit caps the step at 0.248 m), and with
/// the proximal term of [`GaitProblem::sqp_settings`] but no margins 7 of 9 orbits were unstable
/// (Poincaré spectral radius 8–30). With 5 % of μ, 2 % of the torque limits and 0.005 rad all
/// nine verify and are stable (radius ≤ 0.98) and walk 40 steps with no violation
/// (docs/decisions/037-default-planning-margins.md).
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
/// With 0.05 rad P1 converged (cost 8 614, before transversal touch-downs) and walked from 5 cm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins {
    pub friction: f64,
    pub torque: f64,
    pub joint: f64,
    pub knee: f64,
}

/// The default knee margin (rad): see [`Margins`].
pub const KNEE_MARGIN: f64 = 0.05;
/// The default friction and torque margins (fractions) and joint margin (rad): see [`Margins`].
pub const FRICTION_MARGIN: f64 = 0.05;
pub const TORQUE_MARGIN: f64 = 0.02;
pub const JOINT_MARGIN: f64 = 0.005;

impl Default for Margins {
    fn default() -> Self {
        Margins {
            friction: FRICTION_MARGIN,
            torque: TORQUE_MARGIN,
            joint: JOINT_MARGIN,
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
        let defaults = ScaledDefaults::for_robot(&model);
        let mut p = GaitProblem {
            model,
            speed,
            x0,
            layout: Layout::new(intervals, order),
            duration_bounds: defaults.duration_bounds,
            step_length_bounds: defaults.step_length_bounds,
            toe_clearance: defaults.toe_clearance,
            touchdown_speed: TOUCHDOWN_SPEED,
            swing_heel_clearance: defaults.swing_heel_clearance,
            margins: Margins::default(),
            n_eq: 0,
            n_ineq: 0,
            elements: Vec::new(),
            blocks: Vec::new(),
            places: Vec::new(),
            jacobian_pattern: Arc::new([]),
        };
        let x = vec![0.1; p.layout.n];
        let mut g = Vec::new();
        let mut pattern = Vec::new();
        let rows = p.rows(&x, &mut g, Entries::Pattern(&mut pattern));
        p.jacobian_pattern = pattern.into();
        p.blocks = rows.blocks;
        p.places = rows.places;
        p.n_eq = rows.n_eq;
        p.n_ineq = g.len() - rows.n_eq;
        p.elements = rows.elements;
        p
    }

    /// The SQP settings `gaitlab plan` solves gait problems with (README, "Solver"): the cost
    /// (O(1e4) in SI units) scaled by 1e-3 to O(10) like the rows, and per step space its
    /// measured best line search and proximal term. Reduced: the ℓ1 merit function, and
    /// 1e-2·I added to the first reduced Hessian. With impulse-free toe strikes, P1 from its seed
    /// converged at cost 13 635 / 10 997 / 10 368 / 8 893 with 1e-1 / 1e-2 / 3e-3 / 1e-3 (the
    /// flat optimum has many local minima; a small term explores further); with transversal
    /// touch-downs, 1e-3 keeps the long, slow-cadence branch whose continuation stalls at the
    /// ankle limit past 0.40 m/s, while 1e-2 keeps a shorter step from which all of F1 is
    /// reached ([`Margins`]). Full: the filter and a 1e-2 proximal term.
    pub fn sqp_settings(space: StepSpace, max_iterations: usize) -> SqpSettings {
        let (globalization, proximal) = match space {
            StepSpace::Reduced => (Globalization::Merit, 1e-2),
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
    fn rows(&self, x: &[f64], g: &mut Vec<f64>, jac: Entries) -> RowStructure {
        g.clear();
        let mut rows = Rows {
            g,
            jac,
            elements: Vec::new(),
            element: None,
            next_element: 0,
            blocks: Vec::new(),
            scratch: Vec::with_capacity(64),
            places: Vec::new(),
        };
        let mut n_eq = 0;
        for (k, &(name, block)) in ROW_BLOCKS.iter().enumerate() {
            if k == EQUALITY_BLOCKS {
                n_eq = rows.g.len();
            }
            rows.block(name);
            block(self, x, &mut rows);
        }
        if let Entries::Values { out, next, .. } = &rows.jac {
            assert_eq!(*next, out.len(), "the Jacobian's values fill its pattern");
        }
        RowStructure {
            n_eq,
            elements: rows.elements,
            blocks: rows.blocks,
            places: rows.places,
        }
    }
}

/// What [`GaitProblem::rows`] learns of the rows besides their values: the number of equality
/// rows, each row's quasi-Newton element, the blocks and the places.
struct RowStructure {
    n_eq: usize,
    elements: Vec<Option<usize>>,
    blocks: RowBlocks,
    places: Vec<(usize, RowPlace)>,
}
