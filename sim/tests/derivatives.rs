//! Every exact derivative against central finite differences.
//!
//! The base coordinates x_b, z_b, θ_b are plain coordinates (no manifold), so `z + h e_k` is the
//! right perturbation. Tolerances: central differences with step h have truncation error
//! ~h² |f'''| and rounding error ~ε |f| / h. With h = 1e-6 and |f| ≲ 1e3 that is ≲ 1e-6, so
//! entries are compared to 1e-6 · (1 + |entry|) unless a comment says otherwise. Each test first
//! asserts that the derivative it checks is not zero.
#![allow(non_snake_case)]

mod common;

use common::{random_q, random_u, random_vector, rng};
use gaitlab_sim::model::derivatives::{
    contact_derivatives, point, point_residual_hvp, point_residual_jacobian, point_residuals,
    reset_derivatives, PointVariables, VelocityKinematics,
};
use gaitlab_sim::model::kinematics::Kinematics;
use gaitlab_sim::model::reset::{reset_map, Impact};
use gaitlab_sim::topology::Domain;
use gaitlab_sim::topology::{Body, ContactPoint};
use gaitlab_sim::{RobotModel, VectorQ};
use nalgebra::{DMatrix, DVector};

const H: f64 = 1e-6;

/// Central-difference Jacobian of f at x.
fn fd_jacobian(
    f: impl Fn(&DVector<f64>) -> DVector<f64>,
    x: &DVector<f64>,
    h: f64,
) -> DMatrix<f64> {
    let m = f(x).len();
    let mut J = DMatrix::zeros(m, x.len());
    for k in 0..x.len() {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[k] += h;
        xm[k] -= h;
        J.set_column(k, &((f(&xp) - f(&xm)) / (2.0 * h)));
    }
    J
}

fn assert_close(what: &str, exact: &DMatrix<f64>, fd: &DMatrix<f64>, tol: f64) {
    assert_eq!(exact.shape(), fd.shape(), "{what}");
    assert!(exact.abs().max() > 1e-3, "{what}: derivative is zero");
    for i in 0..exact.nrows() {
        for j in 0..exact.ncols() {
            let (a, b) = (exact[(i, j)], fd[(i, j)]);
            assert!(
                (a - b).abs() <= tol * (1.0 + a.abs()),
                "{what}[{i},{j}]: exact {a}, differences {b}"
            );
        }
    }
}

fn q_of(x: &DVector<f64>) -> VectorQ {
    VectorQ::from_column_slice(&x.as_slice()[..9])
}

fn random_point(model: &RobotModel, domain: Domain, r: &mut rand::rngs::StdRng) -> PointVariables {
    let mut z = PointVariables::zeros();
    z.fixed_rows_mut::<9>(point::Q.start)
        .copy_from(&random_q(model, r));
    z.fixed_rows_mut::<9>(point::DQ.start)
        .copy_from(&random_vector::<9>(r, 2.0));
    z.fixed_rows_mut::<9>(point::DDQ.start)
        .copy_from(&random_vector::<9>(r, 5.0));
    z.fixed_rows_mut::<6>(point::U.start)
        .copy_from(&random_u(r));
    for i in 0..domain.n_rows() {
        z[point::LAMBDA.start + i] = if i % 2 == 1 { 150.0 } else { 20.0 };
    }
    z
}

#[test]
fn point_kinematics_jacobian_and_bias_match_differences() {
    let m = RobotModel::planar7();
    let mut r = rng(11);
    let q = random_q(&m, &mut r);
    let dq = random_vector::<9>(&mut r, 2.0);
    let local = [0.05, -0.1];
    for body in Body::ALL {
        let pk = Kinematics::new(&m, &q, &dq).point(body, local);
        let p = |x: &DVector<f64>| {
            let p = Kinematics::new(&m, &q_of(x), &VectorQ::zeros())
                .point(body, local)
                .p;
            DVector::from_column_slice(p.as_slice())
        };
        let x = DVector::from_column_slice(q.as_slice());
        let fd = fd_jacobian(p, &x, H);
        assert_close(
            "J",
            &DMatrix::from_column_slice(2, 9, pk.J.as_slice()),
            &fd,
            1e-6,
        );
        // J̇ q̇ = d/dt (J q̇) at fixed q̇ = (∂(J q̇)/∂q) q̇.
        let h = 1e-6;
        let jp = Kinematics::new(&m, &(q + dq * h), &dq).point(body, local).J * dq;
        let jm = Kinematics::new(&m, &(q - dq * h), &dq).point(body, local).J * dq;
        let reference = (jp - jm) / (2.0 * h);
        assert!(pk.Jdot_qdot.norm() > 1e-3);
        assert!((pk.Jdot_qdot - reference).abs().max() < 1e-6 * (1.0 + reference.norm()));
    }
}

