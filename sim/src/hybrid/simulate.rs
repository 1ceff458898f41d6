//! The hybrid closed-loop simulator: FA → UA → OA → FA … under the controller of Eqs. (13)–(14),
//! with guards located to ≤ 1e-9 s, the reset maps of Eq. (5), the relabel, and a check of every
//! physical condition at every accepted integration step (SPEC §3–5).

use serde::Serialize;

use crate::control::controller::{
    closed_loop_acceleration, control_and_acceleration, control_with, ControlOutput, Gains,
    TorqueSolver,
};
use crate::control::outputs::DesiredPosition;
use crate::error::SimError;
use crate::files::gait::Gait;
use crate::hybrid::integrator::{dop853_step, next_step_size, State};
use crate::model::domain::cone_margin;
use crate::model::kinematics::Kinematics;
use crate::model::reset::switch_state;
use crate::model::robot::RobotModel;
use crate::topology::Domain;
use crate::topology::PerDomain;
use crate::topology::{ContactPoint, Leg, VectorQ};

/// Largest difference between the integrated closed-loop q̈ (from [`closed_loop_acceleration`])
/// and the controller's at a sample, relative to 1 + |q̈|∞. The two solve the same equations two
/// ways; they agree to about κ ε, so a larger gap means a nearly singular closed loop.
pub const CLOSED_LOOP_AGREEMENT: f64 = 1e-6;

/// A controller failure at a sample ends the run only once the step to it is this short (s):
/// longer steps that end in one are halved first.
pub const SAMPLE_FAILURE_SPAN: f64 = 1e-9;

/// Simulation settings; `Default` is what `gaitlab simulate` uses.
#[derive(Clone, Debug)]
pub struct SimOptions {
    /// Steps to walk.
    pub steps: usize,
    /// PD gains per domain (default K_p = 225, K_d = 15 everywhere).
    pub gains: PerDomain<Gains>,
    /// Use the modified desired position x̄_d in OA (SPEC §4).
    pub modified_xd: bool,
    /// How OA's over-actuated torques are chosen.
    pub torque_solver: TorqueSolver,
    /// Integrator tolerances (absolute, relative) and largest step (s).
    pub atol: f64,
    pub rtol: f64,
    pub max_step: f64,
    /// A domain that lasts longer than this many times its nominal duration is a failure.
    pub time_bound_factor: f64,
    /// Fall: hip below this height (m) or torso pitch beyond this angle (rad).
    pub fall_height: f64,
    pub torso_limit: f64,
    /// The normalized phase may leave [0, 1] by this much before it is a violation.
    pub phase_margin: f64,
    /// Tolerance of the contact checks: forces (N) and heights (m).
    pub force_tolerance: f64,
    pub height_tolerance: f64,
    /// Impulses at the hip.
    pub pushes: Vec<Push>,
    /// Height (m) of the ground wherever a foot lands, from the first landing on: a step up
    /// (> 0) or down (< 0) the gait was not planned for. The first stance foot stands on z = 0.
    /// (The planar feet overlap along x, 0.25 m long against 0.2 m steps, so the step is
    /// modelled per foot rather than as an edge at some x.)
    pub ground_offset: f64,
    /// Integration steps (accepted and rejected) allowed per domain before the run stops as a
    /// model failure; a nominal domain takes tens to a few hundred.
    pub max_domain_steps: usize,
    /// Keep every sample in [`SimResult::trace`]; when false only the last one (batches, which
    /// need the per-step records alone, save the 3.8 MB of a 40-step walk of P1).
    pub keep_trace: bool,
    /// Blend x_d from the initial state as x̄_d does in OA, over the whole first domain: a start
    /// off x_d is then brought onto it smoothly instead of by ÿ = −K_p e₀, which at e₀ = 5 cm
    /// asks 11 m/s² of the hip, beyond what friction can give (an extension of SPEC §4).
    pub blend_start: bool,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            steps: 40,
            gains: PerDomain {
                fa: Gains::default(),
                ua: Gains::default(),
                oa: Gains::default(),
            },
            modified_xd: true,
            torque_solver: TorqueSolver::MinimumNorm,
            atol: 1e-9,
            rtol: 1e-9,
            max_step: 0.02,
            time_bound_factor: 3.0,
            fall_height: 0.45,
            torso_limit: 1.2,
            phase_margin: 0.25,
            force_tolerance: 1e-6,
            height_tolerance: 1e-6,
            pushes: Vec::new(),
            ground_offset: 0.0,
            max_domain_steps: 20_000,
            keep_trace: true,
            blend_start: false,
        }
    }
}

/// An impulse (N·s) applied at the hip at time `time`, with the domain's contacts held.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Push {
    pub time: f64,
    pub impulse: [f64; 2],
}

