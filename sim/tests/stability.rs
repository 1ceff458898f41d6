//! The stability analysis (SPEC §6) on hand-computed cases and on the shipped P1 gait: the
//! Lyapunov constants in closed form, the switching maps' linearization against perturbed walks,
//! and ρ composed from its ingredients as Eq. (40) chains them.

use gaitlab_sim::analysis::stability::{
    error_coordinates, lyapunov_constants, lyapunov_ratio, ErrorFrame, RatioOptions,
};
use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::hybrid::{simulate, InitialCondition, SimOptions};
use gaitlab_sim::model::kinematics::Kinematics;
use gaitlab_sim::model::reset::{project_onto_held, switch_state};
use gaitlab_sim::topology::ContactPoint;
use gaitlab_sim::Domain;

fn p1() -> Gait {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../gaits/p1-planar7-v0.20.json"
    );
    Gait::from_file(std::path::Path::new(path)).expect("the shipped P1 gait reads")
}

fn one_step() -> SimOptions {
    SimOptions {
        steps: 1,
        ..SimOptions::default()
    }
}

/// c₁, c₂ of ÿ = −225 y − 15 ẏ against the closed-form solution of AᵀP + PA = −I for
/// A = [[0, 1], [−k_p, −k_d]]: p₁₂ = 1/(2k_p), p₂₂ = (1 + 1/k_p)/(2k_d), p₁₁ = k_p p₂₂ + k_d p₁₂.
#[test]
fn lyapunov_constants_match_the_closed_form() {
    let (kp, kd): (f64, f64) = (225.0, 15.0);
    let p12 = 1.0 / (2.0 * kp);
    let p22 = (1.0 + 1.0 / kp) / (2.0 * kd);
    let p11 = kp * p22 + kd * p12;
    let (mean, half) = (
        (p11 + p22) / 2.0,
        ((p11 - p22).powi(2) / 4.0 + p12 * p12).sqrt(),
    );
    for outputs in [1, 5, 6] {
        let c = lyapunov_constants(kp, kd, outputs).expect("Hurwitz");
        assert!((c.c1 - (mean - half)).abs() < 1e-12, "{c:?}");
        assert!((c.c2 - (mean + half)).abs() < 1e-10, "{c:?}");
        assert!((c.c3 - 1.0 / (mean + half)).abs() < 1e-12);
    }
    assert!(lyapunov_constants(0.0, 15.0, 6).is_none());
}

/// The closed-form c₁, c₂, c₃ of one 2×2 block.
fn closed_form(kp: f64, kd: f64) -> (f64, f64, f64) {
    let p12 = 1.0 / (2.0 * kp);
    let p22 = (1.0 + 1.0 / kp) / (2.0 * kd);
    let p11 = kp * p22 + kd * p12;
    let mean = (p11 + p22) / 2.0;
    let half = ((p11 - p22).powi(2) / 4.0 + p12 * p12).sqrt();
    (mean - half, mean + half, 1.0 / (mean + half))
}

/// ρ, N̄ and L̄ recomputed from the report's ingredients with the closed-form constants, as
/// Eqs. (38)–(44) chain them (with the report's four stated corrections).
#[test]
fn the_ratio_is_composed_as_eq_40_chains_its_ingredients() {
    let gait = p1();
    let ro = RatioOptions {
        samples: 4,
        ..RatioOptions::default()
    };
    let r = lyapunov_ratio(&gait, &one_step(), &ro).expect("the ratio is estimated");
    let (c1, c2, c3) = closed_form(225.0, 15.0);
    let a = |eps: f64, dt: f64| (c2 / c1).sqrt() * (-c3 / 2.0 * (1.0 - eps) * dt).exp();
    let [f, u, o] = [&r.switches[0], &r.switches[1], &r.switches[2]];
    let [df, du, dd] = [gait.durations.fa, gait.durations.ua, gait.durations.oa];
    let (af, au, ao) = (a(f.epsilon, df), a(u.epsilon, du), a(o.epsilon, dd));
    let gu = au.max(1.0);
    let l_bar = o.l_x * ao * u.l_x * gu * f.l_x * af;
    let n_bar = o.l_t * o.epsilon * dd
        + o.l_x
            * ao
            * (u.l_t * u.epsilon * du
                + u.l_x * (r.k_f * (1.0 + u.epsilon) * du + gu * f.l_t * f.epsilon * df));
    let rho = 2.0 * c2 * l_bar * l_bar / c1;
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * y.abs();
    assert!(close(r.l_bar, l_bar), "{} vs {l_bar}", r.l_bar);
    assert!(close(r.n_bar, n_bar), "{} vs {n_bar}", r.n_bar);
    assert!(close(r.rho, rho), "{} vs {rho}", r.rho);
    assert!(r.rho.is_finite() && r.rho > 0.0);
    assert_eq!(r.a3_holds, r.rho < 1.0);
    for s in &r.switches {
        // Eq. (34), impact invariance: the nominal orbit switches into zero error.
        assert!(s.linearization.nominal_post < 1e-6, "{s:?}");
        // Perturbed walks switch off τ, and the linear bound of Eqs. (35)–(37) holds on them.
        assert!(s.epsilon > 0.0 && s.l_x > 0.0 && s.l_t > 0.0, "{s:?}");
        assert!(
            s.sample_bound_ratio > 0.0 && s.sample_bound_ratio <= 1.0,
            "{s:?}"
        );
    }
    // Off the orbit the stance foot's pitch deviates from its nominal course in UA.
    assert!(r.k_f > 0.0);
}

