//! Input-output linearizing control, Eq. (13) in FA and OA, Eq. (14) in UA (SPEC §5):
//! with q̈ = M⁻¹ (B̄ u − c̄) (Eq. 4) and ÿ = H q̈ + drift, choosing
//! `u = A⁺ (v + H M⁻¹ c̄ − drift)`, A = H M⁻¹ B̄, v = −K_p y − K_d ẏ, gives ÿ = v.
//! A is 6×6 in FA and UA; in OA it is 5×6 and A⁺ is the Moore–Penrose (minimum-norm) inverse.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::control::outputs::{
    evaluate_outputs_with, DesiredPosition, DomainOutputs, OutputState, MAX_OUTPUTS,
};
use crate::error::{Result, SimError};
use crate::model::dense::solve_in_place;
use crate::model::dynamics::{held_rows, mass_matrix_and_bias, ConstrainedDynamics, HeldDynamics};
use crate::model::kinematics::Kinematics;
use crate::model::robot::RobotModel;
use crate::topology::Domain;
use crate::topology::{VectorQ, VectorU, NQ, NU};

/// Condition number of the decoupling matrix above which it counts as singular.
pub const MAX_DECOUPLING_CONDITION: f64 = 1e10;

/// PD gains of one domain (the same for every output), SPEC §5.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    pub kp: f64,
    pub kd: f64,
}

impl Default for Gains {
    /// The paper's K_p = 225, K_d = 15.
    fn default() -> Self {
        Gains {
            kp: 225.0,
            kd: 15.0,
        }
    }
}

/// Outcome of one controller evaluation.
#[derive(Clone, Copy, Debug)]
pub struct ControlOutput {
    pub u: VectorU,
    /// The closed-loop constrained dynamics under u (q̈, λ).
    pub dynamics: ConstrainedDynamics,
    pub outputs: OutputState,
    /// An upper bound of the decoupling matrix A's 2-norm condition number (the exact one is
    /// computed when this exceeds [`MAX_DECOUPLING_CONDITION`]).
    pub condition_bound: f64,
}

/// How the torques are chosen among those that give ÿ = v.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TorqueSolver {
    /// In OA, the solution of A u = rhs nearest the gait's planned torque u_p(s),
    /// u = u_p + A⁺ (rhs − A u_p): u_p itself on the planned orbit, so every limit and cone the
    /// planner kept holds in the walk (SPEC §5). Minimum norm where the gait stores no planned
    /// torques (files planned before they were stored). FA and UA have a square A: u is unique.
    #[default]
    Planned,
    /// Minimum-norm solution of A u = rhs (the paper's rule; unique in FA and UA).
    MinimumNorm,
    /// In OA, min ‖u‖² s.t. A u = rhs, |u| ≤ limits and contact forces in their friction cones
    /// (clarabel). FA and UA have a square A, so u is unique there and this equals MinimumNorm.
    Qp,
}

/// Evaluates the controller of `domain` at (q, q̇) and the closed-loop dynamics it produces.
pub fn control(
    model: &RobotModel,
    domain: Domain,
    desired: &DomainOutputs,
    gains: Gains,
    q: &VectorQ,
    dq: &VectorQ,
    xd: &DesiredPosition,
) -> Result<ControlOutput> {
    control_with(
        model,
        domain,
        desired,
        gains,
        TorqueSolver::MinimumNorm,
        q,
        dq,
        xd,
    )
}

/// [`control`] with a choice of torque solver.
#[allow(clippy::too_many_arguments)]
pub fn control_with(
    model: &RobotModel,
    domain: Domain,
    desired: &DomainOutputs,
    gains: Gains,
    solver: TorqueSolver,
    q: &VectorQ,
    dq: &VectorQ,
    xd: &DesiredPosition,
) -> Result<ControlOutput> {
    let law = Controller {
        model,
        domain,
        desired,
        gains,
        solver,
    };
    let kin = Kinematics::new(model, q, dq);
    law.control(&kin, law.outputs(&kin, q, dq, xd))
}

