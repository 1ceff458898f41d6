//! The guards of SPEC §3 and the location of their roots inside an accepted integration step,
//! to 1e-12 s, by re-integrating trial steps from the step's start.

use crate::error::SimError;
use crate::hybrid::integrator::State;
use crate::hybrid::reference::ModifiedPosition;
use crate::hybrid::run::Run;
use crate::hybrid::sample::SampleData;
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
        match domain {
            Domain::FA => data.ctrl.dynamics.lambda.as_slice()[FA_GUARD_ROW],
            Domain::UA => self.height_above_landing(ContactPoint::SwHeel, &data.kin),
            Domain::OA => self.height_above_landing(ContactPoint::SwToe, &data.kin),
        }
    }

    /// Whether the accepted step from `start` to `end` = (h, x(h), the sample there) ends the
    /// domain, and where: the guard's sign change (g > 0 at the start, gn ≤ 0 at the end),
    /// located.
    pub(super) fn switch_in_step(
        &self,
        domain: Domain,
        start: &Start,
        g: f64,
        gn: f64,
        (h, xn, _data): (f64, State, &SampleData),
    ) -> Result<Option<(f64, State)>, SimError> {
        if g > 0.0 && gn <= 0.0 {
            let guard = |c: &SampleData| self.guard(domain, c);
            return self.locate(domain, start, (g, h, gn, xn), guard).map(Some);
        }
        Ok(None)
    }

    /// Finds the root of `guard` inside an accepted step from `start` with the guard `g0` > 0
    /// there and `gh` ≤ 0 at its end (h, x(h)), by the Anderson–Björck method on re-integrated
    /// trial steps, to 1e-12 s.
    fn locate(
        &self,
        domain: Domain,
        start: &Start,
        (g0, h, gh, xh): (f64, f64, f64, State),
        guard: impl Fn(&SampleData) -> f64,
    ) -> Result<(f64, State), SimError> {
        let Start {
            t,
            x,
            first,
            modified,
        } = *start;
        let at = |tau: f64| -> Result<(f64, State), SimError> {
            let (xs, _) = self.trial_step(domain, (t, x, first), tau, modified)?;
            let (_, c) = self.sample(domain, t + tau, &xs, modified)?;
            Ok((guard(&c), xs))
        };
        let (mut a, mut fa, mut b, mut fb) = (0.0, g0, h, gh);
        let mut best = (b, xh);
        let mut side = 0;
        // The previous trial (time, guard), for the secant's estimate of the remaining error.
        let mut last = (b, fb);
        for _ in 0..200 {
            if b - a < 1e-12 {
                break;
            }
            let mut c = b - fb * (b - a) / (fb - fa);
            if !(c > a && c < b) {
                c = 0.5 * (a + b);
            }
            let (fc, xc) = at(c)?;
            // Anderson–Björck: when the same end moves twice, the other end's value is scaled
            // by 1 − f(c)/f(old end) (0.5 where that is not positive).
            let scale = |f_old: f64| {
                let m = 1.0 - fc / f_old;
                if m > 0.0 {
                    m
                } else {
                    0.5
                }
            };
            if fc <= 0.0 {
                if side == -1 {
                    fa *= scale(fb);
                }
                b = c;
                fb = fc;
                best = (c, xc);
                side = -1;
            } else {
                if side == 1 {
                    fb *= scale(fa);
                }
                a = c;
                fa = fc;
                side = 1;
            }
            // Done when the root is within 1e-12 s of c by the secant through the last two
            // trials (or g vanishes to rounding).
            let to_root = (fc * (c - last.0) / (fc - last.1)).abs();
            if fc.abs() < 1e-13 || to_root < 1e-12 {
                best = (c, xc);
                break;
            }
            last = (c, fc);
        }
        Ok((t + best.0, best.1))
    }
}
