//! The guards of SPEC §3 and the location of their roots inside an accepted integration step,
//! to 1e-12 s, by re-integrating trial steps from the step's start.

use crate::error::SimError;
use crate::hybrid::integrator::State;
use crate::hybrid::reference::ModifiedPosition;
use crate::hybrid::run::Run;
use crate::hybrid::sample::{split, SampleData};
use crate::model::kinematics::Kinematics;
use crate::topology::{ContactPoint, Domain};

/// Swing-toe height (m) within which (±) reaching the end of OA's phase counts as touch-down.
pub const TOUCHDOWN_HEIGHT: f64 = 1e-4;

/// Where an integration step starts: (t, x), f(t, x) and the blend in force.
#[derive(Clone, Copy)]
pub(super) struct Start<'a> {
    pub t: f64,
    pub x: &'a State,
    pub first: &'a State,
    pub modified: Option<ModifiedPosition>,
}

impl Run<'_> {
    /// The guard of `domain` (SPEC §3): positive inside the domain, crossing zero downward at
    /// the switch.
    ///
    /// OA → FA is a soft touch-down: the phase reaching s = 1 while the swing toe is within
    /// ±[`TOUCHDOWN_HEIGHT`] of the ground, else the toe reaching −[`TOUCHDOWN_HEIGHT`] (it
    /// strikes early, moving) or, when it is still higher at s = 1, the toe's height reaching that
    /// band. Impact invariance (Eq. 12) makes a planned toe strike impulse-free (ẋ_b = v before
    /// and after, and the swing heel is already held), so on the nominal orbit the toe reaches the
    /// ground at rest, tangentially. A height guard there would be crossed at a time that moves
    /// with the square root of a perturbation (measured: a Poincaré "eigenvalue" of 468), while the
    /// phase guard is transversal (θ̇ = ẋ_b > 0) and the step-to-step map smooth.
    ///
    /// Written as min(max(1 − s, z/b − 1), z/b + 1) with z the toe height and b the band: the
    /// same sign as the three cases in every region, but continuous across the band's edges, and
    /// 1 − s itself near a touch-down in the band, so the root finder neither crawls along a
    /// branch that ends in a jump (12 trials per touch-down with the piecewise form, measured)
    /// nor meets a clipped, flat guard.
    pub(super) fn guard(&self, domain: Domain, data: &SampleData) -> f64 {
        match domain {
            Domain::FA => data.ctrl.dynamics.lambda.as_slice()[1],
            Domain::UA => self.height_above_landing(ContactPoint::SwHeel, &data.kin),
            Domain::OA => {
                let h =
                    self.height_above_landing(ContactPoint::SwToe, &data.kin) / TOUCHDOWN_HEIGHT;
                (1.0 - data.ctrl.outputs.s).max(h - 1.0).min(h + 1.0)
            }
        }
    }

    /// Whether the accepted step from `start` to `end` = (h, x(h), controller there) ends the
    /// domain, and where. In OA, first the phase: when s passes 1 inside the step and the toe is
    /// in the band there, that is the touch-down (the guard equals 1 − s there, and 1 − s is
    /// nearly linear in time, so this root costs 3 trials where the guard's min/max took 6).
    /// This also catches a touch-down the samples miss, when the toe enters the band and leaves
    /// it again within one step. Otherwise the guard's sign change (g > 0, then gn ≤ 0),
    /// located. `(g, s)` are the guard and phase at the start.
    pub(super) fn switch_in_step(
        &self,
        domain: Domain,
        start: &Start,
        (g, s): (f64, f64),
        gn: f64,
        (h, xn, data): (f64, State, &SampleData),
    ) -> Result<Option<(f64, State)>, SimError> {
        let sn = data.ctrl.outputs.s;
        if domain == Domain::OA && s < 1.0 && sn >= 1.0 {
            let phase = |c: &SampleData| 1.0 - c.ctrl.outputs.s;
            let (te, xe) = self.locate(domain, start, (1.0 - s, h, 1.0 - sn, xn), phase)?;
            let (q, dq) = split(&xe);
            let kin = Kinematics::new(self.model, &q, &dq);
            if self.height_above_landing(ContactPoint::SwToe, &kin).abs() <= TOUCHDOWN_HEIGHT {
                return Ok(Some((te, xe)));
            }
        }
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
