//! Rigid-body dynamics: M(q), c(q, q̇), the constrained dynamics of each domain (Eqs. 2–4).
//!
//! With every body's COM Jacobian J_b (2×NQ) and pitch selector S_b (φ_b = S_b q):
//! - M = Σ_b m_b J_bᵀ J_b + I_b S_bᵀ S_b,
//! - c = Σ_b m_b J_bᵀ (J̇_b q̇ + g e_z)  (planar bodies have no gyroscopic term),
//!
//! so the inverse dynamics M q̈ + c is Σ_b m_b J_bᵀ (a_b + g e_z) + I_b S_bᵀ φ̈_b.
#![allow(non_snake_case)]

use nalgebra::{Cholesky, Const, SMatrix, SVector, Vector2};

use crate::error::{Result, SimError};
use crate::model::kinematics::{
    body_com, body_inertia, cst, perp, pitch_selector, Kinematics, PointKinematics,
};
use crate::model::robot::RobotModel;
use crate::topology::{Body, VectorQ, VectorU, NQ, NU};
use crate::topology::{ContactSet, Domain, MAX_ROWS};
use crate::Scalar;

/// NQ×NQ matrix.
pub type MatrixQ<T = f64> = SMatrix<T, NQ, NQ>;
/// The actuation matrix shape, NQ×NU.
pub type MatrixQU<T = f64> = SMatrix<T, NQ, NU>;

/// Actuation matrix B = [0₃ₓ₆; I₆] (SPEC §2).
pub fn actuation_matrix<T: Scalar>() -> MatrixQU<T> {
    let mut B = MatrixQU::<T>::zeros();
    for i in 0..NU {
        B[(3 + i, i)] = T::one();
    }
    B
}

/// B u (dim NQ).
pub fn actuate<T: Scalar>(u: &VectorU<T>) -> VectorQ<T> {
    let mut f = VectorQ::<T>::zeros();
    f.fixed_rows_mut::<NU>(3).copy_from(u);
    f
}

/// COM kinematics of the seven bodies, order of [`Body::ALL`].
fn com_points<T: Scalar>(model: &RobotModel, kin: &Kinematics<T>) -> [PointKinematics<T>; 7] {
    Body::ALL.map(|b| kin.com(model, b))
}

/// M(q) (NQ×NQ, symmetric positive definite) and c(q, q̇) (dim NQ): Eq. (2). A body's COM
/// Jacobian has at most six non-zero columns: (1, 0) for x_b, (0, 1) for z_b and perp(W_d) for
/// each angle of its chain (see [`crate::model::kinematics::Chain`]), so the sums run over those only.
pub fn mass_matrix_and_bias<T: Scalar>(
    model: &RobotModel,
    kin: &Kinematics<T>,
) -> (MatrixQ<T>, VectorQ<T>) {
    let g: T = cst(model.gravity);
    let mut M = MatrixQ::<T>::zeros();
    let mut c = VectorQ::<T>::zeros();
    for body in Body::ALL {
        let (m, I) = body_inertia(model, body);
        let (m, I): (T, T) = (cst(m), cst(I));
        let chain = kin.chain(body, body_com(model, body));
        let tails = chain.tail_sums();
        let mut cols = [(0usize, Vector2::x()); 6];
        cols[1] = (1, Vector2::y());
        let mut n = 2;
        for &(j, d) in chain.coords() {
            cols[n] = (j, perp(&tails[d]));
            n += 1;
        }
        let mut a0 = Vector2::new(T::zero(), g);
        for k in 0..chain.len {
            a0 -= chain.w[k] * (chain.rate[k] * chain.rate[k]);
        }
        for x in 0..n {
            let (i, Ji) = cols[x];
            c[i] += m * Ji.dot(&a0);
            for (y, &(j, Jj)) in cols.iter().enumerate().take(n).skip(x) {
                let mut v = m * Ji.dot(&Jj);
                if x >= 2 && y >= 2 {
                    v += I;
                }
                M[(i, j)] += v;
            }
        }
    }
    M.fill_lower_triangle_with_upper_triangle();
    (M, c)
}

/// Inverse dynamics M(q) q̈ + c(q, q̇) (dim NQ) without forming M.
pub fn inverse_dynamics<T: Scalar>(
    model: &RobotModel,
    kin: &Kinematics<T>,
    ddq: &VectorQ<T>,
) -> VectorQ<T> {
    let g: T = cst(model.gravity);
    let mut tau = VectorQ::<T>::zeros();
    for (body, com) in Body::ALL.iter().zip(com_points(model, kin)) {
        let (m, I) = body_inertia(model, *body);
        let a = com.J * ddq + com.Jdot_qdot + Vector2::new(T::zero(), g);
        tau.gemv_tr(cst(m), &com.J, &a, T::one());
        let s = pitch_selector(*body);
        let mut phi_dd = T::zero();
        for i in 0..NQ {
            if s[i] {
                phi_dd += ddq[i];
            }
        }
        let Iphi: T = phi_dd * cst(I);
        for i in 0..NQ {
            if s[i] {
                tau[i] += Iphi;
            }
        }
    }
    tau
}

