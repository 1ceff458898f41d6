//! The Lyapunov ratio of condition (A3): ρ = 2 c₂F L̄² / c₁F (Eq. 44), with N̄ (Eq. 41) and L̄
//! (the coefficient of ‖x_F⁺‖ in Eq. 40), from the Lyapunov constants of each domain, the
//! switching maps' Lipschitz constants ([`SwitchLinearization`]) and, from perturbed walks
//! around the nominal orbit, the switching-time spreads ε_i (|T − τ| ≤ ε Δτ, Eqs. 27, 33), the
//! internal-dynamics bound k_f (Eq. 24).
//!
//! The chain of bounds, per step (a_i = √(c₂ᵢ/c₁ᵢ) exp(−c₃ᵢ/(2c₂ᵢ) (1 − εᵢ) Δτᵢ)):
//! ‖x_F⁻‖ ≤ a_F ‖x_F⁺‖ (Eq. 38), ‖x_U⁺‖ ≤ L_tF ε_F Δτ_F + L_xF ‖x_F⁻‖ (Eq. 35),
//! ‖x_U⁻‖ ≤ g_U ‖x_U⁺‖ + k_f (1 + ε_U) Δτ_U, ‖x_O⁺‖ ≤ L_tU ε_U Δτ_U + L_xU ‖x_U⁻‖ (Eq. 36),
//! ‖x_O⁻‖ ≤ a_O ‖x_O⁺‖ (Eq. 39), ‖x_F⁺‖ ≤ L_tO ε_O Δτ_O + L_xO ‖x_O⁻‖ (Eq. 37); hence
//! ‖x_F⁺‖_next ≤ N̄ + L̄ ‖x_F⁺‖ with L̄ = L_xO a_O L_xU g_U L_xF a_F.
//!
//! Corrections to the paper, stated in the report (SPEC §6 and ours):
//! 1. L̄ is the coefficient of ‖x_F⁺‖ in Eq. (40); Eq. (42) prints a stray ‖x_F‖ factor.
//! 2. The decay over a phase of actual length in [(1 − ε)Δτ, (1 + ε)Δτ] is bounded with
//!    (1 − ε)Δτ, the conservative end (Eqs. 38–40 print 1 + ε).
//! 3. Eq. (40) passes x_U through UA with gain 1, which Eq. (28) gives for η alone; the
//!    controlled part ξ may grow by up to a_U = √(c₂ξ/c₁ξ) exp(−c₃ξ/(2c₂ξ)(1 − ε_U)Δτ_U) (Eq.
//!    20), so ‖x_U⁻‖ ≤ max(1, a_U) ‖x_U⁺‖ + k_f (1 + ε_U) Δτ_U (triangle inequality in
//!    (‖ξ‖, ‖η‖)). g_U = max(1, a_U); the report also gives ρ with g_U = 1, as the paper chains it.
//!
//! Δ_{O→F} also depends on where the swing heel landed, which x_O does not hold (the paper's
//! error coordinates are not a full state of a walk along the ground); the report gives that
//! partial, L_p, and the samples' largest foothold offset beside L_xO and L_tO, and checks Eq. (37)
//! as printed on the samples all the same.
//!
//! The Lipschitz constants come from the partial derivatives of the maps at the nominal switch;
//! each perturbed walk then checks Eq. (35)–(37), ‖x⁺‖ ≤ L_t |T − τ| + L_x ‖x⁻‖, and where a
//! sample exceeds that bound (the map's curvature) both constants are scaled up by the largest
//! excess, so that the bounds hold on every sample.

use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::Serialize;

use super::lyapunov::{lyapunov_constants, LyapunovConstants};
use super::section::{entry, Section};
use super::switching::{error_coordinates, ErrorFrame, SwitchLinearization};
use super::StabilityError;
use crate::control::outputs::output_kinds;
use crate::files::gait::Gait;
use crate::hybrid::{simulate, InitialCondition, SimOptions, SimResult};
use crate::model::kinematics::Kinematics;
use crate::topology::Domain;
use crate::topology::{ContactPoint, VectorQ};

/// How the perturbed walks are drawn.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RatioOptions {
    /// Number of perturbed walks.
    pub samples: usize,
    /// Norm of each start perturbation in the Poincaré section's coordinates (tangent
    /// deviations of q and q̇ in m, rad, m/s, rad/s and the global-position error in m).
    pub radius: f64,
    /// Seed of the directions (ChaCha8, so the same seed gives the same samples everywhere).
    pub seed: u64,
    /// Step of the central differences of the switching maps.
    pub difference_step: f64,
}

