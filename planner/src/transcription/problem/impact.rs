//! Rows at the impacts and the step's ends: the heel strike's reset (Eq. 5), the impulse-free
//! toe strike with periodicity and relabel, and the kinematic equalities (stance toe, phase
//! range, guards).

use super::*;

impl GaitProblem {
    /// M(q)(q̇⁺ − q̇⁻) − Jᵀ δF = 0 and J q̇⁺ = 0 for held rows `set`. `dq_plus_column(i)` is the
    /// variable holding component i of q̇⁺; q, q̇⁻ are those of point `pre` of domain `d`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn impact_rows(
        &self,
        x: &[f64],
        rows: &mut Rows,
        set: &ContactSet,
        d: &DomainLayout,
        pre: usize,
        dq_plus_column: &dyn Fn(usize) -> usize,
        impulse: usize,
    ) {
        let nf = set.rows.len();
        let q = self.q_at(x, d, pre);
        let dqm = self.dq_at(x, d, pre);
        let dqp = VectorQ::from_fn(|i, _| x[dq_plus_column(i)]);
        let mut z1 = PointVariables::zeros();
        let mut z0 = PointVariables::zeros();
        let mut z2 = PointVariables::zeros();
        for i in 0..9 {
            z0[i] = q[i];
            z1[i] = q[i];
            z2[i] = q[i];
            z1[point::DDQ.start + i] = dqp[i] - dqm[i];
            z2[point::DDQ.start + i] = dqp[i];
        }
        for k in 0..nf {
            z1[point::LAMBDA.start + k] = x[impulse + k];
        }
        let (r1, j1) = point_residual_jacobian(&self.model, set, &z1);
        let (r0, j0) = point_residual_jacobian(&self.model, set, &z0);
        let (r2, j2) = point_residual_jacobian(&self.model, set, &z2);
        rows.nonlinear();
        for i in 0..9 {
            let e = rows.entries();
            for j in 0..9 {
                e.push((d.q(pre, j), j1[(i, j)] - j0[(i, j)]));
                e.push((dq_plus_column(j), j1[(i, 18 + j)]));
                e.push((d.dq(pre, j), -j1[(i, 18 + j)]));
            }
            for k in 0..nf {
                e.push((impulse + k, j1[(i, 33 + k)]));
            }
            rows.push_entries(r1[i] - r0[i]);
        }
        for r in 0..nf {
            let e = rows.entries();
            for j in 0..9 {
                e.push((d.q(pre, j), j2[(9 + r, j)]));
                e.push((dq_plus_column(j), j2[(9 + r, 18 + j)]));
            }
            rows.push_entries(r2[9 + r]);
        }
    }

    pub(super) fn heel_strike_rows(&self, x: &[f64], rows: &mut Rows) {
        let (u, o) = (
            self.layout.domain(Domain::UA),
            self.layout.domain(Domain::OA),
        );
        rows.at(RowPlace::Condition("q continuous through the heel strike"));
        rows.linear();
        for i in 0..9 {
            let (co, cu) = (o.q(0, i), u.q(u.last(), i));
            rows.push(x[co] - x[cu], &[(co, 1.0), (cu, -1.0)]);
        }
        let plus = |i: usize| o.dq(0, i);
        rows.at(RowPlace::Condition("the heel strike's reset map (Eq. 5)"));
        self.impact_rows(
            x,
            rows,
            Domain::OA.contacts(),
            u,
            u.last(),
            &plus,
            self.layout.impulse_heel,
        );
    }

    pub(super) fn toe_strike_rows(&self, x: &[f64], rows: &mut Rows) {
        let (o, f) = (
            self.layout.domain(Domain::OA),
            self.layout.domain(Domain::FA),
        );
        let l = self.layout.step_length;
        rows.at(RowPlace::Condition(
            "periodicity of q (relabelled, shifted by L)",
        ));
        rows.linear();
        for i in 0..9 {
            let (cf, co) = (f.q(0, i), o.q(o.last(), relabel_index(i)));
            let shift = if i == 0 { x[l] } else { 0.0 };
            let e = rows.entries();
            e.extend([(cf, 1.0), (co, -1.0)]);
            if i == 0 {
                e.push((l, 1.0));
            }
            rows.push_entries(x[cf] - x[co] + shift);
        }
        // The toe strike (Eq. 5) with every row held after it (sw heel x, z; sw toe z), into
        // FA's first point through the relabel: q̇⁺ = relabel(q̇_F,0).
        let plus = |i: usize| f.dq(0, relabel_index(i));
        rows.at(RowPlace::Condition(
            "the toe strike's reset map (Eq. 5) into FA's first q̇",
        ));
        self.impact_rows(
            x,
            rows,
            &TOE_STRIKE_CONTACTS,
            o,
            o.last(),
            &plus,
            self.layout.impulse_toe,
        );
    }

    /// A contact point's height or x at point p as a row (value − offset).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn point_row(
        &self,
        x: &[f64],
        rows: &mut Rows,
        d: &DomainLayout,
        p: usize,
        c: ContactPoint,
        axis: usize,
        offset: f64,
    ) {
        let q = self.q_at(x, d, p);
        let pk = Kinematics::new(&self.model, &q, &VectorQ::zeros()).contact(&self.model, c);
        let e = rows.entries();
        e.extend((0..9).map(|j| (d.q(p, j), pk.J[(axis, j)])));
        rows.push_entries(pk.p[axis] - offset);
    }

    pub(super) fn kinematic_equality_rows(&self, x: &[f64], rows: &mut Rows) {
        let f = self.layout.domain(Domain::FA);
        rows.at(RowPlace::Condition(
            "the stance toe at x = 0 at the step's start",
        ));
        rows.nonlinear();
        self.point_row(x, rows, f, 0, ContactPoint::StToe, 0, 0.0);
        rows.at(RowPlace::Condition(
            "θ⁺ and θ⁻ of FA, UA and OA (the phase range)",
        ));
        for d in &self.layout.domains {
            for (p, var) in [(0, d.theta_plus), (d.last(), d.theta_minus)] {
                // θ_var − θ(q) with θ = x_b − x_st_toe.
                let q = self.q_at(x, d, p);
                let pk = Kinematics::new(&self.model, &q, &VectorQ::zeros())
                    .contact(&self.model, ContactPoint::StToe);
                rows.nonlinear();
                let e = rows.entries();
                e.push((var, 1.0));
                for j in 0..9 {
                    let dtheta = if j == 0 { 1.0 } else { 0.0 } - pk.J[(0, j)];
                    e.push((d.q(p, j), -dtheta));
                }
                rows.push_entries(x[var] - (q[0] - pk.p.x));
            }
        }
        rows.at(RowPlace::Condition(
            "FA's guard: the stance heel's normal force at 0",
        ));
        rows.linear();
        let heel_z = f.lambda(f.last(), FA_GUARD_ROW);
        rows.push(x[heel_z], &[(heel_z, 1.0)]);
        let u = self.layout.domain(Domain::UA);
        rows.at(RowPlace::Condition(
            "UA's guard: the swing heel on the ground",
        ));
        rows.nonlinear();
        self.point_row(x, rows, u, u.last(), ContactPoint::SwHeel, 1, 0.0);
        let o = self.layout.domain(Domain::OA);
        rows.at(RowPlace::Condition(
            "OA's guard: the swing toe on the ground",
        ));
        rows.nonlinear();
        self.point_row(x, rows, o, o.last(), ContactPoint::SwToe, 1, 0.0);
    }
}
