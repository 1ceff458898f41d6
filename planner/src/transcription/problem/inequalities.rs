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
        // The toe strike's impulses in the landing foot's whole-foot cone (normals ≥ 0 are
        // bounds): |δF_heel,x| ≤ μ (δF_heel,z + δF_toe,z).
        let t = self.layout.impulse_toe;
        for sign in [1.0, -1.0] {
            rows.push(
                mu * (x[t + 1] + x[t + 2]) - sign * x[t],
                &[(t + 1, mu), (t + 2, mu), (t, -sign)],
            );
        }
        // Transversal touch-downs (SPEC §3): the landing point descends at ≥ v_td just before.
        let (u, o, f) = (
            self.layout.domain(Domain::UA),
            self.layout.domain(Domain::OA),
            self.layout.domain(Domain::FA),
        );
        let v_td = self.touchdown_speed;
        self.vertical_speed_row(x, rows, (u, u.last()), ContactPoint::SwHeel, -1.0, v_td);
        self.vertical_speed_row(x, rows, (o, o.last()), ContactPoint::SwToe, -1.0, v_td);
        // The released stance toe separates: after the relabel it is FA's swing toe.
        self.vertical_speed_row(x, rows, (f, 0), ContactPoint::SwToe, 1.0, 0.0);
    }

    /// `sign · ż(point) − offset ≥ 0` at point p of a domain (ż in m/s).
    fn vertical_speed_row(
        &self,
        x: &[f64],
        rows: &mut Rows,
        (d, p): (&DomainLayout, usize),
        point: ContactPoint,
        sign: f64,
        offset: f64,
    ) {
        let (q, dq) = (self.q_at(x, d, p), self.dq_at(x, d, p));
        let cd = contact_derivatives(&self.model, point, &q, &dq, &VectorQ::zeros());
        let e: Vec<(usize, f64)> = (0..9)
            .flat_map(|j| {
                [
                    (d.q(p, j), sign * cd.dv_dq[(1, j)]),
                    (d.dq(p, j), sign * cd.J[(1, j)]),
                ]
            })
            .collect();
        rows.nonlinear();
        rows.push(sign * cd.v[1] - offset, &e);
    }
}
