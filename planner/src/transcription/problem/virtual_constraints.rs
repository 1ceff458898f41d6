//! The virtual-constraint rows: y = ẏ = ÿ = 0 at every point with x_d(t) = v t + x_0 (impact
//! invariance, Eq. 12, at a domain's first point).

use super::*;

/// (y, ẏ, ÿ) of every output of a domain.
type OutputTriple = (OutputVector, OutputVector, OutputVector);

impl GaitProblem {
    /// Time of point p of domain d: t = Σ_{d' < d} T_d' + p/(2N) T_d.
    pub(super) fn time_coefficients(&self, d: Domain, p: usize) -> Vec<(usize, f64)> {
        let n = self.layout.domain(d).intervals as f64;
        Domain::ALL
            .iter()
            .take(d as usize + 1)
            .map(|&k| {
                let c = if k == d { p as f64 / (2.0 * n) } else { 1.0 };
                (self.layout.domain(k).duration, c)
            })
            .collect()
    }

    /// The virtual constraints' rows. Dual numbers over q, q̇, θ⁺, θ⁻ and t (21 directions): ÿ is
    /// affine in q̈ with ∂ÿ/∂q̈ = H, which needs no dual part, and α enters affinely (below).
    pub(super) fn output_rows(&self, x: &[f64], rows: &mut Rows) {
        let alphas: Vec<Vec<Vec<f64>>> = self
            .layout
            .domains
            .iter()
            .map(|d| {
                (0..d.alpha_rows)
                    .map(|r| (0..d.alpha_len).map(|k| x[d.alpha_index(r, k)]).collect())
                    .collect()
            })
            .collect();
        if !rows.derivatives() {
            for (d, alpha) in self.layout.domains.iter().zip(&alphas) {
                for p in 0..d.points.len() {
                    let tc = self.time_coefficients(d.domain, p);
                    let t: f64 = tc.iter().map(|&(i, c)| c * x[i]).sum();
                    rows.at(RowPlace::point(d, p));
                    self.output_values(x, d, p, t, alpha, rows);
                }
            }
            return;
        }
        // The points' rows are independent: computed on both threads, pushed in order.
        let points: Vec<(usize, usize)> = (0..self.layout.domains.len())
            .flat_map(|k| (0..self.layout.domains[k].points.len()).map(move |p| (k, p)))
            .collect();
        let per_point: Vec<PointRows> = points
            .par_iter()
            .with_min_len(8)
            .map(|&(k, p)| self.output_point_rows(x, &self.layout.domains[k], p, &alphas[k]))
            .collect();
        for (&(k, p), point_rows) in points.iter().zip(per_point) {
            rows.at(RowPlace::point(&self.layout.domains[k], p));
            rows.nonlinear();
            point_rows.push_onto(rows);
        }
    }

