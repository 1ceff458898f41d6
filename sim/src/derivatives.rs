//! Exact derivatives for the planner, by forward-mode automatic differentiation (num-dual)
//! through the same scalar-generic model code the simulator runs.
//!
//! One collocation point of domain d has the variables (layout [`point`]):
//! `z = [q (9), q̇ (9), q̈ (9), u (6), λ (4)]` (dim 37; λ holds the domain's n_h rows first, the
//! rest unused), and the residuals
//! `r(z) = [M q̈ + c − B u − J_hᵀ λ (9); J_h q̈ + J̇_h q̇ (4)]` (dim 13; rows past 9 + n_h are 0).
#![allow(non_snake_case)]

use nalgebra::{Const, SMatrix, SVector, U1};
use num_dual::{Derivative, DualSVec64, HyperDualSVec64};

use crate::domain::Domain;
use crate::dynamics::{actuate, held_rows, inverse_dynamics, mass_matrix_and_bias, MatrixQ};
use crate::error::{Result, SimError};
use crate::kinematics::{ContactPoint, Kinematics, VectorQ, VectorU, NQ};
use crate::reset::{reset_velocity, Impact};
use crate::robot::RobotModel;
use crate::Scalar;

/// Index layout of one collocation point's variables and residuals.
pub mod point {
    use std::ops::Range;
    pub const Q: Range<usize> = 0..9;
    pub const DQ: Range<usize> = 9..18;
    pub const DDQ: Range<usize> = 18..27;
    pub const U: Range<usize> = 27..33;
    pub const LAMBDA: Range<usize> = 33..37;
    /// Number of variables.
    pub const NZ: usize = 37;
    /// Residual rows: dynamics 0..9, held contact accelerations 9..13.
    pub const DYNAMICS: Range<usize> = 0..9;
    pub const CONTACT: Range<usize> = 9..13;
    pub const NR: usize = 13;
}

/// Point variables z (dim 37).
pub type PointVariables<T = f64> = SVector<T, { point::NZ }>;
/// Point residuals r (dim 13).
pub type PointResiduals<T = f64> = SVector<T, { point::NR }>;
/// ∂r/∂z, 13×37.
pub type PointJacobian = SMatrix<f64, { point::NR }, { point::NZ }>;

/// Held rows padded to 4: J_h (4×NQ) and J̇_h q̇ (dim 4), zero past n_h.
fn held_padded<T: Scalar>(
    model: &RobotModel,
    kin: &Kinematics<T>,
    domain: Domain,
) -> (SMatrix<T, 4, NQ>, SVector<T, 4>) {
    let mut J = SMatrix::<T, 4, NQ>::zeros();
    let mut b = SVector::<T, 4>::zeros();
    match domain {
        Domain::FA => {
            let (j, jb) = held_rows::<T, 3>(model, kin, domain.contacts());
            J.fixed_rows_mut::<3>(0).copy_from(&j);
            b.fixed_rows_mut::<3>(0).copy_from(&jb);
        }
        Domain::UA => {
            let (j, jb) = held_rows::<T, 2>(model, kin, domain.contacts());
            J.fixed_rows_mut::<2>(0).copy_from(&j);
            b.fixed_rows_mut::<2>(0).copy_from(&jb);
        }
        Domain::OA => {
            let (j, jb) = held_rows::<T, 4>(model, kin, domain.contacts());
            J.copy_from(&j);
            b.copy_from(&jb);
        }
    }
    (J, b)
}

fn split<T: Scalar>(
    z: &PointVariables<T>,
) -> (
    VectorQ<T>,
    VectorQ<T>,
    VectorQ<T>,
    VectorU<T>,
    SVector<T, 4>,
) {
    (
        z.fixed_rows::<9>(point::Q.start).into_owned(),
        z.fixed_rows::<9>(point::DQ.start).into_owned(),
        z.fixed_rows::<9>(point::DDQ.start).into_owned(),
        z.fixed_rows::<6>(point::U.start).into_owned(),
        z.fixed_rows::<4>(point::LAMBDA.start).into_owned(),
    )
}

