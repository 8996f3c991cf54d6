//! The initial posture of an arm whose hand must be at a given pose, for any robot: a
//! deterministic multi-start inverse-kinematics search that keeps the answer farthest from the
//! joint limits and from singularities.
//!
//! Seeds: the centre of the joint limits, then [`SEEDS`] − 1 points drawn uniformly within the
//! limits (±π for an unlimited joint) from a fixed-seed generator, so the answer is the same on
//! every run and machine. Each seed is solved by damped Gauss–Newton IK without restarts; of the
//! converged answers the one with the largest score wins:
//!
//! score = (smallest joint-limit margin as a fraction of the joint's half range) × σ_min(J),
//!
//! so an answer must be clear of both the limits and the singular configurations to win.

use bimanual_kinematics::rng::SplitMix64;
use bimanual_kinematics::{Chain, IkOptions, IkSolver, KinematicsError, Pose};
use nalgebra::Dyn;

/// Seeds tried per arm.
pub const SEEDS: usize = 24;

/// What the search found for one arm.
#[derive(Debug, Clone, PartialEq)]
pub struct Posture {
    /// Joint angles (rad).
    pub q: Vec<f64>,
    /// Smallest joint-limit margin as a fraction of the joint's half range (1 at the centre).
    pub margin: f64,
    /// Smallest singular value of the Jacobian there.
    pub sigma_min: f64,
}

/// Smallest distance to a limit over all joints, each as a fraction of its half range
/// (unlimited joints count as 1).
pub fn limit_margin(chain: &Chain, q: &[f64]) -> f64 {
    chain
        .lower()
        .iter()
        .zip(chain.upper())
        .zip(q)
        .map(|((lo, hi), q)| {
            let half = 0.5 * (hi - lo);
            if half.is_finite() && half > 0.0 {
                ((q - lo).min(hi - q) / half).max(0.0)
            } else {
                1.0
            }
        })
        .fold(1.0, f64::min)
}

/// The best posture putting `chain`'s tool at `target` (root frame), or the last IK error if no
/// seed converges.
pub fn search(chain: &Chain, target: &Pose) -> Result<Posture, KinematicsError> {
    let n = chain.dof();
    let mut solver = IkSolver::new(Dyn(n));
    let options = IkOptions {
        restarts: 0,
        max_iterations: 200,
        ..IkOptions::default()
    };
    let bounds: Vec<(f64, f64)> = chain
        .lower()
        .iter()
        .zip(chain.upper())
        .map(|(lo, hi)| (lo.max(-std::f64::consts::PI), hi.min(std::f64::consts::PI)))
        .collect();
    let mut rng = SplitMix64::new(0x5eed_0fa1);
    let mut seed: Vec<f64> = bounds.iter().map(|(lo, hi)| 0.5 * (lo + hi)).collect();
    let mut q = vec![0.0; n];
    let mut best: Option<Posture> = None;
    let mut last_error = None;
    for k in 0..SEEDS {
        if k > 0 {
            for (s, (lo, hi)) in seed.iter_mut().zip(&bounds) {
                *s = rng.range(*lo, *hi);
            }
        }
        match solver.solve(chain, target, &seed, &options, &mut q) {
            Ok(_) => {
                let margin = limit_margin(chain, &q);
                let sigma_min = chain.singular_values(&q)?.into_iter().fold(f64::INFINITY, f64::min);
                if best
                    .as_ref()
                    .is_none_or(|b| margin * sigma_min > b.margin * b.sigma_min)
                {
                    best = Some(Posture {
                        q: q.clone(),
                        margin,
                        sigma_min,
                    });
                }
            }
            Err(e) => last_error = Some(e),
        }
    }
    best.ok_or_else(|| {
        last_error.unwrap_or(KinematicsError::InvalidArgument {
            what: "posture search",
            problem: "tried no seed",
        })
    })
}
