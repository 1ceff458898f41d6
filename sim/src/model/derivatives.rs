//! Exact derivatives for the planner, by forward-mode automatic differentiation (num-dual)
//! through the same scalar-generic model code the simulator runs.
//!
//! One collocation point of domain d has the variables (layout [`point`]):
//! `z = [q (9), q̇ (9), q̈ (9), u (6), λ (4)]` (dim 37; λ holds the domain's n_h rows first, the
//! rest unused), and the residuals
//! `r(z) = [M q̈ + c − B u − J_hᵀ λ (9); J_h q̈ + J̇_h q̇ (4)]` (dim 13; rows past 9 + n_h are 0).
#![allow(non_snake_case)]

use nalgebra::Vector2;
use nalgebra::{Const, SMatrix, SVector, U1};
use num_dual::{Dual64, DualSVec64};

use crate::error::{Result, SimError};
use crate::model::dynamics::{actuate, held_rows, inverse_dynamics, mass_matrix_and_bias, MatrixQ};
use crate::model::kinematics::{body_com, body_inertia, cst, perp, Chain, Kinematics};
use crate::model::reset::{reset_velocity, Impact};
use crate::model::robot::RobotModel;
use crate::topology::{Axis, ContactSet};
use crate::topology::{Body, ContactPoint, VectorQ, VectorU, NQ};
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
    set: &ContactSet,
) -> (SMatrix<T, 4, NQ>, SVector<T, 4>) {
    let mut J = SMatrix::<T, 4, NQ>::zeros();
    let mut b = SVector::<T, 4>::zeros();
    match set.rows.len() {
        2 => {
            let (j, jb) = held_rows::<T, 2>(model, kin, set);
            J.fixed_rows_mut::<2>(0).copy_from(&j);
            b.fixed_rows_mut::<2>(0).copy_from(&jb);
        }
        3 => {
            let (j, jb) = held_rows::<T, 3>(model, kin, set);
            J.fixed_rows_mut::<3>(0).copy_from(&j);
            b.fixed_rows_mut::<3>(0).copy_from(&jb);
        }
        _ => {
            let (j, jb) = held_rows::<T, 4>(model, kin, set);
            J.copy_from(&j);
            b.copy_from(&jb);
        }
    }
    (J, b)
}

/// The parts of z: (q, q̇, q̈, u, λ padded to 4).
type Parts<T> = (
    VectorQ<T>,
    VectorQ<T>,
    VectorQ<T>,
    VectorU<T>,
    SVector<T, 4>,
);

fn split<T: Scalar>(z: &PointVariables<T>) -> Parts<T> {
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
    set: &ContactSet,
    z: &PointVariables<T>,
) -> PointResiduals<T> {
    let (q, dq, ddq, u, lambda) = split(z);
    let kin = Kinematics::new(model, &q, &dq);
    let (J, jdq) = held_padded(model, &kin, set);
    let dynamics = inverse_dynamics(model, &kin, &ddq) - actuate(&u) - J.transpose() * lambda;
    let contact = J * ddq + jdq;
    let mut r = PointResiduals::<T>::zeros();
    r.fixed_rows_mut::<9>(0).copy_from(&dynamics);
    r.fixed_rows_mut::<4>(9).copy_from(&contact);
    r
}

/// Tail sums of one chain that its derivatives need, at accelerations q̈:
/// `W_d = Σ_{k≥d} w_k`, `Aq_d = Σ_{k≥d} (−φ̈_k w_k − φ̇_k² perp(w_k))` (= ∂a/∂q_j for a
/// coordinate starting at segment d), `Av_d = Σ_{k≥d} −2 φ̇_k w_k` (= ∂a/∂q̇_j), and the
/// point's acceleration a = (q̈₀, q̈₁) + Σ_k (φ̈_k perp(w_k) − φ̇_k² w_k).
struct ChainTails<T: Scalar> {
    chain: Chain<T>,
    W: [Vector2<T>; 3],
    Aq: [Vector2<T>; 3],
    Av: [Vector2<T>; 3],
    a: Vector2<T>,
}

fn chain_tails<T: Scalar>(chain: Chain<T>, ddq: &VectorQ<T>) -> ChainTails<T> {
    let mut phi_dd = [T::zero(); 3];
    for &(j, d) in chain.coords() {
        for acc in phi_dd.iter_mut().take(chain.len).skip(d) {
            *acc += ddq[j];
        }
    }
    let two: T = cst(2.0);
    let W = chain.tail_sums();
    let Aq = chain.tail_sums_of(|k| {
        -(chain.w[k] * phi_dd[k]) - perp(&chain.w[k]) * (chain.rate[k] * chain.rate[k])
    });
    let Av = chain.tail_sums_of(|k| -(chain.w[k] * (two * chain.rate[k])));
    let mut a = Vector2::new(ddq[0], ddq[1]);
    for (k, &pdd) in phi_dd.iter().enumerate().take(chain.len) {
        a += perp(&chain.w[k]) * pdd - chain.w[k] * (chain.rate[k] * chain.rate[k]);
    }
    ChainTails {
        chain,
        W,
        Aq,
        Av,
        a,
    }
}