/// The residuals r(z) of one collocation point of `domain` (Eqs. 2–3), generic in the scalar.
pub fn point_residuals<T: Scalar>(
    model: &RobotModel,
    domain: Domain,
    z: &PointVariables<T>,
) -> PointResiduals<T> {
    let (q, dq, ddq, u, lambda) = split(z);
    let kin = Kinematics::new(model, &q, &dq);
    let (J, jdq) = held_padded(model, &kin, domain);
    let dynamics = inverse_dynamics(model, &kin, &ddq) - actuate(&u) - J.transpose() * lambda;
    let contact = J * ddq + jdq;
    let mut r = PointResiduals::<T>::zeros();
    r.fixed_rows_mut::<9>(0).copy_from(&dynamics);
    r.fixed_rows_mut::<4>(9).copy_from(&contact);
    r
}

/// r(z) and its exact Jacobian ∂r/∂z (13×37). The (q, q̇) columns come from dual numbers with
/// 18 directions; the columns of q̈, u, λ, in which r is linear, are M, J_h, −B and −J_hᵀ.
pub fn point_residual_jacobian(
    model: &RobotModel,
    domain: Domain,
    z: &PointVariables,
) -> (PointResiduals, PointJacobian) {
    let mut zd: PointVariables<DualSVec64<18>> = z.map(DualSVec64::from_re);
    for i in 0..18 {
        zd[i] = zd[i].derivative(i);
    }
    let rd = point_residuals(model, domain, &zd);
    let mut jac = PointJacobian::zeros();
    let mut r = PointResiduals::zeros();
    for i in 0..point::NR {
        r[i] = rd[i].re;
        let eps = rd[i].eps.unwrap_generic(Const::<18>, U1);
        for j in 0..18 {
            jac[(i, j)] = eps[j];
        }
    }
    let (q, dq, ..) = split(z);
    let kin = Kinematics::new(model, &q, &dq);
    let (M, _) = mass_matrix_and_bias(model, &kin);
    let (J, _) = held_padded(model, &kin, domain);
    jac.fixed_view_mut::<9, 9>(0, point::DDQ.start)
        .copy_from(&M);
    jac.fixed_view_mut::<4, 9>(9, point::DDQ.start)
        .copy_from(&J);
    for i in 0..6 {
        jac[(3 + i, point::U.start + i)] = -1.0;
    }
    jac.fixed_view_mut::<9, 4>(0, point::LAMBDA.start)
        .copy_from(&(-J.transpose()));
    (r, jac)
}

/// Hessian–vector product of a weighted sum of residuals: `∇²_z (wᵀ r(z)) v` (dim 37), exact,
/// for an exact Lagrangian Hessian in the planner. Hyper-dual numbers carry the direction v in
/// their first part and the 37 coordinate directions in their second.
pub fn point_residual_hvp(
    model: &RobotModel,
    domain: Domain,
    z: &PointVariables,
    w: &PointResiduals,
    v: &PointVariables,
) -> PointVariables {
    type H = HyperDualSVec64<1, { point::NZ }>;
    let mut zh: PointVariables<H> = z.map(H::from_re);
    for i in 0..point::NZ {
        zh[i] = zh[i].derivative2(i);
        zh[i].eps1 = Derivative::some(SVector::<f64, 1>::new(v[i]));
    }
    let rh = point_residuals(model, domain, &zh);
    let mut s = H::from_re(0.0);
    for i in 0..point::NR {
        s += rh[i] * w[i];
    }
    let cross = s
        .eps1eps2
        .unwrap_generic(Const::<1>, Const::<{ point::NZ }>);
    PointVariables::from_iterator(cross.iter().copied())
}

/// A contact point's position, velocity and acceleration with their exact Jacobians.
#[derive(Clone, Copy, Debug)]
pub struct ContactDerivatives {
    /// p (m), v = J q̇ (m/s), a = J q̈ + J̇ q̇ (m/s²), each `[x, z]`.
    pub p: [f64; 2],
    pub v: [f64; 2],
    pub a: [f64; 2],
    /// ∂p/∂q = J; also ∂v/∂q̇ and ∂a/∂q̈ (2×NQ).
    pub J: SMatrix<f64, 2, NQ>,
    /// ∂v/∂q (2×NQ).
    pub dv_dq: SMatrix<f64, 2, NQ>,
    /// ∂a/∂q and ∂a/∂q̇ (2×NQ each).
    pub da_dq: SMatrix<f64, 2, NQ>,
    pub da_ddq: SMatrix<f64, 2, NQ>,
}

