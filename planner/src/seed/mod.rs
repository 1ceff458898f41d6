//! The automatic initial guess, so `gaitlab plan` needs none from the user.
//!
//! A kinematic walk: the hip at x_d(t) = v t + x_0 and a constant height, torso upright; the
//! stance foot flat in FA, then rolling on its toe through UA and OA; the swing foot leaves with
//! its toe at x = −L and the previous stance foot's pitch, moves on a smooth lifted path to a heel
//! strike at x = L − (toe − heel), and rotates flat about its heel in OA. Legs follow by two-link
//! inverse kinematics, q̇ and q̈ by central differences in time, u and λ by least squares on the
//! dynamics, α by a least-squares Bézier fit of h_c against the phase, impulses by the reset maps.
#![allow(non_snake_case)]

pub mod continuation;

use gaitlab_sim::control::bezier::bernstein_basis;
use gaitlab_sim::control::outputs::{
    evaluate_outputs, phase_variable, tracks_global_position, DesiredPosition, DomainOutputs,
};
use gaitlab_sim::model::dynamics::{actuation_matrix, held_rows, mass_matrix_and_bias};
use gaitlab_sim::model::reset::{reset_map, Impact};
use gaitlab_sim::topology::{PerDomain, VectorQ};
use gaitlab_sim::{Domain, Kinematics, RobotModel};
use nalgebra::{DMatrix, DVector, Vector2};

use crate::error::PlannerError;
use crate::transcription::layout::{point, DomainLayout};
use crate::transcription::problem::GaitProblem;

/// Shape parameters of the seed walk.
#[derive(Clone, Copy, Debug)]
pub struct SeedShape {
    /// Nominal durations of FA, UA, OA (s). FA should last about as long as the hip needs to
    /// come over the stance toe: at constant speed the centre of pressure stays under the centre
    /// of mass, so the heel unloads (the FA → UA guard) only then. See [`SeedShape::for_problem`].
    pub durations: PerDomain<f64>,
    /// Hip height (m).
    pub hip_height: f64,
    /// Stance-foot pitch at the end of the step (rad, heel up) and the swing foot's pitch at heel
    /// strike (rad, toe up: negative).
    pub toe_off_pitch: f64,
    pub landing_pitch: f64,
    /// Swing-ankle lift at mid-swing (m).
    pub lift: f64,
}

impl SeedShape {
    /// The shape for `problem`'s robot, speed and x_0: the default (planar7's) with its lengths
    /// (hip height, lift) scaled by the robot's [`length_scale`](RobotModel::length_scale) and
    /// UA's and OA's durations by its [`time_scale`](RobotModel::time_scale), and
    /// T_F = 0.88 · (−x_0 / v) within the problem's FA bounds: the hip then reaches the stance
    /// toe shortly after FA ends. With P1's v = 0.2 m/s, x_0 = −0.14 m this is 0.62 s;
    /// simulated, that seed walks a whole step (T_F 0.611 s, T_U 0.159 s, T_O 0.120 s).
    pub fn for_problem(problem: &GaitProblem) -> SeedShape {
        let model = &problem.model;
        let (s, tau) = (model.length_scale(), model.time_scale());
        let base = SeedShape::default();
        let [lo, hi] = problem.duration_bounds.fa;
        // The foot pitches that raise the heel at toe-off and the toe at landing by planar7's
        // heights scaled to the robot: a longer foot pitches less.
        let ratio = s * RobotModel::planar7().foot.length() / model.foot.length();
        let pitch = |p: f64| (ratio * p.sin()).clamp(-0.9, 0.9).asin();
        let (ua, oa) = (base.durations.ua * tau, base.durations.oa * tau);
        let fa = (0.88 * (-problem.x0 / problem.speed)).clamp(lo, hi);
        let shape = SeedShape {
            durations: PerDomain {
                fa: fa_clear_of_coincident_contacts(problem, fa, ua + oa),
                ua,
                oa,
            },
            hip_height: base.hip_height * s,
            lift: base.lift * s,
            toe_off_pitch: pitch(base.toe_off_pitch),
            landing_pitch: pitch(base.landing_pitch),
        };
        let walk = Walk::new(problem, &shape);
        let knee = model.joint_limits.knee[0] + problem.margins.knee + SEED_KNEE_BEND;
        SeedShape {
            hip_height: shape.hip_height.min(walk.reachable_hip_height(knee)),
            ..shape
        }
    }
}

