//! Coordinated control of two arms holding one payload: each control period the payload's
//! desired motion is resolved through the grasp into both hands' targets, and each arm's
//! resolved-motion controller follows its hand.

use nalgebra::SVector;

use crate::chain::Chain;
use crate::closed_chain::Grasp;
use crate::control::{ArmCommand, ArmController, ControlSettings, HandTargets, StepInfo};
use crate::error::KinematicsError;
use crate::trajectory::MotionState;

/// Measured joint state of one arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState<const N: usize> {
    pub q: SVector<f64, N>,
    pub qd: SVector<f64, N>,
}

/// Both arms' controllers and the grasp that couples them.
#[derive(Debug, Clone)]
pub struct Coordinator<const N: usize> {
    pub settings: ControlSettings,
    grasp: Grasp,
    arms: [ArmController<N>; 2],
}

impl<const N: usize> Coordinator<N> {
    /// Controllers for arms 0 (left) and 1 (right) starting at rest at `q0`.
    pub fn new(
        chains: [&Chain; 2],
        grasp: Grasp,
        q0: [SVector<f64, N>; 2],
        settings: ControlSettings,
    ) -> Result<Self, KinematicsError> {
        let arms = [
            ArmController::new(chains[0], &q0[0])?,
            ArmController::new(chains[1], &q0[1])?,
        ];
        Ok(Coordinator { settings, grasp, arms })
    }

    pub fn grasp(&self) -> &Grasp {
        &self.grasp
    }

    pub fn arm(&self, i: usize) -> &ArmController<N> {
        &self.arms[i]
    }

    pub fn command(&self, i: usize) -> &ArmCommand<N> {
        self.arms[i].command()
    }

    /// One control period of length `dt`. `start`, `mid` and `end` are the payload's desired
    /// motion at the start, middle and end of the period (RMPC aims at `end`; RMRC and RMAC
    /// correct errors against `start` and feed forward `mid`).
    pub fn step(
        &mut self,
        start: &MotionState,
        mid: &MotionState,
        end: &MotionState,
        measured: &[JointState<N>; 2],
        dt: f64,
    ) -> Result<[StepInfo; 2], (usize, KinematicsError)> {
        let (a, b, c) = (
            self.grasp.resolve(start),
            self.grasp.resolve(mid),
            self.grasp.resolve(end),
        );
        let mut info = [StepInfo::default(); 2];
        for i in 0..2 {
            let targets = HandTargets {
                start: a[i],
                mid: b[i],
                end: c[i],
            };
            info[i] = self.arms[i]
                .step(&self.settings, &targets, &measured[i].q, &measured[i].qd, dt)
                .map_err(|e| (i, e))?;
        }
        Ok(info)
    }
}