/// ∂r/∂z of [`point_residuals`] (13×37), analytic and generic in the scalar. With J_b[:, j] =
/// perp(W_{d_j}) and ∂perp(W_d)/∂q_l = −W_{max(d, d_l)}, a body term m J_bᵀ (a_b + g e_z) has
/// ∂/∂q_l = m (−W_{max(d_i,d_l)}·(a_b + g e_z) + J_b[:, i]·Aq_{d_l}) and ∂/∂q̇_l = m J_b[:, i]·Av_{d_l};
/// the pitch-inertia terms are constant in (q, q̇). Contact rows and −J_hᵀλ follow the same rules.
pub fn residual_jacobian<T: Scalar>(
    model: &RobotModel,
    set: &ContactSet,
    z: &PointVariables<T>,
) -> SMatrix<T, { point::NR }, { point::NZ }> {
    let (q, dq, ddq, _, lambda) = split(z);
    let kin = Kinematics::new(model, &q, &dq);
    let mut jac = SMatrix::<T, { point::NR }, { point::NZ }>::zeros();
    let g: T = cst(model.gravity);
    let (Q, DQ) = (point::Q.start, point::DQ.start);
    for body in Body::ALL {
        let t = chain_tails(kin.chain(body, body_com(model, body)), &ddq);
        let m: T = cst(body_inertia(model, body).0);
        let load = t.a + Vector2::new(T::zero(), g);
        for &(l, dl) in t.chain.coords() {
            for k in 0..2 {
                jac[(k, Q + l)] += m * t.Aq[dl][k];
                jac[(k, DQ + l)] += m * t.Av[dl][k];
            }
            for &(i, di) in t.chain.coords() {
                let Ji = perp(&t.W[di]);
                jac[(i, Q + l)] += m * (Ji.dot(&t.Aq[dl]) - t.W[di.max(dl)].dot(&load));
                jac[(i, DQ + l)] += m * Ji.dot(&t.Av[dl]);
            }
        }
    }
    let (M, _) = mass_matrix_and_bias(model, &kin);
    jac.fixed_view_mut::<9, 9>(0, point::DDQ.start)
        .copy_from(&M);
    for i in 0..6 {
        jac[(3 + i, point::U.start + i)] = -T::one();
    }
    for (r, row) in set.rows.iter().enumerate() {
        let c = row.point;
        let t = chain_tails(kin.chain(Body::Foot(c.leg()), c.local(model)), &ddq);
        let e = match row.axis {
            Axis::X => 0,
            Axis::Z => 1,
        };
        let (res, col) = (point::CONTACT.start + r, point::LAMBDA.start + r);
        let basis = if e == 0 { 0 } else { 1 };
        jac[(res, point::DDQ.start + basis)] = T::one();
        jac[(basis, col)] = -T::one();
        for &(l, dl) in t.chain.coords() {
            jac[(res, Q + l)] = t.Aq[dl][e];
            jac[(res, DQ + l)] = t.Av[dl][e];
            jac[(res, point::DDQ.start + l)] = perp(&t.W[dl])[e];
            jac[(l, col)] = -perp(&t.W[dl])[e];
            for &(i, di) in t.chain.coords() {
                jac[(i, Q + l)] += lambda[r] * t.W[di.max(dl)][e];
            }
        }
    }
    jac
}

/// r(z) and its exact Jacobian ∂r/∂z (13×37), see [`residual_jacobian`].
pub fn point_residual_jacobian(
    model: &RobotModel,
    set: &ContactSet,
    z: &PointVariables,
) -> (PointResiduals, PointJacobian) {
    (
        point_residuals(model, set, z),
        residual_jacobian(model, set, z),
    )
}