/// The least distance between the stance toe and the swing heel in the seed's OA, as a fraction
/// of the foot's length: planar7's seed at P1's speed has 0.26 (its heel lands 6.5 cm behind the
/// stance toe).
pub const SEED_CONTACT_GAP: f64 = 0.25;

/// FA's duration T_F for the seed: `natural` unless OA's two contact points, the stance toe and
/// the swing heel L − ℓ_f ahead of it (step length L = v (T_F + `rest`), foot length ℓ_f), come
/// closer than [`SEED_CONTACT_GAP`]·ℓ_f. Then T_F puts the heel that far behind the toe, or ahead
/// of it when FA's lower bound forbids a step that short.
///
/// Why: where the two points coincide, their forces exert no moment about them, so OA's dynamics
/// rows and its virtual constraints' ÿ rows turn dependent (J_E rank-deficient) and near it the
/// contact forces grow as 1/(L − ℓ_f). long-legs' natural seed lands its heel 5 mm ahead of the toe,
/// and the first basis of the SQP was singular (docs/decisions/055-coincident-contacts.md).
pub fn fa_clear_of_coincident_contacts(problem: &GaitProblem, natural: f64, rest: f64) -> f64 {
    let [lo, hi] = problem.duration_bounds.fa;
    let foot = problem.model.foot.length();
    let gap = SEED_CONTACT_GAP * foot;
    let offset = problem.speed * (natural + rest) - foot;
    if offset.abs() >= gap {
        return natural;
    }
    let behind = (foot - gap) / problem.speed - rest;
    if behind >= lo {
        return behind.min(hi);
    }
    ((foot + gap) / problem.speed - rest).clamp(lo, hi)
}

impl Default for SeedShape {
    fn default() -> Self {
        SeedShape {
            durations: PerDomain {
                fa: 0.62,
                ua: 0.15,
                oa: 0.15,
            },
            hip_height: 0.80,
            toe_off_pitch: 0.45,
            landing_pitch: -0.25,
            lift: 0.05,
        }
    }
}

/// How far inside its limits (rad) the seed keeps the swing ankle: twice the default joint
/// margin, so that the SQP starts inside its bounds.
const SEED_JOINT_INSET: f64 = 0.01;

/// The least knee bend (rad, above the knee's lower limit and margin) the seed's hip height
/// leaves both legs: a straight knee is the decoupling matrix's singularity.
const SEED_KNEE_BEND: f64 = 0.15;

/// A foot pose: ankle position and pitch.
#[derive(Clone, Copy, Debug)]
struct FootPose {
    ankle: Vector2<f64>,
    pitch: f64,
}

fn rotate(phi: f64, r: [f64; 2]) -> Vector2<f64> {
    Vector2::new(
        r[0] * phi.cos() + r[1] * phi.sin(),
        -r[0] * phi.sin() + r[1] * phi.cos(),
    )
}

/// The foot pose with contact point `at` (foot-frame `local`) at `world` and pitch `pitch`.
fn pose_about(world: Vector2<f64>, local: [f64; 2], pitch: f64) -> FootPose {
    FootPose {
        ankle: world - rotate(pitch, local),
        pitch,
    }
}

fn smoothstep(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

struct Walk<'a> {
    model: &'a RobotModel,
    shape: SeedShape,
    speed: f64,
    x0: f64,
    step: f64,
}