/// The linearized switching maps predict the errors after each switch of a perturbed walk:
/// x⁺ ≈ x⁺₀ + ∂Δ/∂x (x⁻ − x⁻₀) + ∂Δ/∂t (T − T₀) (+ ∂Δ/∂p δp for where the swing heel landed,
/// at OA → FA), the partial derivatives (central differences of the chart
/// and the reset maps, no integration) checked against the simulator's guards and resets.
#[test]
fn the_switching_linearization_predicts_a_perturbed_walk() {
    let gait = p1();
    let opts = one_step();
    let r = lyapunov_ratio(
        &gait,
        &opts,
        &RatioOptions {
            samples: 1,
            ..RatioOptions::default()
        },
    )
    .unwrap();
    let nominal = simulate(&gait, &InitialCondition::from_gait(&gait, 0.0), &opts);
    let frame = ErrorFrame::new(&gait, true, &nominal.trace).unwrap();
    // 0.1 mm ahead of x_d on the nominal foothold (the maps' charts hold the stance foot where the
    // nominal orbit has it; see the module docs), and the torso rotating 1e-3 rad/s faster
    // (projected onto the contacts).
    let mut init = InitialCondition::from_gait(&gait, 0.0);
    init.t = -1e-4 / gait.speed;
    init.dq[2] += 1e-3;
    init.dq = project_onto_held(&gait.robot, Domain::FA, &init.q, &init.dq).unwrap();
    let run = simulate(&gait, &init, &opts);
    // The errors just before and after switch k of a walk.
    let switch_errors = |run: &gaitlab_sim::hybrid::SimResult, k: usize| {
        let from = Domain::ALL[k];
        let t = run.steps[0].switch_times[k];
        let pre = run
            .trace
            .iter()
            .rev()
            .find(|row| row.domain == from && row.t == t)
            .unwrap();
        let (q, dq) = if from == Domain::OA {
            let (q, dq, _) = switch_state(&gait.robot, from, &pre.q, &pre.dq).unwrap();
            (q, dq)
        } else {
            let row = run
                .trace
                .iter()
                .find(|row| row.domain == from.next() && row.t == t)
                .unwrap();
            (row.q, row.dq)
        };
        (
            t,
            error_coordinates(&frame, from, t, &pre.q, &pre.dq, false),
            error_coordinates(&frame, from.next(), t, &q, &dq, true),
        )
    };
    for (k, from) in Domain::ALL.into_iter().enumerate() {
        let lin = &r.switches[k].linearization;
        let (t0, x0_minus, x0_plus) = switch_errors(&nominal, k);
        let (t, x_minus, x_plus) = switch_errors(&run, k);
        assert_eq!(t0, lin.time);
        let mut predicted = &x0_plus + &lin.d_x * (&x_minus - &x0_minus) + &lin.d_t * (t - t0);
        if let (Some(d_p), Some(p0)) = (&lin.d_p, lin.heel_foothold) {
            // Where the swing heel landed, which x_O does not hold.
            let pre = run
                .trace
                .iter()
                .rev()
                .find(|row| row.domain == from)
                .unwrap();
            let kin = Kinematics::new(&gait.robot, &pre.q, &pre.dq);
            predicted += d_p * (kin.contact(&gait.robot, ContactPoint::SwHeel).p.x - p0);
        }
        assert!(
            x_plus.norm() > 1e-6,
            "{from}: the perturbation reaches the switch"
        );
        let miss = (&x_plus - &predicted).norm() / x_plus.norm();
        // Second-order terms of a 1e-3 perturbation against first-order ones, plus the orbit's
        // the guards' location (1e-12 s): well under 1 %.
        assert!(miss < 1e-2, "{from}: relative miss {miss:.3e}");
    }
}

/// The same seed gives the same samples, another seed other ones.
#[test]
fn the_ratio_is_deterministic_for_a_seed() {
    let gait = p1();
    let est = |seed: u64| {
        let ro = RatioOptions {
            samples: 2,
            seed,
            ..RatioOptions::default()
        };
        let r = lyapunov_ratio(&gait, &one_step(), &ro).unwrap();
        serde_json::to_string(&r).unwrap()
    };
    assert_eq!(est(7), est(7));
    assert_ne!(est(7), est(8));
}

