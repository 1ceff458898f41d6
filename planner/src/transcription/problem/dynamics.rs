//! Rows of the motion within a domain: the full-order dynamics and held-contact
//! accelerations at every point, UA's Hermite–Simpson defects, held contacts fixed and at rest,
//! and FA → UA continuity.

use super::*;

impl GaitProblem {
    pub(super) fn dynamics_rows(&self, x: &[f64], rows: &mut Rows) {
        for d in &self.layout.domains {
            for p in 0..d.points.len() {
                rows.at(RowPlace::point(d, p));
                let z = self.z_at(x, d, p);
                if !rows.derivatives() {
                    let r = point_residuals(&self.model, d.domain.contacts(), &z);
                    rows.nonlinear();
                    for i in 0..9 + d.n_rows {
                        rows.push(r[i], &[]);
                    }
                    continue;
                }
                let (r, jac) = point_residual_jacobian(&self.model, d.domain.contacts(), &z);
                rows.nonlinear();
                let width = d.point_width();
                for i in 0..9 + d.n_rows {
                    let e = rows.entries();
                    e.extend((0..width).map(|j| (d.points[p] + j, jac[(i, j)])));
                    rows.push_entries(r[i]);
                }
            }
        }
    }

    pub(super) fn collocation_rows(&self, x: &[f64], rows: &mut Rows) {
        let d = self.layout.domain(Domain::UA);
        let n = d.intervals as f64;
        {
            let t = x[d.duration];
            for k in 0..d.intervals {
                let (a, c, b) = (2 * k, 2 * k + 1, 2 * k + 2);
                rows.at(RowPlace::point(d, c));
                rows.nonlinear();
                for (state, rate) in [(0usize, 9usize), (9, 18)] {
                    {
                        let i = 0;
                        let idx = |p: usize, part: usize| d.points[p] + part + i;
                        let (sa, sb, sc) = (x[idx(a, state)], x[idx(b, state)], x[idx(c, state)]);
                        let (fa, fb, fc) = (x[idx(a, rate)], x[idx(b, rate)], x[idx(c, rate)]);
                        let h8 = t / (8.0 * n);
                        rows.push(
                            sc - 0.5 * (sa + sb) - h8 * (fa - fb),
                            &[
                                (idx(c, state), 1.0),
                                (idx(a, state), -0.5),
                                (idx(b, state), -0.5),
                                (idx(a, rate), -h8),
                                (idx(b, rate), h8),
                                (d.duration, -(fa - fb) / (8.0 * n)),
                            ],
                        );
                        let h6 = t / (6.0 * n);
                        rows.push(
                            sb - sa - h6 * (fa + 4.0 * fc + fb),
                            &[
                                (idx(b, state), 1.0),
                                (idx(a, state), -1.0),
                                (idx(a, rate), -h6),
                                (idx(c, rate), -4.0 * h6),
                                (idx(b, rate), -h6),
                                (d.duration, -(fa + 4.0 * fc + fb) / (6.0 * n)),
                            ],
                        );
                    }
                }
            }
        }
    }

    /// Held contacts at points 1..=2N: position equal to point 0's and velocity zero.
    pub(super) fn held_contact_rows(&self, x: &[f64], rows: &mut Rows) {
        for d in &self.layout.domains {
            let held = d.domain.contacts().rows;
            let start = Kinematics::new(&self.model, &self.q_at(x, d, 0), &VectorQ::zeros());
            let at_start: Vec<_> = held
                .iter()
                .map(|r| start.contact(&self.model, r.point))
                .collect();
            for p in 1..d.points.len() {
                rows.at(RowPlace::point(d, p));
                let kin =
                    VelocityKinematics::new(&self.model, &self.q_at(x, d, p), &self.dq_at(x, d, p));
                rows.nonlinear();
                // A point's rows are consecutive; its contact is read once for them (the
                // constraint values measured 0.21 → 0.18 ms against a read per row).
                let mut point: Option<(ContactPoint, ContactVelocity)> = None;
                for (r, c0) in held.iter().zip(&at_start) {
                    let c = match point {
                        Some((id, c)) if id == r.point => c,
                        _ => {
                            let c = kin.contact(&self.model, r.point);
                            point = Some((r.point, c));
                            c
                        }
                    };
                    let axis = r.axis as usize;
                    let e = rows.entries();
                    for j in 0..9 {
                        e.push((d.q(p, j), c.J[(axis, j)]));
                        e.push((d.q(0, j), -c0.J[(axis, j)]));
                    }
                    rows.push_entries(c.p[axis] - c0.p[axis]);
                    let e = rows.entries();
                    for j in 0..9 {
                        e.push((d.q(p, j), c.dv_dq[(axis, j)]));
                        e.push((d.dq(p, j), c.J[(axis, j)]));
                    }
                    rows.push_entries(c.v[axis]);
                }
            }
        }
    }

    pub(super) fn junction_rows(&self, x: &[f64], rows: &mut Rows) {
        let (f, u) = (
            self.layout.domain(Domain::FA),
            self.layout.domain(Domain::UA),
        );
        rows.at(RowPlace::Condition("q and q̇ continuous from FA into UA"));
        rows.linear();
        for i in 0..18 {
            let (cu, cf) = (u.points[0] + i, f.points[f.last()] + i);
            rows.push(x[cu] - x[cf], &[(cu, 1.0), (cf, -1.0)]);
        }
    }
}