/// What went wrong, where and when.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Violation {
    pub kind: ViolationKind,
    pub step: usize,
    pub domain: Domain,
    pub t: f64,
    /// The offending value (N, m, N·m or 1) and what it was compared with.
    pub value: f64,
    pub limit: f64,
    pub detail: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum ViolationKind {
    NegativeNormalForce,
    FrictionCone,
    FootBelowGround,
    TorqueLimit,
    JointLimit,
    PhaseOutOfRange,
    InadmissibleImpact,
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Termination {
    Completed,
    Fell {
        step: usize,
        t: f64,
        reason: String,
    },
    GuardNotReached {
        step: usize,
        domain: Domain,
        t: f64,
    },
    ModelFailure {
        step: usize,
        domain: Domain,
        t: f64,
        message: String,
    },
}

/// One trace sample (SPEC §8's CSV row).
#[derive(Clone, Debug)]
pub struct TraceRow {
    pub t: f64,
    pub step: usize,
    pub domain: Domain,
    pub q: VectorQ,
    pub dq: VectorQ,
    pub ddq: VectorQ,
    pub u: [f64; 6],
    /// st heel x, z; st toe x, z; sw heel x, z; sw toe x, z (0 where not held).
    pub lambda: [f64; 8],
    pub y: Vec<f64>,
    pub dy: Vec<f64>,
}

/// What happened in one step.
#[derive(Clone, Debug, Serialize)]
pub struct StepRecord {
    pub step: usize,
    pub t_start: f64,
    /// Actual ends of FA, UA, OA (s).
    pub switch_times: Vec<f64>,
    /// Desired ends: the domain's actual start plus its nominal duration (s).
    pub desired_switch_times: Vec<f64>,
    /// Peak ∞-norm of the tracking error y in each domain walked (FA, UA, OA).
    pub peak_error: Vec<f64>,
    /// Peak |x_b − x_d| and |x_b − x̄_d| over the step (m).
    pub peak_position_error: f64,
    pub peak_modified_position_error: f64,
    pub violations: Vec<Violation>,
}

/// The whole run.
#[derive(Clone, Debug)]
pub struct SimResult {
    pub steps: Vec<StepRecord>,
    pub trace: Vec<TraceRow>,
    pub termination: Termination,
    /// Final |x_b − x_d| and |x_b − x̄_d| (m).
    pub final_position_error: f64,
    pub final_modified_position_error: f64,
}

impl SimResult {
    pub fn steps_completed(&self) -> usize {
        match self.termination {
            Termination::Completed => self.steps.len(),
            _ => self.steps.len().saturating_sub(1),
        }
    }
    pub fn violations(&self) -> impl Iterator<Item = &Violation> {
        self.steps.iter().flat_map(|s| s.violations.iter())
    }
}

impl std::fmt::Display for Violation {
    /// One line: where, when, what, the value and its limit.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "step {} {} t = {:.4} s: {:?} {} = {:.4e} (limit {:.4e})",
            self.step, self.domain, self.t, self.kind, self.detail, self.value, self.limit
        )
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Termination::Completed => write!(f, "completed"),
            Termination::Fell { step, t, reason } => {
                write!(f, "fell in step {step} at t = {t:.4} s: {reason}")
            }
            Termination::GuardNotReached { step, domain, t } => {
                write!(
                    f,
                    "guard of {domain} not reached in step {step} by t = {t:.4} s"
                )
            }
            Termination::ModelFailure {
                step,
                domain,
                t,
                message,
            } => write!(
                f,
                "model failure in step {step}, {domain} at t = {t:.4} s: {message}"
            ),
        }
    }
}

/// How far past σ = 1 a time still counts as the blend's end. The step that ends at the blend's
/// end lands on it only up to rounding, and its last stage, evaluated past it on x_d's side of
/// the acceleration jump, made its error estimate 10–90 times the tolerance: 5–6 rejections and
/// as many shrinking steps per OA (measured on P1). Then σ ≤ 1 + 1e-9 is still the blend (its
/// left limit there), and the simulator drops the blend once the step has ended.
const BLEND_END_ROUNDING: f64 = 1e-9;

/// A modified desired position (SPEC §4): x̄_d(t) = x_d(t) + (e₀ + ė₀ (t − t₀)) b(σ),
/// σ = (t − t₀)/half, with the cubic blend b(σ) = 1 − 3σ² + 2σ³ on [0, 1] and 0 afterwards
/// (`half` = T_O/2 in OA).
#[derive(Clone, Copy, Debug)]
pub struct ModifiedPosition {
    pub t0: f64,
    pub e0: f64,
    pub de0: f64,
    pub half: f64,
}

impl ModifiedPosition {
    /// The blend that starts at (t, q, q̇): x̄_d meets the actual position and velocity there.
    pub fn anchored(gait: &Gait, t: f64, q: &VectorQ, dq: &VectorQ, half: f64) -> Self {
        let base = gait.desired_position(t);
        ModifiedPosition {
            t0: t,
            e0: q[0] - base.x,
            de0: dq[0] - base.dx,
            half,
        }
    }

