//! The physical checks of every accepted sample (SPEC §3–5): unilateral contact, friction cones,
//! clearance, torque and joint limits, the phase range, and falls. They read the sample's data
//! ([`SampleData`]: kinematics and controller output) and never recompute it.

use crate::hybrid::integrator::State;
use crate::hybrid::report::{FallReason, Termination, TraceRow, Violation, ViolationKind};
use crate::hybrid::run::Run;
use crate::hybrid::sample::{split, SampleData};
use crate::model::domain::friction_margin;
use crate::topology::{Axis, ContactPoint, Domain, VectorQ};

/// A violation without its place (step, domain, time), filled in by [`Run::check`].
struct Finding {
    kind: ViolationKind,
    value: f64,
    limit: f64,
    detail: String,
}

impl Finding {
    fn new(kind: ViolationKind, value: f64, limit: f64, detail: impl Into<String>) -> Self {
        Finding {
            kind,
            value,
            limit,
            detail: detail.into(),
        }
    }
}

impl Run<'_> {
    /// Checks and records one accepted sample: the step's peak errors, its violations (the worst
    /// per kind and domain), the trace row; returns a termination on a fall.
    pub(super) fn observe(
        &mut self,
        step: usize,
        domain: Domain,
        t: f64,
        x: &State,
        data: &SampleData,
    ) -> Option<Termination> {
        let (q, dq) = split(x);
        self.record_peaks(domain, t, &q, data);
        for v in self.check(step, domain, t, &q, data) {
            let rec = self.record();
            match rec
                .violations
                .iter_mut()
                .find(|w| w.kind == v.kind && w.domain == v.domain)
            {
                Some(w) if (v.value - v.limit).abs() > (w.value - w.limit).abs() => *w = v,
                Some(_) => {}
                None => rec.violations.push(v),
            }
        }
        if !self.opts.keep_trace {
            self.trace.clear();
        }
        self.trace
            .push(TraceRow::new(t, step, domain, (q, dq), &data.ctrl));
        self.fall(&q)
            .map(|reason| Termination::Fell { step, t, reason })
    }

    /// The step's peak |y|∞ of this domain and peak |x_b − x_d|, |x_b − x̄_d| (m).
    fn record_peaks(&mut self, domain: Domain, t: f64, q: &VectorQ, data: &SampleData) {
        let out = &data.ctrl.outputs;
        let yinf = out.y.rows(0, out.n).amax();
        let pos_err = (q[0] - self.gait.desired_position(t).x).abs();
        let mod_err = if domain == Domain::UA {
            pos_err
        } else {
            out.y[0].abs()
        };
        let rec = self.record();
        if let Some(peak) = rec.peak_error.last_mut() {
            *peak = peak.max(yinf);
        }
        rec.peak_position_error = rec.peak_position_error.max(pos_err);
        rec.peak_modified_position_error = rec.peak_modified_position_error.max(mod_err);
    }

    /// A fall: the hip below the fall height or the torso pitched beyond its limit.
    fn fall(&self, q: &VectorQ) -> Option<FallReason> {
        let opts = self.opts;
        let fall_height = opts.fall_height_for(&self.gait.robot);
        if q[1] < fall_height {
            return Some(FallReason::HipTooLow {
                height: q[1],
                limit: fall_height,
            });
        }
        (q[2].abs() > opts.torso_limit).then_some(FallReason::TorsoPitch {
            pitch: q[2],
            limit: opts.torso_limit,
        })
    }

    /// Every violated condition at one sample.
    fn check(
        &self,
        step: usize,
        domain: Domain,
        t: f64,
        q: &VectorQ,
        data: &SampleData,
    ) -> Vec<Violation> {
        let mut found = self.contact_findings(domain, data);
        found.extend(self.limit_findings(q, data));
        found
            .into_iter()
            .map(|f| Violation {
                kind: f.kind,
                step,
                domain,
                t,
                value: f.value,
                limit: f.limit,
                detail: f.detail,
            })
            .collect()
    }

    /// Unilateral contact and friction of the held rows, clearance of the others.
    fn contact_findings(&self, domain: Domain, data: &SampleData) -> Vec<Finding> {
        let (m, opts) = (self.model, self.opts);
        let mut out = Vec::new();
        let set = domain.contacts();
        let lambda = data.ctrl.dynamics.lambda.as_slice();
        for (i, row) in set.rows.iter().enumerate() {
            // FA's heel normal force reaching 0 is its guard, not a violation.
            let is_guard = domain == Domain::FA && i == 1;
            if row.axis == Axis::Z && !is_guard && lambda[i] < -opts.force_tolerance {
                let what = format!("{} normal force", row.point.name());
                out.push(Finding::new(
                    ViolationKind::NegativeNormalForce,
                    lambda[i],
                    0.0,
                    what,
                ));
            }
        }
        // FA: the whole-foot cone alone, since the heel's own normal vanishes at the guard; the
        // point contacts of UA and OA: normals and cones together.
        let mu = m.friction_coefficient;
        let margin = if domain == Domain::FA {
            friction_margin(set, lambda, mu)
        } else {
            crate::model::domain::cone_margin(set, lambda, mu)
        };
        if margin < -opts.force_tolerance {
            let what = "friction cone margin μλ_z − |λ_x|";
            out.push(Finding::new(ViolationKind::FrictionCone, margin, 0.0, what));
        }
        for c in ContactPoint::ALL {
            let held = set.rows.iter().any(|r| r.point == c);
            let z = data.kin.contact(m, c).p.y - self.floor(c.leg());
            if !held && z < -opts.height_tolerance {
                let what = format!("{} height", c.name());
                out.push(Finding::new(ViolationKind::FootBelowGround, z, 0.0, what));
            }
        }
        out
    }

    /// Torque and joint limits and the phase range.
    fn limit_findings(&self, q: &VectorQ, data: &SampleData) -> Vec<Finding> {
        let (m, ctrl) = (self.model, &data.ctrl);
        let mut out = Vec::new();
        for (i, (&u, lim)) in ctrl.u.iter().zip(m.torque_limits_u()).enumerate() {
            if u.abs() > lim {
                out.push(Finding::new(
                    ViolationKind::TorqueLimit,
                    u,
                    lim,
                    format!("u{i}"),
                ));
            }
        }
        for (i, [lo, hi]) in m.joint_limits_q().iter().enumerate() {
            let v = q[3 + i];
            if v < *lo || v > *hi {
                let lim = if v < *lo { *lo } else { *hi };
                let what = format!("q{}", 3 + i);
                out.push(Finding::new(ViolationKind::JointLimit, v, lim, what));
            }
        }
        let s = ctrl.outputs.s;
        let margin = self.opts.phase_margin;
        if s < -margin || s > 1.0 + margin {
            let lim = if s < 0.0 { 0.0 } else { 1.0 };
            let what = "normalized phase s";
            out.push(Finding::new(ViolationKind::PhaseOutOfRange, s, lim, what));
        }
        out
    }
}
