//! The guards of SPEC §3 and the location of their roots inside an accepted integration step,
//! to 1e-12 s, by re-integrating trial steps from the step's start.

use crate::error::SimError;
use crate::hybrid::integrator::State;
use crate::hybrid::reference::ModifiedPosition;
use crate::hybrid::run::Run;
use crate::hybrid::sample::{split, SampleData};
use crate::model::kinematics::Kinematics;
use crate::topology::{ContactPoint, Domain, FA_GUARD_ROW};

/// Where an integration step starts: (t, x), f(t, x) and the blend in force.
#[derive(Clone, Copy)]
pub(super) struct Start<'a> {
    pub t: f64,
    pub x: &'a State,
    pub first: &'a State,
    pub modified: Option<ModifiedPosition>,
}

impl Run<'_> {
    /// The guard of `domain` (SPEC §3), positive inside the domain and crossing zero downward
    /// at the switch: the stance heel's normal force (FA → UA), the swing heel's height (UA → OA)
    /// and the swing toe's height (OA → FA). The planner keeps both touch-downs transversal (the
    /// landing point descends at ≥ v_td), so the heights are crossed with a non-zero slope and
    /// the crossing time moves smoothly with a perturbation.
    pub(super) fn guard(&self, domain: Domain, data: &SampleData) -> f64 {
        match landing_point(domain) {
            None => data.ctrl.dynamics.lambda.as_slice()[FA_GUARD_ROW],
            Some(point) => self.height_above_landing(point, &data.kin),
        }
    }

    /// Whether the accepted step from `start` to `end` = (h, x(h), the sample there) ends the
    /// domain, and where: the guard's first downward zero in the step, located. That is a sign
    /// change (g > 0 at the start, gn ≤ 0 at the end), or, for a touch-down height positive at
    /// both ends, a dip below the ground between them ([`Run::dip_in_step`]). A height's slopes
    /// at the two ends come from the start's kinematics and the sample's.
    pub(super) fn switch_in_step(
        &self,
        domain: Domain,
        start: &Start,
        g: f64,
        gn: f64,
        (h, xn, data): (f64, State, &SampleData),
    ) -> Result<Option<(f64, State)>, SimError> {
        if g <= 0.0 {
            return Ok(None);
        }
        let slopes = match landing_point(domain) {
            None => None,
            Some(point) => {
                let (_, d0) = self.guard_at(domain, start.t, start.x, start.modified)?;
                d0.map(|d0| (d0, self.landing_speed(point, &data.kin, &xn)))
            }
        };
        if gn <= 0.0 {
            return self.locate(domain, start, (g, h, gn, xn), slopes).map(Some);
        }
        let Some((d0, dh)) = slopes else {
            return Ok(None);
        };
        match self.dip_in_step(domain, start, (g, d0), (h, gn, dh))? {
            Some((tau, g_tau, d_tau, x_tau)) => {
                let slopes = Some((d0, d_tau));
                self.locate(domain, start, (g, tau, g_tau, x_tau), slopes)
                    .map(Some)
            }
            None => Ok(None),
        }
    }

    /// A touch-down height that is positive at both ends of a step, (g0, ġ0) at its start and
    /// (gh, ġh) at its end h, may still cross the ground and come back inside it (the landing
    /// foot passing through the ground and its extension past s = 1 lifting it again). When
    /// the height descends at the start and rises at the end, the step is re-integrated to the
    /// minimum of its cubic Hermite interpolant; a height ≤ 0 there is returned as
    /// (τ, g(τ), ġ(τ), x(τ)), the right end of a bracket of the first root.
    fn dip_in_step(
        &self,
        domain: Domain,
        start: &Start,
        (g0, d0): (f64, f64),
        (h, gh, dh): (f64, f64, f64),
    ) -> Result<Option<(f64, f64, f64, State)>, SimError> {
        if !(d0 < 0.0 && dh > 0.0) {
            return Ok(None);
        }
        let Some(tau) = Hermite::new((g0, d0), (gh, dh), h).minimum() else {
            return Ok(None);
        };
        let Start {
            t,
            x,
            first,
            modified,
        } = *start;
        let (xs, _) = self.trial_step(domain, (t, x, first), tau, modified)?;
        Ok(match self.guard_at(domain, t + tau, &xs, modified)? {
            (g_tau, Some(d_tau)) if g_tau <= 0.0 => Some((tau, g_tau, d_tau, xs)),
            _ => None,
        })
    }

    /// The guard of `domain` at a state the locator reached, with its time derivative where the
    /// state alone gives it: a touch-down height and the landing point's vertical velocity, from
    /// the kinematics (no controller). FA's guard, the heel's normal force, needs the controller.
    fn guard_at(
        &self,
        domain: Domain,
        t: f64,
        x: &State,
        modified: Option<ModifiedPosition>,
    ) -> Result<(f64, Option<f64>), SimError> {
        let Some(point) = landing_point(domain) else {
            let data = self.evaluate(domain, t, x, modified)?;
            return Ok((self.guard(domain, &data), None));
        };
        let (q, dq) = split(x);
        let kin = Kinematics::new(self.model, &q, &dq);
        let height = self.height_above_landing(point, &kin);
        Ok((height, Some(self.landing_speed(point, &kin, x))))
    }

    /// The vertical velocity (m/s) of the swing-foot point `point` at the state x whose
    /// kinematics are `kin`.
    fn landing_speed(&self, point: ContactPoint, kin: &Kinematics, x: &State) -> f64 {
        let (_, dq) = split(x);
        kin.contact(self.model, point).velocity(&dq).y
    }

    /// Finds the guard's root inside an accepted step from `start` with the guard `g0` > 0 there
    /// and `gh` ≤ 0 at its end (h, x(h)), on re-integrated trial steps, to 1e-12 s. Each trial
    /// is a Newton step where the guard's derivative is known (the heights) and it stays inside
    /// the bracket, else an Anderson–Björck step; with the guard's `slopes` at both ends, the
    /// first trial is the root of its cubic Hermite interpolant.
    fn locate(
        &self,
        domain: Domain,
        start: &Start,
        (g0, h, gh, xh): (f64, f64, f64, State),
        slopes: Option<(f64, f64)>,
    ) -> Result<(f64, State), SimError> {
        let Start {
            t,
            x,
            first,
            modified,
        } = *start;
        let at = |tau: f64| -> Result<(f64, Option<f64>, State), SimError> {
            let (xs, _) = self.trial_step(domain, (t, x, first), tau, modified)?;
            let (g, dg) = self.guard_at(domain, t + tau, &xs, modified)?;
            Ok((g, dg, xs))
        };
        let mut bracket = Bracket::new((g0, h, gh));
        let mut best = (h, xh);
        let mut next = slopes.and_then(|(d0, dh)| hermite_root((g0, d0), (gh, dh), h));
        // The previous trial (time, guard), for the secant's estimate of the remaining error.
        let mut last = (h, gh);
        for _ in 0..200 {
            if bracket.width() < 1e-12 {
                break;
            }
            let c = next.take().unwrap_or_else(|| bracket.candidate());
            let (fc, dc, xc) = at(c)?;
            if fc <= 0.0 {
                best = (c, xc);
            }
            bracket.update(c, fc);
            // Done when the root is within 1e-12 s of c by Newton's step (or the secant
            // through the last two trials), or g vanishes to rounding.
            let to_root = match dc {
                Some(d) if d != 0.0 => fc / d,
                _ => fc * (c - last.0) / (fc - last.1),
            };
            if fc.abs() < 1e-13 || to_root.abs() < 1e-12 {
                best = (c, xc);
                break;
            }
            next = dc.map(|_| c - to_root).filter(|&n| bracket.contains(n));
            last = (c, fc);
        }
        Ok((t + best.0, best.1))
    }
}

