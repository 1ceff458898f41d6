//! The three-phase chain of (A3) (decision 044) on the shipped P1 gait: the phase maps against
//! the step map they compose and against walks started at their own sections, the periodic
//! Stein solution against its equations, and the stage ratios against perturbed walks.

use gaitlab_sim::analysis::stability::{
    entry, phase_chain, phase_map, quadratic_gain, stage_maps, step_sections, PhaseChain, StageMaps,
};
use gaitlab_sim::analysis::verify::walk_options;
use gaitlab_sim::control::controller::Gains;
use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::hybrid::{simulate, SimOptions};
use gaitlab_sim::topology::PerDomain;
use gaitlab_sim::Domain;
use nalgebra::{DMatrix, DVector};

fn p1() -> Gait {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../gaits/p1-planar7-v0.20.json"
    );
    Gait::from_file(std::path::Path::new(path)).expect("the shipped P1 gait reads")
}

fn at_gains(kp: f64, kd: f64) -> SimOptions {
    let g = Gains { kp, kd };
    SimOptions {
        gains: PerDomain {
            fa: g,
            ua: g,
            oa: g,
        },
        ..walk_options(&SimOptions::default())
    }
}

fn relative(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

fn radius(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max)
}

/// K_OF K_UO K_FU, from walks started at each phase's own section, is Φ from walks over the whole
/// step: UA's coordinates hold everything the walks carry past FA, in 12 of 13 directions (FA's
/// guard, the heel's normal force reaching zero, is one condition), and OA's 12, the foothold
/// among them, hold everything carried past UA.
#[test]
fn the_phase_maps_compose_to_the_step_map() {
    let gait = p1();
    for (kp, kd) in [(225.0, 15.0), (25.0, 5.0)] {
        let maps = stage_maps(&gait, &at_gains(kp, kd), 1e-6).expect("the maps");
        assert_eq!(
            (maps.fa_ua.shape(), maps.ua_oa.shape(), maps.oa_fa.shape()),
            ((13, 13), (12, 13), (13, 12))
        );
        let product = &maps.oa_fa * &maps.ua_oa * &maps.fa_ua;
        let off = relative(&product, &maps.step);
        assert!(off < 1e-5, "{kp}/{kd}: K_OF K_UO K_FU is {off} off Φ");
        assert!((off - maps.composition).abs() < 1e-12);
        assert!(maps.ua_gap < 1e-4, "{kp}/{kd}: UA gap {}", maps.ua_gap);
        // K_FU has rank 12: one direction of UA's 13 coordinates is no walk's.
        let sigma = maps.fa_ua.singular_values();
        assert!(sigma.min() < 1e-6 * sigma.max(), "{sigma}");
    }
}

/// FA's phase map from walks at its own section is the K_FU read off the step's walks, and
/// dropping OA's foothold coordinate breaks the composition: Δ_{O→F} depends on it (the
/// paper's x_O lacks it, finding 4).
#[test]
fn each_phase_map_is_its_sections_and_the_foothold_is_needed() {
    let gait = p1();
    let opts = at_gains(225.0, 15.0);
    let maps = stage_maps(&gait, &opts, 1e-6).expect("the maps");
    let sections = step_sections(&gait, &opts).expect("the sections");
    let fa = phase_map(&gait, &opts, &sections, 0, 1e-6).expect("FA's map");
    assert!(maps.fa_ua.norm() > 1.0);
    assert!(relative(&maps.fa_ua, &fa) < 1e-9);
    // OA's first coordinate direction with the heel's x held: the foothold's column removed.
    let foothold = sections[2].foothold_direction(&gait);
    assert!(foothold.norm() > 0.5, "{foothold}");
    let mut cut = maps.ua_oa.clone();
    for c in 0..cut.ncols() {
        let along = foothold.dot(&cut.column(c));
        cut.column_mut(c).axpy(-along, &foothold, 1.0);
    }
    let without = relative(&(&maps.oa_fa * cut * &maps.fa_ua), &maps.step);
    assert!(
        without > 1e-3,
        "the step does not depend on the foothold: {without}"
    );
}

