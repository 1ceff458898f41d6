//! Shared helpers of the sim integration tests: seeded random states.
#![allow(dead_code)]

use gaitlab_sim::{RobotModel, VectorQ, VectorU};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// A configuration within the joint limits, hip 0.6–0.9 m high, torso within ±0.4 rad.
pub fn random_q(model: &RobotModel, rng: &mut StdRng) -> VectorQ {
    let limits = model.joint_limits_q();
    let mut q = VectorQ::zeros();
    q[0] = rng.random_range(-1.0..1.0);
    q[1] = rng.random_range(0.6..0.9);
    q[2] = rng.random_range(-0.4..0.4);
    for i in 0..6 {
        q[3 + i] = rng.random_range(limits[i][0]..limits[i][1]);
    }
    q
}

pub fn random_vector<const N: usize>(rng: &mut StdRng, scale: f64) -> nalgebra::SVector<f64, N> {
    nalgebra::SVector::from_fn(|_, _| rng.random_range(-scale..scale))
}

pub fn random_u(rng: &mut StdRng) -> VectorU {
    random_vector::<6>(rng, 50.0)
}