/// The swing-foot point whose height is `domain`'s guard: the heel in UA, the toe in OA; none in
/// FA, whose guard is the stance heel's normal force.
fn landing_point(domain: Domain) -> Option<ContactPoint> {
    match domain {
        Domain::FA => None,
        Domain::UA => Some(ContactPoint::SwHeel),
        Domain::OA => Some(ContactPoint::SwToe),
    }
}

/// The guard's bracket [a, b] (g(a) > 0 ≥ g(b)) with the Anderson–Björck scaling of its end
/// values.
struct Bracket {
    a: f64,
    fa: f64,
    b: f64,
    fb: f64,
    /// Which end moved last: 1 the left, −1 the right, 0 none.
    side: i8,
}

impl Bracket {
    fn new((g0, h, gh): (f64, f64, f64)) -> Self {
        Bracket {
            a: 0.0,
            fa: g0,
            b: h,
            fb: gh,
            side: 0,
        }
    }

    fn width(&self) -> f64 {
        self.b - self.a
    }

    fn contains(&self, c: f64) -> bool {
        c > self.a && c < self.b
    }

    /// The regula falsi point of the scaled ends (the midpoint if rounding puts it outside).
    fn candidate(&self) -> f64 {
        let c = self.b - self.fb * (self.b - self.a) / (self.fb - self.fa);
        if self.contains(c) {
            c
        } else {
            0.5 * (self.a + self.b)
        }
    }

    /// Moves the end on g(c)'s side to c. Anderson–Björck: when the same end moves twice, the
    /// other end's value is scaled by 1 − g(c)/g(old end) (0.5 where that is not positive).
    fn update(&mut self, c: f64, fc: f64) {
        let scale = |f_old: f64| {
            let m = 1.0 - fc / f_old;
            if m > 0.0 {
                m
            } else {
                0.5
            }
        };
        if fc <= 0.0 {
            if self.side == -1 {
                self.fa *= scale(self.fb);
            }
            (self.b, self.fb, self.side) = (c, fc, -1);
        } else {
            if self.side == 1 {
                self.fb *= scale(self.fa);
            }
            (self.a, self.fa, self.side) = (c, fc, 1);
        }
    }
}

