//! Sections of a gait's orbit at the start of each domain and their coordinates (SPEC §6): the
//! charts in which the step-to-step map and its three phase maps are linearized.
//!
//! Every section holds the state relative to the stance toe (x_b measured from it) as deviations
//! from the nominal state in the tangent space of the contacts a walk can arrive with, δq = N a
//! and δq̇ = N' b, and the global-position error e = x_b − x_d(t), because x_d(t) is global.
//! Where the footholds lie along the track is left out: a walk shifted along the track by δ and in
//! time by δ/v is the same walk, a neutral mode of every gait of this controller.
//!
//! | section  | held when a walk arrives                  | a, b, e     | dim |
//! |----------|-------------------------------------------|-------------|-----|
//! | FA start | stance foot flat (toe x, z; heel z)        | 6 + 6 + 1   | 13  |
//! | UA start | stance foot flat: FA→UA lifts the heel with ψ = ψ̇ = 0 | 6 + 6 + 1 | 13 |
//! | OA start | stance toe and swing heel; the heel's x free (the foothold) | 6 + 5 + 1 | 12 |
//!
//! Only states a walk can reach are charted: a UA start with the stance foot pitched is not the
//! image of any FA, so UA's section uses FA's contacts, and OA's configuration coordinates
//! include where the swing heel landed (Δ_{O→F} depends on it).

use nalgebra::{DMatrix, DVector};

use super::switching::{oa_sliding_basis, tangent_basis};
use super::StabilityError;
use crate::files::gait::Gait;
use crate::hybrid::{simulate, InitialCondition, SimOptions, SimResult, Termination};
use crate::model::kinematics::Kinematics;
use crate::model::reset::{project_onto_held, switch_state};
use crate::topology::{ContactPoint, Domain, VectorQ};

/// The section at the start of one domain: its nominal state and the bases of its coordinates.
#[derive(Clone, Debug)]
pub struct Section {
    /// The domain a walk starts in here.
    pub domain: Domain,
    /// The nominal time (s) and state at the section.
    pub t: f64,
    pub q: VectorQ,
    pub dq: VectorQ,
    /// Orthonormal bases of the configuration (9 × m) and velocity (9 × n) deviations.
    configuration: DMatrix<f64>,
    velocity: DMatrix<f64>,
    /// Whose contacts a started velocity is projected onto (FA at the start of UA).
    held: Domain,
    /// The raw coordinates of the nominal state, subtracted from every reading.
    origin: DVector<f64>,
}

impl Section {
    /// The section at the start of `domain` through the state (t, q, q̇).
    pub fn at(gait: &Gait, domain: Domain, t: f64, q: &VectorQ, dq: &VectorQ) -> Section {
        let (configuration, velocity, held) = match domain {
            Domain::FA | Domain::UA => {
                let n = tangent_basis(gait, Domain::FA, q);
                (n.clone(), n, Domain::FA)
            }
            Domain::OA => (
                oa_sliding_basis(gait, q),
                tangent_basis(gait, Domain::OA, q),
                Domain::OA,
            ),
        };
        let mut section = Section {
            domain,
            t,
            q: *q,
            dq: *dq,
            configuration,
            velocity,
            held,
            origin: DVector::zeros(0),
        };
        section.origin = section.raw(gait, t, q, dq);
        section
    }

    /// FA's section at the gait's initial state, t = 0: the Poincaré section.
    pub fn of_gait(gait: &Gait) -> Section {
        let (q, dq) = gait.initial();
        Section::at(gait, Domain::FA, 0.0, &q, &dq)
    }

    /// Number of coordinates (a, b, e).
    pub fn dim(&self) -> usize {
        self.configuration.ncols() + self.velocity.ncols() + 1
    }

    /// The coordinates before the origin is subtracted: (Nᵀ q_rel, N'ᵀ q̇, x_b − x_d(t)), with
    /// q_rel the configuration whose x_b is measured from the stance toe.
    fn raw(&self, gait: &Gait, t: f64, q: &VectorQ, dq: &VectorQ) -> DVector<f64> {
        let kin = Kinematics::new(&gait.robot, q, dq);
        let mut rel = *q;
        rel[0] -= kin.contact(&gait.robot, ContactPoint::StToe).p.x;
        let (m, n) = (self.configuration.ncols(), self.velocity.ncols());
        let mut out = DVector::zeros(m + n + 1);
        out.rows_mut(0, m).copy_from(
            &(self.configuration.transpose() * DVector::from_column_slice(rel.as_slice())),
        );
        out.rows_mut(m, n)
            .copy_from(&(self.velocity.transpose() * DVector::from_column_slice(dq.as_slice())));
        out[m + n] = q[0] - gait.desired_position(t).x;
        out
    }