/// q̈ of the closed loop of `domain` at (q, q̇), without forming the torques: the motion that
/// Eq. (13)/(14) imposes, ÿ = v with the domain's rows held. It equals [`control_with`]'s
/// `dynamics.ddq` (for either torque solver: every torque with A u = rhs gives the same q̈)
/// whenever A is non-singular, at a fraction of the cost:
/// - FA and OA (n outputs + n_h held rows = 9 = NQ): the kinematic system
///   [H; J_h] q̈ = [v − drift; −J̇_h q̇], 9×9. No mass matrix: FA and OA are fully actuated.
/// - UA (6 + 2 = 8 rows, one degree of underactuation): with the three unactuated rows of
///   Eq. (2), M₀ q̈ − J_h,₀ᵀ λ = −c₀, an 11×11 system in (q̈, λ).
///
/// `None` when the system is singular (then so is A, or J_h has dependent rows).
pub fn closed_loop_acceleration(
    model: &RobotModel,
    domain: Domain,
    desired: &DomainOutputs,
    gains: Gains,
    q: &VectorQ,
    dq: &VectorQ,
    xd: &DesiredPosition,
) -> Option<VectorQ> {
    let law = Controller {
        model,
        domain,
        desired,
        gains,
        solver: TorqueSolver::MinimumNorm,
    };
    let kin = Kinematics::new(model, q, dq);
    law.acceleration(&kin, &law.outputs(&kin, q, dq, xd))
}

/// The control law of one domain (model, desired outputs, gains, torque solver), evaluated at a
/// state whose [`Kinematics`] the caller computed once and shares with its other uses (the
/// simulator's guards and checks read the same kinematics).
#[derive(Clone, Copy)]
pub struct Controller<'a> {
    pub model: &'a RobotModel,
    pub domain: Domain,
    pub desired: &'a DomainOutputs,
    pub gains: Gains,
    pub solver: TorqueSolver,
}

impl Controller<'_> {
    /// The tracking errors y at (q, q̇) (kinematics `kin` of that state) for x_d = `xd`.
    pub fn outputs(
        &self,
        kin: &Kinematics,
        q: &VectorQ,
        dq: &VectorQ,
        xd: &DesiredPosition,
    ) -> OutputState {
        evaluate_outputs_with(self.model, kin, self.domain, self.desired, q, dq, xd)
    }

    /// Eqs. (13)/(14) at the state of `kin` with its outputs `out`: u, then q̈ and λ under u.
    pub fn control(&self, kin: &Kinematics, out: OutputState) -> Result<ControlOutput> {
        let (model, domain) = (self.model, self.domain);
        match domain {
            Domain::FA => self.apply(&HeldDynamics::<3>::new(model, kin, domain)?, out),
            Domain::UA => self.apply(&HeldDynamics::<2>::new(model, kin, domain)?, out),
            Domain::OA => self.apply(&HeldDynamics::<4>::new(model, kin, domain)?, out),
        }
    }

    /// [`closed_loop_acceleration`] at the state of `kin` with its outputs `out`.
    pub fn acceleration(&self, kin: &Kinematics, out: &OutputState) -> Option<VectorQ> {
        let gains = self.gains;
        let v = |i: usize| -gains.kp * out.y[i] - gains.kd * out.dy[i] - out.drift[i];
        let (model, domain) = (self.model, self.domain);
        match domain {
            Domain::FA => kinematic_acceleration::<3>(model, kin, domain, out, v),
            Domain::OA => kinematic_acceleration::<4>(model, kin, domain, out, v),
            Domain::UA => underactuated_acceleration(model, kin, out, v),
        }
    }
}

/// [H; J_h] q̈ = [v − drift; −J̇_h q̇] with n + NH = NQ rows (FA, OA).
fn kinematic_acceleration<const NH: usize>(
    model: &RobotModel,
    kin: &Kinematics,
    domain: Domain,
    out: &OutputState,
    v: impl Fn(usize) -> f64,
) -> Option<VectorQ> {
    let n = out.n;
    debug_assert_eq!(n + NH, NQ);
    let (J, jdq) = held_rows::<f64, NH>(model, kin, domain.contacts());
    let mut K = [[0.0; NQ]; NQ];
    let mut r = [0.0; NQ];
    for (i, row) in K.iter_mut().enumerate() {
        if i < n {
            row.copy_from_slice(out.H.row(i).transpose().as_slice());
            r[i] = v(i);
        } else {
            row.copy_from_slice(J.row(i - n).transpose().as_slice());
            r[i] = -jdq[i - n];
        }
    }
    solve_in_place(&mut K, &mut r).then(|| VectorQ::from(r))
}

