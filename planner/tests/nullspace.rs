//! The augmented matrix's rough projection against dense linear algebra (nalgebra's SVD), on a
//! random sparse full-row-rank J (20 × 35, ~20 % dense).

mod common;

use common::{dense, random_jacobian, random_matrix};
use gaitlab_planner::solver::nullspace::NullSpace;
use nalgebra::{DMatrix, DVector};

#[test]
fn the_rough_projection_is_in_the_null_space_and_near_the_orthogonal_one() {
    let (m, n) = (20, 35);
    let t = random_jacobian(m, n);
    let j = dense(m, n, &t);
    let projector = DMatrix::<f64>::identity(n, n) - j.clone().pseudo_inverse(1e-14).unwrap() * &j;
    // Directions far from null(J), as the first iteration's random ones, and a basis of a
    // nearby null space, as a later iteration's.
    let far = random_matrix(n, 3, 5);
    let nearby: Vec<(usize, usize, f64)> = t
        .iter()
        .map(|&(i, k, v)| (i, k, v * (1.0 + 1e-3 * ((i + 2 * k) as f64).sin())))
        .collect();
    let j_nearby = dense(m, n, &nearby);
    let near = (DMatrix::<f64>::identity(n, n)
        - j_nearby.clone().pseudo_inverse(1e-14).unwrap() * &j_nearby)
        * random_matrix(n, 3, 6);
    let ns = NullSpace::new(n, m, &t).expect("factored");
    for v in [far, near] {
        let got = ns.rough_projection(&v);
        for k in 0..v.ncols() {
            let vk = DVector::from_fn(n, |i, _| v[(i, k)]);
            let expected = &projector * &vk;
            let g = DVector::from_fn(n, |i, _| got[(i, k)]);
            // Unrefined, the correction c = v − Pv carries the shifted factorization's relative
            // error (a pivot of −1e-12 amplifies rounding by up to 1e12 ε ≈ 1e-4; measured
            // 3e-5 … 7e-5 here), so the result is within 1e-3 ‖c‖ of the orthogonal projection,
            // while J times it is as small as an exact solve leaves it (1e-12; ~1e-15 measured).
            let correction = (&vk - &expected).amax();
            assert!(
                correction > 1e-5,
                "a non-trivial correction: {correction:e}"
            );
            let err = (&g - &expected).amax();
            assert!(
                err < 1e-3 * correction,
                "projection error {err:e} of {correction:e}"
            );
            let leak = (&j * &g).amax();
            assert!(leak < 1e-12, "J P v = {leak:e}");
        }
    }
}