    /// The coordinates of the state (t, q, q̇) at this section, relative to the nominal state's.
    pub fn coordinates(&self, gait: &Gait, t: f64, q: &VectorQ, dq: &VectorQ) -> DVector<f64> {
        self.raw(gait, t, q, dq) - &self.origin
    }

    /// The unit direction of this section's coordinates that moves the swing heel's foothold along
    /// the ground fastest (OA's section: the configuration part along Nᵀ ∂x_heel/∂q); zero at the
    /// other sections, where the swing heel is not held.
    pub fn foothold_direction(&self, gait: &Gait) -> DVector<f64> {
        let mut out = DVector::zeros(self.dim());
        if self.domain != Domain::OA {
            return out;
        }
        let kin = Kinematics::new(&gait.robot, &self.q, &self.dq);
        let heel = kin.contact(&gait.robot, ContactPoint::SwHeel).J;
        let gradient = DVector::from_fn(9, |c, _| heel[(0, c)]);
        let along = self.configuration.transpose() * gradient;
        let m = along.len();
        out.rows_mut(0, m).copy_from(&along.normalize());
        out
    }

    /// The initial condition at the perturbation z = (a, b, e): the nominal state moved by
    /// δq = N a on the nominal stance foothold, at the time when x_d is e behind it. The velocity
    /// q̇ + N' b is projected onto the held contacts at the perturbed configuration: N' b alone
    /// would leave J(q + δq) q̇ = J'(q)[δq] q̇, first order in δq, and the foot would slide.
    pub fn start(&self, gait: &Gait, z: &DVector<f64>) -> Result<InitialCondition, StabilityError> {
        let (m, n) = (self.configuration.ncols(), self.velocity.ncols());
        let q =
            self.q + VectorQ::from_column_slice((&self.configuration * z.rows(0, m)).as_slice());
        let moved =
            self.dq + VectorQ::from_column_slice((&self.velocity * z.rows(m, n)).as_slice());
        let dq = project_onto_held(&gait.robot, self.held, &q, &moved)
            .ok_or(StabilityError::SingularContacts { domain: self.held })?;
        Ok(InitialCondition {
            t: self.t - z[m + n] / gait.speed,
            q,
            dq,
            domain: self.domain,
        })
    }
}

/// The state (t, q, q̇) where a walk that began in step 0 enters `domain` next after `from`:
/// the first row of `domain` in step 0, or, after OA, the toe strike's image of OA's last row (as
/// the simulator computes it), so that the walk need not go on into a second step.
pub fn entry(
    gait: &Gait,
    run: &SimResult,
    from: Domain,
) -> Result<(f64, VectorQ, VectorQ), StabilityError> {
    let missing = || StabilityError::NextStepNotReached {
        termination: run.termination.clone(),
    };
    if from != Domain::OA {
        let row = run
            .trace
            .iter()
            .find(|r| r.step == 0 && r.domain == from.next())
            .ok_or_else(missing)?;
        return Ok((row.t, row.q, row.dq));
    }
    let switched = matches!(run.termination, Termination::Completed);
    let last = run
        .trace
        .iter()
        .rev()
        .find(|r| r.step == 0 && r.domain == Domain::OA)
        .filter(|_| switched)
        .ok_or_else(missing)?;
    let (q, dq, _) =
        switch_state(&gait.robot, Domain::OA, &last.q, &last.dq).map_err(|source| {
            StabilityError::Switch {
                from: Domain::OA,
                source,
            }
        })?;
    Ok((last.t, q, dq))
}

/// The sections at the start of FA, UA and OA of one step of the unperturbed walk: FA's at the
/// gait's initial state, UA's and OA's where that walk enters them.
pub fn step_sections(gait: &Gait, opts: &SimOptions) -> Result<[Section; 3], StabilityError> {
    let fa = Section::of_gait(gait);
    let run = walk_one_step(gait, opts, &InitialCondition::from_gait(gait, 0.0));
    let (tu, qu, dqu) = entry(gait, &run, Domain::FA)?;
    let (to, qo, dqo) = entry(gait, &run, Domain::UA)?;
    Ok([
        fa,
        Section::at(gait, Domain::UA, tu, &qu, &dqu),
        Section::at(gait, Domain::OA, to, &qo, &dqo),
    ])
}

/// The rest of step 0 from `init`, traced.
pub(super) fn walk_one_step(gait: &Gait, opts: &SimOptions, init: &InitialCondition) -> SimResult {
    simulate(
        gait,
        init,
        &SimOptions {
            steps: 1,
            keep_trace: true,
            ..opts.clone()
        },
    )
}