/// UA: unknowns (q̈, λ) (9 + 2); rows: the unactuated rows 0..3 of M q̈ + c = B u + J_hᵀ λ, the
/// six outputs, the two held rows.
fn underactuated_acceleration(
    model: &RobotModel,
    kin: &Kinematics,
    out: &OutputState,
    v: impl Fn(usize) -> f64,
) -> Option<VectorQ> {
    const NH: usize = 2;
    const UNACTUATED: usize = NQ - NU;
    let (M, c) = mass_matrix_and_bias(model, kin);
    let (J, jdq) = held_rows::<f64, NH>(model, kin, Domain::UA.contacts());
    let mut K = [[0.0; NQ + NH]; NQ + NH];
    let mut r = [0.0; NQ + NH];
    for i in 0..UNACTUATED {
        for j in 0..NQ {
            K[i][j] = M[(i, j)];
        }
        for k in 0..NH {
            K[i][NQ + k] = -J[(k, i)];
        }
        r[i] = -c[i];
    }
    for i in 0..out.n {
        K[UNACTUATED + i][..NQ].copy_from_slice(out.H.row(i).transpose().as_slice());
        r[UNACTUATED + i] = v(i);
    }
    for k in 0..NH {
        K[UNACTUATED + out.n + k][..NQ].copy_from_slice(J.row(k).transpose().as_slice());
        r[UNACTUATED + out.n + k] = -jdq[k];
    }
    solve_in_place(&mut K, &mut r).then(|| VectorQ::from_fn(|i, _| r[i]))
}

impl Controller<'_> {
    /// The decoupling matrix A = H M⁻¹ B̄ (n×NU) and rhs = v + H M⁻¹ c̄ − drift (dim n) of
    /// Eq. (13) from the domain's factored dynamics; rows past n are zero (OA has 5 outputs).
    fn decoupling<const NH: usize>(
        &self,
        held: &HeldDynamics<NH>,
        out: &OutputState,
    ) -> Result<(SMatrix<f64, MAX_OUTPUTS, NU>, SVector<f64, MAX_OUTPUTS>)> {
        let red = held.reduced()?;
        let Minv_Bbar = held.chol.solve(&red.B_bar);
        let Minv_cbar = held.chol.solve(&red.c_bar);
        let H = out.H.rows(0, out.n);
        let mut A = SMatrix::<f64, MAX_OUTPUTS, NU>::zeros();
        let mut rhs = SVector::<f64, MAX_OUTPUTS>::zeros();
        for i in 0..out.n {
            for j in 0..NU {
                A[(i, j)] = (H.row(i) * Minv_Bbar.column(j))[0];
            }
            rhs[i] = -self.gains.kp * out.y[i] - self.gains.kd * out.dy[i]
                + (H.row(i) * Minv_cbar)[0]
                - out.drift[i];
        }
        Ok((A, rhs))
    }

    /// The planned torque u_p(s) the default rule follows (OA, when the gait stores it).
    fn planned_torque(&self, s: f64) -> Option<VectorU> {
        match (self.solver, self.domain) {
            (TorqueSolver::Planned, Domain::OA) => {
                self.desired.planned_torques.as_ref().map(|p| p.at(s))
            }
            _ => None,
        }
    }

    /// Eqs. (13)/(14) from the domain's factored dynamics: u, then q̈ and λ under u.
    fn apply<const NH: usize>(
        &self,
        held: &HeldDynamics<NH>,
        out: OutputState,
    ) -> Result<ControlOutput> {
        let domain = self.domain;
        let n = out.n;
        let (A, mut rhs) = self.decoupling(held, &out)?;
        // Following the plan: A δu = rhs − A u_p, u = u_p + δu (δu of minimum norm).
        let planned = self.planned_torque(out.s);
        if let Some(u_p) = &planned {
            rhs -= A * u_p;
        }
        let solved = match n {
            6 => decoupled_solve_6(&A, &rhs),
            _ => decoupled_solve_5(&A, &rhs),
        }
        .map(|(u, c)| (u + planned.unwrap_or_else(VectorU::zeros), c));
        let (mut u, condition_bound) = solved.ok_or(SimError::SingularDecoupling {
            domain,
            condition: f64::INFINITY,
        })?;
        if condition_bound > MAX_DECOUPLING_CONDITION {
            // The cheap bound only clears A; its verdict needs the exact condition number.
            let condition = decoupling_condition(&A, n);
            if condition.is_nan() || condition > MAX_DECOUPLING_CONDITION {
                return Err(SimError::SingularDecoupling { domain, condition });
            }
        }
        if self.solver == TorqueSolver::Qp && domain == Domain::OA {
            let A = DMatrix::from_fn(n, NU, |i, j| A[(i, j)]);
            let rhs = DVector::from_fn(n, |i, _| rhs[i]);
            u = crate::control::torque_qp::torque_qp(self.model, domain, held, &A, &rhs)?;
        }
        Ok(ControlOutput {
            u,
            dynamics: held.solve(&u)?,
            outputs: out,
            condition_bound,
        })
    }
}