    /// The virtual-constraint rows of point p (y, ẏ, ÿ of every output, less those that repeat
    /// OA's end) with their Jacobian entries.
    pub(super) fn output_point_rows(
        &self,
        x: &[f64],
        d: &DomainLayout,
        p: usize,
        alpha: &[Vec<f64>],
    ) -> PointRows {
        type D = DualSVec64<21>;
        let dom = d.domain;
        let skip = tracks_global_position(dom) as usize;
        let n_out = d.alpha_rows + skip;
        let tc = self.time_coefficients(dom, p);
        let t: f64 = tc.iter().map(|&(i, c)| c * x[i]).sum();
        let var = |i: usize, dir: usize| D::from_re(x[i]).derivative(dir);
        let q: VectorQ<D> = VectorQ::from_fn(|i, _| var(d.q(p, i), i));
        let dq: VectorQ<D> = VectorQ::from_fn(|i, _| var(d.dq(p, i), 9 + i));
        let ddq: VectorQ<D> = VectorQ::from_fn(|i, _| D::from_re(x[d.ddq(p, i)]));
        let range = (var(d.theta_plus, 18), var(d.theta_minus, 19));
        let td = D::from_re(t).derivative(20);
        let xd = DesiredPosition::walking(self.speed, self.x0, td);
        let out = outputs_at(&self.model, dom, alpha, range, &q, &dq, &xd);
        let ddy = out.H * ddq + out.drift;
        let (base, unit) = self.unit_alpha_outputs(x, d, p, t);
        let mut point_rows = PointRows::default();
        // (kind 0: y, 1: ẏ, 2: ÿ)
        for kind in 0..3 {
            for i in 0..n_out {
                let v = match kind {
                    0 => out.y[i],
                    1 => out.dy[i],
                    _ => ddy[i],
                };
                let eps = v.eps.unwrap_generic(nalgebra::Const::<21>, nalgebra::U1);
                let e = &mut point_rows.entries;
                for j in 0..9 {
                    let by_ddq = if kind == 2 { out.H[(i, j)].re } else { 0.0 };
                    e.push((d.q(p, j), eps[j]));
                    e.push((d.dq(p, j), eps[9 + j]));
                    e.push((d.ddq(p, j), by_ddq));
                }
                e.push((d.theta_plus, eps[18]));
                e.push((d.theta_minus, eps[19]));
                for &(ti, c) in &tc {
                    e.push((ti, eps[20] * c));
                }
                if i >= skip {
                    for (k, unit_k) in unit.iter().enumerate() {
                        let pick = |o: &(OutputVector, OutputVector, OutputVector)| {
                            let (y, dy, ddy) = o;
                            match kind {
                                0 => y[i],
                                1 => dy[i],
                                _ => ddy[i],
                            }
                        };
                        e.push((d.alpha_index(i - skip, k), pick(unit_k) - pick(&base)));
                    }
                }
                point_rows.finish(v.re);
            }
        }
        point_rows
    }

    /// The outputs (y, ẏ, ÿ) at point p (time t) with α = 0 and, for each coefficient k, with
    /// α_{i,k} = 1 for every row i: the outputs are affine in α, so the differences give
    /// ∂/∂α_{i,k} exactly.
    fn unit_alpha_outputs(
        &self,
        x: &[f64],
        d: &DomainLayout,
        p: usize,
        t: f64,
    ) -> (OutputTriple, Vec<OutputTriple>) {
        let f64_out = |a: &[Vec<f64>]| self.output_values_at(x, d, p, t, a);
        let zero = vec![vec![0.0; d.alpha_len]; d.alpha_rows];
        let base = f64_out(&zero);
        let unit: Vec<_> = (0..d.alpha_len)
            .map(|k| {
                let a: Vec<Vec<f64>> = (0..d.alpha_rows)
                    .map(|_| {
                        (0..d.alpha_len)
                            .map(|j| if j == k { 1.0 } else { 0.0 })
                            .collect()
                    })
                    .collect();
                f64_out(&a)
            })
            .collect();
        (base, unit)
    }

    /// (y, ẏ, ÿ) of the outputs at point p (time t) with coefficients α, in f64.
    pub(super) fn output_values_at(
        &self,
        x: &[f64],
        d: &DomainLayout,
        p: usize,
        t: f64,
        alpha: &[Vec<f64>],
    ) -> (OutputVector, OutputVector, OutputVector) {
        let xd = DesiredPosition::walking(self.speed, self.x0, t);
        let range = (x[d.theta_plus], x[d.theta_minus]);
        let (q, dq) = (self.q_at(x, d, p), self.dq_at(x, d, p));
        let o = outputs_at(&self.model, d.domain, alpha, range, &q, &dq, &xd);
        let ddq = VectorQ::from_column_slice(&x[d.part(p, point::DDQ)]);
        (o.y, o.dy, o.H * ddq + o.drift)
    }

    /// [`GaitProblem::output_rows`]' values at point p, without derivatives: the same rows in
    /// the same order.
    pub(super) fn output_values(
        &self,
        x: &[f64],
        d: &DomainLayout,
        p: usize,
        t: f64,
        alpha: &[Vec<f64>],
        rows: &mut Rows,
    ) {
        let n_out = d.alpha_rows + tracks_global_position(d.domain) as usize;
        let (y, dy, ddy) = self.output_values_at(x, d, p, t, alpha);
        rows.nonlinear();
        for values in [y, dy, ddy].iter() {
            for &v in values.iter().take(n_out) {
                rows.push(v, &[]);
            }
        }
    }
}