impl Default for RatioOptions {
    fn default() -> Self {
        RatioOptions {
            samples: 16,
            radius: 1e-4,
            seed: 1,
            difference_step: 1e-6,
        }
    }
}

/// One switching map's estimates.
#[derive(Clone, Debug, Serialize)]
pub struct SwitchEstimate {
    /// "FA → UA", "UA → OA" or "OA → FA".
    pub switch: String,
    pub linearization: SwitchLinearization,
    /// The largest ‖x⁺‖ / (L_t |T − τ| + L_x ‖x⁻‖) over the samples, and the factor (≥ 1)
    /// applied to the linearization's constants.
    pub sample_bound_ratio: f64,
    pub l_x: f64,
    pub l_t: f64,
    /// ε = max |T − τ| / Δτ over the samples, and that largest |T − τ| (s).
    pub epsilon: f64,
    pub max_time_error: f64,
    /// For OA → FA: the largest offset of the swing heel's foothold from the nominal one (m)
    /// over the samples, which with L_p bounds the term Eq. (37) leaves out.
    pub max_foothold_offset: Option<f64>,
}

/// The Lyapunov-ratio report (SPEC §6).
#[derive(Clone, Debug, Serialize)]
pub struct RatioReport {
    pub options: RatioOptions,
    /// c₁, c₂, c₃ of FA, UA (the ξ block) and OA.
    pub lyapunov: [LyapunovConstants; 3],
    /// Nominal durations Δτ_F, Δτ_U, Δτ_O (s).
    pub durations: [f64; 3],
    pub switches: Vec<SwitchEstimate>,
    /// max ‖f_η‖ over the samples' UA phases (Eq. 24).
    pub k_f: f64,
    /// a_F, a_O and the UA gain g_U = max(1, a_U).
    pub decay_fa: f64,
    pub decay_oa: f64,
    pub gain_ua: f64,
    pub n_bar: f64,
    pub l_bar: f64,
    pub rho: f64,
    /// ρ with g_U = 1, as Eq. (40) chains UA.
    pub rho_paper_chain: f64,
    /// Condition (A3)'s sufficient test: ρ < 1.
    pub a3_holds: bool,
    pub corrections: Vec<&'static str>,
}

const CORRECTIONS: [&str; 4] = [
    "decay exponent c₃/2 with c₃ = λ_min(Q)/λ_max(P) (V̇ ≤ −c₃V), not the paper's c₃/(2c₂) (SPEC §6)",
    "L̄ is the coefficient of ‖x_F⁺‖ in Eq. (40) (Eq. 42 prints a stray ‖x_F‖ factor)",
    "phase decay bounded with (1 − ε)Δτ, the conservative end (Eqs. 38–40 print 1 + ε)",
    "UA passes x_U with gain max(1, a_U), not 1: Eq. (28) bounds η only, ξ may grow by a_U",
];

/// A switch seen in a walk: the pre- and post-switch states, T and τ.
struct Crossing {
    pre: (VectorQ, VectorQ),
    post: (VectorQ, VectorQ),
    time: f64,
    desired: f64,
}

/// The three switches of a one-step walk. The state after the toe strike is the switch map's
/// image of the last row (as the simulator computes it), so the walk need not go on into a
/// second step.
fn crossings(gait: &Gait, run: &SimResult) -> Result<[Crossing; 3], StabilityError> {
    let step = run
        .steps
        .first()
        .filter(|s| s.switch_times.len() == 3)
        .ok_or_else(|| StabilityError::StepNotWalked {
            termination: run.termination.clone(),
        })?;
    let find = |k: usize| -> Result<Crossing, StabilityError> {
        let from = Domain::ALL[k];
        let time = step.switch_times[k];
        let missing = || StabilityError::SwitchMissing {
            from,
            termination: run.termination.clone(),
        };
        let pre = run
            .trace
            .iter()
            .rev()
            .find(|r| r.step == 0 && r.domain == from && r.t == time)
            .ok_or_else(missing)?;
        let (_, q, dq) = entry(gait, run, from)?;
        Ok(Crossing {
            pre: (pre.q, pre.dq),
            post: (q, dq),
            time,
            desired: step.desired_switch_times[k],
        })
    };
    Ok([find(0)?, find(1)?, find(2)?])
}

/// What one perturbed walk shows: per switch the ratio of the post-switch error to its bound
/// and |T − τ|; the swing heel's foothold offset; and max ‖f_η‖ over UA.
struct SampleMeasure {
    ratio: [f64; 3],
    time_error: [f64; 3],
    foothold: f64,
    k_f: f64,
}

