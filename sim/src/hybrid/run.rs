//! The run loop: steps of FA → UA → OA, each domain integrated by DOP853 with step-size control
//! (Hairer, Nørsett & Wanner, §II.4) up to its guard, then the switch: reset map of Eq. (5) and
//! relabel where they apply (SPEC §3–5).

use crate::error::SimError;
use crate::files::gait::Gait;
use crate::hybrid::events::Start;
use crate::hybrid::integrator::{next_step_size, State};
use crate::hybrid::options::{Push, SimOptions};
use crate::hybrid::reference::{blend_for, ModifiedPosition};
use crate::hybrid::report::{
    SimResult, StepRecord, Termination, TraceRow, Violation, ViolationKind,
};
use crate::hybrid::sample::{join, split, SampleData};
use crate::model::kinematics::Kinematics;
use crate::model::reset::switch_state;
use crate::model::robot::RobotModel;
use crate::topology::{Domain, Leg, PerDomain, VectorQ};

/// A controller failure at a sample ends the run only once the step to it is this short (s):
/// longer steps that end in one are halved first.
pub const SAMPLE_FAILURE_SPAN: f64 = 1e-9;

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

/// The simulator's state between samples: the immutable model, gait and options beside the
/// growing records.
pub(super) struct Run<'a> {
    pub(super) model: &'a RobotModel,
    pub(super) gait: &'a Gait,
    pub(super) opts: &'a SimOptions,
    steps: Vec<StepRecord>,
    pub(super) trace: Vec<TraceRow>,
    pushes: Vec<Push>,
    /// The ground height (m) each foot last stood on, [stance, swing] in this step's labels.
    levels: [f64; 2],
    /// Per domain, the first step the error control would take from the domain's start, from
    /// the first accepted step of its last visit ([`opening_step`]).
    opening: PerDomain<Option<f64>>,
}

/// Where a domain ended.
enum DomainEnd {
    Guard { t: f64, x: State },
    Stop(Termination),
}

/// The integration of one domain between accepted steps: the last accepted sample (t, x) with
/// its guard g, phase s and f(t, x), the next step size and the blend in force.
struct Cursor {
    step: usize,
    domain: Domain,
    t_limit: f64,
    t: f64,
    x: State,
    g: f64,
    s: f64,
    first: State,
    h: f64,
    rejected: bool,
    trials: usize,
    modified: Option<ModifiedPosition>,
    /// No step of this domain accepted yet.
    opening: bool,
}

/// The step that meets the tolerance from a domain's start, estimated from its first accepted
/// step (h, error norm `err`) with DOP853's rule but without its growth cap of 6: a walk enters
/// each domain at nearly the same state every step, so the next visit can open with it instead
/// of growing from nominal/50 again (measured on P1's 40 steps: see docs/simulator.md).
fn opening_step(h: f64, err: f64) -> f64 {
    if err > 0.0 {
        (h * 0.9 * err.powf(-1.0 / 8.0)).max(h)
    } else {
        f64::INFINITY
    }
}

/// What one trial step from the cursor gave. Returned by value once per trial: boxing the
/// accepted states would allocate per step.
#[allow(clippy::large_enum_variant)]
enum Trial {
    /// Rejected by the error estimate or halved after a controller failure: try again.
    Retry,
    /// Accepted: step h, the new state, its error norm, f there and its sample data.
    Accepted(f64, State, f64, State, SampleData),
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
        opening: PerDomain {
            fa: None,
            ua: None,
            oa: None,
        },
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
        steps_requested: opts.steps,
        final_position_error: fe,
        final_modified_position_error: fme,
    }
}