#[test]
fn point_residual_jacobian_matches_differences_in_every_domain() {
    let m = RobotModel::planar7();
    let mut r = rng(12);
    for domain in Domain::ALL {
        let z = random_point(&m, domain, &mut r);
        let (res, jac) = point_residual_jacobian(&m, domain.contacts(), &z);
        assert!(
            (res - point_residuals(&m, domain.contacts(), &z))
                .abs()
                .max()
                < 1e-12
        );
        let f = |x: &DVector<f64>| {
            let z = PointVariables::from_column_slice(x.as_slice());
            DVector::from_column_slice(point_residuals(&m, domain.contacts(), &z).as_slice())
        };
        let fd = fd_jacobian(f, &DVector::from_column_slice(z.as_slice()), H);
        let exact = DMatrix::from_column_slice(point::NR, point::NZ, jac.as_slice());
        assert_close(&format!("{domain} ∂r/∂z"), &exact, &fd, 1e-6);
        // Every block with content is non-zero.
        for (name, cols) in [
            ("q", point::Q),
            ("dq", point::DQ),
            ("ddq", point::DDQ),
            ("u", point::U),
        ] {
            let block = exact.columns(cols.start, cols.len());
            assert!(block.abs().max() > 1e-3, "{domain}: ∂r/∂{name} is zero");
        }
        let lam = exact.columns(point::LAMBDA.start, domain.n_rows());
        assert!(lam.abs().max() > 1e-3);
    }
}

#[test]
fn point_residual_hvp_matches_differences_of_the_gradient() {
    let m = RobotModel::planar7();
    let mut r = rng(13);
    for domain in Domain::ALL {
        let z = random_point(&m, domain, &mut r);
        let w = random_vector::<{ point::NR }>(&mut r, 1.0);
        let v = random_vector::<{ point::NZ }>(&mut r, 1.0);
        let hv = point_residual_hvp(&m, domain.contacts(), &z, &w, &v);
        assert!(hv.norm() > 1e-3, "{domain}: Hv is zero");
        // ∇(wᵀr) = (∂r/∂z)ᵀ w, exact; difference it along v. h = 1e-5: rounding ~1e-16·1e3/1e-5.
        let grad = |z: &PointVariables| {
            point_residual_jacobian(&m, domain.contacts(), z)
                .1
                .transpose()
                * w
        };
        let h = 1e-5;
        let fd = (grad(&(z + v * h)) - grad(&(z - v * h))) / (2.0 * h);
        for i in 0..point::NZ {
            assert!(
                (hv[i] - fd[i]).abs() < 1e-6 * (1.0 + hv[i].abs()),
                "{domain} (Hv)[{i}]: {} vs {}",
                hv[i],
                fd[i]
            );
        }
        // The Hessian is symmetric: aᵀ(H v) = vᵀ(H a).
        let a = random_vector::<{ point::NZ }>(&mut r, 1.0);
        let ha = point_residual_hvp(&m, domain.contacts(), &z, &w, &a);
        assert!((a.dot(&hv) - v.dot(&ha)).abs() < 1e-9 * (1.0 + a.dot(&hv).abs()));
    }
}

#[test]
fn contact_derivatives_match_differences() {
    let m = RobotModel::planar7();
    let mut r = rng(14);
    let q = random_q(&m, &mut r);
    let dq = random_vector::<9>(&mut r, 2.0);
    let ddq = random_vector::<9>(&mut r, 5.0);
    for c in ContactPoint::ALL {
        let d = contact_derivatives(&m, c, &q, &dq, &ddq);
        // Stack x = [q, q̇, q̈] and f = [p, v, a].
        let f = |x: &DVector<f64>| {
            let s = x.as_slice();
            let (q, dq, ddq) = (
                VectorQ::from_column_slice(&s[..9]),
                VectorQ::from_column_slice(&s[9..18]),
                VectorQ::from_column_slice(&s[18..]),
            );
            let pk = Kinematics::new(&m, &q, &dq).contact(&m, c);
            let v = pk.J * dq;
            let a = pk.J * ddq + pk.Jdot_qdot;
            DVector::from_vec(vec![pk.p.x, pk.p.y, v.x, v.y, a.x, a.y])
        };
        let mut x = DVector::zeros(27);
        x.rows_mut(0, 9).copy_from(&q);
        x.rows_mut(9, 9).copy_from(&dq);
        x.rows_mut(18, 9).copy_from(&ddq);
        let fd = fd_jacobian(f, &x, H);
        let mut exact = DMatrix::zeros(6, 27);
        let put =
            |e: &mut DMatrix<f64>, row: usize, col: usize, b: &nalgebra::SMatrix<f64, 2, 9>| {
                e.view_mut((row, col), (2, 9)).copy_from(b)
            };
        put(&mut exact, 0, 0, &d.J);
        put(&mut exact, 2, 0, &d.dv_dq);
        put(&mut exact, 2, 9, &d.J);
        put(&mut exact, 4, 0, &d.da_dq);
        put(&mut exact, 4, 9, &d.da_ddq);
        put(&mut exact, 4, 18, &d.J);
        assert_close(&format!("{c:?}"), &exact, &fd, 1e-6);
        assert!(d.dv_dq.abs().max() > 1e-3 && d.da_ddq.abs().max() > 1e-3);
    }
}