/// One step walked from the deviation z (section coordinates) and measured against the
/// linearized switching maps.
fn measure_sample(
    gait: &Gait,
    frame: &ErrorFrame,
    lins: &[SwitchLinearization],
    section: &Section,
    walk: &SimOptions,
    sample: usize,
    z: &DVector<f64>,
) -> Result<SampleMeasure, StabilityError> {
    let init = section.start(gait, z)?;
    let run = simulate(gait, &init, walk);
    let cross = crossings(gait, &run).map_err(|e| StabilityError::Sample {
        sample,
        source: Box::new(e),
    })?;
    let mut m = SampleMeasure {
        ratio: [0.0; 3],
        time_error: [0.0; 3],
        foothold: 0.0,
        k_f: 0.0,
    };
    for (k, c) in cross.iter().enumerate() {
        let from = Domain::ALL[k];
        let pre = error_coordinates(frame, from, c.time, &c.pre.0, &c.pre.1, false);
        let post = error_coordinates(frame, from.next(), c.time, &c.post.0, &c.post.1, true);
        let dt = (c.time - c.desired).abs();
        let bound = lins[k].l_t * dt + lins[k].l_x * pre.norm();
        m.ratio[k] = post.norm() / bound;
        m.time_error[k] = dt;
    }
    if let Some(p0) = lins[2].heel_foothold {
        let kin = Kinematics::new(&gait.robot, &cross[2].pre.0, &cross[2].pre.1);
        m.foothold = (kin.contact(&gait.robot, ContactPoint::SwHeel).p.x - p0).abs();
    }
    for row in run
        .trace
        .iter()
        .filter(|r| r.step == 0 && r.domain == Domain::UA)
    {
        let f = frame.internal_dynamics(row);
        m.k_f = m.k_f.max(f[0].hypot(f[1]));
    }
    Ok(m)
}

fn check(ro: &RatioOptions) -> Result<(), StabilityError> {
    if ro.samples == 0 {
        return Err(StabilityError::InvalidOption {
            what: "samples",
            value: 0.0,
            expected: "at least one perturbed walk",
        });
    }
    for (name, v) in [
        ("radius", ro.radius),
        ("difference step", ro.difference_step),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(StabilityError::InvalidOption {
                what: name,
                value: v,
                expected: "a finite value > 0",
            });
        }
    }
    Ok(())
}

/// The decay factor a = √(c₂/c₁) exp(−c₃ (1 − ε) Δτ / 2) of one phase (SPEC §6): with
/// c₃ = λ_min(Q)/λ_max(P), V̇ ≤ −c₃ V, so V falls as e^{−c₃t} and the error norm, √(V/c₁) at
/// most, as √(c₂/c₁) e^{−c₃t/2}. (The paper's c₃/(2c₂) belongs to V̇ ≤ −c₃‖x‖²; with this c₃ it
/// would divide by c₂ twice.)
pub fn decay(c: &LyapunovConstants, epsilon: f64, duration: f64) -> f64 {
    (c.c2 / c.c1).sqrt() * (-c.c3 / 2.0 * (1.0 - epsilon).max(0.0) * duration).exp()
}

/// ρ and its ingredients for `gait` under the controller of `opts` (one-step walks are run with
/// `opts` but its step count).
pub fn lyapunov_ratio(
    gait: &Gait,
    opts: &SimOptions,
    ro: &RatioOptions,
) -> Result<RatioReport, StabilityError> {
    check(ro)?;
    let walk = SimOptions {
        steps: 1,
        ..opts.clone()
    };
    let lyapunov = domain_constants(opts)?;
    let durations = [gait.durations.fa, gait.durations.ua, gait.durations.oa];
    let nominal = simulate(gait, &InitialCondition::from_gait(gait, 0.0), &walk);
    let frame = ErrorFrame::new(gait, opts.modified_xd, &nominal.trace)
        .ok_or(StabilityError::NoUnderactuatedPhase)?;
    let mut lins = Vec::new();
    for (k, c) in crossings(gait, &nominal)?.iter().enumerate() {
        let (q, dq) = (&c.pre.0, &c.pre.1);
        let step = ro.difference_step;
        lins.push(SwitchLinearization::at(
            &frame,
            Domain::ALL[k],
            c.time,
            q,
            dq,
            step,
        )?);
    }
    let worst = sample_maxima(gait, &frame, &lins, &walk, ro)?;
    let switches = switch_estimates(lins, &worst, durations);
    Ok(assemble(ro, lyapunov, durations, worst.k_f, switches))
}

