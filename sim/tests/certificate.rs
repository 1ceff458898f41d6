//! The quadratic certificate of (A3) on the step-to-step map: the Stein solve against closed
//! forms and its own residual, the certified ratio as a bound on the linear map, and the
//! first-order certificate against perturbed walks of P1.

use gaitlab_sim::analysis::stability::{
    deviation_sequence, observed_radius, poincare_jacobian, quadratic_ratio, stein,
    step_certificate, PoincareReport, OBSERVED_TOLERANCE,
};
use gaitlab_sim::analysis::verify::walk_options;
use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::hybrid::SimOptions;
use nalgebra::{DMatrix, DVector};

fn p1() -> Gait {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../gaits/p1-planar7-v0.20.json"
    );
    Gait::from_file(std::path::Path::new(path)).expect("the shipped P1 gait reads")
}

/// For A = diag(a_i), AᵀPA − P = −I has P = diag(1/(1 − a_i²)), and the largest V(Ax)/V(x) is
/// max a_i² (the floor r², reached along the slowest axis).
#[test]
fn the_stein_solution_matches_the_diagonal_closed_form() {
    let a = [0.9, -0.5, 0.1, 0.0];
    let m = DMatrix::from_diagonal(&DVector::from_row_slice(&a));
    let p = stein(&m, &DMatrix::identity(4, 4)).expect("solvable");
    for (i, ai) in a.iter().enumerate() {
        assert!((p[(i, i)] - 1.0 / (1.0 - ai * ai)).abs() < 1e-12, "{p}");
        for j in 0..4 {
            if j != i {
                assert!(p[(i, j)].abs() < 1e-12, "{p}");
            }
        }
    }
    // Diagonal A and P: V(Ax)/V(x) = Σ P_i a_i² x_i² / Σ P_i x_i², at most max a_i² = 0.81.
    let ratio = quadratic_ratio(&m, &p).expect("P > 0");
    assert!((ratio - 0.81).abs() < 1e-12, "{ratio}");
    let scaled = DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, 4.0, 9.0, 16.0]));
    assert!((quadratic_ratio(&m, &scaled).unwrap() - 0.81).abs() < 1e-12);
    // A non-normal A = [[0.5, 1], [0, 0.5]]: with P = I the ratio is σ_max(A)² > r² = 0.25;
    // the certificate's P does better, and never beats the floor.
    let shear = DMatrix::from_row_slice(2, 2, &[0.5, 1.0, 0.0, 0.5]);
    let sigma = shear.singular_values().max();
    let euclid = quadratic_ratio(&shear, &DMatrix::identity(2, 2)).unwrap();
    assert!((euclid - sigma * sigma).abs() < 1e-12, "{euclid}");
    let c = step_certificate(&shear, 0.5).expect("stable");
    assert!(c.rho_cert < euclid && c.rho_cert >= 0.25, "{c:?}");
}

/// On P1's map: P is symmetric positive definite and solves its Stein equation; ρ_cert lies
/// between the floor r² and ten times it and below 1; and V(Φx) ≤ ρ_cert V(x) holds for the
/// linear map along many directions, with equality approached along P's stiffest direction.
#[test]
fn p1s_certificate_is_a_bound_on_its_linearized_map() {
    let gait = p1();
    let opts = walk_options(&SimOptions::default());
    let map = poincare_jacobian(&gait, &opts, 1e-6).expect("the map");
    let report = PoincareReport::of(&map, 1e-6);
    let c = step_certificate(&map, report.spectral_radius).expect("a stable map");
    assert!(c.certified && c.rho_cert < 1.0, "{c:?}");
    assert!(
        c.floor <= c.rho_cert && c.rho_cert <= 10.0 * c.floor,
        "{c:?}"
    );
    assert!(c.stein_residual < 1e-10, "{c:?}");
    let n = map.nrows();
    let p = DMatrix::from_fn(n, n, |i, j| c.p[i][j]);
    assert!((&p - p.transpose()).abs().max() < 1e-9 * p.abs().max());
    let a = &map / c.gamma;
    let residual = (a.transpose() * &p * &a - &p + DMatrix::identity(n, n)).norm();
    assert!(residual < 1e-8 * p.norm(), "{residual}");
    assert!(p.symmetric_eigenvalues().min() > 0.0);
    let v = |x: &DVector<f64>| (x.transpose() * &p * x)[0];
    let mut worst: f64 = 0.0;
    for k in 0..200 {
        let x = DVector::from_fn(n, |i, _| ((k * 31 + i * 17) as f64 * 0.618).sin());
        let ratio = v(&(&map * &x)) / v(&x);
        assert!(
            ratio <= c.rho_cert * (1.0 + 1e-9),
            "{ratio} > {}",
            c.rho_cert
        );
        worst = worst.max(ratio);
    }
    let stiff = p.clone().symmetric_eigen();
    let x = stiff
        .eigenvectors
        .column(stiff.eigenvalues.imax())
        .into_owned();
    worst = worst.max(v(&(&map * &x)) / v(&x));
    assert!(worst > 0.5 * c.rho_cert, "{worst} against {}", c.rho_cert);
}

/// The first-order certificate against walks: 1e-4 off P1's orbit, every walk's V_F falls by at
/// least ρ_cert per step (to the map's accuracy), and a walk along P's stiffest direction
/// measured independently of `observed_radius` agrees.
#[test]
fn perturbed_walks_of_p1_keep_the_certified_ratio() {
    let gait = p1();
    let opts = walk_options(&SimOptions::default());
    let map = poincare_jacobian(&gait, &opts, 1e-6).expect("the map");
    let c = step_certificate(&map, PoincareReport::of(&map, 1e-6).spectral_radius).unwrap();
    let observed = observed_radius(&gait, &opts, &c).expect("walks");
    assert!(observed.radius >= 1e-4, "{observed:?}");
    let n = map.nrows();
    let p = DMatrix::from_fn(n, n, |i, j| c.p[i][j]);
    let stiff = p.clone().symmetric_eigen();
    let x = stiff
        .eigenvectors
        .column(stiff.eigenvalues.imax())
        .into_owned()
        * 1e-4;
    let walk = deviation_sequence(&gait, &opts, &x, 2).expect("a walk");
    let v = |x: &DVector<f64>| (x.transpose() * &p * x)[0];
    let ratio = v(&walk.deviations[1]) / v(&walk.deviations[0]);
    assert!(
        ratio <= c.rho_cert * (1.0 + OBSERVED_TOLERANCE),
        "{ratio} > {}",
        c.rho_cert
    );
    assert!(
        ratio > 0.5 * c.rho_cert,
        "the stiff direction is not the worst: {ratio}"
    );
}