/// From this bound on A's condition number on, [`decoupled_solve_5`]/[`decoupled_solve_6`] solve
/// by a QR of Aᵀ instead of the normal equations: these lose accuracy as ε κ², 2e-4 at κ = 1e6, and
/// would let the singularity limit of 1e10 act from κ ≈ 1e8 on; the QR keeps ε κ.
///
/// Below it the normal equations stay: the planner's seed walks a simulated step, and the QR's
/// ~1e-15 different torques there send P1's SQP from its seed to another optimum (cost 16 026
/// against 15 651 from the same solver, measured on 2026-12-22).
const QR_FROM_CONDITION: f64 = 1e6;

/// The minimum-norm solution u of A u = rhs for A (N×6, full row rank; the first N rows of `A`),
/// A⁻¹ rhs when N = 6, with an upper bound of A's 2-norm condition number; `None` when A is
/// singular. One function per size (5: OA, 6: FA and UA), all on the stack.
///
/// First by the normal equations, u = Aᵀ (A Aᵀ)⁻¹ rhs, with the bound √(tr G · tr G⁻¹) ≥
/// √(λ_max/λ_min) of G = A Aᵀ (tr G⁻¹ = ‖L⁻¹‖²_F from G's Cholesky factor L). Where that bound
/// reaches [`QR_FROM_CONDITION`] or G is not positive definite, by a QR factorization Aᵀ = Q R:
/// A = Rᵀ Qᵀ, so u = Q R⁻ᵀ rhs, with the bound ‖R‖_F ‖R⁻¹‖_F ≥ σ_max/σ_min (κ(A) = κ(R)).
macro_rules! decoupled_solve {
    ($name:ident, $n:literal) => {
        fn $name(
            A: &SMatrix<f64, MAX_OUTPUTS, NU>,
            rhs: &SVector<f64, MAX_OUTPUTS>,
        ) -> Option<(VectorU, f64)> {
            let a = A.fixed_rows::<$n>(0).into_owned();
            let b = rhs.fixed_rows::<$n>(0).into_owned();
            let finite = |bound: f64| {
                if bound.is_finite() {
                    bound
                } else {
                    f64::INFINITY
                }
            };
            let g = a * a.transpose();
            if let Some(chol) = g.cholesky() {
                let l_inv = chol
                    .l()
                    .solve_lower_triangular(&SMatrix::<f64, $n, $n>::identity())?;
                let bound = (g.trace() * l_inv.norm_squared()).sqrt();
                if bound < QR_FROM_CONDITION {
                    return Some((a.transpose() * chol.solve(&b), bound));
                }
            }
            let qr = a.transpose().qr();
            let (q, r) = (qr.q(), qr.r());
            let y = r.transpose().solve_lower_triangular(&b)?;
            let r_inv = r.solve_upper_triangular(&SMatrix::<f64, $n, $n>::identity())?;
            Some((q * y, finite(r.norm() * r_inv.norm())))
        }
    };
}
decoupled_solve!(decoupled_solve_5, 5);
decoupled_solve!(decoupled_solve_6, 6);

