//! Resolved-motion control of an arm whose joint count is known only at run time (it comes from
//! a URDF): [`arm_controller`] picks the [`ArmController`] compiled for that count, so the
//! per-step maths stays on fixed-size stack matrices for every supported count, and the two arms
//! of a robot may differ.

use nalgebra::SVector;

use crate::chain::Chain;
use crate::control::{ArmController, ControlSettings, HandTargets, StepInfo};
use crate::error::KinematicsError;

/// Fewest joints an arm may have: the hand follows a 6-D pose.
pub const MIN_ARM_JOINTS: usize = 6;
/// Most joints an arm may have (the controllers are compiled for each count in between).
pub const MAX_ARM_JOINTS: usize = 12;

/// The joint command of one arm, whatever its joint count: rad, rad/s, rad/s².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandView<'a> {
    /// Commanded joint angles (rad), one per joint.
    pub q: &'a [f64],
    /// Commanded joint velocities (rad/s).
    pub qd: &'a [f64],
    /// Commanded joint accelerations (rad/s²).
    pub qdd: &'a [f64],
}

/// One arm's resolved-motion controller behind its joint count.
pub trait ArmControl: Send + Sync + std::fmt::Debug {
    /// Joints of the arm.
    fn dof(&self) -> usize;
    /// The chain this controller drives.
    fn chain(&self) -> &Chain;
    /// The current command (for the coming control period).
    fn command(&self) -> CommandView<'_>;
    /// One control period of `dt` seconds from the measured joint state `q` (rad), `qd` (rad/s);
    /// see [`ArmController::step`].
    fn step(
        &mut self,
        settings: &ControlSettings,
        target: &HandTargets,
        q: &[f64],
        qd: &[f64],
        dt: f64,
    ) -> Result<StepInfo, KinematicsError> {
        self.step_slowed(settings, target, q, qd, dt, 1.0)
    }
    /// [`Self::step`] slowed down by at least `slowdown`; see [`ArmController::step_slowed`].
    fn step_slowed(
        &mut self,
        settings: &ControlSettings,
        target: &HandTargets,
        q: &[f64],
        qd: &[f64],
        dt: f64,
        slowdown: f64,
    ) -> Result<StepInfo, KinematicsError>;
    /// Puts the controller back as it was before its last step; see
    /// [`ArmController::undo_step`].
    fn undo_step(&mut self);
    /// The exact smallest singular value of J at the current command.
    fn sigma_min_now(&self) -> Result<f64, KinematicsError>;
    /// Restarts from the joint state `q` (rad), `qd` (rad/s); see [`ArmController::reset`].
    fn reset(&mut self, q: &[f64], qd: &[f64]) -> Result<(), KinematicsError>;
    /// A boxed copy of this controller (what `Clone` for `Box<dyn ArmControl>` uses).
    fn box_clone(&self) -> Box<dyn ArmControl>;
}

impl Clone for Box<dyn ArmControl> {
    fn clone(&self) -> Self {
        self.box_clone()
    }
}

fn vector<const N: usize>(what: &'static str, v: &[f64]) -> Result<SVector<f64, N>, KinematicsError> {
    if v.len() != N {
        return Err(KinematicsError::WrongLength {
            what,
            expected: N,
            got: v.len(),
        });
    }
    Ok(SVector::from_column_slice(v))
}

impl<const N: usize> ArmControl for ArmController<N> {
    fn dof(&self) -> usize {
        N
    }

    fn chain(&self) -> &Chain {
        ArmController::chain(self)
    }

    fn command(&self) -> CommandView<'_> {
        let c = ArmController::command(self);
        CommandView {
            q: c.q.as_slice(),
            qd: c.qd.as_slice(),
            qdd: c.qdd.as_slice(),
        }
    }

    fn step_slowed(
        &mut self,
        settings: &ControlSettings,
        target: &HandTargets,
        q: &[f64],
        qd: &[f64],
        dt: f64,
        slowdown: f64,
    ) -> Result<StepInfo, KinematicsError> {
        let (q, qd) = (vector::<N>("measured q", q)?, vector::<N>("measured qd", qd)?);
        ArmController::step_slowed(self, settings, target, &q, &qd, dt, slowdown)
    }

    fn undo_step(&mut self) {
        ArmController::undo_step(self)
    }

    fn sigma_min_now(&self) -> Result<f64, KinematicsError> {
        ArmController::sigma_min_now(self)
    }

    fn reset(&mut self, q: &[f64], qd: &[f64]) -> Result<(), KinematicsError> {
        let (q, qd) = (vector::<N>("q", q)?, vector::<N>("qd", qd)?);
        ArmController::reset(self, &q, &qd)
    }

    fn box_clone(&self) -> Box<dyn ArmControl> {
        Box::new(self.clone())
    }
}

fn boxed<const N: usize>(chain: &Chain, q0: &[f64]) -> Result<Box<dyn ArmControl>, KinematicsError> {
    Ok(Box::new(ArmController::<N>::new(chain, &vector::<N>("q0", q0)?)?))
}

/// The controller of `chain` starting at rest at `q0` (rad, within the limits), for any joint
/// count from [`MIN_ARM_JOINTS`] to [`MAX_ARM_JOINTS`].
pub fn arm_controller(chain: &Chain, q0: &[f64]) -> Result<Box<dyn ArmControl>, KinematicsError> {
    match chain.dof() {
        6 => boxed::<6>(chain, q0),
        7 => boxed::<7>(chain, q0),
        8 => boxed::<8>(chain, q0),
        9 => boxed::<9>(chain, q0),
        10 => boxed::<10>(chain, q0),
        11 => boxed::<11>(chain, q0),
        12 => boxed::<12>(chain, q0),
        n => Err(KinematicsError::UnsupportedJointCount {
            got: n,
            min: MIN_ARM_JOINTS,
            max: MAX_ARM_JOINTS,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chain::{DhConvention, DhRow};
    use crate::se3::Pose;

    fn planar(n: usize) -> Chain {
        let rows: Vec<DhRow> = (0..n)
            .map(|i| DhRow {
                a: 0.1,
                alpha: if i % 2 == 0 { std::f64::consts::FRAC_PI_2 } else { 0.0 },
                d: 0.05,
                theta0: 0.0,
            })
            .collect();
        Chain::from_dh(&rows, DhConvention::Standard, Pose::identity(), Pose::identity(), None).unwrap()
    }

    #[test]
    fn every_supported_count_gets_its_own_controller_and_others_a_typed_error() {
        for n in MIN_ARM_JOINTS..=MAX_ARM_JOINTS {
            let q0 = vec![0.1; n];
            let c = arm_controller(&planar(n), &q0).unwrap();
            assert_eq!(c.dof(), n);
            assert_eq!(c.command().q, &q0[..]);
            assert!(c.command().qd.iter().all(|v| *v == 0.0));
        }
        for n in [1, 5, 13, 40] {
            let e = arm_controller(&planar(n), &vec![0.1; n]).unwrap_err();
            assert_eq!(
                e.to_string(),
                format!("an arm of {n} joints is not supported: arms need 6 to 12 revolute joints")
            );
        }
        let e = arm_controller(&planar(7), &[0.0; 6]).unwrap_err();
        assert!(
            matches!(
                e,
                KinematicsError::WrongLength {
                    expected: 7,
                    got: 6,
                    ..
                }
            ),
            "{e}"
        );
    }
}
