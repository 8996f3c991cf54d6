//! Feasibility before a run: IK along both hands' paths, reporting how close each arm comes to
//! its joint limits and to a singularity, and the first time a hand leaves reach.
//!
//! The payload trajectory is sampled at the control period (at most [`MAX_SAMPLES`] samples,
//! evenly spaced); each hand's target is the payload pose times its grasp, and each sample's IK
//! is warm-started from the previous answer, starting at the run's initial posture, so the
//! sweep follows the branch a run would.

use bimanual_kinematics::{IkOptions, IkSolver, Robot};
use nalgebra::Dyn;

use crate::error::SimError;
use crate::scenario::Scenario;
use crate::setup::{RunOptions, Setup};

/// Most trajectory samples a check takes.
pub const MAX_SAMPLES: usize = 4000;

/// What the sweep found for one arm.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmReport {
    /// The arm's name.
    pub arm: String,
    /// Smallest distance of any joint to its nearest limit (rad), the joint, and when (s).
    pub min_margin_rad: f64,
    /// The joint with the smallest margin.
    pub min_margin_joint: String,
    /// When the smallest margin occurred (s).
    pub min_margin_at_s: f64,
    /// Smallest singular value of the Jacobian along the path, and when (s).
    pub min_sigma: f64,
    /// When the smallest singular value occurred (s).
    pub min_sigma_at_s: f64,
    /// The first time a joint reaches a limit (within 1e-6 rad): where a run's controller
    /// starts to lose the task if the others cannot take it over.
    pub first_limit_at_s: Option<f64>,
    /// The largest joint speed along the path as a multiple of the joint's limit, the joint, and
    /// when; above 1 the motion is too fast for the arm.
    pub max_speed_ratio: f64,
    /// The joint with the largest speed ratio.
    pub max_speed_joint: String,
    /// When the largest speed ratio occurred (s).
    pub max_speed_at_s: f64,
    /// The first time the hand's target could not be reached (IK failed), with why.
    pub unreachable_at_s: Option<f64>,
    /// The IK (or Jacobian) error at `unreachable_at_s`.
    pub unreachable_why: Option<String>,
}

/// The whole check.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Intervals the path was split into: IK was solved at `samples + 1` evenly spaced times
    /// from 0 to the scenario's duration (fewer if a hand left reach).
    pub samples: usize,
    /// What the sweep found for the left-side and the right-side arm.
    pub arms: [ArmReport; 2],
}

impl Report {
    /// True when both hands stay within reach along the whole path and no joint needs more than
    /// its speed limit.
    pub fn feasible(&self) -> bool {
        self.arms
            .iter()
            .all(|a| a.unreachable_at_s.is_none() && a.max_speed_ratio <= 1.0)
    }

    /// A few lines for a terminal.
    pub fn table(&self) -> String {
        let mut out = format!(
            "{:<10} {:>16} {:>18} {:>8} {:>8} {:>12} {:>10}  reach\n",
            "arm", "min margin (rad)", "joint", "min σ", "at (s)", "max speed", "at limit"
        );
        for a in &self.arms {
            let reach = match (a.unreachable_at_s, &a.unreachable_why) {
                (Some(t), Some(why)) => format!("lost at t = {t:.3} s: {why}"),
                _ => "whole path".to_string(),
            };
            let limit = a.first_limit_at_s.map_or("-".to_string(), |t| format!("{t:.3} s"));
            out.push_str(&format!(
                "{:<10} {:>16.4} {:>18} {:>8.4} {:>8.3} {:>11.0}% {:>10}  {reach}\n",
                a.arm,
                a.min_margin_rad,
                a.min_margin_joint,
                a.min_sigma,
                a.min_sigma_at_s,
                100.0 * a.max_speed_ratio,
                limit
            ));
            if a.max_speed_ratio > 1.0 {
                out.push_str(&format!(
                    "{:<10} too fast: {} needs {:.1}x its speed limit at t = {:.3} s\n",
                    "", a.max_speed_joint, a.max_speed_ratio, a.max_speed_at_s
                ));
            }
        }
        out
    }
}

/// Sweeps IK along both hands' paths of `scenario` on `robot` (arms and initial posture as a run
/// with `options` would pick them).
pub fn check(robot: &Robot, scenario: &Scenario, options: &RunOptions) -> Result<Report, SimError> {
    let setup = Setup::new(robot, scenario, options)?;
    let duration = scenario.duration_s();
    let samples = setup.n_steps.clamp(1, MAX_SAMPLES);
    let opts = IkOptions {
        restarts: 0,
        max_iterations: 100,
        ..IkOptions::default()
    };
    let arms = [0, 1].map(|i| {
        let chain = &setup.chains[i];
        let n = chain.dof();
        let mut solver = IkSolver::new(Dyn(n));
        let mut q = setup.q0[i].clone();
        let mut next = vec![0.0; n];
        let mut report = ArmReport {
            arm: setup.arm_names[i].clone(),
            min_margin_rad: f64::INFINITY,
            min_margin_joint: String::new(),
            min_margin_at_s: 0.0,
            min_sigma: f64::INFINITY,
            min_sigma_at_s: 0.0,
            first_limit_at_s: None,
            max_speed_ratio: 0.0,
            max_speed_joint: String::new(),
            max_speed_at_s: 0.0,
            unreachable_at_s: None,
            unreachable_why: None,
        };
        for k in 0..=samples {
            let t = duration * k as f64 / samples as f64;
            let hand = scenario.trajectory.sample(t).pose * setup.grasp.payload_from_hand[i];
            match solver.solve(chain, &hand, &q, &opts, &mut next) {
                Ok(_) => {
                    if k > 0 {
                        let h = duration / samples as f64;
                        for (j, spec) in chain.joints().iter().enumerate() {
                            let ratio = (next[j] - q[j]).abs() / h / spec.velocity_limit_rad_s;
                            if ratio > report.max_speed_ratio {
                                report.max_speed_ratio = ratio;
                                report.max_speed_joint.clone_from(&spec.name);
                                report.max_speed_at_s = t;
                            }
                        }
                    }
                    q.copy_from_slice(&next)
                }
                Err(e) => {
                    report.unreachable_at_s = Some(t);
                    report.unreachable_why = Some(e.to_string());
                    break;
                }
            }
            for (j, spec) in chain.joints().iter().enumerate() {
                let margin = (q[j] - spec.lower_rad).min(spec.upper_rad - q[j]);
                if margin < 1e-6 && report.first_limit_at_s.is_none() {
                    report.first_limit_at_s = Some(t);
                }
                if margin < report.min_margin_rad {
                    report.min_margin_rad = margin;
                    report.min_margin_joint.clone_from(&spec.name);
                    report.min_margin_at_s = t;
                }
            }
            let sigma = chain
                .singular_values(&q)
                .map_err(SimError::from)
                .map(|s| s.into_iter().fold(f64::INFINITY, f64::min));
            match sigma {
                Ok(s) if s < report.min_sigma => {
                    report.min_sigma = s;
                    report.min_sigma_at_s = t;
                }
                Ok(_) => {}
                Err(e) => {
                    report.unreachable_at_s = Some(t);
                    report.unreachable_why = Some(e.to_string());
                    break;
                }
            }
        }
        report
    });
    Ok(Report { samples, arms })
}