    pub fn apply(&self, base: DesiredPosition, t: f64) -> DesiredPosition {
        let tau = t - self.t0;
        let sigma = tau / self.half;
        if sigma > 1.0 + BLEND_END_ROUNDING {
            return base;
        }
        let (b, db, ddb) = (
            1.0 - 3.0 * sigma * sigma + 2.0 * sigma.powi(3),
            (-6.0 * sigma + 6.0 * sigma * sigma) / self.half,
            (-6.0 + 12.0 * sigma) / (self.half * self.half),
        );
        let e = self.e0 + self.de0 * tau;
        DesiredPosition {
            x: base.x + e * b,
            dx: base.dx + self.de0 * b + e * db,
            ddx: base.ddx + 2.0 * self.de0 * db + e * ddb,
        }
    }
}

/// The closed-loop system of [`closed_loop_acceleration`] met a zero pivot where the controller
/// itself did not fail.
fn singular_closed_loop(domain: Domain, condition_bound: f64) -> SimError {
    SimError::Singular {
        what: "closed-loop system [H; J_h]",
        domain,
        detail: format!(
            "a zero pivot, while the decoupling matrix passed (condition ≤ {condition_bound:.3e})"
        ),
    }
}

/// Where an integration step starts: (t, x), f(t, x) and the blend in force.
#[derive(Clone, Copy)]
struct Start<'a> {
    t: f64,
    x: &'a State,
    first: &'a State,
    modified: Option<ModifiedPosition>,
}

/// Initial condition of a run.
#[derive(Clone, Copy, Debug)]
pub struct InitialCondition {
    pub t: f64,
    pub q: VectorQ,
    pub dq: VectorQ,
    /// The domain the first step starts in (FA for a whole step).
    pub domain: Domain,
}

impl InitialCondition {
    /// The gait's nominal initial state with the whole robot shifted forward by `dx` (m): a
    /// global-position error of dx.
    pub fn from_gait(gait: &Gait, dx: f64) -> Self {
        let (mut q, dq) = gait.initial();
        q[0] += dx;
        InitialCondition {
            t: 0.0,
            q,
            dq,
            domain: Domain::FA,
        }
    }
}

/// Swing-toe height (m) within which (±) reaching the end of OA's phase counts as touch-down.
pub const TOUCHDOWN_HEIGHT: f64 = 1e-4;

struct Run<'a> {
    model: &'a RobotModel,
    gait: &'a Gait,
    opts: &'a SimOptions,
    steps: Vec<StepRecord>,
    trace: Vec<TraceRow>,
    pushes: Vec<Push>,
    /// The ground height (m) each foot last stood on, [stance, swing] in this step's labels.
    levels: [f64; 2],
}

/// Where a domain ended.
enum DomainEnd {
    Guard { t: f64, x: State },
    Stop(Termination),
}

fn split(x: &State) -> (VectorQ, VectorQ) {
    (
        x.fixed_rows::<9>(0).into_owned(),
        x.fixed_rows::<9>(9).into_owned(),
    )
}

fn join(q: &VectorQ, dq: &VectorQ) -> State {
    let mut x = State::zeros();
    x.fixed_rows_mut::<9>(0).copy_from(q);
    x.fixed_rows_mut::<9>(9).copy_from(dq);
    x
}

/// Walks `opts.steps` steps of `gait` from `init`.
pub fn simulate(gait: &Gait, init: &InitialCondition, opts: &SimOptions) -> SimResult {
    let mut pushes = opts.pushes.clone();
    pushes.sort_by(|a, b| a.time.total_cmp(&b.time));
    let mut run = Run {
        model: &gait.robot,
        gait,
        opts,
        steps: Vec::new(),
        trace: Vec::new(),
        pushes,
        levels: [0.0; 2],
    };
    let termination = run.walk(init);
    let last = run.trace.last();
    let (fe, fme) = last.map_or((0.0, 0.0), |r| {
        let e = (r.q[0] - gait.desired_position(r.t).x).abs();
        (
            e,
            if r.domain.eq(&Domain::UA) {
                e
            } else {
                r.y.first().map_or(e, |y| y.abs())
            },
        )
    });
    SimResult {
        steps: run.steps,
        trace: run.trace,
        termination,
        final_position_error: fe,
        final_modified_position_error: fme,
    }
}