/// The periodic Stein solution solves its three equations, is positive definite, and gives each
/// stage a ratio below β²; the chain bounds the step's ratio in P_F, which no quadratic V_F
/// brings below r²; the Euclidean chain of the same maps (Q = I) shows nothing.
fn check_chain(maps: &StageMaps, c: &PhaseChain) {
    let ks = [&maps.fa_ua, &maps.ua_oa, &maps.oa_fa];
    for (k, map) in ks.into_iter().enumerate() {
        let (p, next) = (&c.p[k], &c.p[(k + 1) % 3]);
        let n = p.nrows();
        let rhs = DMatrix::identity(n, n) + map.transpose() * next * map / c.beta.powi(2);
        assert!(relative(p, &rhs) < 1e-10, "stage {k}");
        assert!(p.clone().cholesky().is_some(), "P_{k} > 0");
        assert!(c.stage_ratios[k] < c.beta.powi(2), "{c:?}");
        let again = quadratic_gain(map, p, next).unwrap();
        assert!((again - c.stage_ratios[k]).abs() <= 1e-12 * again);
    }
    let phi = &maps.oa_fa * &maps.ua_oa * &maps.fa_ua;
    let r = radius(&phi);
    assert!(c.rho_chain >= c.rho_step * (1.0 - 1e-9), "{c:?}");
    assert!(c.rho_step >= r * r * (1.0 - 1e-9), "{c:?} r² {}", r * r);
    let euclid: f64 = c.euclidean_gains.iter().map(|g| g * g).product();
    assert!(euclid > 1.0, "Q = I already certifies: {euclid}");
}

#[test]
fn the_periodic_stein_chain_certifies_p1_at_the_papers_and_weak_gains() {
    let gait = p1();
    for (kp, kd, most) in [(225.0, 15.0, 1e-3), (25.0, 5.0, 0.5)] {
        let maps = stage_maps(&gait, &at_gains(kp, kd), 1e-6).expect("the maps");
        let c = phase_chain(&maps).expect("a chain");
        check_chain(&maps, &c);
        assert!(c.certified && c.rho_chain < most, "{kp}/{kd}: {c:?}");
    }
}

/// Walks 1e-5 off the orbit, read at the three sections: each stage's V ratio stays within its
/// γ² (to 1 %, the maps' accuracy), along the diagonal and P_F's stiffest direction.
#[test]
fn perturbed_walks_keep_every_stage_ratio() {
    let gait = p1();
    let opts = at_gains(225.0, 15.0);
    let maps = stage_maps(&gait, &opts, 1e-6).expect("the maps");
    let c = phase_chain(&maps).expect("a chain");
    let sections = step_sections(&gait, &opts).expect("the sections");
    let eig = c.p[0].clone().symmetric_eigen();
    let stiff = eig.eigenvectors.column(eig.eigenvalues.imax()).into_owned();
    let diagonal = DVector::from_element(13, 1.0 / 13f64.sqrt());
    let v = |p: &DMatrix<f64>, x: &DVector<f64>| (x.transpose() * p * x)[0];
    for d in [diagonal, stiff] {
        let init = sections[0].start(&gait, &(d * 1e-5)).unwrap();
        let run = simulate(
            &gait,
            &init,
            &SimOptions {
                steps: 1,
                ..opts.clone()
            },
        );
        let mut x = vec![sections[0].coordinates(&gait, init.t, &init.q, &init.dq)];
        for (k, from) in Domain::ALL.into_iter().enumerate() {
            let (t, q, dq) = entry(&gait, &run, from).expect("walked");
            x.push(sections[(k + 1) % 3].coordinates(&gait, t, &q, &dq));
        }
        for k in 0..3 {
            let ratio = v(&c.p[(k + 1) % 3], &x[k + 1]) / v(&c.p[k], &x[k]);
            assert!(
                ratio <= c.stage_ratios[k] * 1.01,
                "stage {k}: {ratio} against γ² {}",
                c.stage_ratios[k]
            );
        }
    }
}

/// `poincare_jacobian` walks only what Φ needs, and gives the same Φ as `stage_maps`.
#[test]
fn the_poincare_map_alone_is_the_stage_maps_step() {
    let gait = p1();
    let opts = at_gains(225.0, 15.0);
    let maps = stage_maps(&gait, &opts, 1e-6).expect("the maps");
    let phi = gaitlab_sim::analysis::stability::poincare_jacobian(&gait, &opts, 1e-6).unwrap();
    assert!(phi.norm() > 0.0);
    assert!(
        relative(&phi, &maps.step) < 1e-12,
        "{}",
        relative(&phi, &maps.step)
    );
}