/// The Lyapunov constants c₁, c₂, c₃ of each domain's gains (Eqs. 16, 20).
fn domain_constants(opts: &SimOptions) -> Result<[LyapunovConstants; 3], StabilityError> {
    let mut lyapunov = Vec::new();
    for d in Domain::ALL {
        let g = opts.gains.get(d);
        lyapunov.push(lyapunov_constants(g.kp, g.kd, output_kinds(d).len()).ok_or(
            StabilityError::InvalidGains {
                domain: d,
                kp: g.kp,
                kd: g.kd,
            },
        )?);
    }
    Ok(lyapunov.try_into().expect("three domains"))
}

/// The maxima over `ro.samples` perturbed one-step walks of each measured quantity. The
/// directions come from one seeded sequence; the walks run in parallel and are folded in sample
/// order (maxima, and the first failing sample's error), so the report's bytes do not depend on
/// the thread count.
fn sample_maxima(
    gait: &Gait,
    frame: &ErrorFrame,
    lins: &[SwitchLinearization],
    walk: &SimOptions,
    ro: &RatioOptions,
) -> Result<SampleMeasure, StabilityError> {
    let section = Section::of_gait(gait);
    let mut rng = ChaCha8Rng::seed_from_u64(ro.seed);
    let directions: Vec<DVector<f64>> = (0..ro.samples)
        .map(|_| {
            DVector::<f64>::from_fn(13, |_, _| rng.sample(StandardNormal)).normalize() * ro.radius
        })
        .collect();
    let measured: Vec<Result<SampleMeasure, StabilityError>> = directions
        .par_iter()
        .enumerate()
        .map(|(sample, z)| measure_sample(gait, frame, lins, &section, walk, sample, z))
        .collect();
    let mut worst = SampleMeasure {
        ratio: [0.0; 3],
        time_error: [0.0; 3],
        foothold: 0.0,
        k_f: 0.0,
    };
    for m in measured {
        let m = m?;
        for k in 0..3 {
            worst.ratio[k] = worst.ratio[k].max(m.ratio[k]);
            worst.time_error[k] = worst.time_error[k].max(m.time_error[k]);
        }
        worst.foothold = worst.foothold.max(m.foothold);
        worst.k_f = worst.k_f.max(m.k_f);
    }
    Ok(worst)
}

/// Each switch's Lipschitz estimates, scaled up by the largest sample-to-bound ratio where the
/// samples exceed the linearization, and its ε = max |T − τ| / Δτ.
fn switch_estimates(
    lins: Vec<SwitchLinearization>,
    worst: &SampleMeasure,
    durations: [f64; 3],
) -> Vec<SwitchEstimate> {
    lins.into_iter()
        .enumerate()
        .map(|(k, lin)| {
            let factor = worst.ratio[k].max(1.0);
            SwitchEstimate {
                switch: format!("{} → {}", Domain::ALL[k], Domain::ALL[k].next()),
                sample_bound_ratio: worst.ratio[k],
                l_x: lin.l_x * factor,
                l_t: lin.l_t * factor,
                epsilon: worst.time_error[k] / durations[k],
                max_time_error: worst.time_error[k],
                max_foothold_offset: lin.heel_foothold.map(|_| worst.foothold),
                linearization: lin,
            }
        })
        .collect()
}

/// ρ = 2c₂F L̄²/c₁F of Eq. (44) from the per-domain decays and the switch estimates.
fn assemble(
    ro: &RatioOptions,
    lyapunov: [LyapunovConstants; 3],
    durations: [f64; 3],
    k_f: f64,
    switches: Vec<SwitchEstimate>,
) -> RatioReport {
    let [f, u, o] = [&switches[0], &switches[1], &switches[2]];
    let [df, du, dd] = durations;
    let a_f = decay(&lyapunov[0], f.epsilon, df);
    let a_u = decay(&lyapunov[1], u.epsilon, du);
    let a_o = decay(&lyapunov[2], o.epsilon, dd);
    let gain_ua = a_u.max(1.0);
    let n_bar = o.l_t * o.epsilon * dd
        + o.l_x
            * a_o
            * (u.l_t * u.epsilon * du
                + u.l_x * (k_f * (1.0 + u.epsilon) * du + gain_ua * f.l_t * f.epsilon * df));
    let chain = |g: f64| o.l_x * a_o * u.l_x * g * f.l_x * a_f;
    let l_bar = chain(gain_ua);
    let rho_of = |l: f64| 2.0 * lyapunov[0].c2 * l * l / lyapunov[0].c1;
    let rho = rho_of(l_bar);
    RatioReport {
        options: ro.clone(),
        lyapunov,
        durations,
        k_f,
        decay_fa: a_f,
        decay_oa: a_o,
        gain_ua,
        n_bar,
        l_bar,
        rho,
        rho_paper_chain: rho_of(chain(1.0)),
        a3_holds: rho < 1.0,
        corrections: CORRECTIONS.to_vec(),
        switches,
    }
}