impl<'a> Walk<'a> {
    /// The seed walk of `problem` with `shape`: its step length is the speed times the period.
    fn new(problem: &'a GaitProblem, shape: &SeedShape) -> Walk<'a> {
        let walk = Walk {
            model: &problem.model,
            shape: *shape,
            speed: problem.speed,
            x0: problem.x0,
            step: 0.0,
        };
        let step = problem.speed * walk.period();
        Walk { step, ..walk }
    }

    /// The highest hip from which both legs reach their ankles with the knee bent at least
    /// `knee` (rad) throughout the step: the stance ankle as the foot rolls, the swing ankle at
    /// lift-off, at heel strike and as the foot rotates flat in OA (m).
    fn reachable_hip_height(&self, knee: f64) -> f64 {
        let (l1, l2) = (self.model.thigh.length, self.model.shank.length);
        let reach = (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * knee.cos()).sqrt();
        let PerDomain { fa, ua, oa } = self.shape.durations;
        let highest = |t: f64, ankle: Vector2<f64>| {
            let dx = self.x0 + self.speed * t - ankle.x;
            ankle.y + (reach * reach - dx * dx).max(0.0).sqrt()
        };
        let samples = 40;
        let mut h = f64::INFINITY;
        for k in 0..=samples {
            let t = (fa + ua + oa) * k as f64 / samples as f64;
            let domain = if t < fa {
                Domain::FA
            } else if t < fa + ua {
                Domain::UA
            } else {
                Domain::OA
            };
            h = h.min(highest(t, self.stance(t, domain).ankle));
            if domain == Domain::OA || k == 0 {
                h = h.min(highest(t, self.swing(t, domain).ankle));
            }
        }
        h.min(highest(fa + ua, self.swing(fa + ua, Domain::UA).ankle))
    }

    fn period(&self) -> f64 {
        self.shape.durations.iter().map(|(_, t)| t).sum()
    }

    /// Stance-foot pitch: 0 in FA, rising as σ² over UA + OA to the toe-off pitch.
    fn stance_pitch(&self, t: f64, domain: Domain) -> f64 {
        if domain == Domain::FA {
            return 0.0;
        }
        let PerDomain {
            fa: tf,
            ua: tu,
            oa: to,
        } = self.shape.durations;
        let s = (t - tf) / (tu + to);
        self.shape.toe_off_pitch * s * s
    }

    fn stance(&self, t: f64, domain: Domain) -> FootPose {
        pose_about(
            Vector2::zeros(),
            self.model.foot.toe,
            self.stance_pitch(t, domain),
        )
    }

    /// The swing foot in `domain` (each domain's formula, extended past its ends so that
    /// differences at a domain's first and last points stay inside it).
    fn swing(&self, t: f64, domain: Domain) -> FootPose {
        let PerDomain { fa: tf, ua: tu, .. } = self.shape.durations;
        let heel_world = Vector2::new(self.step - self.model.foot.length(), 0.0);
        let landing = pose_about(heel_world, self.model.foot.heel, self.shape.landing_pitch);
        if domain == Domain::OA {
            // OA: rotate flat about the heel.
            let s = smoothstep((t - tf - tu) / self.shape.durations.oa);
            return pose_about(
                heel_world,
                self.model.foot.heel,
                self.shape.landing_pitch * (1.0 - s),
            );
        }
        let start = pose_about(
            Vector2::new(-self.step, 0.0),
            self.model.foot.toe,
            self.shape.toe_off_pitch,
        );
        let s = t / (tf + tu);
        let b = smoothstep(s);
        let ankle = start.ankle * (1.0 - b)
            + landing.ankle * b
            + Vector2::new(0.0, self.shape.lift * (std::f64::consts::PI * s).sin());
        FootPose {
            ankle,
            pitch: start.pitch * (1.0 - b) + landing.pitch * b,
        }
    }

    /// Joint angles of a leg reaching `pose` from the hip, knee bent (≥ 0).
    fn leg(&self, hip: Vector2<f64>, torso: f64, pose: FootPose) -> [f64; 3] {
        let (l1, l2) = (self.model.thigh.length, self.model.shank.length);
        let d = pose.ankle - hip;
        let r = d.norm().min(l1 + l2 - 1e-6);
        let knee = ((r * r - l1 * l1 - l2 * l2) / (2.0 * l1 * l2))
            .clamp(-1.0, 1.0)
            .acos();
        let beta = (-d.x).atan2(-d.y);
        let thigh = beta - (l2 * knee.sin()).atan2(l1 + l2 * knee.cos());
        [thigh - torso, knee, pose.pitch - thigh - knee]
    }

    fn q(&self, t: f64, domain: Domain) -> VectorQ {
        let hip = Vector2::new(self.x0 + self.speed * t, self.shape.hip_height);
        let st = self.leg(hip, 0.0, self.stance(t, domain));
        let mut sw = self.leg(hip, 0.0, self.swing(t, domain));
        if domain != Domain::OA {
            // The swing foot in the air pitches as far as its ankle's limits allow (a short leg
            // with a long foot cannot follow planar7's pitches); in OA it rests on its heel.
            let [lo, hi] = self.model.joint_limits.ankle;
            let inside = SEED_JOINT_INSET.min(0.25 * (hi - lo));
            sw[2] = sw[2].clamp(lo + inside, hi - inside);
        }
        VectorQ::from_column_slice(&[hip.x, hip.y, 0.0, st[0], st[1], st[2], sw[0], sw[1], sw[2]])
    }

    /// (q, q̇, q̈) at t by central differences of the analytic walk.
    fn state(&self, t: f64, domain: Domain) -> (VectorQ, VectorQ, VectorQ) {
        let h = 1e-4;
        let (qm, q, qp) = (
            self.q(t - h, domain),
            self.q(t, domain),
            self.q(t + h, domain),
        );
        (q, (qp - qm) / (2.0 * h), (qp - q * 2.0 + qm) / (h * h))
    }
}

/// Torques and contact forces that best satisfy M q̈ + c = B u + J_hᵀ λ (least squares).
fn forces(model: &RobotModel, d: Domain, q: &VectorQ, dq: &VectorQ, ddq: &VectorQ) -> DVector<f64> {
    let kin = Kinematics::new(model, q, dq);
    let (M, c) = mass_matrix_and_bias(model, &kin);
    let rhs = M * ddq + c;
    let nh = d.n_rows();
    let mut A = DMatrix::zeros(9, 6 + nh);
    A.view_mut((0, 0), (9, 6))
        .copy_from(&actuation_matrix::<f64>());
    let jt: DMatrix<f64> = match d {
        Domain::FA => DMatrix::from_iterator(
            3,
            9,
            held_rows::<f64, 3>(model, &kin, d.contacts())
                .0
                .iter()
                .copied(),
        ),
        Domain::UA => DMatrix::from_iterator(
            2,
            9,
            held_rows::<f64, 2>(model, &kin, d.contacts())
                .0
                .iter()
                .copied(),
        ),
        Domain::OA => DMatrix::from_iterator(
            4,
            9,
            held_rows::<f64, 4>(model, &kin, d.contacts())
                .0
                .iter()
                .copied(),
        ),
    }
    .transpose();
    A.view_mut((0, 6), (9, nh)).copy_from(&jt);
    let b = DVector::from_column_slice(rhs.as_slice());
    A.svd(true, true)
        .solve(&b, 1e-9)
        .unwrap_or_else(|_| DVector::zeros(6 + nh))
}
/// The seed decision vector for `problem`.
pub fn seed(problem: &GaitProblem, shape: &SeedShape) -> Vec<f64> {
    let model = &problem.model;
    let l = &problem.layout;
    let walk = Walk::new(problem, shape);
    let step = walk.step;
    let mut x = vec![0.0; l.n];
    let mut t0 = 0.0;
    for d in &l.domains {
        let n = d.intervals as f64;
        let duration = shape.durations[d.domain];
        let times: Vec<f64> = (0..d.points.len())
            .map(|p| t0 + duration * p as f64 / (2.0 * n))
            .collect();
        let states: Vec<_> = times.iter().map(|&t| walk.state(t, d.domain)).collect();
        for (p, (q, dq, ddq)) in states.iter().enumerate() {
            x[d.part(p, point::Q)].copy_from_slice(q.as_slice());
            x[d.part(p, point::DQ)].copy_from_slice(dq.as_slice());
            x[d.part(p, point::DDQ)].copy_from_slice(ddq.as_slice());
            // u and λ side by side: `forces` returns [u; λ_h].
            let f = forces(model, d.domain, q, dq, ddq);
            x[d.u(p, 0)..d.lambdas(p).end].copy_from_slice(f.as_slice());
        }
        let (theta_plus, theta_minus) = (
            phase_variable(model, &states[0].0),
            phase_variable(model, &states[d.last()].0),
        );
        x[d.theta_plus] = theta_plus;
        x[d.theta_minus] = theta_minus;
        x[d.duration] = duration;
        fit_alpha(problem, d.domain, &states, theta_plus, theta_minus, &mut x);
        t0 += duration;
    }
    x[l.step_length] = step;
    set_impulses(problem, &mut x);
    x
}

/// The heel strike's impulses from the reset map at UA's last point of `x` (the toe strike has
/// none in the transcription).
fn set_impulses(problem: &GaitProblem, x: &mut [f64]) {
    let l = &problem.layout;
    let dl = l.domain(Domain::UA);
    let q = VectorQ::from_column_slice(&x[dl.part(dl.last(), point::Q)]);
    let dq = VectorQ::from_column_slice(&x[dl.part(dl.last(), point::DQ)]);
    if let Ok(r) = reset_map(&problem.model, Impact::HeelStrike, &q, &dq) {
        let at = l.impulse_heel;
        x[at..at + 4].copy_from_slice(r.impulse.as_slice());
    }
    let dl = l.domain(Domain::OA);
    let o = dl.points[dl.last()];
    let q = VectorQ::from_column_slice(&x[o..o + 9]);
    let dq = VectorQ::from_column_slice(&x[o + 9..o + 18]);
    if let Ok(r) = reset_map(&problem.model, Impact::ToeStrike, &q, &dq) {
        let at = l.impulse_toe;
        x[at..at + 3].copy_from_slice(&r.impulse.as_slice()[..3]);
    }
}

/// Least-squares Bézier coefficients of each phase-based output over the domain's points.
fn fit_alpha(
    problem: &GaitProblem,
    d: Domain,
    states: &[(VectorQ, VectorQ, VectorQ)],
    tp: f64,
    tm: f64,
    x: &mut [f64],
) {
    let dl = problem.layout.domain(d);
    let model = &problem.model;
    let probe = DomainOutputs {
        theta_plus: tp,
        theta_minus: tm,
        alpha: vec![vec![0.0; dl.alpha_len]; dl.alpha_rows],
        planned_torques: None,
    };
    let xd = DesiredPosition {
        x: 0.0,
        dx: 0.0,
        ddx: 0.0,
    };
    let skip = tracks_global_position(d) as usize;
    let rows = states.len();
    let mut B = DMatrix::zeros(rows, dl.alpha_len);
    let mut H = DMatrix::zeros(rows, dl.alpha_rows);
    for (p, (q, dq, _)) in states.iter().enumerate() {
        let out = evaluate_outputs(model, d, &probe, q, dq, &xd);
        let s = out.s;
        for (k, b) in bernstein_basis(problem.layout.order, s).iter().enumerate() {
            B[(p, k)] = *b;
        }
        for i in 0..dl.alpha_rows {
            H[(p, i)] = out.y[i + skip];
        }
    }
    let svd = B.svd(true, true);
    for i in 0..dl.alpha_rows {
        let a = svd
            .solve(&H.column(i).into_owned(), 1e-12)
            .unwrap_or_else(|_| DVector::zeros(dl.alpha_len));
        for k in 0..dl.alpha_len {
            x[dl.alpha_index(i, k)] = a[k];
        }
    }
}

/// A dynamically consistent seed: the kinematic seed's gait walked for one step by the
/// simulator (closed loop, with the modified x̄_d in OA), resampled at the collocation times. Dynamics,
/// contact forces and the underactuated zero dynamics of UA then hold up to interpolation;
/// periodicity and impact invariance are left to the optimizer. `Err` says why that step could
/// not be walked (a fall, a guard not reached or a model failure).
pub fn simulated_seed(problem: &GaitProblem, shape: &SeedShape) -> Result<Vec<f64>, PlannerError> {
    let x = seed(problem, shape);
    let gait = crate::transcription::solution::to_gait(problem, &x);
    from_gait(problem, &gait)
}

/// Writes q, q̇, q̈, u and λ of point p of domain d from the trace, linearly interpolated at
/// time t between the two rows that bracket it (`rows`: the domain's rows of one step, sorted
/// by t, at least two).
fn resample_point(
    x: &mut [f64],
    d: &DomainLayout,
    p: usize,
    rows: &[&gaitlab_sim::hybrid::report::TraceRow],
    t: f64,
) {
    let k = rows.partition_point(|r| r.t < t).clamp(1, rows.len() - 1);
    let (a, b) = (rows[k - 1], rows[k]);
    let w = if b.t > a.t {
        ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let lerp = |u: f64, v: f64| u + w * (v - u);
    for i in 0..9 {
        x[d.q(p, i)] = lerp(a.q[i], b.q[i]);
        x[d.dq(p, i)] = lerp(a.dq[i], b.dq[i]);
        x[d.ddq(p, i)] = lerp(a.ddq[i], b.ddq[i]);
    }
    for i in 0..6 {
        x[d.u(p, i)] = lerp(a.u[i], b.u[i]);
    }
    for (r, row) in d.domain.contacts().rows.iter().enumerate() {
        let c = 2 * row.point as usize + (row.axis == gaitlab_sim::topology::Axis::Z) as usize;
        x[d.lambda(p, r)] = lerp(a.lambda[c], b.lambda[c]);
    }
}

/// Whether a walk that did not complete its step still walked OA to the gait's planned end
/// `planned_end` (s): a gait whose toe strike grazes (older files, planned without a
/// touch-down speed) never crosses the toe-height guard, yet its first step up to the planned
/// strike is a warm start as good as any.
fn reaches_planned_end(trace: &[gaitlab_sim::hybrid::report::TraceRow], planned_end: f64) -> bool {
    let mut oa = trace
        .iter()
        .filter(|r| r.step == 0 && r.domain == Domain::OA);
    oa.clone().next().is_some() && oa.any(|r| r.t >= planned_end)
}

/// A warm start from an existing gait (`gaitlab plan --init`): the gait walked for one step and
/// resampled at the collocation times of `problem`, α refitted to the problem's Bézier order.
/// The gait may have been planned at another speed, interval count or order.
pub fn from_gait(
    problem: &GaitProblem,
    gait: &gaitlab_sim::files::gait::Gait,
) -> Result<Vec<f64>, PlannerError> {
    use gaitlab_sim::hybrid::{simulate, InitialCondition, SimOptions, Termination};
    let mut shape = SeedShape::for_problem(problem);
    shape.durations = gait.durations;
    let mut x = seed(problem, &shape);
    let opts = SimOptions {
        steps: 1,
        max_step: 1e-3,
        ..SimOptions::default()
    };
    let run = simulate(gait, &InitialCondition::from_gait(gait, 0.0), &opts);
    let planned_end: f64 = gait.durations.iter().map(|(_, t)| t).sum();
    if run.termination != Termination::Completed && !reaches_planned_end(&run.trace, planned_end) {
        return Err(PlannerError::DoesNotWalk {
            rows: run.trace.len(),
            termination: run.termination,
        });
    }
    let l = &problem.layout;
    for d in &l.domains {
        let n = d.intervals as f64;
        let rows: Vec<_> = run
            .trace
            .iter()
            .filter(|r| r.step == 0 && r.domain == d.domain)
            .filter(|r| d.domain != Domain::OA || r.t <= planned_end + 1e-12)
            .collect();
        let (t0, t1) = match (rows.first(), rows.last()) {
            (Some(a), Some(b)) => (a.t, b.t),
            _ => return Err(PlannerError::NoTraceRows(d.domain)),
        };
        x[d.duration] = t1 - t0;
        for p in 0..d.points.len() {
            let t = t0 + (t1 - t0) * p as f64 / (2.0 * n);
            resample_point(&mut x, d, p, &rows, t);
        }
        let states: Vec<(VectorQ, VectorQ, VectorQ)> = d
            .points
            .iter()
            .map(|&o| {
                let v = |k: usize| VectorQ::from_column_slice(&x[o + k..o + k + 9]);
                (v(0), v(9), v(18))
            })
            .collect();
        let (tp, tm) = (
            phase_variable(&problem.model, &states[0].0),
            phase_variable(&problem.model, &states[d.last()].0),
        );
        x[d.theta_plus] = tp;
        x[d.theta_minus] = tm;
        fit_alpha(problem, d.domain, &states, tp, tm, &mut x);
    }
    let o = l.domain(Domain::OA);
    let q_end = VectorQ::from_column_slice(&x[o.points[o.last()]..o.points[o.last()] + 9]);
    let kin = Kinematics::new(&problem.model, &q_end, &VectorQ::zeros());
    x[l.step_length] = kin
        .contact(&problem.model, gaitlab_sim::ContactPoint::SwToe)
        .p
        .x;
    set_impulses(problem, &mut x);
    Ok(x)
}