/// Kinetic energy ½ q̇ᵀ M q̇ (J).
pub fn kinetic_energy(model: &RobotModel, q: &VectorQ, dq: &VectorQ) -> f64 {
    let kin = Kinematics::new(model, q, dq);
    let (M, _) = mass_matrix_and_bias(model, &kin);
    0.5 * dq.dot(&(M * dq))
}

/// Potential energy Σ m g z_com (J).
pub fn potential_energy(model: &RobotModel, q: &VectorQ) -> f64 {
    let kin = Kinematics::new(model, q, &VectorQ::zeros());
    Body::ALL
        .iter()
        .map(|&b| body_inertia(model, b).0 * model.gravity * kin.com(model, b).p.y)
        .sum()
}

/// Held-row Jacobian J_h (NH×NQ) and bias J̇_h q̇ (dim NH) of a contact set.
pub fn held_rows<T: Scalar, const NH: usize>(
    model: &RobotModel,
    kin: &Kinematics<T>,
    set: &ContactSet,
) -> (SMatrix<T, NH, NQ>, SVector<T, NH>) {
    debug_assert_eq!(set.rows.len(), NH);
    let mut J = SMatrix::<T, NH, NQ>::zeros();
    let mut b = SVector::<T, NH>::zeros();
    // Rows come in (x, z) pairs per point: each point's kinematics is evaluated once.
    let mut point = None;
    let mut pk = PointKinematics::<T> {
        p: Vector2::zeros(),
        J: SMatrix::zeros(),
        Jdot_qdot: Vector2::zeros(),
    };
    for (i, r) in set.rows.iter().enumerate() {
        if point != Some(r.point) {
            pk = kin.contact(model, r.point);
            point = Some(r.point);
        }
        let k = match r.axis {
            crate::topology::Axis::X => 0,
            crate::topology::Axis::Z => 1,
        };
        J.set_row(i, &pk.J.row(k));
        b[i] = pk.Jdot_qdot[k];
    }
    (J, b)
}

/// Values on the held rows of a contact set (forces λ or impulses δF), in the set's row order:
/// per contact point tangential x then normal z (SPEC §3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowValues {
    len: usize,
    values: [f64; MAX_ROWS],
}

impl RowValues {
    pub fn from_slice(v: &[f64]) -> Self {
        let mut values = [0.0; MAX_ROWS];
        values[..v.len()].copy_from_slice(v);
        RowValues {
            len: v.len(),
            values,
        }
    }
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

/// Outcome of the constrained forward dynamics of a domain.
#[derive(Clone, Copy, Debug)]
pub struct ConstrainedDynamics {
    /// q̈ (dim NQ).
    pub ddq: VectorQ,
    /// Contact forces λ on the domain's rows (dim n_h).
    pub lambda: RowValues,
}

/// Solves `M q̈ + c = B u + J_hᵀ λ`, `J_h q̈ + J̇_h q̇ = 0` for a domain (Eqs. 2–3) by the
/// Schur complement: λ = (J M⁻¹ Jᵀ)⁻¹ (−J̇q̇ − J M⁻¹ (Bu − c)), q̈ = M⁻¹ (Bu − c + Jᵀλ).
pub fn constrained_dynamics(
    model: &RobotModel,
    domain: Domain,
    q: &VectorQ,
    dq: &VectorQ,
    u: &VectorU,
) -> Result<ConstrainedDynamics> {
    let kin = Kinematics::new(model, q, dq);
    match domain {
        Domain::FA => HeldDynamics::<3>::new(model, &kin, domain)?.solve(u),
        Domain::UA => HeldDynamics::<2>::new(model, &kin, domain)?.solve(u),
        Domain::OA => HeldDynamics::<4>::new(model, &kin, domain)?.solve(u),
    }
}

/// What the dynamics of a domain with NH held rows needs at one state, factored once: M, c,
/// the Cholesky factor of M, the held rows J_h (NH×NQ), J̇_h q̇ and M⁻¹ J_hᵀ (NQ×NH). The
/// reduced dynamics (Eq. 4) and the constrained dynamics under any u both come from it.
#[derive(Clone, Debug)]
pub struct HeldDynamics<const NH: usize> {
    domain: Domain,
    pub M: MatrixQ,
    pub c: VectorQ,
    pub chol: Cholesky<f64, Const<NQ>>,
    pub J: SMatrix<f64, NH, NQ>,
    pub jdq: SVector<f64, NH>,
    pub MinvJt: SMatrix<f64, NQ, NH>,
}

impl<const NH: usize> HeldDynamics<NH> {
    /// Factors the dynamics of `domain` (which holds NH rows) at the state of `kin`.
    pub fn new(model: &RobotModel, kin: &Kinematics, domain: Domain) -> Result<Self> {
        let (M, c) = mass_matrix_and_bias(model, kin);
        let (J, jdq) = held_rows::<f64, NH>(model, kin, domain.contacts());
        let chol = cholesky(&M, domain)?;
        let MinvJt = chol.solve(&J.transpose());
        Ok(HeldDynamics {
            domain,
            M,
            c,
            chol,
            J,
            jdq,
            MinvJt,
        })
    }

