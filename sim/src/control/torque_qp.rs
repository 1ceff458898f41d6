//! OA's torques by a QP (SPEC §5, `--torque-qp`): among the torques that give ÿ = v, the one of
//! least norm that keeps every torque limit and every contact force in its friction cone.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use crate::error::{Result, SimError};
use crate::model::dynamics::HeldDynamics;
use crate::model::robot::RobotModel;
use crate::topology::{Domain, VectorU, NU};

/// min ‖u‖² s.t. A u = rhs, |u| ≤ limits, λ(u) in the domain's cones (clarabel), with the
/// contact forces affine in u (see [`force_map`]).
pub fn torque_qp<const NH: usize>(
    model: &RobotModel,
    domain: Domain,
    held: &HeldDynamics<NH>,
    A: &DMatrix<f64>,
    rhs: &DVector<f64>,
) -> Result<VectorU> {
    let (G, lambda0) = force_map(domain, held)?;
    let rows = inequality_rows(model, domain, &G, &lambda0);
    solve_torque_qp(domain, A, rhs, &rows)
}

/// λ = λ₀ + G u with G = −Λ J M⁻¹ B (NH×NU), λ₀ = Λ (J M⁻¹ c − J̇ q̇), Λ = (J M⁻¹ Jᵀ)⁻¹.
fn force_map<const NH: usize>(
    domain: Domain,
    held: &HeldDynamics<NH>,
) -> Result<(SMatrix<f64, NH, NU>, SVector<f64, NH>)> {
    let Lambda = (held.J * held.MinvJt)
        .try_inverse()
        .ok_or_else(|| crate::model::dynamics::dependent_rows(domain))?;
    let B = crate::model::dynamics::actuation_matrix::<f64>();
    let G = -(Lambda * held.J * held.chol.solve(&B));
    let lambda0 = Lambda * (held.J * held.chol.solve(&held.c) - held.jdq);
    Ok((G, lambda0))
}

/// Rows of "row · u ≤ bound": the torque limits ±u_i ≤ limit_i, then every normal force
/// λ_z ≥ 0 and both sides of every friction cone, μ Σλ_z ∓ λ_x ≥ 0, written as −(expression
/// at u) ≤ its value at u = 0 (the cones of [`crate::topology::ContactSet::cones`]).
fn inequality_rows<const NH: usize>(
    model: &RobotModel,
    domain: Domain,
    G: &SMatrix<f64, NH, NU>,
    lambda0: &SVector<f64, NH>,
) -> Vec<(DVector<f64>, f64)> {
    let mut rows: Vec<(DVector<f64>, f64)> = Vec::new();
    for (i, lim) in model.torque_limits_u().iter().enumerate() {
        let mut e = DVector::zeros(NU);
        e[i] = 1.0;
        rows.push((e.clone(), *lim));
        rows.push((-e, *lim));
    }
    let mu = model.friction_coefficient;
    let g = |k: usize| DVector::from_iterator(NU, G.row(k).iter().copied());
    for cone in domain.contacts().cones {
        let x = cone.tangential();
        for z in cone.normals() {
            rows.push((-g(z), lambda0[z]));
        }
        let gn: DVector<f64> = cone.normals().map(g).fold(DVector::zeros(NU), |a, b| a + b);
        let ln: f64 = cone.normals().map(|z| lambda0[z]).sum();
        for sign in [1.0, -1.0] {
            rows.push((-(&gn * mu - g(x) * sign), mu * ln - sign * lambda0[x]));
        }
    }
    rows
}

/// min ‖u‖² s.t. A u = rhs (zero cone) and the `rows` (non-negative cone), by clarabel.
fn solve_torque_qp(
    domain: Domain,
    A: &DMatrix<f64>,
    rhs: &DVector<f64>,
    rows: &[(DVector<f64>, f64)],
) -> Result<VectorU> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
    };
    let n_eq = A.nrows();
    let (mut ri, mut ci, mut vi) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    let all = (0..n_eq).map(|i| (A.row(i).transpose(), rhs[i]));
    let all = all.chain(rows.iter().map(|(row, bound)| (row.clone(), *bound)));
    for (k, (row, bound)) in all.enumerate() {
        for j in 0..NU {
            ri.push(k);
            ci.push(j);
            vi.push(row[j]);
        }
        b.push(bound);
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