/// The held-contact kinematics (dual numbers over q only): p, v and their Jacobians against
/// central differences of the plain kinematics, for every contact point (H = 1e-6 on O(1)
/// angles gives truncation O(H²) and rounding O(ε/H) ≈ 1e-10, so 1e-6 is a wide margin).
#[test]
fn velocity_kinematics_match_differences() {
    let m = RobotModel::planar7();
    let mut r = rng(16);
    let q = random_q(&m, &mut r);
    let dq = random_vector::<9>(&mut r, 2.0);
    let kin = VelocityKinematics::new(&m, &q, &dq);
    for c in ContactPoint::ALL {
        let d = kin.contact(&m, c);
        let f = |x: &DVector<f64>| {
            let s = x.as_slice();
            let (q, dq) = (
                VectorQ::from_column_slice(&s[..9]),
                VectorQ::from_column_slice(&s[9..]),
            );
            let pk = Kinematics::new(&m, &q, &dq).contact(&m, c);
            let v = pk.J * dq;
            DVector::from_vec(vec![pk.p.x, pk.p.y, v.x, v.y])
        };
        let mut x = DVector::zeros(18);
        x.rows_mut(0, 9).copy_from(&q);
        x.rows_mut(9, 9).copy_from(&dq);
        let values = f(&x);
        assert_eq!(
            [values[0], values[1], values[2], values[3]],
            [d.p[0], d.p[1], d.v[0], d.v[1]]
        );
        let mut exact = DMatrix::zeros(4, 18);
        exact.view_mut((0, 0), (2, 9)).copy_from(&d.J);
        exact.view_mut((2, 0), (2, 9)).copy_from(&d.dv_dq);
        exact.view_mut((2, 9), (2, 9)).copy_from(&d.J);
        assert_close(&format!("{c:?}"), &exact, &fd_jacobian(f, &x, H), 1e-6);
        assert!(d.dv_dq.abs().max() > 1e-3, "{c:?}: ∂v/∂q is zero");
    }
}

#[test]
fn reset_derivatives_match_differences() {
    let m = RobotModel::planar7();
    let mut r = rng(15);
    for impact in [Impact::HeelStrike, Impact::ToeStrike] {
        let q = random_q(&m, &mut r);
        let dq = random_vector::<9>(&mut r, 2.0);
        let d = reset_derivatives(&m, impact, &q, &dq).unwrap();
        let p = impact.held().rows.len();
        let f = |x: &DVector<f64>| {
            let s = x.as_slice();
            let out = reset_map(
                &m,
                impact,
                &VectorQ::from_column_slice(&s[..9]),
                &VectorQ::from_column_slice(&s[9..]),
            )
            .unwrap();
            let mut v = out.dq_plus.as_slice().to_vec();
            v.extend_from_slice(out.impulse.as_slice());
            DVector::from_vec(v)
        };
        let mut x = DVector::zeros(18);
        x.rows_mut(0, 9).copy_from(&q);
        x.rows_mut(9, 9).copy_from(&dq);
        let fd = fd_jacobian(f, &x, H);
        let mut exact = DMatrix::zeros(9 + p, 18);
        exact.view_mut((0, 0), (9, 9)).copy_from(&d.ddqplus_dq);
        exact
            .view_mut((0, 9), (9, 9))
            .copy_from(&d.ddqplus_ddqminus);
        exact
            .view_mut((9, 0), (p, 9))
            .copy_from(&d.dimpulse_dq.rows(0, p));
        exact
            .view_mut((9, 9), (p, 9))
            .copy_from(&d.dimpulse_ddqminus.rows(0, p));
        assert_close(&format!("{impact:?}"), &exact, &fd, 1e-6);
        assert!(d.ddqplus_dq.abs().max() > 1e-3, "∂q̇⁺/∂q is zero");
        assert!(
            (d.dq_plus - reset_map(&m, impact, &q, &dq).unwrap().dq_plus)
                .abs()
                .max()
                < 1e-12
        );
    }
}
