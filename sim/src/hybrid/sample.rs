//! The simulator's evaluation of one state: the model-data workspace of a sample (SPEC §5's
//! controller with its kinematics, computed once and read by the integrator's next stage, the
//! guards, the checks and the trace), and the closed-loop vector field of the integrator.

use crate::control::controller::{ControlOutput, Controller};
use crate::control::outputs::OutputState;
use crate::error::SimError;
use crate::hybrid::integrator::{dop853_step, State};
use crate::hybrid::reference::{desired_at, ModifiedPosition};
use crate::hybrid::run::Run;
use crate::model::kinematics::Kinematics;
use crate::topology::{ContactPoint, Domain, VectorQ};

/// Largest difference between the integrated closed-loop q̈ (from
/// [`crate::control::controller::closed_loop_acceleration`]) and the controller's at a sample,
/// relative to 1 + |q̈|∞. The two solve the same equations two ways; they agree to about κ ε,
/// so a larger gap means a nearly singular closed loop.
pub const CLOSED_LOOP_AGREEMENT: f64 = 1e-6;

/// Everything the simulator derives from one state (q, q̇) (dim NQ each) of a domain: its
/// kinematics (built once per state) and the controller's output there (u, q̈, λ, y).
#[derive(Clone, Copy, Debug)]
pub struct SampleData {
    pub kin: Kinematics,
    pub ctrl: ControlOutput,
}

/// (q, q̇) of a state x = [q; q̇] (dim 2 NQ).
pub fn split(x: &State) -> (VectorQ, VectorQ) {
    (
        x.fixed_rows::<9>(0).into_owned(),
        x.fixed_rows::<9>(9).into_owned(),
    )
}

/// x = [q; q̇].
pub fn join(q: &VectorQ, dq: &VectorQ) -> State {
    let mut x = State::zeros();
    x.fixed_rows_mut::<9>(0).copy_from(q);
    x.fixed_rows_mut::<9>(9).copy_from(dq);
    x
}

/// The closed-loop system met a zero pivot where the controller itself did not fail.
fn singular_closed_loop(domain: Domain, condition_bound: f64) -> SimError {
    SimError::Singular {
        what: "closed-loop system [H; J_h]",
        domain,
        detail: format!(
            "a zero pivot, while the decoupling matrix passed (condition ≤ {condition_bound:.3e})"
        ),
    }
}

impl Run<'_> {
    /// The controller of `domain` with the run's gains and torque solver.
    fn controller(&self, domain: Domain) -> Controller<'_> {
        Controller {
            model: self.model,
            domain,
            desired: &self.gait.outputs.get(domain).outputs,
            gains: *self.opts.gains.get(domain),
            solver: self.opts.torque_solver,
        }
    }

    /// The law of `domain` at (t, x) with the blend `modified`: the state's kinematics (the one
    /// evaluation per state), its outputs, and q̇.
    fn at_state(
        &self,
        domain: Domain,
        t: f64,
        x: &State,
        modified: Option<ModifiedPosition>,
    ) -> (Controller<'_>, Kinematics, OutputState, VectorQ) {
        let (q, dq) = split(x);
        let law = self.controller(domain);
        let kin = Kinematics::new(self.model, &q, &dq);
        let out = law.outputs(&kin, &q, &dq, &desired_at(self.gait, t, modified));
        (law, kin, out, dq)
    }

    /// The full controller at (t, x) with the blend `modified`.
    pub(super) fn evaluate(
        &self,
        domain: Domain,
        t: f64,
        x: &State,
        modified: Option<ModifiedPosition>,
    ) -> Result<SampleData, SimError> {
        let (law, kin, out, _) = self.at_state(domain, t, x, modified);
        let ctrl = law.control(&kin, out)?;
        Ok(SampleData { kin, ctrl })
    }

    /// f(t, x) = [q̇; q̈] of the closed loop from
    /// [`crate::control::controller::closed_loop_acceleration`], which skips the torques. Where
    /// its system is singular, the full controller says why (a singular decoupling matrix with
    /// its condition number, or a singular M).
    pub(super) fn vector_field(
        &self,
        domain: Domain,
        t: f64,
        x: &State,
        modified: Option<ModifiedPosition>,
    ) -> Result<State, SimError> {
        let (law, kin, out, dq) = self.at_state(domain, t, x, modified);
        match law.acceleration(&kin, &out) {
            Some(ddq) => Ok(join(&dq, &ddq)),
            None => Err(match law.control(&kin, out) {
                Err(e) => e,
                Ok(c) => singular_closed_loop(domain, c.condition_bound),
            }),
        }
    }

    /// One DOP853 trial of the closed loop from (t, x) with step h and f(t, x) = `first`: the
    /// new state and the error norm.
    pub(super) fn trial_step(
        &self,
        domain: Domain,
        (t, x, first): (f64, &State, &State),
        h: f64,
        modified: Option<ModifiedPosition>,
    ) -> Result<(State, f64), SimError> {
        let mut rhs = |ts: f64, xs: &State| self.vector_field(domain, ts, xs, modified);
        dop853_step(&mut rhs, t, x, h, self.opts.atol, self.opts.rtol, first)
    }

    /// A sample the integrator reached: f there (the next step's first stage) and the sample's
    /// data (kinematics and full controller, for the checks, the guards and the trace), whose q̈
    /// must agree with f's.
    pub(super) fn sample(
        &self,
        domain: Domain,
        t: f64,
        x: &State,
        modified: Option<ModifiedPosition>,
    ) -> Result<(State, SampleData), SimError> {
        let (law, kin, out, dq) = self.at_state(domain, t, x, modified);
        let fast = law.acceleration(&kin, &out);
        let ctrl = law.control(&kin, out)?;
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
        Ok((join(&dq, &fast), SampleData { kin, ctrl }))
    }

    /// Height (m) of a swing-foot point above the ground where it lands, from the state's
    /// kinematics.
    pub(super) fn height_above_landing(&self, point: ContactPoint, kin: &Kinematics) -> f64 {
        kin.contact(self.model, point).p.y - self.opts.ground_offset
    }
}
