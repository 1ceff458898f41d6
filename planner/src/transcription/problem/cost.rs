//! The cost ∫‖u‖²dt / L and the problem as an [`Nlp`]: bounds, objective, gradient and the
//! constraint rows with their Jacobian and Hessian blocks.

use super::*;

impl GaitProblem {
    /// The cost ∫‖u‖²dt / L (Simpson per interval), J = Σ_p c_p T_d ‖u_p‖² / L, c_p = w_p / N.
    pub(super) fn cost_terms(&self) -> Vec<(usize, usize, f64)> {
        let mut out = Vec::new();
        for d in &self.layout.domains {
            let n = d.intervals as f64;
            for p in 0..d.points.len() {
                out.push((d.u(p, 0), d.duration, simpson_weight(p, d.last()) / n));
            }
        }
        out
    }
}

impl Nlp for GaitProblem {
    fn n(&self) -> usize {
        self.layout.n
    }
    fn n_eq(&self) -> usize {
        self.n_eq
    }
    fn n_ineq(&self) -> usize {
        self.n_ineq
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.layout.n;
        let (mut lo, mut hi) = (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]);
        let joints = self.model.joint_limits_q();
        let torques = self
            .model
            .torque_limits_u()
            .map(|t| t * (1.0 - self.margins.torque));
        for d in &self.layout.domains {
            for p in 0..d.points.len() {
                for i in 0..6 {
                    let knee = if i == 1 || i == 4 {
                        self.margins.knee
                    } else {
                        0.0
                    };
                    lo[d.q(p, 3 + i)] = joints[i][0] + self.margins.joint.max(knee);
                    hi[d.q(p, 3 + i)] = joints[i][1] - self.margins.joint;
                    lo[d.u(p, i)] = -torques[i];
                    hi[d.u(p, i)] = torques[i];
                }
                for k in d.domain.contacts().normal_rows() {
                    // The FA heel's normal force is fixed by its guard row at the last point.
                    if !(d.domain == Domain::FA && p == d.last() && k == FA_GUARD_ROW) {
                        lo[d.lambda(p, k)] = 0.0;
                    }
                }
            }
            let [a, b] = self.duration_bounds[d.domain];
            lo[d.duration] = a;
            hi[d.duration] = b;
        }
        for k in TOE_STRIKE_CONTACTS.normal_rows() {
            lo[self.layout.impulse_toe + k] = 0.0;
        }
        lo[self.layout.step_length] = self.step_length_bounds[0];
        hi[self.layout.step_length] = self.step_length_bounds[1];
        (lo, hi)
    }
    fn objective(&self, x: &[f64]) -> f64 {
        let l = x[self.layout.step_length];
        self.cost_terms()
            .iter()
            .map(|&(u, t, c)| c * x[t] * (0..6).map(|i| x[u + i] * x[u + i]).sum::<f64>() / l)
            .sum()
    }
    fn gradient(&self, x: &[f64], g: &mut [f64]) {
        g.iter_mut().for_each(|v| *v = 0.0);
        let li = self.layout.step_length;
        let l = x[li];
        for (u, t, c) in self.cost_terms() {
            let uu: f64 = (0..6).map(|i| x[u + i] * x[u + i]).sum();
            for i in 0..6 {
                g[u + i] += 2.0 * c * x[t] * x[u + i] / l;
            }
            g[t] += c * uu / l;
            g[li] -= c * x[t] * uu / (l * l);
        }
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        let mut v = Vec::with_capacity(g.len());
        self.rows(x, &mut v, Entries::None);
        g.copy_from_slice(&v);
    }
    fn jacobian_pattern(&self) -> Arc<[(usize, usize)]> {
        Arc::clone(&self.jacobian_pattern)
    }
    fn jacobian_values(&self, x: &[f64], values: &mut [f64]) {
        let mut g = Vec::with_capacity(self.n_eq + self.n_ineq);
        let out = Entries::Values {
            out: values,
            next: 0,
            pattern: &self.jacobian_pattern,
        };
        self.rows(x, &mut g, out);
    }
    /// The exact Hessian of the cost; the constraints' curvature comes from the quasi-Newton
    /// elements.
    fn hessian(&self, x: &[f64], sigma: f64, _w: &[f64], blocks: &mut Vec<HessianBlock>) {
        let li = self.layout.step_length;
        let l = x[li];
        for (u, t, c) in self.cost_terms() {
            let T = x[t];
            let uu: f64 = (0..6).map(|i| x[u + i] * x[u + i]).sum();
            let mut h = DMatrix::zeros(8, 8);
            for i in 0..6 {
                h[(i, i)] = 2.0 * c * T / l;
                h[(i, 6)] = 2.0 * c * x[u + i] / l;
                h[(i, 7)] = -2.0 * c * T * x[u + i] / (l * l);
                h[(6, i)] = h[(i, 6)];
                h[(7, i)] = h[(i, 7)];
            }
            h[(6, 7)] = -c * uu / (l * l);
            h[(7, 6)] = h[(6, 7)];
            h[(7, 7)] = 2.0 * c * T * uu / (l * l * l);
            let mut indices: Vec<usize> = (0..6).map(|i| u + i).collect();
            indices.push(t);
            indices.push(li);
            blocks.push(HessianBlock {
                indices,
                values: h * sigma,
            });
        }
    }
    fn quasi_newton_elements(&self) -> Vec<Option<usize>> {
        self.elements.clone()
    }
    /// The outputs are affine in α; leaving α out of the quasi-Newton blocks loses only the
    /// α–q cross curvature and keeps each point's block from coupling the whole domain.
    fn quasi_newton_column(&self, j: usize) -> bool {
        !self
            .layout
            .domains
            .iter()
            .any(|d| j >= d.alpha && j < d.alpha + d.alpha_rows * d.alpha_len)
    }
}