/// Hessian–vector product of a weighted sum of residuals, `∇²_z (wᵀ r(z)) v` (dim 37), exact,
/// for an exact Lagrangian Hessian in the planner: the directional derivative of the gradient
/// (∂r/∂z)ᵀ w along v, by one dual number through [`residual_jacobian`].
pub fn point_residual_hvp(
    model: &RobotModel,
    set: &ContactSet,
    z: &PointVariables,
    w: &PointResiduals,
    v: &PointVariables,
) -> PointVariables {
    let zd: PointVariables<Dual64> = PointVariables::from_fn(|i, _| Dual64::new(z[i], v[i]));
    let wd: PointResiduals<Dual64> = w.map(Dual64::from_re);
    let grad = residual_jacobian(model, set, &zd).transpose() * wd;
    grad.map(|g| g.eps)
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

/// A contact point's position and velocity with ∂v/∂q, what a held contact's rows need.
#[derive(Clone, Copy, Debug)]
pub struct ContactVelocity {
    /// p (m) and v = J q̇ (m/s), each `[x, z]`.
    pub p: [f64; 2],
    pub v: [f64; 2],
    /// ∂p/∂q = ∂v/∂q̇ = J, and ∂v/∂q (2×NQ each).
    pub J: SMatrix<f64, 2, NQ>,
    pub dv_dq: SMatrix<f64, 2, NQ>,
}

/// The kinematics at (q, q̇) with dual numbers over q only: half the width of
/// [`contact_derivatives`]' (v is linear in q̇, so ∂v/∂q̇ = J needs no dual part), computed once
/// for all the contact points of one collocation point.
pub struct VelocityKinematics {
    kinematics: Kinematics<DualSVec64<NQ>>,
    dq: VectorQ<DualSVec64<NQ>>,
}

impl VelocityKinematics {
    pub fn new(model: &RobotModel, q: &VectorQ, dq: &VectorQ) -> Self {
        type D = DualSVec64<NQ>;
        let qd: VectorQ<D> = VectorQ::from_fn(|i, _| D::from_re(q[i]).derivative(i));
        let dqd: VectorQ<D> = dq.map(D::from_re);
        VelocityKinematics {
            kinematics: Kinematics::new(model, &qd, &dqd),
            dq: dqd,
        }
    }

    /// Position, velocity and their Jacobians of `point`.
    pub fn contact(&self, model: &RobotModel, point: ContactPoint) -> ContactVelocity {
        let pk = self.kinematics.contact(model, point);
        let v = pk.J * self.dq;
        let mut out = ContactVelocity {
            p: [pk.p.x.re, pk.p.y.re],
            v: [v.x.re, v.y.re],
            J: pk.J.map(|x| x.re),
            dv_dq: SMatrix::zeros(),
        };
        for k in 0..2 {
            let ev = v[k].eps.unwrap_generic(Const::<NQ>, U1);
            for j in 0..NQ {
                out.dv_dq[(k, j)] = ev[j];
            }
        }
        out
    }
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

/// The reset map of Eq. (5) with its exact Jacobians. q̇⁺ and δF are linear in q̇⁻, so
/// ∂/∂q̇⁻ is the map itself applied to unit vectors (q̇⁺ = R(q) q̇⁻); ∂/∂q comes from nine
/// single-direction dual numbers through the same generic reset code.
pub fn reset_derivatives(
    model: &RobotModel,
    impact: Impact,
    q: &VectorQ,
    dq_minus: &VectorQ,
) -> Result<ResetDerivatives> {
    let singular = || SimError::Singular {
        what: "impact matrix",
        domain: impact.next_domain(),
        detail: "M or J M⁻¹ Jᵀ of the post-impact rows is not positive definite".into(),
    };
    let mut out = ResetDerivatives {
        dq_plus: VectorQ::zeros(),
        impulse: SVector::zeros(),
        ddqplus_dq: MatrixQ::zeros(),
        ddqplus_ddqminus: MatrixQ::zeros(),
        dimpulse_dq: SMatrix::zeros(),
        dimpulse_ddqminus: SMatrix::zeros(),
    };
    let dqd = dq_minus.map(Dual64::from_re);
    for j in 0..NQ {
        let qd = VectorQ::from_fn(|i, _| Dual64::new(q[i], if i == j { 1.0 } else { 0.0 }));
        let (v, f) = reset_velocity(model, impact, &qd, &dqd).ok_or_else(singular)?;
        out.ddqplus_dq.set_column(j, &v.map(|x| x.eps));
        out.dimpulse_dq.set_column(j, &f.map(|x| x.eps));
        if j == 0 {
            out.dq_plus = v.map(|x| x.re);
            out.impulse = f.map(|x| x.re);
        }
        let (vj, fj) = reset_velocity(
            model,
            impact,
            q,
            &VectorQ::from_fn(|i, _| (i == j) as u8 as f64),
        )
        .ok_or_else(singular)?;
        out.ddqplus_ddqminus.set_column(j, &vj);
        out.dimpulse_ddqminus.set_column(j, &fj);
    }
    Ok(out)
}
