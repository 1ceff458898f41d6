//! The inequality rows: friction cones, clearance of the free foot points, admissible and
//! transversal impacts.

use super::*;

impl GaitProblem {
    /// The friction coefficient the plan's cones use: μ (1 − friction margin).
    pub(super) fn planned_friction(&self) -> f64 {
        self.model.friction_coefficient * (1.0 - self.margins.friction)
    }

    pub(super) fn friction_rows(&self, x: &[f64], rows: &mut Rows) {
        let mu = self.planned_friction();
        rows.linear();
        for d in &self.layout.domains {
            let cones: &[(usize, &[usize])] = match d.domain {
                Domain::FA => &[(0, &[1, 2])],
                Domain::UA => &[(0, &[1])],
                Domain::OA => &[(0, &[1]), (2, &[3])],
            };
            for p in 0..d.points.len() {
                for &(tx, normals) in cones {
                    let n: f64 = normals.iter().map(|&k| x[d.lambda(p, k)]).sum();
                    for sign in [1.0, -1.0] {
                        let mut e: Vec<(usize, f64)> =
                            normals.iter().map(|&k| (d.lambda(p, k), mu)).collect();
                        e.push((d.lambda(p, tx), -sign));
                        rows.push(mu * n - sign * x[d.lambda(p, tx)], &e);
                    }
                }
            }
        }
    }

    pub(super) fn clearance_rows(&self, x: &[f64], rows: &mut Rows) {
        use ContactPoint::{StHeel, SwHeel, SwToe};
        for d in &self.layout.domains {
            let last = d.last();
            for p in 0..d.points.len() {
                let points: Vec<ContactPoint> = match d.domain {
                    Domain::FA => [SwHeel, SwToe]
                        .into_iter()
                        .filter(|&c| !(p == 0 && c == SwToe))
                        .collect(),
                    Domain::UA => [StHeel, SwHeel, SwToe]
                        .into_iter()
                        .filter(|&c| !(p == 0 && c == StHeel || p == last && c == SwHeel))
                        .collect(),
                    Domain::OA => [StHeel, SwToe]
                        .into_iter()
                        .filter(|&c| !(p == last && c == SwToe))
                        .collect(),
                };
                rows.nonlinear();
                for c in points {
                    let offset = if d.domain == Domain::FA && p == last && c == SwToe {
                        self.toe_clearance
                    } else if d.domain == Domain::FA && c == SwHeel {
                        self.swing_heel_clearance
                    } else {
                        0.0
                    };
                    self.point_row(x, rows, d, p, c, 1, offset);
                }
            }
        }
    }

    pub(super) fn impact_admissibility_rows(&self, x: &[f64], rows: &mut Rows) {
        let mu = self.planned_friction();
        let h = self.layout.impulse_heel;
        rows.linear();
        for (tx, nz) in [(h, h + 1), (h + 2, h + 3)] {
            for sign in [1.0, -1.0] {
                rows.push(mu * x[nz] - sign * x[tx], &[(nz, mu), (tx, -sign)]);
            }
        }
        // A transversal heel strike: the heel descends at ≥ `landing_speed` just before.
        let u = self.layout.domain(Domain::UA);
        let p = u.last();
        let (q, dq) = (self.q_at(x, u, p), self.dq_at(x, u, p));
        let cd = contact_derivatives(
            &self.model,
            ContactPoint::SwHeel,
            &q,
            &dq,
            &VectorQ::zeros(),
        );
        let e: Vec<(usize, f64)> = (0..9)
            .flat_map(|j| [(u.q(p, j), -cd.dv_dq[(1, j)]), (u.dq(p, j), -cd.J[(1, j)])])
            .collect();
        rows.nonlinear();
        rows.push(-cd.v[1] - self.landing_speed, &e);
    }
}
