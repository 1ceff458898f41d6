//! Input-output linearizing control, Eq. (13) in FA and OA, Eq. (14) in UA (SPEC §5):
//! with q̈ = M⁻¹ (B̄ u − c̄) (Eq. 4) and ÿ = H q̈ + drift, choosing
//! `u = A⁺ (v + H M⁻¹ c̄ − drift)`, A = H M⁻¹ B̄, v = −K_p y − K_d ẏ, gives ÿ = v.
//! A is 6×6 in FA and UA; in OA it is 5×6 and A⁺ is the Moore–Penrose (minimum-norm) inverse.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::domain::Domain;
use crate::dynamics::{constrained_dynamics, reduced_dynamics, ConstrainedDynamics};
use crate::error::{Result, SimError};
use crate::kinematics::{VectorQ, VectorU, NU};
use crate::outputs::{evaluate_outputs, DesiredPosition, DomainOutputs, OutputState};
use crate::robot::RobotModel;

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
    /// Condition number of the decoupling matrix A.
    pub condition: f64,
}

/// How the torques are chosen among those that give ÿ = v.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TorqueSolver {
    /// Minimum-norm solution of A u = rhs (the paper's choice; unique in FA and UA).
    #[default]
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
    let red = reduced_dynamics(model, domain, q, dq)?;
    let out = evaluate_outputs(model, domain, desired, q, dq, xd);
    let n = out.n;
    let chol = crate::dynamics::cholesky(&red.M, domain)?;
    let Minv_Bbar = chol.solve(&red.B_bar);
    let Minv_cbar = chol.solve(&red.c_bar);
    let H = out.H.rows(0, n);
    let A = DMatrix::from_fn(n, NU, |i, j| (H.row(i) * Minv_Bbar.column(j))[0]);
    let rhs = DVector::from_fn(n, |i, _| {
        -gains.kp * out.y[i] - gains.kd * out.dy[i] + (H.row(i) * Minv_cbar)[0] - out.drift[i]
    });
    let solved = match n {
        6 => decoupled_solve_6(&A, &rhs),
        _ => decoupled_solve_5(&A, &rhs),
    };
    let (mut u, condition) = match solved {
        Some((u, c)) if c <= MAX_DECOUPLING_CONDITION => (u, c),
        Some((_, c)) => {
            return Err(SimError::SingularDecoupling {
                domain,
                condition: c,
            })
        }
        None => {
            return Err(SimError::SingularDecoupling {
                domain,
                condition: f64::INFINITY,
            })
        }
    };
    if solver == TorqueSolver::Qp && domain == Domain::OA {
        u = torque_qp(model, domain, q, dq, &A, &rhs)?;
    }
    let dynamics = constrained_dynamics(model, domain, q, dq, &u)?;
    Ok(ControlOutput {
        u,
        dynamics,
        outputs: out,
        condition,
    })
}