/// The 2-norm condition number σ_max/σ_min of the first n rows of A, from its singular values
/// (∞ when σ_min = 0).
fn decoupling_condition(A: &SMatrix<f64, MAX_OUTPUTS, NU>, n: usize) -> f64 {
    let sv = A.rows(0, n).into_owned().singular_values();
    let (smax, smin) = (sv.max(), sv.min());
    if smin > 0.0 && smax.is_finite() {
        smax / smin
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6×6 matrix with singular values 1 … 1/κ from fixed rotations (entries of a smooth
    /// sequence), so its exact condition number is known.
    fn with_condition(kappa: f64, rows: usize) -> SMatrix<f64, MAX_OUTPUTS, NU> {
        let u = SMatrix::<f64, 6, 6>::from_fn(|i, j| ((i * 7 + j * 3) as f64 * 0.37).sin())
            .qr()
            .q();
        let v = SMatrix::<f64, 6, 6>::from_fn(|i, j| ((i * 5 + j * 11) as f64 * 0.23).cos())
            .qr()
            .q();
        let s = SMatrix::<f64, 6, 6>::from_diagonal(&SVector::<f64, 6>::from_fn(|i, _| {
            kappa.powf(-(i as f64) / (rows - 1) as f64)
        }));
        let mut a = u * s * v.transpose();
        for i in rows..MAX_OUTPUTS {
            a.row_mut(i).fill(0.0);
        }
        if rows < MAX_OUTPUTS {
            // Rows of the 5×6 case: the first five rows of U Σ Vᵀ with σ₆ dropped.
            let s5 = SMatrix::<f64, 5, 5>::from_diagonal(&SVector::<f64, 5>::from_fn(|i, _| {
                kappa.powf(-(i as f64) / 4.0)
            }));
            let u5 = u.fixed_view::<5, 5>(0, 0).into_owned().qr().q();
            let a5 = u5 * s5 * v.fixed_columns::<5>(0).transpose();
            a.fixed_rows_mut::<5>(0).copy_from(&a5);
        }
        a
    }

    #[test]
    fn the_condition_bound_covers_the_exact_condition_number() {
        for kappa in [1.0, 10.0, 1e4, 1e6, 1e9] {
            for rows in [5, 6] {
                let a = with_condition(kappa, rows);
                let rhs = SVector::<f64, MAX_OUTPUTS>::from_fn(|i, _| i as f64 - 2.0);
                let (u, bound) = match rows {
                    6 => decoupled_solve_6(&a, &rhs),
                    _ => decoupled_solve_5(&a, &rhs),
                }
                .unwrap();
                let exact = decoupling_condition(&a, rows);
                // The singular values carry a relative error of about ε κ.
                assert!((exact / kappa - 1.0).abs() < 10.0 * f64::EPSILON * kappa + 1e-12);
                // Below QR_FROM_CONDITION (the bound is within a factor n of κ) the normal
                // equations, accurate to ε κ²; above it the QR, accurate to ε κ: at κ = 1e9 the
                // normal equations would leave a residual of order 1.
                let normal = kappa * (rows as f64) < QR_FROM_CONDITION;
                let tol = 10.0 * f64::EPSILON * if normal { kappa * kappa } else { kappa } + 1e-12;
                // tr G ≤ n λ_max and tr G⁻¹ ≤ n / λ_min (‖R‖_F ≤ √n σ_max and ‖R⁻¹‖_F ≤
                // √n / σ_min): the bound is within a factor n.
                assert!(
                    bound >= exact * (1.0 - tol) && bound <= rows as f64 * exact * (1.0 + 1e-9)
                );
                let res = a.rows(0, rows) * u - rhs.rows(0, rows);
                assert!(res.amax() < tol * rhs.amax(), "κ {kappa}: {res}");
                // u has no component in A's null space: it is the minimum-norm solution.
                if rows == 5 {
                    let row_space = a.rows(0, 5).transpose().svd(true, false).u.unwrap();
                    let full =
                        SMatrix::<f64, 6, 6>::from_fn(
                            |i, j| {
                                if j < 5 {
                                    row_space[(i, j)]
                                } else {
                                    0.0
                                }
                            },
                        );
                    let inside = full * full.transpose() * u;
                    assert!((inside - u).amax() < tol * u.amax(), "κ {kappa}: {u}");
                }
            }
        }
    }
}