    /// q̈ and λ under torques u (Eqs. 2–3), by the Schur complement.
    pub fn solve(&self, u: &VectorU) -> Result<ConstrainedDynamics> {
        let tau = actuate(u) - self.c;
        let a_free = self.chol.solve(&tau);
        let G = self.J * self.MinvJt;
        let gchol =
            Cholesky::<f64, Const<NH>>::new(G).ok_or_else(|| dependent_rows(self.domain))?;
        let lambda = gchol.solve(&(-self.jdq - self.J * a_free));
        Ok(ConstrainedDynamics {
            ddq: a_free + self.MinvJt * lambda,
            lambda: RowValues::from_slice(lambda.as_slice()),
        })
    }

    /// The dynamics with the contact forces eliminated, Eq. (4).
    pub fn reduced(&self) -> Result<ReducedDynamics> {
        let Lambda = (self.J * self.MinvJt)
            .try_inverse()
            .ok_or_else(|| dependent_rows(self.domain))?;
        // P = I − Jᵀ Λ J M⁻¹ = I − Jᵀ Λ (M⁻¹ Jᵀ)ᵀ (M symmetric).
        let JtL = self.J.transpose() * Lambda;
        let P = MatrixQ::identity() - JtL * self.MinvJt.transpose();
        Ok(ReducedDynamics {
            M: self.M,
            c_bar: P * self.c + JtL * self.jdq,
            B_bar: P * actuation_matrix::<f64>(),
        })
    }
}

pub(crate) fn cholesky(M: &MatrixQ, domain: Domain) -> Result<Cholesky<f64, Const<NQ>>> {
    Cholesky::new(*M).ok_or_else(|| SimError::Singular {
        what: "mass matrix",
        domain,
        detail: "M(q) is not positive definite".into(),
    })
}

pub(crate) fn dependent_rows(domain: Domain) -> SimError {
    SimError::Singular {
        what: "contact Jacobian",
        domain,
        detail: "J M⁻¹ Jᵀ is not positive definite (dependent held rows)".into(),
    }
}

/// The dynamics with contact forces eliminated, Eq. (4): `M q̈ + c̄ = B̄ u` with
/// B̄ = P B, c̄ = P c + J_hᵀ Λ J̇_h q̇, P = I − J_hᵀ Λ J_h M⁻¹, Λ = (J_h M⁻¹ J_hᵀ)⁻¹.
#[derive(Clone, Copy, Debug)]
pub struct ReducedDynamics {
    /// M(q), NQ×NQ.
    pub M: MatrixQ,
    /// c̄(q, q̇), dim NQ.
    pub c_bar: VectorQ,
    /// B̄(q), NQ×NU.
    pub B_bar: MatrixQU,
}

/// Eq. (4) for a domain at (q, q̇).
pub fn reduced_dynamics(
    model: &RobotModel,
    domain: Domain,
    q: &VectorQ,
    dq: &VectorQ,
) -> Result<ReducedDynamics> {
    let kin = Kinematics::new(model, q, dq);
    match domain {
        Domain::FA => HeldDynamics::<3>::new(model, &kin, domain)?.reduced(),
        Domain::UA => HeldDynamics::<2>::new(model, &kin, domain)?.reduced(),
        Domain::OA => HeldDynamics::<4>::new(model, &kin, domain)?.reduced(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::kinematics::standing_configuration;

    #[test]
    fn standing_weight_is_carried_by_the_flat_foot() {
        let m = RobotModel::planar7();
        let q = standing_configuration(&m);
        let dq = VectorQ::zeros();
        // Hold the joints still: u = gravity torques found from the FA dynamics itself are not
        // independent, so use zero torque and check the totals instead.
        let out = constrained_dynamics(&m, Domain::FA, &q, &dq, &VectorU::zeros()).unwrap();
        let l = out.lambda.as_slice();
        // Vertical force balance: Σλ_z = m_total (g + z̈_com); the COM moves, so check through
        // the momentum identity: Σ m_b a_b,z = Σλ_z − m g.
        let kin = Kinematics::new(&m, &q, &dq);
        let ma: f64 = Body::ALL
            .iter()
            .map(|&b| {
                let pk = kin.com(&m, b);
                body_inertia(&m, b).0 * (pk.J * out.ddq + pk.Jdot_qdot).y
            })
            .sum();
        let weight = m.total_mass() * m.gravity;
        assert!((l[1] + l[2] - weight - ma).abs() < 1e-9 * weight);
    }
}