/// Contact kinematics of `point` at (q, q̇, q̈) with exact derivatives (dual numbers over q, q̇).
pub fn contact_derivatives(
    model: &RobotModel,
    point_id: ContactPoint,
    q: &VectorQ,
    dq: &VectorQ,
    ddq: &VectorQ,
) -> ContactDerivatives {
    type D = DualSVec64<18>;
    let qd: VectorQ<D> = VectorQ::from_fn(|i, _| D::from_re(q[i]).derivative(i));
    let dqd: VectorQ<D> = VectorQ::from_fn(|i, _| D::from_re(dq[i]).derivative(9 + i));
    let ddqd: VectorQ<D> = ddq.map(D::from_re);
    let kin = Kinematics::new(model, &qd, &dqd);
    let pk = kin.contact(model, point_id);
    let v = pk.J * dqd;
    let a = pk.J * ddqd + pk.Jdot_qdot;
    let mut out = ContactDerivatives {
        p: [pk.p.x.re, pk.p.y.re],
        v: [v.x.re, v.y.re],
        a: [a.x.re, a.y.re],
        J: pk.J.map(|x| x.re),
        dv_dq: SMatrix::zeros(),
        da_dq: SMatrix::zeros(),
        da_ddq: SMatrix::zeros(),
    };
    for k in 0..2 {
        let ev = v[k].eps.unwrap_generic(Const::<18>, U1);
        let ea = a[k].eps.unwrap_generic(Const::<18>, U1);
        for j in 0..NQ {
            out.dv_dq[(k, j)] = ev[j];
            out.da_dq[(k, j)] = ea[j];
            out.da_ddq[(k, j)] = ea[9 + j];
        }
    }
    out
}

/// Exact Jacobians of a reset map: q̇⁺(q, q̇⁻) and the impulses δF(q, q̇⁻) (padded to 4 rows).
#[derive(Clone, Copy, Debug)]
pub struct ResetDerivatives {
    pub dq_plus: VectorQ,
    pub impulse: SVector<f64, 4>,
    /// ∂q̇⁺/∂q and ∂q̇⁺/∂q̇⁻ (NQ×NQ).
    pub ddqplus_dq: MatrixQ,
    pub ddqplus_ddqminus: MatrixQ,
    /// ∂δF/∂q and ∂δF/∂q̇⁻ (4×NQ).
    pub dimpulse_dq: SMatrix<f64, 4, NQ>,
    pub dimpulse_ddqminus: SMatrix<f64, 4, NQ>,
}

/// The reset map of Eq. (5) with its exact Jacobians (dual numbers over q, q̇⁻).
pub fn reset_derivatives(
    model: &RobotModel,
    impact: Impact,
    q: &VectorQ,
    dq_minus: &VectorQ,
) -> Result<ResetDerivatives> {
    type D = DualSVec64<18>;
    let qd: VectorQ<D> = VectorQ::from_fn(|i, _| D::from_re(q[i]).derivative(i));
    let dqd: VectorQ<D> = VectorQ::from_fn(|i, _| D::from_re(dq_minus[i]).derivative(9 + i));
    let (v, f) = reset_velocity(model, impact, &qd, &dqd).ok_or_else(|| SimError::Singular {
        what: "impact matrix",
        domain: impact.next_domain(),
        detail: "M or J M⁻¹ Jᵀ of the post-impact rows is not positive definite".into(),
    })?;
    let mut out = ResetDerivatives {
        dq_plus: v.map(|x| x.re),
        impulse: f.map(|x| x.re),
        ddqplus_dq: MatrixQ::zeros(),
        ddqplus_ddqminus: MatrixQ::zeros(),
        dimpulse_dq: SMatrix::zeros(),
        dimpulse_ddqminus: SMatrix::zeros(),
    };
    for i in 0..NQ {
        let e = v[i].eps.unwrap_generic(Const::<18>, U1);
        for j in 0..NQ {
            out.ddqplus_dq[(i, j)] = e[j];
            out.ddqplus_ddqminus[(i, j)] = e[9 + j];
        }
    }
    for i in 0..4 {
        let e = f[i].eps.unwrap_generic(Const::<18>, U1);
        for j in 0..NQ {
            out.dimpulse_dq[(i, j)] = e[j];
            out.dimpulse_ddqminus[(i, j)] = e[9 + j];
        }
    }
    Ok(out)
}
