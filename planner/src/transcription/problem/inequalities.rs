//! The inequality rows: friction cones, clearance of the free foot points, admissible and
//! transversal impacts.

use super::*;

impl GaitProblem {
    /// The friction coefficient the plan's cones use: μ (1 − friction margin).
    pub(super) fn planned_friction(&self) -> f64 {
        self.model.friction_coefficient * (1.0 - self.margins.friction)
    }

    pub(super) fn friction_rows(&self, x: &[f64], rows: &mut Rows) {
        rows.linear();
        for d in &self.layout.domains {
            for p in 0..d.points.len() {
                rows.at(RowPlace::point(d, p));
                for cone in d.domain.contacts().cones {
                    self.cone_rows(x, rows, cone, &|k| d.lambda(p, k));
                }
            }
        }
    }

    /// The two rows μ' Σ λ_z ± λ_x ≥ 0 of `cone` (μ' the planned friction coefficient) over
    /// the variables `column(row)` of its contact set's rows (forces or impulses).
    fn cone_rows(&self, x: &[f64], rows: &mut Rows, cone: &Cone, column: &dyn Fn(usize) -> usize) {
        let mu = self.planned_friction();
        let n: f64 = cone.normals().map(|k| x[column(k)]).sum();
        let tx = column(cone.tangential());
        for sign in [1.0, -1.0] {
            let e = rows.entries();
            e.extend(cone.normals().map(|k| (column(k), mu)));
            e.push((tx, -sign));
            rows.push_entries(mu * n - sign * x[tx]);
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
                rows.at(RowPlace::point(d, p));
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
        // The impacts' impulses in the cones of the rows they hold: the heel strike's in OA's
        // two point cones, the toe strike's in the landing foot's whole-foot cone (its normals
        // ≥ 0 are bounds).
        rows.linear();
        for (set, first, what) in [
            (
                Domain::OA.contacts(),
                self.layout.impulse_heel,
                "the heel strike's impulses in their friction cones",
            ),
            (
                &TOE_STRIKE_CONTACTS,
                self.layout.impulse_toe,
                "the toe strike's impulses in the foot's friction cone",
            ),
        ] {
            rows.at(RowPlace::Condition(what));
            for cone in set.cones {
                self.cone_rows(x, rows, cone, &|k| first + k);
            }
        }
        // Transversal touch-downs (SPEC §3): the landing point descends at ≥ v_td just before.
        let (u, o, f) = (
            self.layout.domain(Domain::UA),
            self.layout.domain(Domain::OA),
            self.layout.domain(Domain::FA),
        );
        let v_td = self.touchdown_speed;
        rows.at(RowPlace::Condition(
            "the swing heel landing at ≥ v_td at UA → OA (--touchdown-speed)",
        ));
        self.vertical_speed_row(x, rows, (u, u.last()), ContactPoint::SwHeel, -1.0, v_td);
        rows.at(RowPlace::Condition(
            "the swing toe landing at ≥ v_td at OA → FA (--touchdown-speed)",
        ));
        self.vertical_speed_row(x, rows, (o, o.last()), ContactPoint::SwToe, -1.0, v_td);
        // The released stance toe separates: after the relabel it is FA's swing toe.
        rows.at(RowPlace::Condition(
            "the released stance toe rising after OA → FA",
        ));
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
        rows.nonlinear();
        let e = rows.entries();
        for j in 0..9 {
            e.push((d.q(p, j), sign * cd.dv_dq[(1, j)]));
            e.push((d.dq(p, j), sign * cd.J[(1, j)]));
        }
        rows.push_entries(sign * cd.v[1] - offset);
    }
}