impl Run<'_> {
    fn walk(&mut self, init: &InitialCondition) -> Termination {
        let (mut t, mut x) = (init.t, join(&init.q, &init.dq));
        for step in 0..self.opts.steps {
            self.steps.push(StepRecord {
                step,
                t_start: t,
                switch_times: Vec::new(),
                desired_switch_times: Vec::new(),
                peak_error: Vec::new(),
                peak_position_error: 0.0,
                peak_modified_position_error: 0.0,
                violations: Vec::new(),
            });
            let first = if step == 0 { init.domain as usize } else { 0 };
            for domain in Domain::ALL.into_iter().skip(first) {
                let blend = (domain == Domain::OA && self.opts.modified_xd)
                    || (step == 0 && domain == init.domain && self.opts.blend_start);
                let modified = blend.then(|| {
                    let (q, dq) = split(&x);
                    // OA: SPEC §4's half phase. The start: the whole first domain; over its
                    // first half the jump of x̄_d's acceleration at σ = 1, e₀·6/(T_F/2)²,
                    // pulled the stance toe (−47 N, measured at 5 cm).
                    let half = if domain == Domain::OA {
                        self.gait.durations.oa / 2.0
                    } else {
                        *self.gait.durations.get(domain)
                    };
                    ModifiedPosition::anchored(self.gait, t, &q, &dq, half)
                });
                let nominal = *self.gait.durations.get(domain);
                self.record().desired_switch_times.push(t + nominal);
                self.record().peak_error.push(0.0);
                match self.run_domain(step, domain, t, x, nominal, modified) {
                    DomainEnd::Stop(term) => return term,
                    DomainEnd::Guard { t: te, x: xe } => {
                        self.record().switch_times.push(te);
                        t = te;
                        x = match self.switch(step, domain, t, xe, modified) {
                            Ok(x) => x,
                            Err(term) => return term,
                        };
                    }
                }
            }
        }
        Termination::Completed
    }

    /// The lowest ground (m) a point of `leg`'s foot may reach: its stance level for the stance
    /// foot; for the swing foot, the lower of where it lifted off and where it will land.
    fn floor(&self, leg: Leg) -> f64 {
        match leg {
            Leg::Stance => self.levels[0],
            Leg::Swing => self.levels[1].min(self.opts.ground_offset),
        }
    }

    fn record(&mut self) -> &mut StepRecord {
        self.steps.last_mut().expect("a step is open")
    }

    fn desired(&self, t: f64, modified: Option<ModifiedPosition>) -> DesiredPosition {
        let base = self.gait.desired_position(t);
        modified.map_or(base, |m| m.apply(base, t))
    }

    fn evaluate(
        &self,
        domain: Domain,
        t: f64,
        x: &State,
        modified: Option<ModifiedPosition>,
    ) -> Result<ControlOutput, SimError> {
        let (q, dq) = split(x);
        let desired = &self.gait.outputs.get(domain).outputs;
        control_with(
            self.model,
            domain,
            desired,
            *self.opts.gains.get(domain),
            self.opts.torque_solver,
            &q,
            &dq,
            &self.desired(t, modified),
        )
    }

    /// The guard of `domain` (SPEC §3): positive inside the domain, crossing zero downward at
    /// the switch.
    ///
    /// OA → FA is a soft touch-down: the phase reaching s = 1 while the swing toe is within
    /// ±[`TOUCHDOWN_HEIGHT`] of the ground, else the toe reaching −[`TOUCHDOWN_HEIGHT`] (it
    /// strikes early, moving) or, when it is still higher at s = 1, the toe's height reaching that
    /// band. Impact invariance (Eq. 12) makes a planned toe strike impulse-free (ẋ_b = v before
    /// and after, and the swing heel is already held), so on the nominal orbit the toe reaches the
    /// ground at rest, tangentially. A height guard there would be crossed at a time that moves
    /// with the square root of a perturbation (measured: a Poincaré "eigenvalue" of 468), while the
    /// phase guard is transversal (θ̇ = ẋ_b > 0) and the step-to-step map smooth.
    ///
    /// Written as min(max(1 − s, z/b − 1), z/b + 1) with z the toe height and b the band: the
    /// same sign as the three cases in every region, but continuous across the band's edges, and
    /// 1 − s itself near a touch-down in the band, so the root finder neither crawls along a
    /// branch that ends in a jump (12 trials per touch-down with the piecewise form, measured)
    /// nor meets a clipped, flat guard.
    fn guard(&self, domain: Domain, x: &State, ctrl: &ControlOutput) -> f64 {
        match domain {
            Domain::FA => ctrl.dynamics.lambda.as_slice()[1],
            Domain::UA => self.height_above_landing(ContactPoint::SwHeel, x),
            Domain::OA => {
                let h = self.height_above_landing(ContactPoint::SwToe, x) / TOUCHDOWN_HEIGHT;
                (1.0 - ctrl.outputs.s).max(h - 1.0).min(h + 1.0)
            }
        }
    }

    /// Height (m) of a swing-foot point above the ground where it lands.
    fn height_above_landing(&self, point: ContactPoint, x: &State) -> f64 {
        let (q, dq) = split(x);
        let p = Kinematics::new(self.model, &q, &dq)
            .contact(self.model, point)
            .p;
        p.y - self.opts.ground_offset
    }

    fn failure(step: usize, domain: Domain, t: f64, e: SimError) -> Termination {
        Termination::ModelFailure {
            step,
            domain,
            t,
            message: e.to_string(),
        }
    }

    fn run_domain(
        &mut self,
        step: usize,
        domain: Domain,
        t0: f64,
        x0: State,
        nominal: f64,
        mut modified: Option<ModifiedPosition>,
    ) -> DomainEnd {
        let opts = self.opts;
        let t_limit = t0 + opts.time_bound_factor * nominal;
        let (mut t, mut x) = (t0, x0);
        let ctrl = match self.evaluate(domain, t, &x, modified) {
            Ok(c) => c,
            Err(e) => return DomainEnd::Stop(Self::failure(step, domain, t, e)),
        };
        self.observe(step, domain, t, &x, &ctrl);
        let mut g = self.guard(domain, &x, &ctrl);
        let mut s = ctrl.outputs.s;
        // f(t, x), the first stage of the next step.
        let mut first = join(&x.fixed_rows::<9>(9).into_owned(), &ctrl.dynamics.ddq);
        let mut h = (nominal / 50.0).min(opts.max_step);
        let mut trials = 0usize;
        let mut rejected = false;
        loop {
            trials += 1;
            if trials > opts.max_domain_steps {
                let e = SimError::StepLimit {
                    t,
                    limit: opts.max_domain_steps,
                };
                return DomainEnd::Stop(Self::failure(step, domain, t, e));
            }
            if t >= t_limit {
                return DomainEnd::Stop(Termination::GuardNotReached { step, domain, t });
            }
            let push = self
                .pushes
                .first()
                .copied()
                .filter(|p| p.time >= t && p.time <= t + h);
            // A step ends where x̄_d's blend does: its acceleration jumps there, and a step
            // across it is rejected until it ends close by (measured: 3–4 rejections per OA).
            let blend_end = modified
                .map(|m| m.t0 + m.half)
                .filter(|&te| te > t + 1e-12 && te < t + h);
            let h_try = push
                .map_or(h, |p| p.time - t)
                .min(blend_end.map_or(h, |te| te - t))
                .min(t_limit - t)
                .max(1e-12);
            let (xn, err) = match self.trial_step(domain, t, &x, h_try, &first, modified) {
                Ok(r) => r,
                Err(e) => return DomainEnd::Stop(Self::failure(step, domain, t, e)),
            };
            if err.is_nan() || err > 1.0 {
                rejected = true;
                h = next_step_size(h_try, if err.is_finite() { err } else { 1e10 });
                if h < 1e-12 {
                    let e = SimError::StepSizeUnderflow { t, h };
                    return DomainEnd::Stop(Self::failure(step, domain, t, e));
                }
                continue;
            }
            let (k_last, ctrl) = match self.sample(domain, t + h_try, &xn, modified) {
                Ok(r) => r,
                // A step may overshoot its guard into states where the controller has no
                // answer (e.g. OA's torque QP past the touch-down): halve it, down to where the
                // failure is pinned to within SAMPLE_FAILURE_SPAN of the last good sample.
                Err(_) if h_try > SAMPLE_FAILURE_SPAN => {
                    rejected = true;
                    h = 0.5 * h_try;
                    continue;
                }
                Err(e) => return DomainEnd::Stop(Self::failure(step, domain, t + h_try, e)),
            };
            let gn = self.guard(domain, &xn, &ctrl);
            let start = Start {
                t,
                x: &x,
                first: &first,
                modified,
            };
            let end = (h_try, xn, &ctrl);
            match self.switch_in_step(domain, &start, (g, s), gn, end) {
                Ok(Some((te, xe))) => return DomainEnd::Guard { t: te, x: xe },
                Ok(None) => {}
                Err(e) => return DomainEnd::Stop(Self::failure(step, domain, t, e)),
            }
            t += h_try;
            x = xn;
            g = gn;
            s = ctrl.outputs.s;
            first = k_last;
            if blend_end.is_some_and(|te| (te - t).abs() < 1e-12) {
                // The blend is over: from here on x̄_d is x_d, and f(t, x) is the one after the
                // jump of its acceleration.
                modified = None;
                first = match self.vector_field(domain, t, &x, None) {
                    Ok(f) => f,
                    Err(e) => return DomainEnd::Stop(Self::failure(step, domain, t, e)),
                };
            }
            // No growth right after a rejection (Hairer, Nørsett & Wanner, §II.4).
            let grown = next_step_size(h_try, err);
            h = if rejected { grown.min(h_try) } else { grown }.min(opts.max_step);
            rejected = false;
            if let Some(term) = self.observe(step, domain, t, &x, &ctrl) {
                return DomainEnd::Stop(term);
            }
            if let Some(p) = push.filter(|p| (p.time - t).abs() < 1e-12) {
                self.pushes.remove(0);
                match self.apply_push(domain, &x, &p) {
                    Ok(xp) => x = xp,
                    Err(e) => return DomainEnd::Stop(Self::failure(step, domain, t, e)),
                }
                match self.evaluate(domain, t, &x, modified) {
                    Ok(c) => {
                        self.observe(step, domain, t, &x, &c);
                        g = self.guard(domain, &x, &c);
                        first = join(&x.fixed_rows::<9>(9).into_owned(), &c.dynamics.ddq);
                    }
                    Err(e) => return DomainEnd::Stop(Self::failure(step, domain, t, e)),
                }
            }
        }
    }

    /// f(t, x) = [q̇; q̈] of the closed loop from [`closed_loop_acceleration`], which skips the
    /// torques. Where its system is singular, the full controller says why (a singular
    /// decoupling matrix with its condition number, or a singular M).
    fn vector_field(
        &self,
        domain: Domain,
        t: f64,
        x: &State,
        modified: Option<ModifiedPosition>,
    ) -> Result<State, SimError> {
        let (q, dq) = split(x);
        let desired = &self.gait.outputs.get(domain).outputs;
        let gains = *self.opts.gains.get(domain);
        let xd = self.desired(t, modified);
        match closed_loop_acceleration(self.model, domain, desired, gains, &q, &dq, &xd) {
            Some(ddq) => Ok(join(&dq, &ddq)),
            None => Err(match self.evaluate(domain, t, x, modified) {
                Err(e) => e,
                Ok(c) => singular_closed_loop(domain, c.condition_bound),
            }),
        }
    }

    /// One DOP853 trial of the closed loop from (t, x) with step h and f(t, x) = `first`: the
    /// new state and the error norm.
    fn trial_step(
        &self,
        domain: Domain,
        t: f64,
        x: &State,
        h: f64,
        first: &State,
        modified: Option<ModifiedPosition>,
    ) -> Result<(State, f64), SimError> {
        let mut rhs = |ts: f64, xs: &State| self.vector_field(domain, ts, xs, modified);
        dop853_step(&mut rhs, t, x, h, self.opts.atol, self.opts.rtol, first)
    }

    /// A sample the integrator reached: f there (the next step's first stage) and the full
    /// controller (torques, forces, outputs for the checks, the guards and the trace), whose q̈
    /// must agree with f's.
    fn sample(
        &self,
        domain: Domain,
        t: f64,
        x: &State,
        modified: Option<ModifiedPosition>,
    ) -> Result<(State, ControlOutput), SimError> {
        let (q, dq) = split(x);
        let (ctrl, fast) = control_and_acceleration(
            self.model,
            domain,
            &self.gait.outputs.get(domain).outputs,
            *self.opts.gains.get(domain),
            self.opts.torque_solver,
            &q,
            &dq,
            &self.desired(t, modified),
        )?;
        let ddq = ctrl.dynamics.ddq;
        let fast = fast.ok_or_else(|| singular_closed_loop(domain, ctrl.condition_bound))?;
        let difference = (fast - ddq).amax();
        if difference.is_nan() || difference > CLOSED_LOOP_AGREEMENT * (1.0 + ddq.amax()) {
            return Err(SimError::ClosedLoopMismatch {
                domain,
                t,
                difference,
            });
        }
        Ok((join(&dq, &fast), ctrl))
    }

    /// Whether the accepted step from `start` to `end` = (h, x(h), controller there) ends the
    /// domain, and where. In OA, first the phase: when s passes 1 inside the step and the toe is
    /// in the band there, that is the touch-down (the guard equals 1 − s there, and 1 − s is
    /// nearly linear in time, so this root costs 3 trials where the guard's min/max took 6).
    /// This also catches a touch-down the samples miss, when the toe enters the band and leaves
    /// it again within one step. Otherwise the guard's sign change (g > 0, then gn ≤ 0),
    /// located. `(g, s)` are the guard and phase at the start.
    fn switch_in_step(
        &self,
        domain: Domain,
        start: &Start,
        (g, s): (f64, f64),
        gn: f64,
        (h, xn, ctrl): (f64, State, &ControlOutput),
    ) -> Result<Option<(f64, State)>, SimError> {
        let sn = ctrl.outputs.s;
        if domain == Domain::OA && s < 1.0 && sn >= 1.0 {
            let phase = |_: &State, c: &ControlOutput| 1.0 - c.outputs.s;
            let (te, xe) = self.locate(domain, start, (1.0 - s, h, 1.0 - sn, xn), phase)?;
            if self.height_above_landing(ContactPoint::SwToe, &xe).abs() <= TOUCHDOWN_HEIGHT {
                return Ok(Some((te, xe)));
            }
        }
        if g > 0.0 && gn <= 0.0 {
            let guard = |x: &State, c: &ControlOutput| self.guard(domain, x, c);
            return self.locate(domain, start, (g, h, gn, xn), guard).map(Some);
        }
        Ok(None)
    }

    /// Finds the root of `guard` inside an accepted step from `start` with the guard `g0` > 0
    /// there and `gh` ≤ 0 at its end (h, x(h)), by the Anderson–Björck method on re-integrated
    /// trial steps, to 1e-12 s.
    fn locate(
        &self,
        domain: Domain,
        start: &Start,
        (g0, h, gh, xh): (f64, f64, f64, State),
        guard: impl Fn(&State, &ControlOutput) -> f64,
    ) -> Result<(f64, State), SimError> {
        let Start {
            t,
            x,
            first,
            modified,
        } = *start;
        let at = |tau: f64| -> Result<(f64, State), SimError> {
            let (xs, _) = self.trial_step(domain, t, x, tau, first, modified)?;
            let (_, c) = self.sample(domain, t + tau, &xs, modified)?;
            Ok((guard(&xs, &c), xs))
        };
        let (mut a, mut fa, mut b, mut fb) = (0.0, g0, h, gh);
        let mut best = (b, xh);
        let mut side = 0;
        // The previous trial (time, guard), for the secant's estimate of the remaining error.
        let mut last = (b, fb);
        for _ in 0..200 {
            if b - a < 1e-12 {
                break;
            }
            let mut c = b - fb * (b - a) / (fb - fa);
            if !(c > a && c < b) {
                c = 0.5 * (a + b);
            }
            let (fc, xc) = at(c)?;
            // Anderson–Björck: when the same end moves twice, the other end's value is scaled
            // by 1 − f(c)/f(old end) (0.5 where that is not positive).
            let scale = |f_old: f64| {
                let m = 1.0 - fc / f_old;
                if m > 0.0 {
                    m
                } else {
                    0.5
                }
            };
            if fc <= 0.0 {
                if side == -1 {
                    fa *= scale(fb);
                }
                b = c;
                fb = fc;
                best = (c, xc);
                side = -1;
            } else {
                if side == 1 {
                    fb *= scale(fa);
                }
                a = c;
                fa = fc;
                side = 1;
            }
            // Done when the root is within 1e-12 s of c by the secant through the last two
            // trials (or g vanishes to rounding).
            let to_root = (fc * (c - last.0) / (fc - last.1)).abs();
            if fc.abs() < 1e-13 || to_root < 1e-12 {
                best = (c, xc);
                break;
            }
            last = (c, fc);
        }
        Ok((t + best.0, best.1))
    }

    /// Applies a switch at (t, x⁻): reset map and relabel where they apply. Records the pre- and
    /// post-switch trace rows.
    fn switch(
        &mut self,
        step: usize,
        domain: Domain,
        t: f64,
        x: State,
        modified: Option<ModifiedPosition>,
    ) -> Result<State, Termination> {
        let fail = |e| Self::failure(step, domain, t, e);
        let ctrl = self.evaluate(domain, t, &x, modified).map_err(fail)?;
        self.observe(step, domain, t, &x, &ctrl);
        let (q, dq) = split(&x);
        let (q_plus, dq_plus, outcome) =
            switch_state(self.model, domain, &q, &dq, self.opts.ground_offset).map_err(fail)?;
        if domain == Domain::OA {
            // The landed foot is the new stance foot; the released one swings from its level.
            self.levels = [self.opts.ground_offset, self.levels[0]];
        }
        if let Some(out) = outcome.filter(|o| !o.admissible()) {
            self.record().violations.push(Violation {
                kind: ViolationKind::InadmissibleImpact,
                step,
                domain,
                t,
                value: out.cone_margin.min(out.release_velocity.unwrap_or(0.0)),
                limit: 0.0,
                detail: format!("{domain} end: {:?}", out.violations),
            });
        }
        Ok(join(&q_plus, &dq_plus))
    }

    /// Hip impulse with the domain's contacts held:
    /// [M −Jᵀ; J 0][q̇⁺; δF] = [M q̇⁻ + J_hipᵀ P; 0].
    fn apply_push(&self, domain: Domain, x: &State, p: &Push) -> Result<State, SimError> {
        let (q, dq) = split(x);
        let kin = Kinematics::new(self.model, &q, &dq);
        let (m, _) = crate::model::dynamics::mass_matrix_and_bias(self.model, &kin);
        let chol = crate::model::dynamics::cholesky(&m, domain)?;
        let mut f = VectorQ::zeros();
        f[0] = p.impulse[0];
        f[1] = p.impulse[1];
        let free = dq + chol.solve(&f);
        let projected = crate::model::reset::project_onto_held(self.model, domain, &q, &free)
            .ok_or_else(|| crate::model::dynamics::dependent_rows(domain))?;
        Ok(join(&q, &projected))
    }

    /// Checks and records one accepted sample; returns a termination on a fall.
    fn observe(
        &mut self,
        step: usize,
        domain: Domain,
        t: f64,
        x: &State,
        ctrl: &ControlOutput,
    ) -> Option<Termination> {
        let (q, dq) = split(x);
        let n = ctrl.outputs.n;
        let yinf = ctrl.outputs.y.rows(0, n).amax();
        let base = self.gait.desired_position(t);
        let pos_err = (q[0] - base.x).abs();
        let mod_err = if domain == Domain::UA {
            pos_err
        } else {
            ctrl.outputs.y[0].abs()
        };
        {
            let rec = self.record();
            if let Some(peak) = rec.peak_error.last_mut() {
                *peak = peak.max(yinf);
            }
            rec.peak_position_error = rec.peak_position_error.max(pos_err);
            rec.peak_modified_position_error = rec.peak_modified_position_error.max(mod_err);
        }
        for v in self.check(step, domain, t, &q, &dq, ctrl) {
            let rec = self.record();
            match rec
                .violations
                .iter_mut()
                .find(|w| w.kind == v.kind && w.domain == v.domain)
            {
                Some(w) if (v.value - v.limit).abs() > (w.value - w.limit).abs() => *w = v,
                Some(_) => {}
                None => rec.violations.push(v),
            }
        }
        {
            let mut lambda = [0.0; 8];
            for (i, row) in domain.contacts().rows.iter().enumerate() {
                let p = row.point as usize;
                let a = matches!(row.axis, crate::topology::Axis::Z) as usize;
                lambda[2 * p + a] = ctrl.dynamics.lambda.as_slice()[i];
            }
            if !self.opts.keep_trace {
                self.trace.clear();
            }
            self.trace.push(TraceRow {
                t,
                step,
                domain,
                q,
                dq,
                ddq: ctrl.dynamics.ddq,
                u: ctrl.u.as_slice().try_into().expect("6 torques"),
                lambda,
                y: ctrl.outputs.y.as_slice()[..n].to_vec(),
                dy: ctrl.outputs.dy.as_slice()[..n].to_vec(),
            });
        }
        if q[1] < self.opts.fall_height {
            return Some(Termination::Fell {
                step,
                t,
                reason: format!("hip height {:.4} m below {} m", q[1], self.opts.fall_height),
            });
        }
        if q[2].abs() > self.opts.torso_limit {
            return Some(Termination::Fell {
                step,
                t,
                reason: format!(
                    "torso pitch {:.4} rad beyond ±{} rad",
                    q[2], self.opts.torso_limit
                ),
            });
        }
        None
    }

    fn check(
        &self,
        step: usize,
        domain: Domain,
        t: f64,
        q: &VectorQ,
        dq: &VectorQ,
        ctrl: &ControlOutput,
    ) -> Vec<Violation> {
        let m = self.model;
        let opts = self.opts;
        let mut out = Vec::new();
        let mut push = |kind, value: f64, limit: f64, detail: String| {
            out.push(Violation {
                kind,
                step,
                domain,
                t,
                value,
                limit,
                detail,
            })
        };
        let set = domain.contacts();
        let lambda = ctrl.dynamics.lambda.as_slice();
        for (i, row) in set.rows.iter().enumerate() {
            // FA's heel normal force reaching 0 is its guard, not a violation.
            let is_guard = domain == Domain::FA && i == 1;
            if matches!(row.axis, crate::topology::Axis::Z)
                && !is_guard
                && lambda[i] < -opts.force_tolerance
            {
                push(
                    ViolationKind::NegativeNormalForce,
                    lambda[i],
                    0.0,
                    format!("{} normal force", row.point.name()),
                );
            }
        }
        let margin = if domain == Domain::FA {
            // Whole-foot cone; the heel's own normal may vanish at the guard.
            let normal = lambda[1] + lambda[2];
            m.friction_coefficient * normal - lambda[0].abs()
        } else {
            cone_margin(set, lambda, m.friction_coefficient)
        };
        if margin < -opts.force_tolerance {
            push(
                ViolationKind::FrictionCone,
                margin,
                0.0,
                "friction cone margin μλ_z − |λ_x|".into(),
            );
        }
        let kin = Kinematics::new(m, q, dq);
        for c in ContactPoint::ALL {
            let held = set.rows.iter().any(|r| r.point == c);
            let p = kin.contact(m, c).p;
            let z = p.y - self.floor(c.leg());
            if !held && z < -opts.height_tolerance {
                push(
                    ViolationKind::FootBelowGround,
                    z,
                    0.0,
                    format!("{} height", c.name()),
                );
            }
        }
        for (i, (&u, lim)) in ctrl.u.iter().zip(m.torque_limits_u()).enumerate() {
            if u.abs() > lim {
                push(ViolationKind::TorqueLimit, u, lim, format!("u{i}"));
            }
        }
        for (i, [lo, hi]) in m.joint_limits_q().iter().enumerate() {
            let v = q[3 + i];
            if v < *lo || v > *hi {
                push(
                    ViolationKind::JointLimit,
                    v,
                    if v < *lo { *lo } else { *hi },
                    format!("q{}", 3 + i),
                );
            }
        }
        let s = ctrl.outputs.s;
        if s < -opts.phase_margin || s > 1.0 + opts.phase_margin {
            push(
                ViolationKind::PhaseOutOfRange,
                s,
                if s < 0.0 { 0.0 } else { 1.0 },
                "normalized phase s".into(),
            );
        }
        out
    }
}
