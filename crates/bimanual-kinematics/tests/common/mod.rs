#![allow(dead_code)]
use bimanual_humanoid::{self as humanoid, Side};
use bimanual_kinematics::Chain;
use bimanual_kinematics::rng::SplitMix64;

pub fn humanoid_arm(side: &str) -> Chain {
    humanoid::robot()
        .expect("humanoid URDF loads")
        .arm(side)
        .expect("arm exists")
        .clone()
}

pub fn dh_arm(side: Side) -> Chain {
    humanoid::dh_arm(side).expect("D-H arm builds")
}

/// Uniform random joint vector within the limits.
pub fn random_q(chain: &Chain, rng: &mut SplitMix64) -> Vec<f64> {
    chain
        .lower()
        .iter()
        .zip(chain.upper())
        .map(|(&l, &u)| rng.range(l, u))
        .collect()
}

pub fn random_vec(n: usize, scale: f64, rng: &mut SplitMix64) -> Vec<f64> {
    (0..n).map(|_| rng.range(-scale, scale)).collect()
}
