//! Test data shared by the null-space and SQP tests.
#![allow(dead_code)]

pub mod nlp;

use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random sparse J (m × n, ~20 % dense) of full row rank, as triplets.
pub fn random_jacobian(m: usize, n: usize) -> Vec<(usize, usize, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut t = Vec::new();
    for i in 0..m {
        // A diagonal entry keeps the rows independent; the rest is random.
        t.push((i, i, 1.0 + rng.random_range(0.0..1.0)));
        for j in 0..n {
            if j != i && rng.random_range(0.0..1.0) < 0.2 {
                t.push((i, j, rng.random_range(-2.0..2.0)));
            }
        }
    }
    // A duplicate entry adds up, as the Nlp's triplets do.
    t.push((0, 3, 0.5));
    t
}

/// The dense matrix of triplets (duplicates summed).
pub fn dense(m: usize, n: usize, t: &[(usize, usize, f64)]) -> DMatrix<f64> {
    let mut a = DMatrix::zeros(m, n);
    for &(i, j, v) in t {
        a[(i, j)] += v;
    }
    a
}

/// A random dense n × k matrix, entries uniform in [−1, 1) (of full rank almost surely).
pub fn random_matrix(n: usize, k: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    DMatrix::from_fn(n, k, |_, _| rng.random_range(-1.0..1.0))
}