/// min ‖u‖² s.t. A u = rhs, |u| ≤ limits, λ(u) in the domain's cones, with the contact forces
/// affine in u: λ = λ₀ + G u, G = −Λ J M⁻¹ B, λ₀ = Λ (J M⁻¹ c − J̇ q̇), Λ = (J M⁻¹ Jᵀ)⁻¹.
fn torque_qp(
    model: &RobotModel,
    domain: Domain,
    q: &VectorQ,
    dq: &VectorQ,
    A: &DMatrix<f64>,
    rhs: &DVector<f64>,
) -> Result<VectorU> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
    };
    let kin = crate::kinematics::Kinematics::new(model, q, dq);
    let (M, c) = crate::dynamics::mass_matrix_and_bias(model, &kin);
    // Only OA has a wide decoupling matrix, so the held rows are OA's four.
    let set = domain.contacts();
    let (J4, jdq4) = crate::dynamics::held_rows::<f64, 4>(model, &kin, set);
    let J = DMatrix::from_column_slice(4, 9, J4.as_slice());
    let jdq = DVector::from_column_slice(jdq4.as_slice());
    let M = DMatrix::from_column_slice(9, 9, M.as_slice());
    let chol = M.cholesky().ok_or_else(|| SimError::Singular {
        what: "mass matrix",
        domain,
        detail: "M(q) is not positive definite".into(),
    })?;
    let MinvJt = chol.solve(&J.transpose());
    let Lambda = (&J * &MinvJt)
        .try_inverse()
        .ok_or_else(|| crate::dynamics::dependent_rows(domain))?;
    let B =
        DMatrix::from_column_slice(9, NU, crate::dynamics::actuation_matrix::<f64>().as_slice());
    let c = DVector::from_column_slice(c.as_slice());
    let G = -(&Lambda * &J * chol.solve(&B));
    let lambda0 = &Lambda * (&J * chol.solve(&c) - jdq);
    // Rows of "row · u ≤ bound": torque limits, then −(cone expressions) ≤ their value at u = 0.
    let mut rows: Vec<(DVector<f64>, f64)> = Vec::new();
    for (i, lim) in model.torque_limits_u().iter().enumerate() {
        let mut e = DVector::zeros(NU);
        e[i] = 1.0;
        rows.push((e.clone(), *lim));
        rows.push((-e, *lim));
    }
    let mu = model.friction_coefficient;
    let g = |k: usize| G.row(k).transpose();
    for cone in set.cones {
        let (x, normals): (usize, Vec<usize>) = match *cone {
            crate::domain::Cone::Point { x, z } => (x, vec![z]),
            crate::domain::Cone::FlatFoot { x, heel_z, toe_z } => (x, vec![heel_z, toe_z]),
        };
        for &z in &normals {
            rows.push((-g(z), lambda0[z]));
        }
        let gn: DVector<f64> = normals
            .iter()
            .map(|&z| g(z))
            .fold(DVector::zeros(NU), |a, b| a + b);
        let ln: f64 = normals.iter().map(|&z| lambda0[z]).sum();
        for sign in [1.0, -1.0] {
            rows.push((-(&gn * mu - g(x) * sign), mu * ln - sign * lambda0[x]));
        }
    }
    let n_eq = A.nrows();
    let (mut ri, mut ci, mut vi) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    for i in 0..n_eq {
        for j in 0..NU {
            ri.push(i);
            ci.push(j);
            vi.push(A[(i, j)]);
        }
        b.push(rhs[i]);
    }
    for (k, (row, bound)) in rows.iter().enumerate() {
        for j in 0..NU {
            ri.push(n_eq + k);
            ci.push(j);
            vi.push(row[j]);
        }
        b.push(*bound);
    }
    let a = CscMatrix::new_from_triplets(n_eq + rows.len(), NU, ri, ci, vi);
    let p =
        CscMatrix::new_from_triplets(NU, NU, (0..NU).collect(), (0..NU).collect(), vec![2.0; NU]);
    let cones = [ZeroConeT(n_eq), NonnegativeConeT(rows.len())];
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let infeasible = || SimError::TorqueQpInfeasible { domain };
    let mut solver =
        DefaultSolver::new(&p, &[0.0; NU], &a, &b, &cones, settings).map_err(|_| infeasible())?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            Ok(VectorU::from_column_slice(&solver.solution.x))
        }
        _ => Err(infeasible()),
    }
}

/// u = Aᵀ (A Aᵀ)⁻¹ rhs for A (N×6, full row rank): the minimum-norm solution of A u = rhs, and
/// A⁻¹ rhs when N = 6. Returns u and the 2-norm condition number of A, √(λ_max/λ_min) of A Aᵀ;
/// `None` when A Aᵀ is not positive definite. One function per size (5: OA, 6: FA and UA),
/// all on the stack.
macro_rules! decoupled_solve {
    ($name:ident, $n:literal) => {
        fn $name(A: &DMatrix<f64>, rhs: &DVector<f64>) -> Option<(VectorU, f64)> {
            let a = nalgebra::SMatrix::<f64, $n, NU>::from_fn(|i, j| A[(i, j)]);
            let g = a * a.transpose();
            let eig = g.symmetric_eigenvalues();
            let (lmax, lmin) = (eig.max(), eig.min());
            if !(lmin > 0.0 && lmax.is_finite()) {
                return None;
            }
            let y = g
                .cholesky()?
                .solve(&nalgebra::SVector::<f64, $n>::from_fn(|i, _| rhs[i]));
            Some((a.transpose() * y, (lmax / lmin).sqrt()))
        }
    };
}
decoupled_solve!(decoupled_solve_5, 5);
decoupled_solve!(decoupled_solve_6, 6);