/// The cubic Hermite interpolant p(τ) = g0 + d0 τ + c2 τ² + c3 τ³ of a guard on [0, h] with
/// values (g0, gh) and slopes (d0, dh) at its ends.
struct Hermite {
    g0: f64,
    d0: f64,
    c2: f64,
    c3: f64,
    h: f64,
}

impl Hermite {
    fn new((g0, d0): (f64, f64), (gh, dh): (f64, f64), h: f64) -> Self {
        Hermite {
            g0,
            d0,
            c2: (3.0 * (gh - g0) / h - 2.0 * d0 - dh) / h,
            c3: (2.0 * (g0 - gh) / h + d0 + dh) / (h * h),
            h,
        }
    }

    fn value(&self, tau: f64) -> f64 {
        self.g0 + tau * (self.d0 + tau * (self.c2 + tau * self.c3))
    }

    fn slope(&self, tau: f64) -> f64 {
        self.d0 + tau * (2.0 * self.c2 + 3.0 * tau * self.c3)
    }

    /// The root in (0, h) by Newton's method from `tau`; `None` if it leaves (0, h) or does not
    /// settle.
    fn root_from(&self, mut tau: f64) -> Option<f64> {
        for _ in 0..20 {
            let dp = self.slope(tau);
            if dp == 0.0 || !dp.is_finite() {
                return None;
            }
            let step = self.value(tau) / dp;
            tau -= step;
            if !(tau > 0.0 && tau < self.h) {
                return None;
            }
            if step.abs() < 1e-15 * self.h {
                return Some(tau);
            }
        }
        None
    }

    /// The interior minimum of p where its slope turns from negative (at 0) to positive (at
    /// h): the root of p′ = d0 + 2 c2 τ + 3 c3 τ² in (0, h), by bisection (p′ changes sign).
    fn minimum(&self) -> Option<f64> {
        let (mut a, mut b) = (0.0, self.h);
        if !(self.slope(a) < 0.0 && self.slope(b) > 0.0) {
            return None;
        }
        for _ in 0..60 {
            let m = 0.5 * (a + b);
            if self.slope(m) < 0.0 {
                a = m;
            } else {
                b = m;
            }
        }
        Some(0.5 * (a + b))
    }
}

/// The root in (0, h) of the cubic Hermite interpolant of (g0, ġ0) at 0 and (gh, ġh) at h, by
/// Newton's method from the secant point.
fn hermite_root((g0, d0): (f64, f64), (gh, dh): (f64, f64), h: f64) -> Option<f64> {
    Hermite::new((g0, d0), (gh, dh), h).root_from(h * g0 / (g0 - gh))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cubic is its own Hermite interpolant: values, slopes, the root and the minimum of
    /// p(τ) = (τ − 0.3)(τ − 0.7)(τ + 1) on [0, 1] are exact.
    #[test]
    fn hermite_interpolant_reproduces_a_cubic() {
        let p = |t: f64| (t - 0.3) * (t - 0.7) * (t + 1.0);
        let dp = |t: f64| (t - 0.7) * (t + 1.0) + (t - 0.3) * (t + 1.0) + (t - 0.3) * (t - 0.7);
        let c = Hermite::new((p(0.0), dp(0.0)), (p(1.0), dp(1.0)), 1.0);
        for t in [0.0, 0.2, 0.5, 0.9, 1.0] {
            assert!((c.value(t) - p(t)).abs() < 1e-14, "{t}");
            assert!((c.slope(t) - dp(t)).abs() < 1e-14, "{t}");
        }
        // Its two roots in (0, 1) are 0.3 and 0.7; Newton from 0.2 finds the first.
        assert!((c.root_from(0.2).unwrap() - 0.3).abs() < 1e-14);
        // p = τ³ − 0.79 τ + 0.21, so p′ = 3τ² − 0.79 vanishes in (0, 1) at τ = √(0.79 / 3).
        let expected = (0.79f64 / 3.0).sqrt();
        assert!((c.minimum().unwrap() - expected).abs() < 1e-12);
        assert!(c.value(expected) < 0.0);
    }

    /// A guard that only descends has no interior minimum; a root outside (0, h) is refused.
    #[test]
    fn hermite_minimum_and_root_need_them_inside_the_step() {
        let falling = Hermite::new((1.0, -1.0), (0.5, -0.2), 1.0);
        assert!(falling.minimum().is_none());
        assert!(hermite_root((1.0, -1.0), (0.5, -0.2), 1.0).is_none());
        // A straight line through (0, 1) and (1, −1): root 0.5 from any secant start.
        assert!((hermite_root((1.0, -2.0), (-1.0, -2.0), 1.0).unwrap() - 0.5).abs() < 1e-15);
    }
}