/// The per-phase decay √(c₂/c₁) e^{−c₃t/2} is a bound on the PD error dynamics: against the
/// exact solution x(t) = e^{At} x₀ of ÿ = −k_p y − k_d ẏ, over many directions and times, the
/// largest gain ‖x(t)‖/‖x₀‖ stays below it (at 225/15 and 25/5), and at some time comes within
/// a factor 3 of it, so the exponent is not the paper's c₃/(2c₂), which is 1/c₂ ≈ 30 times
/// weaker here.
#[test]
fn the_phase_decay_bounds_the_error_dynamics() {
    use gaitlab_sim::analysis::stability::decay;
    use nalgebra::Matrix2;
    for (kp, kd) in [(225.0, 15.0), (25.0, 5.0)] {
        let c = lyapunov_constants(kp, kd, 1).expect("Hurwitz");
        let a = Matrix2::new(0.0, 1.0, -kp, -kd);
        let mut tightest: f64 = 0.0;
        for k in 1..=200 {
            let t = 0.005 * k as f64;
            let bound = decay(&c, 0.0, t);
            let gain = (a * t).exp().singular_values().max();
            assert!(
                gain <= bound * (1.0 + 1e-9),
                "{kp}/{kd} t = {t}: {gain} > {bound}"
            );
            tightest = tightest.max(gain / bound);
        }
        assert!(
            tightest > 1.0 / 3.0,
            "{kp}/{kd}: the bound is loose by {}",
            1.0 / tightest
        );
        let paper = (c.c2 / c.c1).sqrt() * (-c.c3 / (2.0 * c.c2) * 1.0).exp();
        assert!(
            decay(&c, 0.0, 1.0) < paper,
            "the corrected decay is the stronger bound"
        );
    }
}

/// The Poincaré map reads both sides in the section's coordinates. The perturbations the walks
/// start from are not those coordinates (the start's velocity is projected onto the contacts),
/// and at weak gains (25/5), where the map contracts slowly, the asymptotic step-to-step ratio
/// of a measured perturbed walk is the spectral radius: the map in one set of coordinates
/// matches it within 5 % (measured 0.34 against 0.346; mixed coordinates gave 0.470).
#[test]
fn the_poincare_map_in_one_set_of_coordinates_predicts_the_measured_contraction() {
    use gaitlab_sim::analysis::stability::{
        measured_contraction, poincare_jacobian, start_coordinates,
    };
    use gaitlab_sim::analysis::verify::walk_options;
    use gaitlab_sim::control::controller::Gains;
    let gait = p1();
    let c = start_coordinates(&gait, 1e-6).expect("the start's coordinates");
    let off = (&c - nalgebra::DMatrix::<f64>::identity(13, 13))
        .abs()
        .max();
    assert!(
        off > 0.1,
        "the start's coordinates are the section's: {off}"
    );
    let gains = Gains { kp: 25.0, kd: 5.0 };
    let opts = SimOptions {
        gains: gaitlab_sim::topology::PerDomain {
            fa: gains,
            ua: gains,
            oa: gains,
        },
        ..walk_options(&SimOptions::default())
    };
    let radius = |m: &nalgebra::DMatrix<f64>| {
        m.complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max)
    };
    let map = poincare_jacobian(&gait, &opts, 1e-6).expect("the map");
    let (corrected, mixed) = (radius(&map), radius(&(&map * &c)));
    // The measured rate: the least-squares slope of log ‖deviation‖ over steps 3–15 of a walk
    // started 1e-4 off (linear there: 1e-5 gives the same deviations ×0.1; past step 16 the
    // deviations reach the integrator's floor), which averages the dominant complex pair's beat.
    let walk = measured_contraction(&gait, &opts, 1e-4, 16).expect("the perturbed walk");
    assert!(walk.stopped.is_none(), "{:?}", walk.stopped);
    let d = &walk.deviations;
    let ks: Vec<f64> = (3..=15).map(|k| k as f64).collect();
    let logs: Vec<f64> = (3..=15).map(|k| d[k].ln()).collect();
    let (mk, ml) = (
        ks.iter().sum::<f64>() / 13.0,
        logs.iter().sum::<f64>() / 13.0,
    );
    let slope = ks
        .iter()
        .zip(&logs)
        .map(|(k, l)| (k - mk) * (l - ml))
        .sum::<f64>()
        / ks.iter().map(|k| (k - mk).powi(2)).sum::<f64>();
    let measured = slope.exp();
    assert!(
        d[15] > 1e-10,
        "the deviation reached the noise floor: {d:?}"
    );
    assert!(
        (corrected - measured).abs() < 0.05 * measured,
        "map {corrected} against measured {measured} ({d:?})"
    );
    assert!(
        (corrected - measured).abs() < (mixed - measured).abs(),
        "one set of coordinates {corrected}, mixed {mixed}, measured {measured}"
    );
}