impl Run<'_> {
    fn walk(&mut self, init: &InitialCondition) -> Termination {
        let (mut t, mut x) = (init.t, join(&init.q, &init.dq));
        for step in 0..self.opts.steps {
            self.steps.push(StepRecord::open(step, t));
            let first = if step == 0 { init.domain as usize } else { 0 };
            for domain in Domain::ALL.into_iter().skip(first) {
                let (q, dq) = split(&x);
                let first_blend = step == 0 && domain == init.domain && self.opts.blend_start;
                let blends = (self.opts.modified_xd, first_blend);
                let modified = blend_for(self.gait, blends, domain, t, (&q, &dq));
                let nominal = *self.gait.durations.get(domain);
                self.record().desired_switch_times.push(t + nominal);
                self.record().peak_error.push(0.0);
                match self.run_domain(step, domain, (t, x), nominal, modified) {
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
    pub(super) fn floor(&self, leg: Leg) -> f64 {
        match leg {
            Leg::Stance => self.levels[0],
            Leg::Swing => self.levels[1].min(self.opts.ground_offset),
        }
    }

    pub(super) fn record(&mut self) -> &mut StepRecord {
        self.steps.last_mut().expect("a step is open")
    }

    fn failure(step: usize, domain: Domain, t: f64, e: SimError) -> Termination {
        Termination::ModelFailure {
            step,
            domain,
            t,
            message: e.to_string(),
        }
    }

    /// Integrates `domain` from (t₀, x₀) until its guard (or a stop: fall, failure, time bound
    /// of `time_bound_factor` × `nominal`, step limit).
    fn run_domain(
        &mut self,
        step: usize,
        domain: Domain,
        (t0, x0): (f64, State),
        nominal: f64,
        modified: Option<ModifiedPosition>,
    ) -> DomainEnd {
        let data = match self.evaluate(domain, t0, &x0, modified) {
            Ok(c) => c,
            Err(e) => return DomainEnd::Stop(Self::failure(step, domain, t0, e)),
        };
        self.observe(step, domain, t0, &x0, &data);
        let mut c = Cursor {
            step,
            domain,
            t_limit: t0 + self.opts.time_bound_factor * nominal,
            t: t0,
            x: x0,
            g: self.guard(domain, &data),
            s: data.ctrl.outputs.s,
            first: join(&x0.fixed_rows::<9>(9).into_owned(), &data.ctrl.dynamics.ddq),
            h: self
                .opening
                .get(domain)
                .unwrap_or(nominal / 50.0)
                .min(self.opts.max_step),
            rejected: false,
            trials: 0,
            modified,
            opening: true,
        };
        loop {
            if let Err(end) = self.advance(&mut c) {
                return end;
            }
        }
    }

    /// One trial step from the cursor and, when accepted, its bookkeeping; `Err` ends the domain
    /// (once per domain, so its size does not matter).
    #[allow(clippy::result_large_err)]
    fn advance(&mut self, c: &mut Cursor) -> Result<(), DomainEnd> {
        let (step, domain) = (c.step, c.domain);
        let stop = |t, e| DomainEnd::Stop(Self::failure(step, domain, t, e));
        c.trials += 1;
        if c.trials > self.opts.max_domain_steps {
            let limit = self.opts.max_domain_steps;
            return Err(stop(c.t, SimError::StepLimit { t: c.t, limit }));
        }
        if c.t >= c.t_limit {
            let t = c.t;
            return Err(DomainEnd::Stop(Termination::GuardNotReached {
                step,
                domain,
                t,
            }));
        }
        let push = self
            .pushes
            .first()
            .copied()
            .filter(|p| p.time >= c.t && p.time <= c.t + c.h);
        // A step ends where x̄_d's blend does: its acceleration jumps there, and a step across it
        // is rejected until it ends close by (measured: 3–4 rejections per OA).
        let blend_end = c
            .modified
            .map(|m| m.t0 + m.half)
            .filter(|&te| te > c.t + 1e-12 && te < c.t + c.h);
        let h_try = push
            .map_or(c.h, |p| p.time - c.t)
            .min(blend_end.map_or(c.h, |te| te - c.t))
            .min(c.t_limit - c.t)
            .max(1e-12);
        let (h, xn, err, k_last, data) = match self.trial(c, h_try).map_err(|(t, e)| stop(t, e))? {
            Trial::Retry => return Ok(()),
            Trial::Accepted(h, xn, err, k_last, data) => (h, xn, err, k_last, data),
        };
        let gn = self.guard(domain, &data);
        let start = Start {
            t: c.t,
            x: &c.x,
            first: &c.first,
            modified: c.modified,
        };
        match self.switch_in_step(domain, &start, c.g, gn, (h, xn, &data)) {
            Ok(Some((te, xe))) => return Err(DomainEnd::Guard { t: te, x: xe }),
            Ok(None) => {}
            Err(e) => return Err(stop(c.t, e)),
        }
        (c.t, c.x, c.g, c.s, c.first) = (c.t + h, xn, gn, data.ctrl.outputs.s, k_last);
        if blend_end.is_some_and(|te| (te - c.t).abs() < 1e-12) {
            // The blend is over: from here on x̄_d is x_d, and f(t, x) is the one after the jump
            // of its acceleration.
            c.modified = None;
            c.first = self
                .vector_field(domain, c.t, &c.x, None)
                .map_err(|e| stop(c.t, e))?;
        }
        if c.opening {
            c.opening = false;
            *self.opening.get_mut(domain) = Some(opening_step(h, err));
        }
        // No growth right after a rejection (Hairer, Nørsett & Wanner, §II.4).
        let grown = next_step_size(h, err);
        c.h = if c.rejected { grown.min(h) } else { grown }.min(self.opts.max_step);
        c.rejected = false;
        if let Some(term) = self.observe(step, domain, c.t, &c.x, &data) {
            return Err(DomainEnd::Stop(term));
        }
        match push.filter(|p| (p.time - c.t).abs() < 1e-12) {
            Some(p) => self.push_at(c, &p).map_err(|e| stop(c.t, e)),
            None => Ok(()),
        }
    }

    /// The DOP853 trial of step `h_try` from the cursor, with its error control: a rejected
    /// step shrinks the cursor's step size; a sample where the controller fails halves it, down
    /// to [`SAMPLE_FAILURE_SPAN`].
    /// `Err` carries the time of the failure.
    fn trial(&self, c: &mut Cursor, h_try: f64) -> Result<Trial, (f64, SimError)> {
        let (t, domain) = (c.t, c.domain);
        let (xn, err) = self
            .trial_step(domain, (t, &c.x, &c.first), h_try, c.modified)
            .map_err(|e| (t, e))?;
        if err.is_nan() || err > 1.0 {
            c.rejected = true;
            c.h = next_step_size(h_try, if err.is_finite() { err } else { 1e10 });
            if c.h < 1e-12 {
                return Err((t, SimError::StepSizeUnderflow { t, h: c.h }));
            }
            return Ok(Trial::Retry);
        }
        match self.sample(domain, t + h_try, &xn, c.modified) {
            Ok((k_last, data)) => Ok(Trial::Accepted(h_try, xn, err, k_last, data)),
            // A step may overshoot its guard into states where the controller has no answer
            // (e.g. OA's torque QP past the touch-down): halve it, down to where the failure is
            // pinned to within SAMPLE_FAILURE_SPAN of the last good sample.
            Err(_) if h_try > SAMPLE_FAILURE_SPAN => {
                c.rejected = true;
                c.h = 0.5 * h_try;
                Ok(Trial::Retry)
            }
            Err(e) => Err((t + h_try, e)),
        }
    }

    /// Applies the push `p` at the cursor's sample and restarts the integration there.
    fn push_at(&mut self, c: &mut Cursor, p: &Push) -> Result<(), SimError> {
        self.pushes.remove(0);
        c.x = self.apply_push(c.domain, &c.x, p)?;
        let data = self.evaluate(c.domain, c.t, &c.x, c.modified)?;
        self.observe(c.step, c.domain, c.t, &c.x, &data);
        c.g = self.guard(c.domain, &data);
        c.first = join(
            &c.x.fixed_rows::<9>(9).into_owned(),
            &data.ctrl.dynamics.ddq,
        );
        Ok(())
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
        let data = self.evaluate(domain, t, &x, modified).map_err(fail)?;
        self.observe(step, domain, t, &x, &data);
        let (q, dq) = split(&x);
        let (q_plus, dq_plus, outcome) = switch_state(self.model, domain, &q, &dq).map_err(fail)?;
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
                detail: out
                    .violations
                    .iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join("; "),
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
}
