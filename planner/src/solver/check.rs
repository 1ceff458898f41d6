//! Central finite-difference checks of an [`Nlp`]'s derivatives: gradient, constraint
//! Jacobian and Lagrangian Hessian (as the sum of its blocks), for tests and for users who
//! write their own problems.

use crate::solver::nlp::{HessianBlock, Jacobian, Nlp};

/// Largest discrepancy of each derivative, relative to 1 + |exact entry|, and the largest
/// exact entry (to see that the derivative is not zero).
#[derive(Clone, Copy, Debug)]
pub struct DerivativeCheck {
    pub gradient_error: f64,
    pub jacobian_error: f64,
    pub hessian_error: f64,
    pub jacobian_max: f64,
    pub hessian_max: f64,
}

fn dense_jacobian(nlp: &dyn Nlp, x: &[f64]) -> Vec<Vec<f64>> {
    let m = nlp.n_eq() + nlp.n_ineq();
    let mut jac = vec![vec![0.0; nlp.n()]; m];
    for (i, j, v) in Jacobian::at(nlp, x).triplets() {
        jac[i][j] += v;
    }
    jac
}

fn dense_hessian(nlp: &dyn Nlp, x: &[f64], w: &[f64]) -> Vec<Vec<f64>> {
    let n = nlp.n();
    let mut blocks: Vec<HessianBlock> = Vec::new();
    nlp.hessian(x, 1.0, w, &mut blocks);
    let mut h = vec![vec![0.0; n]; n];
    for b in &blocks {
        for (a, &r) in b.indices.iter().enumerate() {
            for (c, &s) in b.indices.iter().enumerate() {
                h[r][s] += b.values[(a, c)];
            }
        }
    }
    h
}

/// Compares the derivatives at `x` (Lagrangian weights `w`) with central differences of step h.
pub fn check_derivatives(nlp: &dyn Nlp, x: &[f64], w: &[f64], h: f64) -> DerivativeCheck {
    let (n, m) = (nlp.n(), nlp.n_eq() + nlp.n_ineq());
    let mut grad = vec![0.0; n];
    nlp.gradient(x, &mut grad);
    let jac = dense_jacobian(nlp, x);
    let hess = dense_hessian(nlp, x, w);
    let lagrangian_gradient = |x: &[f64]| -> Vec<f64> {
        let mut g = vec![0.0; n];
        nlp.gradient(x, &mut g);
        for (i, row) in dense_jacobian(nlp, x).iter().enumerate() {
            for j in 0..n {
                g[j] += w[i] * row[j];
            }
        }
        g
    };
    let mut out = DerivativeCheck {
        gradient_error: 0.0,
        jacobian_error: 0.0,
        hessian_error: 0.0,
        jacobian_max: 0.0,
        hessian_max: 0.0,
    };
    let rel = |exact: f64, fd: f64| (exact - fd).abs() / (1.0 + exact.abs());
    for k in 0..n {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[k] += h;
        xm[k] -= h;
        let dfd = (nlp.objective(&xp) - nlp.objective(&xm)) / (2.0 * h);
        out.gradient_error = out.gradient_error.max(rel(grad[k], dfd));
        let (mut gp, mut gm) = (vec![0.0; m], vec![0.0; m]);
        nlp.constraints(&xp, &mut gp);
        nlp.constraints(&xm, &mut gm);
        for i in 0..m {
            let fd = (gp[i] - gm[i]) / (2.0 * h);
            out.jacobian_error = out.jacobian_error.max(rel(jac[i][k], fd));
            out.jacobian_max = out.jacobian_max.max(jac[i][k].abs());
        }
        let (lp, lm) = (lagrangian_gradient(&xp), lagrangian_gradient(&xm));
        for j in 0..n {
            let fd = (lp[j] - lm[j]) / (2.0 * h);
            out.hessian_error = out.hessian_error.max(rel(hess[j][k], fd));
            out.hessian_max = out.hessian_max.max(hess[j][k].abs());
        }
    }
    out
}
